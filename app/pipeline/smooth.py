"""Reliability-weighted smoothing of each track's readings over time (seconds, not frames).

A track's smoothed reading at time t is the average of its readings j, each weighted by
``w_j * exp(-|t - t_j| / tau)``, where ``w_j = reliability_j ** power``. Over a recording this
kernel is two-sided: a frame where the robot was far from a group (low reliability) takes its
reading mostly from the close-up frames around it, while a reliable change of expression shows
within about ``tau`` seconds. A live stream cannot see the future: it uses the forward half only
(a causal, reliability-weighted exponential filter). Both are two recursions over the readings,
O(1) memory per track.

People's expressions do change, and a kernel long enough to carry a close-up reading to the far
frames also smears a change over seconds. So a track is first cut where its expression changes
(:class:`ChangeModel`: the readings summed into states, e.g. valence, and a Viterbi path over them
that pays ``penalty`` for each switch; the evidence of a reading is its weight times the log of its
state mass), and the kernel never reaches across a cut. Live, the same path's forward half restarts
the filter when its best state switches (a CUSUM-like test with ``penalty`` as its threshold).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from app.pipeline.baseline import Baseline, OnlineBaseline

Floats = npt.NDArray[np.float64]


def reading_weight(reliability: float, power: float) -> float:
    return float(max(reliability, 0.0) ** power)


@dataclass(frozen=True, slots=True)
class ChangeModel:
    """Where a track's expression changes. ``states`` (k, s) sums a reading's first k columns into
    s states (e.g. the 7 emotions into 3 valences); a switch costs ``penalty`` units of evidence
    (reliability-weighted log-likelihood), so a few sure readings or many unsure ones make one."""

    states: Floats
    penalty: float

    def evidence(self, readings: Floats, weights: Floats) -> Floats:
        """(n, s): each reading's weighted log state mass (0 where the weight is 0)."""
        mass = readings[:, : self.states.shape[0]] @ self.states
        return weights[:, None] * np.log(np.maximum(mass, 1e-4))

    def cuts(self, readings: Floats, weights: Floats) -> npt.NDArray[np.intp]:
        """Indices where a new segment starts (the best state path's switches)."""
        path = viterbi(self.evidence(readings, weights), self.penalty)
        return np.flatnonzero(np.diff(path)) + 1


def viterbi(evidence: Floats, penalty: float) -> npt.NDArray[np.intp]:
    """The state sequence maximising the summed evidence minus ``penalty`` per switch."""
    n, k = evidence.shape
    path = np.zeros(n, dtype=np.intp)
    if not n:
        return path
    states = np.arange(k)
    score = evidence[0].copy()
    back = np.zeros((n, k), dtype=np.intp)
    for i in range(1, n):
        best = int(score.argmax())
        stay = score >= score[best] - penalty
        back[i] = np.where(stay, states, best)
        score = np.where(stay, score, score[best] - penalty) + evidence[i]
    path[-1] = int(score.argmax())
    for i in range(n - 1, 0, -1):
        path[i - 1] = back[i, path[i]]
    return path


@dataclass(slots=True)
class _State:
    time: float
    num: Floats
    den: float
    score: Floats | None = None  # the change path's forward scores per state


class ForwardSmoother:
    """The causal half, one state per track: what a live stream can know at each frame."""

    def __init__(
        self, tau_s: float, power: float = 1.0, changes: ChangeModel | None = None, baseline: Baseline | None = None
    ) -> None:
        self.tau_s = tau_s
        self.power = power
        self.changes = changes
        #: each person's resting expression so far (app/pipeline/baseline.py), None: not corrected
        self.baseline = OnlineBaseline(baseline) if baseline is not None else None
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
            if self.baseline is not None:
                reading = self.baseline.correct(track, np.asarray(reading, np.float64), weight)
            if state is None:
                state = self._state[track] = _State(time_s, np.zeros_like(reading, dtype=np.float64), 0.0)
            if self.changes is not None and self._switched(state, reading, weight):
                state.num[:], state.den = 0.0, 0.0
            state.num += weight * reading
            state.den += weight
        if state is None or state.den <= 0:
            return None
        return state.num / state.den

    def value(self, track: int) -> Floats | None:
        """The track's smoothed value now (a copy), None before its first weighted reading."""
        state = self._state.get(track)
        return None if state is None or state.den <= 0 else state.num / state.den

    def forget(self, track: int) -> None:
        self._state.pop(track, None)
        if self.baseline is not None:
            self.baseline.forget(track)

    def _switched(self, state: _State, reading: Floats, weight: float) -> bool:
        """Advance the track's change path by one reading; True when its best state switches."""
        assert self.changes is not None
        e = self.changes.evidence(reading[None, :], np.array([weight]))[0]
        if state.score is None:
            state.score = e
            return False
        before = int(state.score.argmax())
        score = np.maximum(state.score, state.score[before] - self.changes.penalty) + e
        state.score = score - score.max()  # only differences matter; keeps the numbers small
        return int(score.argmax()) != before


def two_sided(
    times: Floats,
    readings: Floats,
    weights: Floats,
    tau_s: float,
    changes: ChangeModel | None = None,
    baseline: Baseline | None = None,
    people: Sequence[int] = (),
) -> tuple[Floats, Floats]:
    """Smoothed readings of one track, (n, k), and the kernel mass behind each (0: no reading near).

    ``times`` ascending (n,), ``readings`` (n, k), ``weights`` (n,) (0 for frames with no reading).
    ``people``: indices where another person takes the track over (app/pipeline/appearance.py):
    each person's part is smoothed alone, as a track of its own. With ``baseline`` the readings
    (their first 7 columns) are first corrected by the person's resting expression over the whole
    track; with ``changes`` the track is cut where its expression changes and each part smoothed alone.
    """
    if len(people):
        values, mass = np.zeros(readings.shape), np.zeros(len(times))
        for part in np.split(np.arange(len(times)), list(people)):
            values[part], mass[part] = two_sided(times[part], readings[part], weights[part], tau_s, changes, baseline)
        return values, mass
    if baseline is not None:
        readings, _ = baseline.correct_track(readings, weights)
    if changes is not None and len(times) > 1:
        cuts = changes.cuts(readings, weights)
        if len(cuts):
            values, mass = np.zeros(readings.shape), np.zeros(len(times))
            for part in np.split(np.arange(len(times)), cuts):
                values[part], mass[part] = two_sided(times[part], readings[part], weights[part], tau_s)
            return values, mass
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
