"""YuNet on ONNX Runtime: the same faces as OpenCV's ``FaceDetectorYN``, in less than half its time.

OpenCV's DNN module runs YuNet at 640×480 in 19.5 ms on one core of the project's machine; ONNX
Runtime runs the same graph in about 9 ms (docs/benchmarks/speed.md). The detector is the larger
part of a robot video's analysis, so this module runs the network on ONNX Runtime and decodes its
output exactly as OpenCV does (``modules/objdetect/src/face_detect.cpp``): the image padded with
zeros on the right and bottom to a multiple of 32, fed as BGR floats 0-255; for each stride (8,
16, 32) and each cell, the score ``sqrt(clip(cls) · clip(obj))``, the box centre offset from the
cell and its size ``exp(·)`` in strides; then OpenCV's own ``NMSBoxes`` on the integer boxes.
``tests/pipeline/test_yunet.py`` checks the faces against ``FaceDetectorYN`` on real frames.

The model file has a free input size (scripts/yunet_dynamic.py), so one session serves every size
the detector asks for (the frame, the far search, the regions, the second look).
"""

from __future__ import annotations

import threading
from pathlib import Path

import cv2
import numpy as np
import onnxruntime as ort

STRIDES = (8, 16, 32)
DIVISOR = 32


class YuNetSession:
    """One ONNX Runtime session of YuNet and OpenCV's decoding. ``run`` gives OpenCV's rows:
    x, y, w, h, five landmarks (x, y), score; float32, input pixels. One intra-op thread by
    default: the engine keeps the other core for the classifier (app/pipeline/run.py)."""

    def __init__(
        self,
        model: Path,
        *,
        score_threshold: float = 0.6,
        nms_threshold: float = 0.3,
        top_k: int = 5000,
        threads: int = 1,
        big_threads: int = 0,
        big_pixels: int = 640 * 480,
    ) -> None:
        self._session = _session(model, threads)
        #: inputs of more than ``big_pixels`` (the far search's frame scaled up) run on a session
        #: of ``big_threads`` threads (0: the one session): the classifier's core is often idle then
        self._big = _session(model, big_threads) if big_threads > 0 else self._session
        self.big_pixels = big_pixels
        self._input = self._session.get_inputs()[0].name
        self.score_threshold = score_threshold
        self.nms_threshold = nms_threshold
        self.top_k = top_k
        self._grids: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._lock = threading.Lock()  # the grids cache; the session itself is thread-safe

    def run(self, image: np.ndarray) -> np.ndarray:
        height, width = image.shape[:2]
        pad_h = ((height - 1) // DIVISOR + 1) * DIVISOR
        pad_w = ((width - 1) // DIVISOR + 1) * DIVISOR
        blob = np.zeros((1, 3, pad_h, pad_w), np.float32)
        blob[0, :, :height, :width] = np.moveaxis(image, -1, 0)
        session = self._big if pad_h * pad_w > self.big_pixels else self._session
        outputs = session.run(None, {self._input: blob})
        n = len(STRIDES)
        rows = []
        for i, stride in enumerate(STRIDES):
            cls, obj, bbox, kps = (outputs[i + n * k].reshape(-1, size) for k, size in enumerate((1, 1, 4, 10)))
            score = np.sqrt(np.clip(cls[:, 0], 0.0, 1.0) * np.clip(obj[:, 0], 0.0, 1.0))
            keep = np.flatnonzero(score >= self.score_threshold)
            if not len(keep):
                continue
            col, row = self._grid(pad_h // stride, pad_w // stride, stride)
            c, r = col[keep], row[keep]
            b, k = bbox[keep], kps[keep]
            w = np.exp(b[:, 2]) * stride
            h = np.exp(b[:, 3]) * stride
            x1 = (c + b[:, 0]) * stride - w / 2.0
            y1 = (r + b[:, 1]) * stride - h / 2.0
            marks = np.empty((len(keep), 10), np.float32)
            marks[:, 0::2] = (k[:, 0::2] + c[:, None]) * stride
            marks[:, 1::2] = (k[:, 1::2] + r[:, None]) * stride
            rows.append(np.column_stack([x1, y1, w, h, marks, score[keep]]).astype(np.float32))
        if not rows:
            return np.empty((0, 15), np.float32)
        faces = np.concatenate(rows)
        if len(faces) == 1:
            return faces
        boxes = [(int(x), int(y), int(w), int(h)) for x, y, w, h in faces[:, :4]]
        kept = cv2.dnn.NMSBoxes(boxes, faces[:, 14].tolist(), self.score_threshold, self.nms_threshold, 1.0, self.top_k)
        return faces[np.asarray(kept, dtype=np.int64).reshape(-1)]

    def _grid(self, rows: int, cols: int, stride: int) -> tuple[np.ndarray, np.ndarray]:
        key = (rows, cols, stride)
        with self._lock:
            grid = self._grids.get(key)
            if grid is None:
                if len(self._grids) > 96:
                    self._grids.clear()
                r, c = np.divmod(np.arange(rows * cols, dtype=np.float32), np.float32(cols))
                grid = self._grids[key] = (c, r)
        return grid


def _session(model: Path, threads: int) -> ort.InferenceSession:
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")  # no busy wait on the other core
    return ort.InferenceSession(str(model), options, providers=["CPUExecutionProvider"])
