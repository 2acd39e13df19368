"""Where the files the product needs at run time are: templates, static files, the Alembic scripts, assets.

The source tree keeps them at the top level (``templates/``, ``static/``, ``migrations/``, ``alembic.ini``);
the wheel maps them into the package as ``app/_data/...`` (pyproject.toml, ``[tool.hatch.build.targets.wheel]``).
Both are found through ``importlib.resources``: the packaged copy first, then, in a source or editable
checkout, the folder beside the ``app`` package.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

#: inside the installed package, where the wheel puts the top-level folders
PACKAGED = "_data"


class ResourceError(RuntimeError):
    """A file the product ships is missing: the installation is broken."""


def _package_dir() -> Path:
    root = files("app")
    if not isinstance(root, Path):  # a zip import: the dashboard and Alembic need real folders
        raise ResourceError(f"groupmood is installed as a zip ({root}); install it from the wheel with pip instead")
    return root


def _find(name: str) -> Path:
    """``app/_data/NAME`` in an installed wheel, else ``NAME`` beside the ``app`` package (a source checkout)."""
    package = _package_dir()
    for candidate in (package / PACKAGED / name, package.parent / name):
        if candidate.exists():
            return candidate
    raise ResourceError(
        f"groupmood's {name} is missing: not in {package / PACKAGED} (an installed wheel) nor in {package.parent} "
        "(a source checkout); reinstall groupmood (pip install groupmood-*.whl, or pip install -e . in the project)"
    )


def templates_dir() -> Path:
    """The dashboard's Jinja2 templates."""
    return _find("templates")


def static_dir() -> Path:
    """The dashboard's CSS, JavaScript and images, served under ``/static``."""
    return _find("static")


def migrations_dir() -> Path:
    """The Alembic scripts (``env.py``, ``versions/``): Alembic's ``script_location``."""
    return _find("migrations")


def alembic_ini() -> Path:
    """Alembic's configuration (logging, and ``script_location`` for the ``alembic`` command in a checkout)."""
    return _find("alembic.ini")


def docs_site_dir() -> Path | None:
    """The built docs site (``mkdocs build``: ``site/`` in a checkout, ``app/_data/site`` if a package
    ships it), served by ``groupmood serve`` under ``/docs-site/``; None when it was not built."""
    package = _package_dir()
    for candidate in (package / PACKAGED / "site", package.parent / "site"):
        if (candidate / "index.html").is_file():
            return candidate
    return None


def assets_dir() -> Path:
    """Models and the demo clip, each with its licence: package data in both layouts."""
    return _package_dir() / "assets"
