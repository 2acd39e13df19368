"""Does fine-tuning a bundled model on faces-dev (and faces-extra) beat it as shipped?

    python -m benchmarks.finetune [--epochs 20] [--full]                  # mini-Xception, head only
    python -m benchmarks.finetune --backbone faceapi [--full --lr 1e-4]   # the face-api.js network
    python -m benchmarks.finetune --backbone faceapi --extra none         # faces-dev only
    python -m benchmarks.finetune ... --everyone                          # the shipped models


faces-dev is split by person: 30% of the people are held out and never seen by training (nor by
its early stopping, which uses 18% of the rest). faces-extra (same source, neutral and happiness
only) is split by the same rule, so a held-out person's extra photos are left out too; the
training side is added to the training folder. Both models are scored on the held-out faces-dev
faces, 7-class, valence and macro-F1. Time and peak memory of the training are reported (goal:
< 15 min, < 4 GB).

``--everyone`` trains the same recipe on every person (nothing held out, so nothing is scored):
that is how the shipped ``faceapi-ft`` and ``minixception-ft`` are made, once the recipe has been
measured on held-out people; the held-out twins the benchmarks read with are in benchmarks/models.
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import tempfile
import time
from pathlib import Path

from app.training.data import import_labels, read_folder, split
from app.training.train import TrainConfig, train
from benchmarks.shared import faces_dev

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "out"
FACES = faces_dev()
HELD_OUT = 0.30
SPLIT_SEED = 2022  # the held-out people; the accuracy benchmark uses the same split
BASE = {"minixception": "minixception", "faceapi": "faceapi"}


def held_out_folders(faces: Path, work: Path, extra: Path | None = None) -> tuple[Path, Path, Path | None]:
    """faces-dev imported, then split by person into work/train and work/test; ``extra`` is split
    by the same rule (a held-out person stays held out): its training side joins work/train, its
    held-out side goes to work/test-extra (returned as the third folder, None without extra)."""
    sources = [(faces, "test")] + ([(extra, "test-extra")] if extra is not None else [])
    for i, (source, test_name) in enumerate(sources):
        all_dir = work / f"all{i}"
        import_labels(source / "labels.csv", source / "images", all_dir)
        train_s, test_s = split(read_folder(all_dir).samples, HELD_OUT, SPLIT_SEED)
        for name, samples in (("train", train_s), (test_name, test_s)):
            for s in samples:
                (work / name / s.label).mkdir(parents=True, exist_ok=True)
                shutil.copyfile(s.path, work / name / s.label / s.path.name)
        shutil.rmtree(all_dir)
    return work / "train", work / "test", (work / "test-extra" if extra is not None else None)


def everyone_folder(faces: Path, work: Path, extra: Path | None = None) -> Path:
    """faces-dev (and ``extra``) imported together into work/train, nobody held out."""
    for i, source in enumerate([faces] + ([extra] if extra is not None else [])):
        all_dir = work / f"all{i}"
        import_labels(source / "labels.csv", source / "images", all_dir)
        for s in read_folder(all_dir).samples:
            (work / "train" / s.label).mkdir(parents=True, exist_ok=True)
            shutil.copyfile(s.path, work / "train" / s.label / s.path.name)
        shutil.rmtree(all_dir)
    return work / "train"


def main() -> None:
    from app.cli import evaluate_model_on_faces

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--backbone", choices=sorted(BASE), default="minixception")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--full", action="store_true", help="train the whole network, not only the head")
    parser.add_argument("--lr", type=float, default=None)
    parser.add_argument("--class-weights", choices=["balanced", "sqrt", "none"], default="balanced")
    parser.add_argument("--max-minutes", type=float, default=14.0, help="training time budget")
    parser.add_argument("--faces", type=Path, default=FACES)
    parser.add_argument(
        "--extra", default="auto", help="faces-extra folder; 'auto': faces-extra beside --faces if there; 'none'"
    )
    parser.add_argument("--seed", type=int, default=0, help="training seed (its validation split and order)")
    parser.add_argument(
        "--scene-p", type=float, default=0.0, help="share of crops augmented as cut from a video frame (0-1)"
    )
    parser.add_argument("--noise-p", type=float, default=0.0, help="share of crops given sensor noise (0-1)")
    parser.add_argument("--out", type=Path, default=OUT / "finetuned.pt")
    parser.add_argument(
        "--everyone", action="store_true", help="train on every person, none held out (the shipped models); no scores"
    )
    args = parser.parse_args()
    extra = None if args.extra == "none" else Path(args.extra)
    if args.extra == "auto":
        extra = args.faces.parent / "faces-extra"
        extra = extra if (extra / "labels.csv").is_file() else None
    who = "every person" if args.everyone else "held-out people left out"
    print(f"training on faces-dev{f' + {extra}' if extra else ' only'} ({who})", flush=True)
    config = TrainConfig(
        backbone=args.backbone,
        epochs=args.epochs,
        freeze_backbone=not args.full,
        lr=args.lr,
        class_weights=args.class_weights,
        max_minutes=args.max_minutes,
        scene_p=args.scene_p,
        noise_p=args.noise_p,
        seed=args.seed,
    )
    if args.everyone:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.monotonic()
            report = train(everyone_folder(args.faces, Path(tmp), extra), args.out, config)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(
            f"training on everyone: {report.epochs_run} epochs (best {report.best_epoch}) in "
            f"{time.monotonic() - t0:.0f} s, peak RSS {rss:.0f} MB -> {args.out}"
        )
        return
    with tempfile.TemporaryDirectory() as tmp:
        train_dir, test_dir, test_extra = held_out_folders(args.faces, Path(tmp), extra)
        t0 = time.monotonic()
        report = train(train_dir, args.out, config)
        seconds = time.monotonic() - t0
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        tests = {"faces-dev": read_folder(test_dir).samples}
        if test_extra is not None:
            tests["faces-extra"] = read_folder(test_extra).samples
            tests["both"] = tests["faces-dev"] + tests["faces-extra"]
        results: dict[str, dict[str, object]] = {}
        for name in (BASE[args.backbone], str(args.out)):
            results[name] = {}
            for part, samples in tests.items():
                paths, truth = [s.path for s in samples], [s.label for s in samples]
                scores, _ = evaluate_model_on_faces(name, paths, truth)
                results[name][part] = scores.as_dict()
                print(
                    f"{Path(name).stem:<14} held-out {part} ({len(truth)} faces): 7-class {scores.accuracy:.1%}, "
                    f"valence {scores.valence_accuracy:.1%}, macro-F1 {scores.macro_f1:.3f}",
                    flush=True,
                )
    print(f"training: {report.epochs_run} epochs (best {report.best_epoch}) in {seconds:.0f} s, peak RSS {rss:.0f} MB")
    (args.out.parent / "finetune.json").write_text(
        json.dumps(
            {
                "seconds": seconds,
                "peak_rss_mb": rss,
                "results": results,
                "full": args.full,
                "epochs": args.epochs,
                "config": vars(args) | {"faces": str(args.faces), "out": str(args.out), "extra": str(extra)},
                "epochs_run": report.epochs_run,
                "best_epoch": report.best_epoch,
                "val_accuracy": report.val_accuracy,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
