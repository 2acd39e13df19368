"""Record the original face-api.js face recognition network's descriptors on fixture crops (run once).

    mkdir -p /tmp/facerec-node && (cd /tmp/facerec-node && npm install @vladmandic/face-api \
        @tensorflow/tfjs @tensorflow/tfjs-backend-wasm)
    python scripts/record_face_recognition_reference.py /tmp/facerec-node tests/data/face_recognition_reference.json

Inputs: eight of the face photos the tests ship (tests/data/faces: three photos of one person, two
of another, three more people), each cut to a non-square box around the face by plain slicing
(so a test can cut it again exactly, with no resampling). Node runs face-api's own
``faceRecognitionNet.computeFaceDescriptor`` on each (scripts/record_face_recognition_reference.mjs,
pure-JS tfjs on the CPU backend), which pads and resizes the crop itself. The JSON holds each
photo's name, box (y0, y1, x0, x1) and descriptor; ``tests/pipeline/test_identity.py`` checks
the port against it.
"""

from __future__ import annotations

import argparse
import base64
import json
import subprocess
import tempfile
from pathlib import Path

import cv2
import numpy as np

SCRIPT = Path(__file__).resolve().with_suffix(".mjs")
FACES = Path(__file__).resolve().parents[1] / "tests/data/faces/images"
PHOTOS = (
    "George_W_Bush_0503.jpg",
    "George_W_Bush_0411.jpg",
    "George_W_Bush_0466.jpg",
    "Jayamadhuri_54.jpg",
    "Jayamadhuri_200.jpg",
    "Colin_Powell_0178.jpg",
    "Lindsay_Davenport_0022.jpg",
    "Cherie_Blair_0002.jpg",
)


def box_of(h: int, w: int, i: int) -> tuple[int, int, int, int]:
    """A face-sized box of an LFW-style photo, taller or wider by turns (both paddings exercised)."""
    if i % 2:
        return h // 5, h - h // 5, w // 4, w - w // 4 - 1
    return h // 4, h - h // 4 + 1, w // 5, w - w // 5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("node_dir", type=Path, help="where npm installed face-api and tfjs")
    parser.add_argument("out", type=Path)
    args = parser.parse_args()
    items, boxes = [], []
    for i, name in enumerate(PHOTOS):
        bgr = cv2.imread(str(FACES / name), cv2.IMREAD_COLOR)
        assert bgr is not None, name
        y0, y1, x0, x1 = box_of(*bgr.shape[:2], i)
        rgb = np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)[y0:y1, x0:x1])
        boxes.append([y0, y1, x0, x1])
        items.append(
            {"name": name, "h": rgb.shape[0], "w": rgb.shape[1], "data": base64.b64encode(rgb.tobytes()).decode()}
        )
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "inputs.json", Path(tmp) / "outputs.json"
        src.write_text(json.dumps(items))
        subprocess.run(["node", str(SCRIPT), str(args.node_dir), str(src), str(dst)], check=True)
        result = json.loads(dst.read_text())
    record = {
        "about": "face-api.js computeFaceDescriptor on RGB crops photo[y0:y1, x0:x1] of tests/data/faces/images "
        "(scripts/record_face_recognition_reference.py)",
        "versions": f"tfjs {result['tfjs']}, face-api {result['faceapi']}, backend {result['backend']}",
        "crops": [
            {"photo": o["name"], "box": box, "descriptor": [round(float(v), 7) for v in o["descriptor"]]}
            for o, box in zip(result["outputs"], boxes, strict=True)
        ],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, separators=(",", ":")) + "\n")
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.1f} KB)")


if __name__ == "__main__":
    main()
