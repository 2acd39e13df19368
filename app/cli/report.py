"""``groupmood report``: a report to hand round, as one self-contained HTML file (no server, no
network needed to read or print it): of a stored recording, of a site over a date range, or of an
analysis document written by ``groupmood analyze --json``."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from datetime import date, datetime, time
from pathlib import Path

from app.cli.common import EXIT_USAGE, service_settings

EPILOG = """\
examples:
  groupmood report 12 --out visit-12.html
  groupmood report --site "Museum - Hall 2" --from 2026-03-01 --to 2026-03-31 --out march.html
  groupmood analyze visit.mp4 --json visit.json --keyframes visit-keyframes/
  groupmood report --json visit.json --keyframes visit-keyframes/ --out visit.html

The file holds its pictures (key frames, charts); open it in a browser and print it (A4).
"""


def _day(text: str) -> date:
    try:
        return date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a date like 2026-03-31") from None


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    r = sub.add_parser(
        "report",
        help="write a report of a recording or a site as one HTML file that prints on A4",
        description="Write a report: what the group felt (shares), the timeline, the scenes with their key "
        "frames, the people, the method and its caveats, as one HTML file that needs no server.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r.add_argument("recording", type=int, nargs="?", help="the id of a stored recording (the dashboard's URLs)")
    r.add_argument("--site", help="a site's report instead: its finished recordings in --from..--to")
    r.add_argument("--from", dest="start", type=_day, metavar="DAY", help="first day (YYYY-MM-DD) of a site report")
    r.add_argument("--to", dest="end", type=_day, metavar="DAY", help="last day (YYYY-MM-DD), included")
    r.add_argument(
        "--json",
        dest="document",
        type=Path,
        metavar="ANALYSIS.json",
        help="a report of an analysis written by `groupmood analyze --json` instead (no database)",
    )
    r.add_argument(
        "--keyframes",
        type=Path,
        metavar="DIR",
        help="with --json: the key frames `groupmood analyze --keyframes DIR` wrote",
    )
    r.add_argument("--title", help="the report's title (default: the recording's)")
    r.add_argument("--out", type=Path, required=True, metavar="REPORT.html", help="the file to write")
    r.add_argument("--data", type=Path, default=None, help="data folder of the service (default ./groupmood-data)")
    r.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    chosen = [x for x in (args.recording is not None, bool(args.site), args.document is not None) if x]
    if len(chosen) != 1:
        print("groupmood report: error: name one of: a RECORDING id, --site NAME, or --json FILE", file=sys.stderr)
        return EXIT_USAGE
    if (args.start or args.end) and not args.site:
        print("groupmood report: error: --from and --to go with --site", file=sys.stderr)
        return EXIT_USAGE
    if args.start and args.end and args.end < args.start:
        print(f"groupmood report: error: --to {args.end} is before --from {args.start}", file=sys.stderr)
        return EXIT_USAGE
    if args.document is not None:
        html = _from_document(args.document, args.keyframes, args.title)
    else:
        html = _from_database(args)
        if html is None:
            return EXIT_USAGE
    args.out.write_text(html, encoding="utf-8")
    print(f"wrote {args.out} ({len(html.encode()) / 1e6:.1f} MB)")
    return 0


def _from_document(path: Path, keyframes: Path | None, title: str | None) -> str:
    import json

    from app.report.facts import Meta, recording_facts
    from app.report.render import render_recording

    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    doc = json.loads(path.read_text())
    facts = recording_facts(doc, Meta(title=title or Path(str(doc.get("source", {}).get("path") or path)).name))
    return render_recording(facts, _keyframe_files(keyframes, [s["number"] for s in facts.scenes]))


def _keyframe_files(folder: Path | None, scenes: list[int]) -> dict[int, bytes]:
    """`analyze --keyframes` names them scene_NNN.jpg (any name ending in the scene's number works)."""
    import re

    if folder is None:
        return {}
    if not folder.is_dir():
        raise ValueError(f"{folder}: no such folder of key frames")
    found = {}
    for file in sorted(folder.glob("*.jpg")):
        digits = re.findall(r"\d+", file.stem)
        if digits and int(digits[-1]) in scenes:
            found[int(digits[-1])] = file.read_bytes()
    return found


def _from_database(args: argparse.Namespace) -> str | None:
    from app.db.migrate import upgrade
    from app.db.session import make_engine, make_sessionmaker
    from app.report import load
    from app.report.render import render_recording, render_site

    settings = service_settings(args)
    if not settings.database_url and not (settings.data_dir / "groupmood.db").is_file():
        print(f"groupmood report: error: no database in {settings.data_dir}; pass --data DIR", file=sys.stderr)
        return None
    engine = make_engine(settings.db_url)
    try:
        upgrade(engine)
        with make_sessionmaker(engine)() as session:
            if args.site:
                start = datetime.combine(args.start, time()) if args.start else None
                end = datetime.combine(args.end, time()) if args.end else None
                return render_site(load.site(session, args.site, start, end))
            facts, keyframes = load.recording(session, args.recording, blur=settings.blur_faces)
            if args.title:
                facts.meta = replace(facts.meta, title=args.title)
            return render_recording(facts, keyframes)
    except load.ReportError as exc:
        print(f"groupmood report: error: {exc}", file=sys.stderr)
        return None
    finally:
        engine.dispose()
