"""Classifier batch size: time per crop and transient memory per batch (CPU, one torch thread).

    python -m benchmarks.classifier                       # batch sizes 1 2 4 8 16 32 64
    python -m benchmarks.classifier --sizes 8 16 32 --model minixception

The transient is how far RSS rises above its level before one batch runs (Linux: the peak is
reset through /proc/self/clear_refs before each batch). Crops are faces cut from the faces-dev
photos. The engine's choice is `TorchEmotionClassifier.BATCH_SIZE`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from benchmarks.shared import faces_dev

DEFAULT_FACES = faces_dev()


def _status_mb(key: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024
    raise KeyError(key)


def _reset_peak() -> None:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64])
    parser.add_argument("--model", default="minixception-ft")
    parser.add_argument("--faces", type=Path, default=DEFAULT_FACES)
    parser.add_argument("--seconds", type=float, default=3.0, help="timing per batch size")
    args = parser.parse_args()

    from app.pipeline.classify import make_classifier
    from app.training.faces import FaceCropper

    classifier = make_classifier(args.model)
    photos = sorted((args.faces / "images").iterdir())[: max(args.sizes)]
    crops, _ = FaceCropper().crops(photos)
    if len(crops) < max(args.sizes):
        raise SystemExit(f"{args.faces}: {len(crops)} readable photos, fewer than the biggest batch")
    print(f"{args.model}, {len(crops)} face crops from {args.faces}")
    print(f"{'batch':>5}  {'ms/crop':>8}  {'transient':>10}")
    for size in args.sizes:
        batch = crops[:size]
        classifier.predict(batch)  # first run of a shape builds its kernels
        transient = 0.0
        for _ in range(3):
            _reset_peak()
            before = _status_mb("VmRSS")
            classifier.predict(batch)
            transient = max(transient, _status_mb("VmHWM") - before)
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < args.seconds:
            classifier.predict(batch)
            n += size
        ms = 1000 * (time.perf_counter() - t0) / n
        print(f"{size:>5}  {ms:>8.2f}  {transient:>7.0f} MB", flush=True)


if __name__ == "__main__":
    main()
