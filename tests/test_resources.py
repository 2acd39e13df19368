"""Run-time files are found through the package (app/resources.py), in a source checkout as in a wheel."""

from __future__ import annotations

import pytest

from app import __version__, resources
from app.cli import main
from app.db.migrate import alembic_config
from app.pipeline import assets
from tests.conftest import ROOT


def test_a_source_checkout_finds_the_top_level_folders() -> None:
    assert resources.templates_dir() == ROOT / "templates" and (resources.templates_dir() / "base.html").is_file()
    assert resources.static_dir() == ROOT / "static" and (resources.static_dir() / "css" / "app.css").is_file()
    assert resources.migrations_dir() == ROOT / "migrations" and (resources.migrations_dir() / "env.py").is_file()
    assert resources.alembic_ini() == ROOT / "alembic.ini"
    assert alembic_config().get_main_option("script_location") == str(ROOT / "migrations")


def test_models_and_demo_are_package_data() -> None:
    for path in (assets.YUNET_MODEL, assets.MINIXCEPTION_WEIGHTS, assets.MINIXCEPTION_FT, assets.DEMO_VIDEO):
        assert path.is_file() and path.is_relative_to(ROOT / "app" / "assets")


def test_a_missing_resource_names_itself_and_the_fix() -> None:
    with pytest.raises(resources.ResourceError, match=r"groupmood's nothing-here is missing: .* reinstall groupmood"):
        resources._find("nothing-here")


def test_version_comes_from_the_package(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"groupmood {__version__}"
