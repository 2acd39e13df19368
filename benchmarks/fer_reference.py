"""The FER package (Haar cascade + mini-Xception on TensorFlow) over one video: the speed reference.

Run by benchmarks/robot_speed.py with the Python of FER's own virtualenv (never a project
dependency), so it imports nothing of groupmood:

    python3 -m venv /work/fer-venv && /work/fer-venv/bin/pip install fer tensorflow-cpu "setuptools<81"
    /work/fer-venv/bin/python benchmarks/fer_reference.py VIDEO

Prints one JSON line: frames, faces found, the seconds spent decoding and in ``detect_emotions``
(wall and CPU, after the model is loaded), and the load time.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main() -> None:
    import cv2

    t0 = time.perf_counter()
    from fer.fer import FER

    detector = FER(mtcnn=False)  # the package's default: OpenCV's Haar cascade, then mini-Xception
    capture = cv2.VideoCapture(sys.argv[1])
    load_s = time.perf_counter() - t0
    frames = faces = 0
    decode_s = read_s = 0.0
    wall0, cpu0 = time.perf_counter(), cpu_s()
    while True:
        t = time.perf_counter()
        ok, image = capture.read()
        decode_s += time.perf_counter() - t
        if not ok:
            break
        t = time.perf_counter()
        faces += len(detector.detect_emotions(image))
        read_s += time.perf_counter() - t
        frames += 1
    wall, cpu = time.perf_counter() - wall0, cpu_s() - cpu0
    out = {"frames": frames, "faces": faces, "wall_s": wall, "cpu_s": cpu, "decode_s": decode_s, "read_s": read_s}
    print(json.dumps({**out, "load_s": load_s}))


if __name__ == "__main__":
    main()
