"""``groupmood evaluate``: an analysis scored against per-frame valence labels (the paper's Tables 5/6)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.cli.common import EXIT_USAGE, add_engine_options, engine_config, run_analysis


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    e = sub.add_parser(
        "evaluate",
        help="compare an analysis with per-frame valence labels",
        description="Analyse INPUT and score it against LABELS (the paper's Tables 5/6).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="LABELS: a CSV with columns Frame,Emotion (1-based frame numbers; positive, neutral "
        "or negative; blank = not labelled), or an .xlsx with one such sheet per video "
        "(the sheet named after the video is used).",
    )
    e.add_argument("input", type=Path)
    e.add_argument("labels", type=Path)
    add_engine_options(e)
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from app.pipeline.evaluate import evaluate, read_labels

    labels = read_labels(args.labels, args.input)
    if not labels:
        print(f"groupmood: error: {args.labels}: no labelled frame", file=sys.stderr)
        return EXIT_USAGE
    config = engine_config(args)
    analysis = run_analysis(args.input, config, quiet=args.quiet)
    ev = evaluate(analysis, labels, polar_weight=config.polar_weight)
    print(f"{Path(analysis.source.path).name}: method {config.method}, {ev.frames_labelled} labelled frames")
    print(f"{'scene':>5}  {'frames':>11}  {'predicted':>9}  {'labelled':>9}  frame accuracy")
    for s in ev.scenes:
        acc = (
            f"{s.frames_correct / s.frames_labelled:.1%} ({s.frames_correct}/{s.frames_labelled})"
            if s.frames_labelled
            else "-"
        )
        print(
            f"{s.number:>5}  {s.start_frame:>5}-{s.end_frame:<5}  {s.predicted or '-':>9}  "
            f"{s.labelled or '-':>9}  {acc}"
        )
    print(f"video emotion: predicted {ev.video_predicted or '-'}, labelled {ev.video_labelled or '-'}")
    if ev.accuracy is not None:
        print(f"per-frame accuracy: {ev.accuracy:.1%} ({ev.frames_correct}/{ev.frames_labelled})")
    print("confusion (rows: label, columns: predicted):")
    cols = ["positive", "neutral", "negative", "none"]
    print(f"{'':>10}" + "".join(f"{c:>10}" for c in cols))
    for truth, row in ev.confusion.items():
        print(f"{truth:>10}" + "".join(f"{row[c]:>10}" for c in cols))
    return 0
