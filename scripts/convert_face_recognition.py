"""Quantise face-api.js's face recognition weights into the one small .npz groupmood ships (run once).

    npm pack @vladmandic/face-api && tar xzf vladmandic-face-api-1.7.15.tgz   # -> package/model/
    python scripts/convert_face_recognition.py package/model/face_recognition_model-weights_manifest.json \
        app/assets/models/face_recognition_int8

face-api's manifest + binary (6.4 MB: 5.6 million weights, most already uint8 per tensor) are read
and dequantised as tfjs does, each convolution's scale layer is folded into it, and every layer's
weights are quantised per output channel, symmetrically, to int8 (app.pipeline.identity.quantise;
``--bits 4`` gives the big layers 4 bits); biases and scales stay float32. The arrays go into
compressed shards OUT.1.npz, OUT.2.npz, ... of at most --max-mb each, whole layers in order (a
shipped file may take 2 MB; int8 is 4.0 MB in all, three shards). 4 bits (the big layers; 8 for
the 16 layers of at most 50,000 weights) is still 2.3 MB, one shard of 2 MB and more, and moves the
distances between faces by up to 0.1 (0.01 with int8), so it is not shipped.

It prints the file size and how far the quantised network's descriptors are from the float32
port's on the recorded reference crops (tests/data/face_recognition_reference.json) and their
mirror images: the largest descriptor difference and the largest pairwise distance difference.
"""

from __future__ import annotations

import argparse
import json
import zlib
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.classify.faceapi import read_tfjs_weights
from app.pipeline.identity import (
    LAYERS,
    FaceDescriber,
    FaceRecognitionNet,
    distance,
    fold_tfjs,
    load_quantised,
    quantise,
    shards,
)

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests/data/face_recognition_reference.json"


def reference_crops() -> tuple[list[np.ndarray], np.ndarray]:
    """The recorded BGR crops and face-api's descriptors of them."""
    ref = json.loads(REFERENCE.read_text())
    crops = []
    for c in ref["crops"]:
        bgr = cv2.imread(str(ROOT / "tests/data/faces/images" / c["photo"]), cv2.IMREAD_COLOR)
        y0, y1, x0, x1 = c["box"]
        crops.append(np.ascontiguousarray(bgr[y0:y1, x0:x1]))
    return crops, np.array([c["descriptor"] for c in ref["crops"]], np.float64)


def _packed(part: dict[str, np.ndarray]) -> int:
    return sum(len(zlib.compress(v.tobytes(), 6)) for v in part.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("manifest", type=Path, help="face-api's face_recognition_model-weights_manifest.json")
    parser.add_argument("out", type=Path, help="the shards' prefix: writes OUT.1.npz, OUT.2.npz, ...")
    parser.add_argument("--bits", type=int, default=8, choices=(4, 8), help="bits of the big layers (default 8)")
    parser.add_argument("--small", type=int, default=50_000, help="layers of at most this many weights get 8 bits")
    parser.add_argument("--max-mb", type=float, default=1.9, help="largest shard, MB (default 1.9)")
    args = parser.parse_args()
    folded = fold_tfjs(read_tfjs_weights(args.manifest))
    bits = {name: 8 if w.size <= args.small else args.bits for name, (w, _) in folded.items()}
    arrays = quantise(folded, bits)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for old in shards(args.out):
        old.unlink()
    parts: list[dict[str, np.ndarray]] = [{}]
    for name in LAYERS:  # whole layers, in order, a new shard when the next would pass --max-mb
        layer = {k: v for k, v in arrays.items() if k.startswith(f"{name}.")}
        size = sum(len(zlib.compress(v.tobytes(), 6)) for v in layer.values())
        if parts[-1] and _packed(parts[-1]) + size > args.max_mb * 1e6 * 0.98:
            parts.append({})
        parts[-1].update(layer)
    for i, part in enumerate(parts, 1):
        path = args.out.with_name(f"{args.out.name}.{i}.npz")
        np.savez_compressed(path, **part)  # type: ignore[arg-type]
        print(f"wrote {path}: {path.stat().st_size / 1e6:.2f} MB")
        if path.stat().st_size > args.max_mb * 1e6:
            raise SystemExit(f"{path} is over --max-mb {args.max_mb}; lower --max-mb and run again")
    print(f"{sum(w.size for w, _ in folded.values())} weights; layers by bits:", sorted(bits.values()).count(8), "x 8")

    crops, recorded = reference_crops()
    crops += [np.ascontiguousarray(c[:, ::-1]) for c in crops]
    exact = FaceDescriber(FaceRecognitionNet().load_folded(folded)).describe(crops).astype(np.float64)
    small = FaceDescriber(load_quantised(args.out)).describe(crops).astype(np.float64)
    n = len(recorded)
    print(f"float32 port vs face-api (recorded): max |descriptor diff| {np.abs(exact[:n] - recorded).max():.2e}")
    d_rec = distance(recorded[:, None], recorded[None])
    print(
        f"quantised vs face-api (recorded, {n} crops): max |descriptor diff| {np.abs(small[:n] - recorded).max():.4f}, "
        f"max |distance diff| {np.abs(distance(small[:n, None], small[None, :n]) - d_rec).max():.4f}"
    )
    d_exact, d_small = distance(exact[:, None], exact[None]), distance(small[:, None], small[None])
    print(
        f"quantised vs float32 on {len(crops)} crops: max |descriptor diff| {np.abs(small - exact).max():.4f} "
        f"(descriptor norms {np.linalg.norm(exact, axis=1).mean():.2f}), "
        f"max |distance diff| {np.abs(d_small - d_exact).max():.4f}, "
        f"mean {np.abs(d_small - d_exact)[np.triu_indices(len(crops), 1)].mean():.4f}, "
        f"self-distance {distance(small, exact).max():.4f}"
    )


if __name__ == "__main__":
    main()
