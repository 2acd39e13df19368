"""Whether a track still follows the same person: face descriptors (app/pipeline/identity.py)
sampled along each track, and the cuts where its person changes.

The tracker links boxes by position and size, so two people passing through one place (one
leaves, another steps in) share a track, and its smoothing would carry the first one's expression
onto the second. While a recording is read, each track's face is described now and then
(:class:`AppearanceLog`: at most every ``every_s`` seconds, faces at least ``min_px`` tall; a
descriptor costs a few milliseconds of CPU, about as much as reading the face's expression).
Once it is read, :func:`person_cuts` splits each track's descriptor sequence where the mean
descriptors before and after differ by more than ``threshold`` (binary segmentation, with
hindsight: a single odd crop, turned or blurred, moves a mean of several little). The smoother
restarts there and the part after it becomes a new track (a new person), as at an expression
change (app/pipeline/smooth.py).
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from app.pipeline.types import Image

Floats = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class AppearancePolicy:
    """How often and how big faces are described, and how far apart two people's means lie."""

    every_s: float
    min_px: float
    threshold: float
    min_side: int


class Describer(Protocol):
    """Face crops -> one descriptor each, (n, d) (app/pipeline/identity.py's FaceDescriber)."""

    def describe(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]: ...


@dataclass(slots=True)
class AppearanceLog:
    """Descriptors sampled along each track: (time, descriptor) in time order. One writer (the
    analyzer's detection stage: :meth:`offer` each tracked face, :meth:`flush` once a batch of
    frames is detected, so the crops go through the network together), read once the recording
    is read."""

    policy: AppearancePolicy
    describer: Describer
    #: track -> (time, face height, descriptor), in time order
    samples: dict[int, list[tuple[float, float, npt.NDArray[np.float32]]]] = field(
        default_factory=lambda: defaultdict(list)
    )
    _last: dict[int, float] = field(default_factory=dict)  # track -> when a crop of it was last taken
    _pending: list[tuple[int, float, float, Image]] = field(default_factory=list)
    seconds: float = 0.0  # spent describing

    def offer(self, track: int | None, now: float, height: float, crop: Image) -> None:
        """Take this face's crop if its track is due a description (at most every ``every_s``
        seconds, faces at least ``min_px`` tall)."""
        if track is None or height < self.policy.min_px or not crop.size:
            return
        last = self._last.get(track)
        if last is not None and now - last < self.policy.every_s:
            return
        self._last[track] = now
        self._pending.append((track, now, height, crop))

    def add(self, track: int, now: float, height: float, descriptor: npt.NDArray[np.float32]) -> None:
        """A descriptor of ``track``'s face, ``height`` px tall, at ``now`` (after the ones before it)."""
        self.samples[track].append((now, height, descriptor))
        self._last[track] = now

    def flush(self) -> None:
        """Describe the crops taken since the last flush."""
        if not self._pending:
            return
        started = time.perf_counter()
        vectors = self.describer.describe([crop for *_, crop in self._pending])
        for (track, now, height, _), vector in zip(self._pending, vectors, strict=True):
            self.add(track, now, height, vector)
        self._pending.clear()
        self.seconds += time.perf_counter() - started

    def cut_times(self, track: int) -> list[float]:
        """When ``track``'s person changes: half-way between the last sample of one person and the
        first of the next."""
        seen = [s for s in self.samples.get(track, []) if s[1] >= self.policy.min_px]
        if len(seen) < 2 * self.policy.min_side:
            return []
        vectors = np.stack([d for *_, d in seen]).astype(np.float64)
        cuts = person_cuts(vectors, self.policy.threshold, self.policy.min_side)
        return [(seen[i - 1][0] + seen[i][0]) / 2 for i in cuts]


def person_cuts(descriptors: Floats, threshold: float, min_side: int = 2) -> list[int]:
    """Indices where a new person starts in a track's descriptor sequence (n, d), ascending.

    The split whose two sides' mean descriptors lie farthest apart, if farther than ``threshold``
    (each side at least ``min_side`` samples), then the same within each side."""
    n = len(descriptors)
    if n < 2 * min_side:
        return []
    prefix = np.vstack([np.zeros(descriptors.shape[1]), np.cumsum(descriptors, axis=0)])
    ks = np.arange(min_side, n - min_side + 1)
    before = prefix[ks] / ks[:, None]
    after = (prefix[n] - prefix[ks]) / (n - ks)[:, None]
    gaps = np.linalg.norm(before - after, axis=1)
    best = int(np.argmax(gaps))
    if gaps[best] <= threshold:
        return []
    k = int(ks[best])
    left = person_cuts(descriptors[:k], threshold, min_side)
    right = [k + i for i in person_cuts(descriptors[k:], threshold, min_side)]
    return [*left, k, *right]


def cut_indices(times: Sequence[float] | Floats, cut_times: Sequence[float]) -> list[int]:
    """The reading indices (into ascending ``times``) where each cut's new person starts."""
    out = sorted({int(np.searchsorted(np.asarray(times), t, side="left")) for t in cut_times})
    return [i for i in out if 0 < i < len(times)]
