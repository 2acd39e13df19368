"""Record the original face-api.js expression network's outputs on fixture inputs (run once).

    mkdir -p /tmp/faceapi-node && (cd /tmp/faceapi-node && npm install @vladmandic/face-api \
        @tensorflow/tfjs @tensorflow/tfjs-backend-wasm)
    python scripts/record_faceapi_reference.py ../shared /tmp/faceapi-node tests/fixtures/faceapi_reference.npz

Inputs: 112x112 RGB squares (faces-dev photos of five labels, centre-cropped and resized here,
then uniform and blocky noise), which face-api feeds its network unchanged, and three small
non-square face crops, which face-api pads to a square and resizes itself. Node runs the original
(scripts/record_faceapi_reference.mjs, pure-JS tfjs on the CPU backend) on each. The npz holds the
uint8 inputs, face-api's probabilities (its label order) and, for the non-square crops, samples of
face-api's preprocessed 112x112 tensor. ``tests/pipeline/test_classify.py`` checks the port.
"""

from __future__ import annotations

import argparse
import base64
import csv
import json
import subprocess
import tempfile
from pathlib import Path

import cv2
import numpy as np

SCRIPT = Path(__file__).resolve().with_suffix(".mjs")
SQUARE_LABELS = ("happiness", "sadness", "surprise", "anger", "neutral")
#: (label, height, width) of the non-square crops: odd and even padding, taller and wider
CROP_SHAPES = (("happiness", 58, 45), ("disgust", 40, 52), ("sadness", 131, 98))
PRE_SAMPLES = 2000


def _photos(shared: Path) -> dict[str, list[str]]:
    with (shared / "data/faces-dev/labels.csv").open() as f:
        rows = list(csv.DictReader(f))
    by_label: dict[str, list[str]] = {}
    for row in rows:
        by_label.setdefault(row["emotion"].strip().lower(), []).append(row["image"])
    return by_label


def _rgb(shared: Path, name: str) -> np.ndarray:
    bgr = cv2.imread(str(shared / "data/faces-dev/images" / name), cv2.IMREAD_COLOR)
    assert bgr is not None, name
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def inputs(shared: Path) -> tuple[list[np.ndarray], list[str], list[np.ndarray], list[str]]:
    photos = _photos(shared)
    squares, square_names = [], []
    for label in SQUARE_LABELS:
        name = photos[label][0]
        img = _rgb(shared, name)
        h, w = img.shape[:2]
        face = img[h // 8 : h - h // 8, w // 8 : w - w // 8]
        squares.append(cv2.resize(face, (112, 112), interpolation=cv2.INTER_AREA))
        square_names.append(name)
    rng = np.random.default_rng(0)
    squares.append(rng.integers(0, 256, (112, 112, 3), dtype=np.uint8))
    square_names.append("noise")
    blocks = rng.integers(0, 256, (14, 14, 3), dtype=np.uint8)
    squares.append(cv2.resize(blocks, (112, 112), interpolation=cv2.INTER_NEAREST))
    square_names.append("blocky-noise")
    crops, crop_names = [], []
    for label, ch, cw in CROP_SHAPES:
        name = photos[label][1]
        img = _rgb(shared, name)
        h, w = img.shape[:2]
        cy, cx, half_h = h // 2, w // 2, int(h * 0.36)
        half_w = half_h * cw // ch
        face = img[cy - half_h : cy + half_h, cx - half_w : cx + half_w]
        crops.append(cv2.resize(face, (cw, ch), interpolation=cv2.INTER_AREA))
        crop_names.append(name)
    return squares, square_names, crops, crop_names


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("shared", type=Path)
    parser.add_argument("node_dir", type=Path, help="where npm installed face-api and tfjs")
    parser.add_argument("out", type=Path)
    args = parser.parse_args()
    squares, square_names, crops, crop_names = inputs(args.shared)
    items = [
        {"name": n, "h": int(a.shape[0]), "w": int(a.shape[1]), "data": base64.b64encode(a.tobytes()).decode()}
        for n, a in zip(square_names + crop_names, squares + crops, strict=True)
    ]
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "inputs.json", Path(tmp) / "outputs.json"
        src.write_text(json.dumps(items))
        subprocess.run(["node", str(SCRIPT), str(args.node_dir), str(src), str(dst)], check=True)
        result = json.loads(dst.read_text())
    probs = np.array([o["probs"] for o in result["outputs"]], dtype=np.float64)
    pre = [np.array(o["pre"], dtype=np.float32) for o in result["outputs"][len(squares) :]]
    rng = np.random.default_rng(1)
    idx = np.sort(rng.choice(112 * 112 * 3, PRE_SAMPLES, replace=False))
    blob: dict[str, np.ndarray] = {
        "squares": np.stack(squares),
        "square_names": np.array(square_names),
        "square_probs": probs[: len(squares)],
        "crop_names": np.array(crop_names),
        "crop_probs": probs[len(squares) :],
        "pre_index": idx.astype(np.int32),
        "versions": np.array([f"tfjs {result['tfjs']}", f"face-api {result['faceapi']}", result["backend"]]),
    }
    for i, (crop, p) in enumerate(zip(crops, pre, strict=True)):
        blob[f"crop{i}"] = crop
        blob[f"crop{i}_pre"] = p[idx]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **blob)  # type: ignore[arg-type]
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} KB); argmax {probs.argmax(1).tolist()}")


if __name__ == "__main__":
    main()
