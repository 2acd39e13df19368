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
  default  YuNet faces, IoU face tracks, temporal smoothing of each track, a quality gate,
           the mini-Xception fine-tuned on faces-dev, scenes cut on a 25% face-size drop
  paper    Viola-Jones faces, FER2013 mini-Xception, no tracking or smoothing, predominant
           fusion, scenes cut on any face-size drop (Quiroz et al. 2022, Algorithm 1)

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
        "--model",
        default=None,
        help="emotion model: minixception-ft (default), minixception (FER2013, the paper method's), faceapi "
        "(face-api.js), a file or a name",
    )
    p.add_argument(
        "--min-face",
        type=int,
        default=None,
        metavar="PX",
        help="ignore faces whose shorter side is below PX pixels (default 20)",
    )
    p.add_argument(
        "--min-score",
        type=float,
        default=None,
        metavar="S",
        help="YuNet detector confidence, 0-1, a face needs (default 0.6; haar gives no score)",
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

    d = sub.add_parser(
        "dataset",
        help="build labelled face folders (DIR/<label>/*.jpg)",
        description="Dataset tools of the paper's Section 4.",
    )
    dsub = d.add_subparsers(dest="dataset_command", metavar="ACTION", required=True)
    dx = dsub.add_parser("extract", help="save every face of videos where everyone shows one emotion")
    dx.add_argument("videos", type=Path, nargs="+")
    dx.add_argument("--label", required=True, help="the emotion everybody shows in these videos")
    dx.add_argument("--out", type=Path, required=True)
    dx.add_argument("--min-face", type=int, default=48, help="smallest face side in pixels (default 48)")
    dx.add_argument(
        "--dedup",
        type=float,
        default=6.0,
        help="skip a crop this close (mean grey-level difference) to the track's previous one",
    )
    di = dsub.add_parser("import", help="turn an image,emotion labels file into the folder layout")
    di.add_argument("labels", type=Path)
    di.add_argument("images", type=Path)
    di.add_argument("--out", type=Path, required=True)
    ds = dsub.add_parser("stats", help="counts per class, a sample grid PNG and the train/validation split")
    ds.add_argument("dir", type=Path)
    ds.add_argument("--val-split", type=float, default=0.18)

    t = sub.add_parser(
        "train",
        help="train or fine-tune the emotion classifier on a labelled folder",
        description="Train on DIR/<label>/*.jpg (split by person), early stopping on validation loss; "
        "writes MODEL.pt and a MODEL.report/ folder (curves, confusion, metrics).",
    )
    t.add_argument("dir", type=Path)
    t.add_argument("--backbone", choices=["minixception", "vggface"], default="minixception")
    t.add_argument(
        "--freeze-backbone",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="train only the classification head (default) or the whole network",
    )
    t.add_argument("--weights", help="vggface: the VGG-Face port's PyTorch state dict (vgg_face_dag.pth)")
    t.add_argument("--epochs", type=int, default=20)
    t.add_argument("--val-split", type=float, default=0.18)
    t.add_argument("--out", type=Path, required=True, metavar="MODEL.pt")
    t.add_argument("--register", metavar="NAME", help="also register the model under NAME (use --model NAME)")
    t.add_argument("--quiet", action="store_true")

    ef = sub.add_parser(
        "evaluate-faces",
        help="per-face accuracy of a model on labelled faces",
        description="Score a model on DIR/<label>/*.jpg, or on LABELS.csv IMAGES (image,emotion).",
    )
    ef.add_argument("data", type=Path, help="a labelled folder, or a labels CSV followed by its image folder")
    ef.add_argument("images", type=Path, nargs="?")
    ef.add_argument("--model", default="minixception-ft", help="minixception-ft, minixception, a name or a file")
    ef.add_argument("--out", type=Path, default=Path("evaluation"), help="folder for the confusion matrix PNG")

    cp = sub.add_parser("compare", help="run several models or methods on the same input, side by side")
    cp.add_argument("input", type=Path, help="a recording, or a labelled face folder")
    cp.add_argument("--model", action="append", default=None, help="repeat: --model A --model B")
    cp.add_argument("--method", action="append", default=None, choices=["default", "paper"], help="repeat")
    cp.add_argument("--labels", type=Path, help="per-frame labels (Frame,Emotion) for a recording")

    w = sub.add_parser("worker", help="run the analysis worker alone (serve starts one for you)")
    w.add_argument("--data", type=Path, default=None, help="data folder (default ./groupmood-data)")
    return parser


def _config(args: argparse.Namespace) -> PipelineConfig:
    return PipelineConfig.for_method(
        args.method,
        beta=args.beta,
        detector=args.detector,
        fusion=args.fusion,
        model=args.model,
        min_face_px=args.min_face,
        score_threshold=args.min_score,
    )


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


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def print_summary(analysis: Analysis) -> None:
    s, t = analysis.source, analysis.timings
    wall = t.get("wall_s", 0.0)
    fps = s.frames / wall if wall else 0.0
    faces = sum(len(f.faces) for f in analysis.frames)
    with_face = sum(1 for f in analysis.frames if f.faces)
    st = analysis.settings
    print(
        f"{Path(s.path).name}: {_count(s.frames, 'frame')}, {s.width}x{s.height}"
        + (f", {s.fps:.2f} fps" if s.fps else "")
        + f" - analysed in {wall:.1f} s ({fps:.0f} frames/s)"
    )
    print(
        f"method {st['method']}: {st['detector']} faces, {st['model']} emotions, {st['fusion']} fusion, "
        f"beta={st['beta']}; {_count(faces, 'face')} read, in {with_face} of {_count(s.frames, 'frame')}"
    )
    if s.decode_errors:
        were = "was" if s.decode_errors == 1 else "were"
        print(f"warning: {_count(s.decode_errors, 'frame')} could not be decoded and {were} skipped")
    print(f"{'scene':>5}  {'frames':>11}  {'start':>7}  {'end':>7}  {'faces/frame':>11}  emotion")
    for sc in analysis.scenes:
        faces_in = sum(len(analysis.frames[i].faces) for i in range(sc.start_frame - 1, sc.end_frame))
        per = faces_in / sc.frame_count
        first, last = analysis.frames[sc.start_frame - 1], analysis.frames[sc.end_frame - 1]
        print(
            f"{sc.number:>5}  {sc.start_frame:>5}-{sc.end_frame:<5}  {_fmt_time(first.time_s):>7}  "
            f"{_fmt_time(last.time_s):>7}  {per:>11.1f}  {sc.emotion or 'no face'}"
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


def cmd_dataset(args: argparse.Namespace) -> int:
    from collections import Counter

    from app.training.data import import_labels, read_folder, sample_grid, split
    from app.training.extract import extract_faces

    if args.dataset_command == "extract":
        r = extract_faces(
            args.videos, label=args.label, out=args.out, min_face_px=args.min_face, dedup_threshold=args.dedup
        )
        print(
            f"{r.frames} frames: saved {r.saved} faces to {args.out}; skipped {r.duplicates} near-duplicates and "
            f"{r.too_small} faces under {args.min_face} px"
        )
        return 0
    if args.dataset_command == "import":
        counts, skipped = import_labels(args.labels, args.images, args.out)
        print(
            f"imported {sum(counts.values())} images into {args.out}: "
            + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        )
        if skipped:
            print(f"skipped {len(skipped)}:")
            for line in skipped[:10]:
                print(f"  {line}")
            if len(skipped) > 10:
                print(f"  ... and {len(skipped) - 10} more")
        return 0
    folder = read_folder(args.dir)
    train_s, val_s = split(folder.samples, args.val_split)
    tc, vc = Counter(s.label for s in train_s), Counter(s.label for s in val_s)
    print(
        f"{args.dir}: {len(folder.samples)} images, {len(folder.labels)} classes; split by person: "
        f"{len(train_s)} train / {len(val_s)} validation"
    )
    print(f"{'class':<10}{'images':>8}{'train':>8}{'val':>8}")
    for label, n in folder.counts().items():
        print(f"{label:<10}{n:>8}{tc[label]:>8}{vc[label]:>8}")
    grid = args.dir / "samples.png"
    sample_grid(folder, grid)
    print(f"wrote {grid}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    import shutil

    from app.pipeline.models import models_dir
    from app.training.train import TrainConfig, train

    config = TrainConfig(
        backbone=args.backbone,
        freeze_backbone=args.freeze_backbone,
        epochs=args.epochs,
        val_split=args.val_split,
        weights=args.weights,
        name=args.register,
    )
    r = train(args.dir, args.out, config, quiet=args.quiet)
    print(
        f"trained {r.epochs_run} epochs in {r.seconds:.0f} s (best: epoch {r.best_epoch}); validation "
        f"accuracy {r.val_accuracy:.1%}, valence {r.val_valence_accuracy:.1%}; labels {', '.join(r.labels)}"
    )
    print(f"wrote {r.model} and {r.report_dir}/")
    if args.register:
        target = models_dir() / f"{args.register}.pt"
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(r.model, target)
        print(f"registered as {args.register!r} ({target}); use --model {args.register}")
    return 0


def _faces_for(data: Path, images: Path | None) -> tuple[list[Path], list[str]]:
    from app.training.data import read_folder, read_labels_csv

    if images is None:
        samples = read_folder(data).samples
    else:
        samples, skipped = read_labels_csv(data, images)
        if skipped:
            print(f"skipped {len(skipped)} rows of {data}, e.g. {skipped[0]}")
    return [s.path for s in samples], [s.label for s in samples]


def evaluate_model_on_faces(model: str, paths: list[Path], truth: list[str]) -> Any:
    from app.pipeline.classify import make_classifier
    from app.pipeline.types import EMOTIONS
    from app.training.faces import FaceCropper
    from app.training.metrics import score

    classifier = make_classifier(model)
    crops, unreadable = FaceCropper().crops(paths)
    keep = [t for p, t in zip(paths, truth, strict=True) if str(p) not in set(unreadable)]
    size = classifier.batch_size
    probs = [classifier.predict(crops[i : i + size]) for i in range(0, len(crops), size)]
    predicted = [EMOTIONS[int(row.argmax())] for batch in probs for row in batch]
    labels = tuple(e for e in EMOTIONS if e in set(keep))
    return score(keep, predicted, labels), unreadable


def cmd_evaluate_faces(args: argparse.Namespace) -> int:
    from app.training.metrics import confusion_png

    paths, truth = _faces_for(args.data, args.images)
    scores, unreadable = evaluate_model_on_faces(args.model, paths, truth)
    print(
        f"{args.model} on {len(truth) - len(unreadable)} faces: 7-class accuracy {scores.accuracy:.1%}, "
        f"valence accuracy {scores.valence_accuracy:.1%}, macro-F1 {scores.macro_f1:.3f}"
    )
    print(f"{'class':<10}{'precision':>10}{'recall':>8}{'f1':>7}{'faces':>7}")
    for label, m in scores.per_class.items():
        print(f"{label:<10}{m['precision']:>10.2f}{m['recall']:>8.2f}{m['f1']:>7.2f}{m['support']:>7}")
    if unreadable:
        print(f"skipped {len(unreadable)} unreadable images, e.g. {unreadable[0]}")
    png = args.out / f"confusion_{Path(args.model).stem}.png"
    confusion_png(scores, f"{args.model}: {scores.accuracy:.1%} 7-class, {scores.valence_accuracy:.1%} valence", png)
    print(f"wrote {png}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    models = args.model or ["minixception"]
    methods = args.method or ["default"]
    if args.input.is_dir() and any(p.is_dir() for p in args.input.iterdir()):
        paths, truth = _faces_for(args.input, None)
        print(f"{'model':<30}{'7-class':>9}{'valence':>9}{'macro-F1':>10}")
        for model in models:
            scores, _ = evaluate_model_on_faces(model, paths, truth)
            print(f"{model:<30}{scores.accuracy:>9.1%}{scores.valence_accuracy:>9.1%}{scores.macro_f1:>10.3f}")
        return 0
    from app.pipeline.evaluate import evaluate, read_labels

    labels = read_labels(args.labels, args.input) if args.labels else None
    runs = []
    for method in methods:
        for model in models:
            config = PipelineConfig.for_method(method, model=model)
            runs.append((f"{method} / {model}", run_analysis(args.input, config, quiet=True)))
    base = runs[0][1]
    print(f"{'run':<34}{'faces':>7}{'scenes':>8}{'video':>10}{'agree':>8}" + (f"{'accuracy':>10}" if labels else ""))
    for name, a in runs:
        faces = sum(len(f.faces) for f in a.frames)
        agree = sum(x.emotion == y.emotion for x, y in zip(a.frames, base.frames, strict=False)) / max(1, len(a.frames))
        line = f"{name:<34}{faces:>7}{len(a.scenes):>8}{a.emotion or '-':>10}{agree:>8.0%}"
        if labels:
            line += f"{evaluate(a, labels).accuracy or 0:>10.1%}"
        print(line)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from app.pipeline.evaluate import LabelsError
    from app.pipeline.models import ModelError
    from app.pipeline.sources import SourceError
    from app.training.data import DatasetError

    args = build_parser().parse_args(argv)
    commands = {
        "analyze": cmd_analyze,
        "evaluate": cmd_evaluate,
        "serve": cmd_serve,
        "worker": cmd_worker,
        "dataset": cmd_dataset,
        "train": cmd_train,
        "evaluate-faces": cmd_evaluate_faces,
        "compare": cmd_compare,
    }
    try:
        return commands[args.command](args)
    except (SourceError, LabelsError, ModelError, DatasetError) as exc:
        print(f"groupmood: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:  # invalid settings, e.g. --beta 0
        print(f"groupmood: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("groupmood: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `groupmood analyze ... | head`: the reader left, not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
