"""``groupmood evaluate-faces`` and ``groupmood compare``: models and methods side by side."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.common import run_analysis
from app.pipeline.config import PipelineConfig
from app.pipeline.models import DEFAULT_MODEL


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    ef = sub.add_parser(
        "evaluate-faces",
        help="per-face accuracy of a model on labelled faces",
        description="Score a model on DIR/<label>/*.jpg, or on LABELS.csv IMAGES (image,emotion).",
    )
    ef.add_argument("data", type=Path, help="a labelled folder, or a labels CSV followed by its image folder")
    ef.add_argument("images", type=Path, nargs="?")
    ef.add_argument(
        "--model",
        default=DEFAULT_MODEL,
        help=f"{DEFAULT_MODEL} (the default method's), faceapi-ft+minixception-ft, faceapi-ft, minixception-ft, "
        "minixception, faceapi, facerec-ft, a name or a file",
    )
    ef.add_argument("--out", type=Path, default=Path("evaluation"), help="folder for the confusion matrix PNG")

    cp = sub.add_parser("compare", help="run several models or methods on the same input, side by side")
    cp.add_argument("input", type=Path, help="a recording, or a labelled face folder")
    cp.add_argument("--model", action="append", default=None, help="repeat: --model A --model B")
    cp.add_argument("--method", action="append", default=None, choices=["default", "paper"], help="repeat")
    cp.add_argument("--labels", type=Path, help="per-frame labels (Frame,Emotion) for a recording")
    ef.set_defaults(run=run_evaluate_faces)
    cp.set_defaults(run=run_compare)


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


def run_evaluate_faces(args: argparse.Namespace) -> int:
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


def run_compare(args: argparse.Namespace) -> int:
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
