"""Held-out people, every one of them: a fine-tuning recipe cross-validated by person.

    python -m benchmarks.crossval                                     # faceapi, whole network, 5 folds
    python -m benchmarks.crossval --backbone minixception --head-only  # the mini-Xception's head
    python -m benchmarks.crossval --folds 5 --only 0                   # one fold (quick look)

Why: the one fixed split of `benchmarks/finetune.py` holds out 30% of the people, and by chance
three film-star people (Dwarakish, Jayamadhuri, Dileep: 285 of its 505 photos, mostly labelled
disgust or sad) fell on the held-out side, while training kept 30 disgust photos. Its score is
mostly "how does this model read three people". Here faces-dev and faces-extra are cut into K
folds by person (the biggest people first, each to the fold with the fewest photos, so no fold
holds two of the big ones), a model is trained on K-1 folds (early stopping on 15% of their
people) and reads the K-th; every photo is read once by a model that never saw its person.
Scores are pooled over the folds: faces-dev (all; LFW-style; film stills), faces-extra, both; the
shipped model's zero-shot scores on the same photos beside them. Results: benchmarks/out/crossval.json.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from app.pipeline.classify import PREPROCESS, _prepare, make_classifier, save_model
from app.pipeline.types import EMOTIONS, Image
from app.training.data import Sample, read_labels_csv, split
from app.training.faces import FaceCropper
from app.training.metrics import score
from app.training.train import TrainConfig, _set_mode, fit
from benchmarks.faces import LFW_NAME
from benchmarks.shared import faces_dev

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "out"
ZERO_SHOT = {"faceapi": "faceapi", "minixception": "minixception"}


@dataclass(frozen=True)
class Photo:
    sample: Sample
    source: str  # faces-dev | faces-extra
    crop: Image

    @property
    def part(self) -> str:
        if self.source == "faces-extra":
            return "faces-extra"
        return "lfw-style" if LFW_NAME.search(self.sample.path.stem) else "film-stills"


def load_photos(faces: Path) -> list[Photo]:
    """faces-dev and (when beside it) faces-extra, each photo's biggest face cropped as training does."""
    cropper = FaceCropper()
    photos = []
    for folder in (faces, faces.parent / "faces-extra"):
        if not (folder / "labels.csv").is_file():
            continue
        samples, _ = read_labels_csv(folder / "labels.csv", folder / "images")
        samples = [s for s in samples if s.label in EMOTIONS]
        crops, bad = cropper.crops([s.path for s in samples])
        readable = [s for s in samples if str(s.path) not in set(bad)]
        photos += [Photo(s, folder.name, c) for s, c in zip(readable, crops, strict=True)]
    return photos


def assign_folds(photos: list[Photo], k: int) -> list[int]:
    """A fold per photo; a person's photos share one; the biggest people are spread first."""
    size: dict[str, int] = defaultdict(int)
    for p in photos:
        size[p.sample.group] += 1
    fill, fold_of = [0] * k, {}
    for group in sorted(size, key=lambda g: (-size[g], g)):
        f = int(np.argmin(fill))
        fold_of[group] = f
        fill[f] += size[group]
    return [fold_of[p.sample.group] for p in photos]


@torch.no_grad()
def predict(net: torch.nn.Module, crops: list[Image], backbone: str, labels: tuple[str, ...]) -> list[str]:
    _set_mode(net, False)
    out: list[str] = []
    for start in range(0, len(crops), 128):
        logits = net(_prepare(crops[start : start + 128], PREPROCESS[backbone]))
        out += [labels[int(i)] for i in logits.argmax(1)]
    return out


def report(photos: list[Photo], predicted: list[str]) -> dict[str, dict[str, float]]:
    parts = {
        "faces-dev": lambda p: p.source == "faces-dev",
        "lfw-style": lambda p: p.part == "lfw-style",
        "film-stills": lambda p: p.part == "film-stills",
        "faces-extra": lambda p: p.source == "faces-extra",
        "both": lambda p: True,
    }
    out = {}
    for name, keep in parts.items():
        idx = [i for i, p in enumerate(photos) if keep(p)]
        if not idx:
            continue
        truth = [photos[i].sample.label for i in idx]
        s = score(truth, [predicted[i] for i in idx], tuple(e for e in EMOTIONS if e in set(truth)))
        out[name] = {"photos": len(idx), "acc7": s.accuracy, "valence": s.valence_accuracy, "macro_f1": s.macro_f1}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--backbone", choices=sorted(ZERO_SHOT), default="faceapi")
    parser.add_argument("--head-only", action="store_true", help="train only the head (default: the whole network)")
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--only", type=int, nargs="*", help="run only these folds")
    parser.add_argument("--epochs", type=int, default=8)
    parser.add_argument("--lr", type=float, default=None)
    parser.add_argument("--class-weights", choices=["balanced", "sqrt", "none"], default="sqrt")
    parser.add_argument("--max-minutes", type=float, default=20.0, help="training time budget a fold")
    parser.add_argument("--faces", type=Path, default=faces_dev())
    parser.add_argument("--out", type=Path, default=OUT / "crossval.json")
    args = parser.parse_args()

    t0 = time.monotonic()
    photos = load_photos(args.faces)
    print(f"{len(photos)} photos cropped in {time.monotonic() - t0:.0f} s", flush=True)
    folds = assign_folds(photos, args.folds)
    zero = make_classifier(ZERO_SHOT[args.backbone])
    probs = [zero.predict([p.crop for p in photos[i : i + 64]]) for i in range(0, len(photos), 64)]
    zero_pred = [EMOTIONS[int(r.argmax())] for batch in probs for r in batch]
    config = TrainConfig(
        backbone=args.backbone,
        freeze_backbone=args.head_only,
        epochs=args.epochs,
        lr=args.lr,
        class_weights=args.class_weights,
        max_minutes=args.max_minutes,
        val_split=0.15,
    )
    labels = EMOTIONS
    predicted: list[str | None] = [None] * len(photos)
    runs = []
    for k in args.only if args.only else range(args.folds):
        rest = [i for i, f in enumerate(folds) if f != k]
        train_s, val_s = split([photos[i].sample for i in rest], config.val_split, config.seed)
        val_paths = {s.path for s in val_s}
        tr = [i for i in rest if photos[i].sample.path not in val_paths]
        va = [i for i in rest if photos[i].sample.path in val_paths]
        t = time.monotonic()
        fitted = fit(
            [photos[i].crop for i in tr],
            [labels.index(photos[i].sample.label) for i in tr],
            [photos[i].crop for i in va],
            [labels.index(photos[i].sample.label) for i in va],
            labels,
            config,
        )
        test = [i for i, f in enumerate(folds) if f == k]
        model = args.out.with_suffix("") / f"fold_{k}.pt"  # for the walkthroughs of this fold's people
        save_model(model, fitted.net, arch=args.backbone, labels=labels, name=f"crossval fold {k}", meta={"fold": k})
        for i, label in zip(
            test, predict(fitted.net, [photos[i].crop for i in test], args.backbone, labels), strict=True
        ):
            predicted[i] = label
        fold_scores = report([photos[i] for i in test], [predicted[i] or "" for i in test])
        runs.append(
            {
                "model": str(model),
                "fold": k,
                "epochs": len(fitted.history),
                "best_epoch": fitted.best_epoch,
                "seconds": time.monotonic() - t,
                "scores": fold_scores,
            }
        )
        both = fold_scores["both"]
        print(
            f"fold {k}: {len(tr)} train, {len(va)} val, {len(test)} test; {len(fitted.history)} epochs "
            f"(best {fitted.best_epoch}) in {time.monotonic() - t:.0f} s; test 7-class {both['acc7']:.1%}, "
            f"valence {both['valence']:.1%}",
            flush=True,
        )
    done = [i for i, p in enumerate(predicted) if p is not None]
    result = {
        "config": vars(args) | {"faces": str(args.faces), "out": str(args.out)},
        "folds": runs,
        "fold_of_person": {p.sample.group: f for p, f in zip(photos, folds, strict=True)},
        "fine_tuned": report([photos[i] for i in done], [predicted[i] or "" for i in done]),
        "zero_shot": report([photos[i] for i in done], [zero_pred[i] for i in done]),
        "seconds": time.monotonic() - t0,
    }
    print(f"{'photos':<12}{'n':>6}  {'zero-shot 7-class / valence':>28}  {'fine-tuned 7-class / valence':>29}")
    for part, ft in result["fine_tuned"].items():
        zs = result["zero_shot"][part]
        print(
            f"{part:<12}{ft['photos']:>6}  {zs['acc7']:>18.1%} / {zs['valence']:.1%}"
            f"  {ft['acc7']:>19.1%} / {ft['valence']:.1%}"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
