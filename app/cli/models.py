"""``groupmood models list|show|export|remove``: the emotion models a data folder offers (bundled,
trained with ``groupmood train --register``, adapted to a site with ``groupmood adapt``)."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from app.cli.common import EXIT_USAGE, service_settings

DESCRIPTION = """\
The emotion models of a data folder: the bundled ones (shipped with groupmood), then those
registered in DATA/models/ - trained (groupmood train --register NAME) or adapted to a site
(groupmood adapt --site NAME, or the dashboard's "Adapt to this site"). Analyses, uploads and
live streams name a model by its name (--model NAME, the upload form, the stream's hello).

  groupmood models list                 the models, with kind, parent, site and score
  groupmood models show site-hall-2     one model in full (JSON)
  groupmood models export site-hall-2 --out site-hall-2.pt
                                        its file, to register on another machine:
                                        copy it to that data folder's models/ (with its .json)
  groupmood models remove site-hall-2   delete a registered model (not a bundled one, nor
                                        one a site uses as its default)
"""
DATA_HELP = "data folder (default ./groupmood-data); its models/ holds the registered models"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    m = sub.add_parser(
        "models",
        help="list, show, export or remove the emotion models (bundled, trained, adapted to a site)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    actions = m.add_subparsers(dest="action", metavar="ACTION", required=True)
    ls = actions.add_parser("list", help="the models: name, kind, parent, site, score, size, created")
    ls.add_argument("--json", action="store_true", help="one JSON list instead of the table")
    show = actions.add_parser("show", help="one model in full, as JSON (its score and how it was made)")
    show.add_argument("name", help="the model's name, as `models list` shows it")
    export = actions.add_parser("export", help="copy a registered model's file out (to use on another machine)")
    export.add_argument("name", help="a registered model's name")
    export.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="FILE",
        help="where to write it (NAME.pt; copy it with NAME.json to another data folder's models/)",
    )
    remove = actions.add_parser("remove", help="delete a registered model (not bundled, not a site's default)")
    remove.add_argument("name", help="a registered model's name")
    for parser in (ls, show, export, remove):
        parser.add_argument("--data", type=Path, default=None, help=DATA_HELP)
        parser.set_defaults(run=run)


def _score(info: Any) -> str:
    if not info.score:
        return ""
    s = info.score
    return f"{s['adapted']['balanced_valence']:.0%} vs {s['parent']['balanced_valence']:.0%} ({s['gain'] * 100:+.1f})"


def _table(models: list[Any]) -> str:
    header = ("NAME", "KIND", "PARENT", "SITE", "SCORE (ADAPTED VS PARENT)", "SIZE", "CREATED")
    rows = [
        (
            m.name,
            m.kind,
            m.parent or "",
            m.site or "",
            _score(m),
            f"{m.size_bytes / 1e6:.1f} MB" if m.size_bytes >= 100_000 else f"{m.size_bytes / 1e3:.1f} kB",
            (m.created_at or "")[:16].replace("T", " "),
        )
        for m in models
    ]
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    return "\n".join(
        "  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in [header, *rows]
    )


def _sites_using(settings: Any, name: str) -> list[str]:
    """The sites whose default model is ``name``, when the data folder has a database."""
    from app.db import adaptations as store
    from app.db.session import make_engine, make_sessionmaker

    if not settings.database_url and not (settings.data_dir / "groupmood.db").is_file():
        return []
    engine = make_engine(settings.db_url)
    try:
        with make_sessionmaker(engine)() as session:
            return [s.name for s in store.sites_using_model(session, model=name)]
    except Exception:  # an older database without the column: no site has a default
        return []
    finally:
        engine.dispose()


def run(args: argparse.Namespace) -> int:
    from app.pipeline import model_store

    settings = service_settings(args)
    registry = settings.registry
    if args.action == "list":
        models = model_store.list_models(registry)
        print(json.dumps([m.to_dict() for m in models], indent=2) if args.json else _table(models))
        return 0
    info = model_store.model_info(registry, args.name)  # ModelError names the choices; main prints it
    if args.action == "show":
        print(json.dumps({**info.to_dict(), "used_by": _sites_using(settings, info.name)}, indent=2))
        return 0
    if args.action == "export":
        source = model_store.model_file(registry, info.name)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, args.out)
        print(f"wrote {args.out} ({info.kind} model {info.name}, {info.size_bytes / 1e3:.1f} kB)")
        return 0
    sites = _sites_using(settings, info.name)
    if sites:
        print(
            f"groupmood models: error: {info.name} is the default model of site {', '.join(map(repr, sites))}: give "
            "the site another default first (the dashboard's Models page, or PUT /api/v1/sites/NAME/model)",
            file=sys.stderr,
        )
        return EXIT_USAGE
    model_store.remove_model(registry, info.name)
    print(f"removed {info.name}")
    return 0
