"""Reliability-weighted smoothing of each track's readings over time (seconds, not frames).

A track's smoothed reading at time t is the average of its readings j, each weighted by
``w_j * exp(-|t - t_j| / tau)``, where ``w_j = reliability_j ** power``. Over a recording this
kernel is two-sided: a frame where the robot was far from a group (low reliability) takes its
reading mostly from the close-up frames around it, while a reliable change of expression shows
within about ``tau`` seconds. A live stream cannot see the future: it uses the forward half only
(a causal, reliability-weighted exponential filter). Both are two recursions over the readings,
O(1) memory per track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Floats = npt.NDArray[np.float64]


def reading_weight(reliability: float, power: float) -> float:
    return float(max(reliability, 0.0) ** power)


@dataclass(slots=True)
class _State:
    time: float
    num: Floats
    den: float


class ForwardSmoother:
    """The causal half, one state per track: what a live stream can know at each frame."""

    def __init__(self, tau_s: float, power: float = 1.0) -> None:
        self.tau_s = tau_s
        self.power = power
        self._state: dict[int, _State] = {}

    def update(self, track: int, time_s: float, reading: Floats | None, weight: float) -> Floats | None:
        """The track's smoothed value after this frame (``reading`` None or ``weight`` 0: none new).

        ``reading`` may carry extra columns (the pipeline smooths the reliability alongside the
        probabilities); None before the track's first weighted reading.
        """
        state = self._state.get(track)
        if state is not None:
            decay = math.exp(-max(0.0, time_s - state.time) / self.tau_s) if self.tau_s > 0 else 0.0
            state.num *= decay
            state.den *= decay
            state.time = time_s
        if reading is not None and weight > 0:
            if state is None:
                state = self._state[track] = _State(time_s, np.zeros_like(reading, dtype=np.float64), 0.0)
            state.num += weight * reading
            state.den += weight
        if state is None or state.den <= 0:
            return None
        return state.num / state.den

    def forget(self, track: int) -> None:
        self._state.pop(track, None)


def two_sided(times: Floats, readings: Floats, weights: Floats, tau_s: float) -> tuple[Floats, Floats]:
    """Smoothed readings of one track, (n, k), and the kernel mass behind each (0: no reading near).

    ``times`` ascending (n,), ``readings`` (n, k), ``weights`` (n,) (0 for frames with no reading).
    """
    n = len(times)
    k = readings.shape[1] if readings.ndim == 2 else 0
    fwd_num, fwd_den = np.zeros((n, k)), np.zeros(n)
    bwd_num, bwd_den = np.zeros((n, k)), np.zeros(n)
    weighted = readings * weights[:, None]
    gaps = np.diff(times)
    decay = np.exp(-np.maximum(gaps, 0.0) / tau_s) if tau_s > 0 else np.zeros(max(0, n - 1))
    num, den = np.zeros(k), 0.0
    for i in range(n):
        if i:
            num, den = num * decay[i - 1], den * decay[i - 1]
        num, den = num + weighted[i], den + weights[i]
        fwd_num[i], fwd_den[i] = num, den
    num, den = np.zeros(k), 0.0
    for i in range(n - 1, -1, -1):
        if i < n - 1:
            num, den = num * decay[i], den * decay[i]
        num, den = num + weighted[i], den + weights[i]
        bwd_num[i], bwd_den[i] = num, den
    total_num = fwd_num + bwd_num - weighted
    total_den = fwd_den + bwd_den - weights
    safe = np.where(total_den > 1e-12, total_den, 1.0)
    return total_num / safe[:, None], np.where(total_den > 1e-12, total_den, 0.0)
