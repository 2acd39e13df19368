"""The ``groupmood`` command."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from app.pipeline.config import DetectorName, Fusion, Method, PipelineConfig
from app.pipeline.types import Analysis

EXIT_USAGE = 2

DESCRIPTION = """\
groupmood tells how the groups a social robot met felt, and when.

It detects the faces in every frame of a recording, classifies each face's emotion,
fuses the faces of a frame into the group's valence (positive, neutral, negative), and
splits the recording into scenes - the groups the robot walked up to - from the size
of the biggest face in each block of --beta frames (Quiroz et al., 2022).
"""

ANALYZE_EPILOG = """\
methods:
  default  YuNet faces, IoU face tracks, temporal smoothing of each track (better)
  paper    Viola-Jones faces, no tracking or smoothing, predominant fusion (the paper)

fusion (how the faces of one frame become the group's emotion):
  predominant  the most frequent face valence; positive/negative weigh 1.5x neutral
  area         face valences weighted by face area (near people count more)
  mean         mean of the faces' probability vectors, then the strongest valence

examples:
  groupmood analyze visit.mp4
  groupmood analyze visit.mp4 --json visit.json --keyframes visit-keyframes/
  groupmood analyze frames/ --method paper --beta 15 --csv frames.csv
"""


def _add_engine_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--beta", type=int, default=None, help="frames per block for scene detection (default 10)")
    p.add_argument(
        "--detector",
        choices=[d.value for d in DetectorName],
        default=None,
        help="face detector (default: yunet; haar with --method paper)",
    )
    p.add_argument(
        "--fusion",
        choices=[f.value for f in Fusion],
        default=None,
        help="how faces of a frame are fused (default predominant)",
    )
    p.add_argument(
        "--method",
        choices=[m.value for m in Method],
        default="default",
        help="default (better) or paper (reproduces Quiroz et al. 2022)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="groupmood", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    a = sub.add_parser(
        "analyze",
        help="analyse a video, an image folder or an image",
        description="Analyse a recording: faces, emotions, scenes.",
        epilog=ANALYZE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    a.add_argument("input", type=Path, help="video file (mp4, avi, mkv, mov...), folder of images, or an image")
    _add_engine_options(a)
    a.add_argument("--json", type=Path, metavar="OUT.json", help="write the full analysis (groupmood.analysis/1)")
    a.add_argument("--csv", type=Path, metavar="OUT.csv", help="write one row per frame")
    a.add_argument("--keyframes", type=Path, metavar="DIR", help="write an annotated key frame per scene")
    a.add_argument("--annotate", type=Path, metavar="OUT.mp4", help="write the video with boxes and emotions")
    a.add_argument("--quiet", action="store_true", help="no progress bar")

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
    _add_engine_options(e)
    e.add_argument("--quiet", action="store_true", help="no progress bar")

    s = sub.add_parser(
        "serve",
        help="start the web dashboard, REST API, live websocket and worker",
        description="Start groupmood on this machine: web server, analysis worker and SQLite database "
        "under --data. Open http://HOST:PORT/ in a browser; the API is at /docs.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("--host", default=None, help="address to bind (default 127.0.0.1; others require an API token)")
    s.add_argument("--port", type=int, default=None, help="port (default 8000)")
    s.add_argument("--data", type=Path, default=None, help="data folder (default ./groupmood-data)")
    s.add_argument("--demo", action="store_true", help="load a sample video at first start")
    s.add_argument("--no-worker", action="store_true", help="do not start a worker (run `groupmood worker` yourself)")

    w = sub.add_parser("worker", help="run the analysis worker alone (serve starts one for you)")
    w.add_argument("--data", type=Path, default=None, help="data folder (default ./groupmood-data)")
    return parser


def _config(args: argparse.Namespace) -> PipelineConfig:
    return PipelineConfig.for_method(args.method, beta=args.beta, detector=args.detector, fusion=args.fusion)


def run_analysis(path: Path, config: PipelineConfig, *, quiet: bool) -> Analysis:
    from tqdm import tqdm

    from app.pipeline.classify import make_classifier
    from app.pipeline.detect import make_detector
    from app.pipeline.run import analyze
    from app.pipeline.sources import open_source

    source = open_source(path)
    detector, classifier = make_detector(config), make_classifier(config.model)
    bar = tqdm(
        total=source.info.frames or None,
        unit="frame",
        desc=path.name,
        disable=quiet or None,
        file=sys.stderr,
        leave=False,
    )

    def progress(done: int, _total: int | None) -> None:
        bar.update(done - bar.n)

    try:
        return analyze(source, config, detector, classifier, progress=progress)
    finally:
        bar.close()


def _fmt_time(seconds: float | None) -> str:
    return "" if seconds is None else f"{seconds:6.1f}s"


def print_summary(analysis: Analysis) -> None:
    s, t = analysis.source, analysis.timings
    wall = t.get("wall_s", 0.0)
    fps = s.frames / wall if wall else 0.0
    faces = sum(len(f.faces) for f in analysis.frames)
    with_face = sum(1 for f in analysis.frames if f.faces)
    st = analysis.settings
    print(
        f"{Path(s.path).name}: {s.frames} frames, {s.width}x{s.height}"
        + (f", {s.fps:.2f} fps" if s.fps else "")
        + f" - analysed in {wall:.1f} s ({fps:.0f} frames/s)"
    )
    print(
        f"method {st['method']}: {st['detector']} faces, {st['model']} emotions, {st['fusion']} fusion, "
        f"beta={st['beta']}; {faces} faces in {with_face} frames"
    )
    if s.decode_errors:
        print(f"warning: {s.decode_errors} frames could not be decoded and were skipped")
    print(f"{'scene':>5}  {'frames':>11}  {'start':>7}  {'end':>7}  {'faces/frame':>11}  emotion")
    for sc in analysis.scenes:
        members = analysis.frames[sc.start_frame - 1 : sc.end_frame]
        per = sum(len(f.faces) for f in members) / len(members)
        print(
            f"{sc.number:>5}  {sc.start_frame:>5}-{sc.end_frame:<5}  {_fmt_time(members[0].time_s):>7}  "
            f"{_fmt_time(members[-1].time_s):>7}  {per:>11.1f}  {sc.emotion or 'no face'}"
        )
    print(f"video emotion: {analysis.emotion or 'no face'}")


def cmd_analyze(args: argparse.Namespace) -> int:
    from app.pipeline.export import write_csv, write_json
    from app.pipeline.render import render
    from app.pipeline.sources import open_source

    config = _config(args)
    analysis = run_analysis(args.input, config, quiet=args.quiet)
    print_summary(analysis)
    if args.json:
        write_json(analysis, args.json)
        print(f"wrote {args.json}")
    if args.csv:
        write_csv(analysis, args.csv)
        print(f"wrote {args.csv}")
    if args.keyframes or args.annotate:
        written = render(open_source(args.input), analysis, keyframes_dir=args.keyframes, video_path=args.annotate)
        if args.keyframes:
            print(f"wrote {sum(1 for p in written if p.suffix == '.jpg')} key frames to {args.keyframes}")
        if args.annotate:
            print(f"wrote {args.annotate}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from app.pipeline.evaluate import evaluate, read_labels

    labels = read_labels(args.labels, args.input)
    if not labels:
        print(f"groupmood: error: {args.labels}: no labelled frame", file=sys.stderr)
        return EXIT_USAGE
    config = _config(args)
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


def _service_settings(args: argparse.Namespace) -> Any:
    from app.settings import Settings

    overrides = {
        k: v
        for k, v in {
            "data_dir": args.data,
            "host": getattr(args, "host", None),
            "port": getattr(args, "port", None),
        }.items()
        if v is not None
    }
    return Settings(**overrides)


def cmd_serve(args: argparse.Namespace) -> int:
    from app.service import serve

    return serve(_service_settings(args), demo=args.demo, start_worker_process=not args.no_worker)


def cmd_worker(args: argparse.Namespace) -> int:
    from app.worker.main import run_worker

    run_worker(_service_settings(args))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from app.pipeline.evaluate import LabelsError
    from app.pipeline.sources import SourceError

    args = build_parser().parse_args(argv)
    commands = {"analyze": cmd_analyze, "evaluate": cmd_evaluate, "serve": cmd_serve, "worker": cmd_worker}
    try:
        return commands[args.command](args)
    except (SourceError, LabelsError) as exc:
        print(f"groupmood: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:  # invalid settings, e.g. --beta 0
        print(f"groupmood: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("groupmood: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
