"""``groupmood adapt --site NAME``: adapt the reader to a site from the faces its staff labelled,
in this process (the same steps as the dashboard's "Adapt to this site", app/worker/adapt_steps.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any
from urllib.parse import quote

from app.cli.common import EXIT_USAGE, service_settings
from app.pipeline.models import DEFAULT_MODEL

DESCRIPTION = """\
Fit the parent model to one site from the faces its staff labelled in the dashboard (the site's
label page, or face labels given through the API), and keep the result only if it reads the
site's people better.

The parent model reads each labelled face, cropped from its recording's stored video; a small
adapter on its reading (a bias on each of the 7 emotions; 7x7 weights too from 500 labels) is
fitted to the labels together with the parent's own training photos, so that it learns what is
particular to the site without forgetting the rest.
It is scored by cross-validation by person: each person's faces are read by an adapter fitted
without them. Only if it beats the parent on that score (balanced valence accuracy; a bootstrap
over people must find it no better in under 5% of resamples) is it registered, as
site-<name>; use it with --model site-<name>, or make it the site's default for uploads and
live streams on the dashboard's Models page (or PUT /api/v1/sites/NAME/model).

It reads the database and videos of --data (stop nothing: `serve` may run meanwhile) and writes
only the model files in its models/ folder.
"""


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    a = sub.add_parser(
        "adapt",
        help="adapt the emotion model to a site from its staff's face labels (registered only if better)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    a.add_argument("--site", required=True, metavar="NAME", help="the site, as its recordings name it")
    a.add_argument(
        "--parent",
        default=DEFAULT_MODEL,
        metavar="MODEL",
        help=f"the model to adapt, by name: bundled or registered, not itself an adaptation (default {DEFAULT_MODEL})",
    )
    a.add_argument("--data", type=Path, default=None, help="the service's data folder (default ./groupmood-data)")
    a.add_argument("--quiet", action="store_true", help="no progress bar and no log lines; the scores only")
    a.set_defaults(run=run)


def _score(name: str, s: dict[str, Any]) -> str:
    emotion = "" if s["emotion"] is None else f", 7 emotions {s['emotion']:.1%}"
    return f"{name}: balanced valence accuracy {s['balanced_valence']:.1%} (valence {s['valence']:.1%}{emotion})"


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from app.db import adaptations as store
    from app.db import repository as repo
    from app.db.migrate import upgrade
    from app.db.session import make_engine, make_sessionmaker
    from app.pipeline.classify import make_classifier
    from app.training.adapt import AdaptError
    from app.worker.adapt_steps import parent_model, run_steps

    settings = service_settings(args)
    parent = parent_model(args.parent, settings.registry)  # ModelError: main prints it
    if not settings.database_url and not (settings.data_dir / "groupmood.db").is_file():
        print(
            f"groupmood adapt: error: {settings.data_dir} holds no groupmood database: give --data the folder "
            "`groupmood serve --data` keeps the site's recordings and labels in",
            file=sys.stderr,
        )
        return EXIT_USAGE
    engine = make_engine(settings.db_url)
    try:
        upgrade(engine)
        with make_sessionmaker(engine)() as session:
            site = store.site_by_name(session, name=args.site.strip())
            if site is None:
                known = ", ".join(repr(s.name) for s in repo.list_sites(session)) or "none yet"
                print(
                    f"groupmood adapt: error: no site {args.site!r} in {settings.data_dir} (known: {known}); "
                    "a site is named by the recordings uploaded or streamed with it",
                    file=sys.stderr,
                )
                return EXIT_USAGE
            name = site.name
            bar = tqdm(total=100, unit="%", desc=f"adapting to {name}", disable=args.quiet or None, leave=False)

            def progress(share: float, line: str) -> None:
                bar.update(round(share * 100) - bar.n)
                if line and not args.quiet:
                    bar.write(line, file=sys.stderr)

            try:
                outcome = run_steps(
                    session,
                    site,
                    parent,
                    classifier=make_classifier,
                    registry=settings.registry,
                    progress=progress,
                    stop=lambda: False,
                    meta={"by": "groupmood adapt"},
                )
            except AdaptError as exc:
                print(
                    f"groupmood adapt: {exc}, on the site's label page (/sites/{quote(name)}/label of "
                    "`groupmood serve`) or through the labels API",
                    file=sys.stderr,
                )
                return EXIT_USAGE
            finally:
                bar.close()
    finally:
        engine.dispose()
    r = outcome.result
    print(f"{r['labels']} labelled faces of {r['people']} people in {r['recordings']} recordings of {name}")
    print(_score(f"parent  {parent}", r["parent"]))
    print(_score("adapted", r["adapted"]))
    print(f"gain {r['gain'] * 100:+.1f} points (no better in {r['p_no_gain']:.1%} of resamples of the people)")
    if r["by_recording"]:
        parent_rec, adapted_rec = r["by_recording"]
        print(
            f"leaving one recording out: {adapted_rec['balanced_valence']:.1%} against "
            f"{parent_rec['balanced_valence']:.1%}"
        )
    print(r["reason"])
    if outcome.model:
        print(f"decision: better; {'; '.join(outcome.lines[1:])} (use --model {outcome.model})")
    else:
        print("decision: not better; nothing registered")
    return 0
