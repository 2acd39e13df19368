"""Short gaps in a track, filled once a recording is read.

A far or turning face is missed by the detector now and then while its track goes on: on
walkthroughs of held-out people about 4% of all visible faces are such one- to eight-frame holes
inside a track (docs/benchmarks/changes.md), most of them faces under 40 px. With hindsight the
face is known to be there on both sides of the hole, so the two-sided pass
(app/pipeline/run.py's ``smooth_recording``) puts it back: its box and its smoothed reading are
interpolated in time between the readings either side, as offline trackers interpolate their
tracklets. Holes longer than ``max_gap_s`` stay holes (the person may have left and come back,
or another face may stand in front), as does anything before a track's first reading or after its
last. A live stream's answer is given before the far side of a hole exists: only its stored,
final pass fills it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Floats = npt.NDArray[np.float64]
Ints = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class Fills:
    """Faces put back into one track: the frame index of each, its box (x, y, w, h, score) and
    its values (the smoothed readings' columns), (n,), (n, 5) and (n, k)."""

    frame: Ints
    box: Floats
    values: Floats


def gap_fills(frame: Ints, boxes: Floats, values: Floats, frame_times: Floats, max_gap_s: float) -> Fills:
    """The frames missing from one track between two of its readings at most ``max_gap_s`` apart.

    ``frame``: the track's frame indices (ascending, into ``frame_times``, the time of every frame
    of the recording); ``boxes`` (n, 5) and ``values`` (n, k) its boxes and smoothed readings there.
    Each missing frame gets the box and values interpolated linearly in time between the readings
    either side (a box's score too)."""
    k = values.shape[1] if values.ndim == 2 else 0
    empty = Fills(np.zeros(0, dtype=np.int64), np.zeros((0, 5)), np.zeros((0, k)))
    if max_gap_s <= 0 or len(frame) < 2:
        return empty
    steps = np.diff(frame)
    t = frame_times[frame]
    holes = np.flatnonzero((steps > 1) & (np.diff(t) <= max_gap_s + 1e-9))
    if not len(holes):
        return empty
    out_frame, out_box, out_values = [], [], []
    for i in holes:
        missing = np.arange(frame[i] + 1, frame[i + 1], dtype=np.int64)
        span = t[i + 1] - t[i]
        w = (frame_times[missing] - t[i]) / span if span > 0 else np.full(len(missing), 0.5)
        w = np.clip(w, 0.0, 1.0)[:, None]
        out_frame.append(missing)
        out_box.append((1 - w) * boxes[i] + w * boxes[i + 1])
        out_values.append((1 - w) * values[i] + w * values[i + 1])
    return Fills(np.concatenate(out_frame), np.vstack(out_box), np.vstack(out_values))
