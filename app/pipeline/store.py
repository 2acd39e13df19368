"""A compact, append-only store of frame results: memory stays flat as recordings grow.

A FrameResult with three faces costs some 5 KB as Python objects; here it costs about 200 bytes
(packed float32 columns), and is rebuilt on access.
"""

from __future__ import annotations

from array import array
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np
import numpy.typing as npt

from app.pipeline.types import VALENCES, Face, FaceBox, FrameResult

_NO_EMOTION = -1
_NO_TRACK = -1
_NAN = float("nan")


class FrameStore(Sequence[FrameResult]):
    def __init__(self) -> None:
        self._number = array("i")
        self._time = array("d")
        self._emotion = array("b")
        self._mass = array("d")  # 3 per frame
        self._area = array("d")
        self._confidence = array("f")  # NaN: none
        self._first_face = array("i")
        self._files: dict[int, str] = {}
        self._boxes = array("f")  # x, y, w, h, score per face
        self._tracks = array("i")
        self._probs = array("f")  # 7 per face
        self._reliability = array("f")  # NaN: none

    def append(self, r: FrameResult) -> None:
        i = len(self._number)
        self._number.append(r.number)
        self._time.append(_NAN if r.time_s is None else r.time_s)
        self._emotion.append(_NO_EMOTION if r.emotion is None else VALENCES.index(r.emotion))
        self._mass.extend(r.valence_probs)
        self._area.append(r.biggest_face_area)
        self._confidence.append(_NAN if r.confidence is None else r.confidence)
        self._first_face.append(len(self._tracks))
        if r.file is not None:
            self._files[i] = r.file
        for f in r.faces:
            b = f.box
            self._boxes.extend((b.x, b.y, b.w, b.h, b.score))
            self._tracks.append(_NO_TRACK if f.track is None else f.track)
            self._probs.extend(f.probs)
            self._reliability.append(_NAN if f.reliability is None else f.reliability)

    def __len__(self) -> int:
        return len(self._number)

    @overload
    def __getitem__(self, index: int) -> FrameResult: ...

    @overload
    def __getitem__(self, index: slice) -> list[FrameResult]: ...

    def __getitem__(self, index: int | slice) -> FrameResult | list[FrameResult]:
        if isinstance(index, slice):
            return [self._frame(i) for i in range(*index.indices(len(self)))]
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(index)
        return self._frame(index)

    def __iter__(self) -> Iterator[FrameResult]:
        return (self._frame(i) for i in range(len(self)))

    def _frame(self, i: int) -> FrameResult:
        start = self._first_face[i]
        end = self._first_face[i + 1] if i + 1 < len(self) else len(self._tracks)
        faces = []
        for k in range(start, end):
            x, y, w, h, score = (round(v, 4) for v in self._boxes[5 * k : 5 * k + 5])
            track = self._tracks[k]
            probs = tuple(round(p, 5) for p in self._probs[7 * k : 7 * k + 7])
            r = self._reliability[k]
            faces.append(
                Face(
                    FaceBox(round(x, 1), round(y, 1), round(w, 1), round(h, 1), score),
                    probs,
                    None if track == _NO_TRACK else track,
                    None if r != r else round(r, 4),
                )
            )
        t = self._time[i]
        e = self._emotion[i]
        m = self._mass[3 * i : 3 * i + 3]
        c = self._confidence[i]
        return FrameResult(
            self._number[i],
            None if t != t else t,
            self._files.get(i),
            tuple(faces),
            None if e == _NO_EMOTION else VALENCES[e],
            (m[0], m[1], m[2]),
            self._area[i],
            None if c != c else round(c, 4),
        )

    def face_columns(self) -> FaceColumns:
        """Every face as parallel arrays (for a second pass over a recording, e.g. smoothing)."""
        n_faces = len(self._tracks)
        counts = np.diff(np.append(np.frombuffer(self._first_face, dtype=np.int32), n_faces))
        return FaceColumns(
            frame=np.repeat(np.arange(len(self), dtype=np.int64), counts),
            track=np.frombuffer(self._tracks, dtype=np.int32).astype(np.int64),
            time=np.repeat(np.frombuffer(self._time, dtype=np.float64), counts),
            number=np.repeat(np.frombuffer(self._number, dtype=np.int32).astype(np.float64), counts),
            probs=np.frombuffer(self._probs, dtype=np.float32).astype(np.float64).reshape(n_faces, 7),
            reliability=np.frombuffer(self._reliability, dtype=np.float32).astype(np.float64),
            height=np.frombuffer(self._boxes, dtype=np.float32).astype(np.float64).reshape(n_faces, 5)[:, 3],
            box=np.frombuffer(self._boxes, dtype=np.float32).astype(np.float64).reshape(n_faces, 5),
        )

    def frame_times(self, fps: float) -> npt.NDArray[np.float64]:
        """Each frame's time in seconds: its own, else from its number at ``fps``."""
        t = np.frombuffer(self._time, dtype=np.float64)
        return np.where(np.isnan(t), (np.frombuffer(self._number, dtype=np.int32) - 1) / fps, t)


@dataclass(frozen=True, slots=True)
class FaceColumns:
    """Per face: its frame index (0-based), track (-1: none), frame time (NaN: none), frame number,
    probabilities (n, 7), reliability (NaN: none), height and box (n, 5: x, y, w, h, score)."""

    frame: npt.NDArray[np.int64]
    track: npt.NDArray[np.int64]
    time: npt.NDArray[np.float64]
    number: npt.NDArray[np.float64]
    probs: npt.NDArray[np.float64]
    reliability: npt.NDArray[np.float64]
    height: npt.NDArray[np.float64]
    box: npt.NDArray[np.float64]
