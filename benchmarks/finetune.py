"""Does fine-tuning the bundled mini-Xception on faces-dev beat the bundled weights?

    python -m benchmarks.finetune [--epochs 20] [--full]

faces-dev is split by person: 30% of the people are held out and never seen by training (nor by
its early stopping, which uses 18% of the rest). Both models are scored on the held-out faces,
7-class and valence. Time and peak memory of the training are reported (goal: < 15 min, < 4 GB).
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


def held_out_folders(faces: Path, work: Path) -> tuple[Path, Path]:
    """faces-dev imported, then split by person into work/train and work/test."""
    all_dir = work / "all"
    import_labels(faces / "labels.csv", faces / "images", all_dir)
    folder = read_folder(all_dir)
    train_s, test_s = split(folder.samples, HELD_OUT, SPLIT_SEED)
    for name, samples in (("train", train_s), ("test", test_s)):
        for s in samples:
            (work / name / s.label).mkdir(parents=True, exist_ok=True)
            shutil.copyfile(s.path, work / name / s.label / s.path.name)
    return work / "train", work / "test"


def main() -> None:
    from app.cli import evaluate_model_on_faces

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--full", action="store_true", help="train the whole network, not only the head")
    parser.add_argument("--faces", type=Path, default=FACES)
    parser.add_argument("--out", type=Path, default=OUT / "finetuned.pt")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        train_dir, test_dir = held_out_folders(args.faces, Path(tmp))
        t0 = time.monotonic()
        report = train(train_dir, args.out, TrainConfig(epochs=args.epochs, freeze_backbone=not args.full))
        seconds = time.monotonic() - t0
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        test = read_folder(test_dir)
        paths, truth = [s.path for s in test.samples], [s.label for s in test.samples]
        results = {}
        for name in ("minixception", str(args.out)):
            scores, _ = evaluate_model_on_faces(name, paths, truth)
            results[name] = scores.as_dict()
            print(
                f"{Path(name).stem:<14} held-out {len(truth)} faces: 7-class {scores.accuracy:.1%}, "
                f"valence {scores.valence_accuracy:.1%}, macro-F1 {scores.macro_f1:.3f}"
            )
    print(f"training: {report.epochs_run} epochs (best {report.best_epoch}) in {seconds:.0f} s, peak RSS {rss:.0f} MB")
    (args.out.parent / "finetune.json").write_text(
        json.dumps(
            {"seconds": seconds, "peak_rss_mb": rss, "results": results, "full": args.full, "epochs": args.epochs},
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
