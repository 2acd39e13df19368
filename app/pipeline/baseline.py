"""Each person's own baseline (participant calibration, without labels).

Some people's resting face reads a little negative to the classifier (a low brow, a downturned
mouth, a film still's lighting): every reading of theirs leans from neutral towards negative, and
the smoother, which averages them, turns the lean into a steady "negative". A person's *resting
expression* can be estimated from their own track without any label: it is the least expressive
part of what they show, so a low quantile of their readings' negative-against-neutral log-odds
``d = log(P(negative) / P(neutral))`` over the readings that are not a smile. When that resting
level sits above ``target`` (a clearly neutral face's level), the whole track's negative mass is
scaled down so that it sits at ``target``; by at most ``max_shift``, and less when the track holds
little evidence yet (``prior_weight``).

What it must not do is hide a real expression. Three rules see to it:

- the shift is the same for every reading of a track, so a change of expression keeps its contrast
  (a reading ``max_shift`` or more beyond the boundary stays on its side);
- a resting level beyond ``cap`` is an expression held (a person sad all along), not a bias: the
  shift falls to 0 between ``cap`` and ``cap + max_shift``;
- readings that are all clearly neutral (resting level at or below ``target``), all smiles (no
  reading counts) or all clearly negative (beyond the cap) are left exactly as they are.

Over a recording the level is the track's whole histogram (:meth:`Baseline.correct_track`); live, the
histogram so far (:class:`OnlineBaseline`: O(1) memory per track, a fixed set of bins).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from app.pipeline.config import PipelineConfig
from app.pipeline.types import VALENCE_SUM

Floats = npt.NDArray[np.float64]

#: the log-odds histogram: bins of BIN wide covering [-LIMIT, LIMIT] (values beyond are clipped)
LIMIT, BIN = 10.0, 0.25
N_BINS = int(2 * LIMIT / BIN)
_POS, _NEU, _NEG = (VALENCE_SUM[:, k] > 0 for k in range(3))


@dataclass(frozen=True, slots=True)
class Baseline:
    """How a person's resting expression moves their neutral/negative boundary (see the module doc)."""

    #: the log-odds a resting face is brought to (negative: neutral is e^-target times as likely)
    target: float = -1.0
    #: the quantile of a track's log-odds taken as its resting level
    quantile: float = 0.3
    #: the largest shift of the log-odds (and so the most a reading can move)
    max_shift: float = 1.5
    #: a resting level beyond this is an expression, not a bias; no shift beyond cap + max_shift
    cap: float = 2.0
    #: summed reading weight at which half the shift is applied (a short track moves less)
    prior_weight: float = 3.0

    def log_odds(self, probs: Floats) -> Floats:
        """(n,) negative-against-neutral log-odds of (n, 7) probabilities."""
        neg = probs[:, _NEG].sum(axis=1)
        neu = probs[:, _NEU].sum(axis=1)
        return np.asarray(np.log(np.maximum(neg, 1e-6)) - np.log(np.maximum(neu, 1e-6)), np.float64)

    def counted(self, probs: Floats, weights: Floats) -> Floats:
        """Each reading's weight in the resting level: 0 for a smile (positive mass >= 0.5)."""
        return np.where(probs[:, _POS].sum(axis=1) < 0.5, np.maximum(weights, 0.0), 0.0)

    def shift(self, hist: Floats) -> float:
        """The log-odds shift for a track whose counted readings make ``hist`` (:func:`histogram`)."""
        total = float(hist.sum())
        if total <= 0:
            return 0.0
        level = quantile(hist, self.quantile)
        raw = min(max(level - self.target, 0.0), self.max_shift)
        taper = min(max((self.cap + self.max_shift - level) / self.max_shift, 0.0), 1.0) if self.max_shift > 0 else 0.0
        return raw * taper * total / (total + self.prior_weight)

    def apply(self, probs: Floats, shift: float) -> Floats:
        """(n, >=7) readings with their negative mass scaled by e^-shift and the 7 renormalised;
        extra columns (the pipeline's reliability) untouched."""
        if shift <= 0:
            return probs
        out = np.array(probs, dtype=np.float64, copy=True)
        seven = out[:, : len(_NEG)]
        seven[:, _NEG] *= np.exp(-shift)
        seven /= np.maximum(seven.sum(axis=1, keepdims=True), 1e-12)
        return out

    def correct_track(self, readings: Floats, weights: Floats) -> tuple[Floats, float]:
        """A whole track's readings (n, >=7) corrected by its resting level (two-sided), and the shift."""
        seven = readings[:, : len(_NEG)]
        s = self.shift(histogram(self.log_odds(seven), self.counted(seven, weights)))
        return self.apply(readings, s), s


def histogram(log_odds: Floats, weights: Floats) -> Floats:
    """(N_BINS,) weighted histogram of log-odds (clipped into [-LIMIT, LIMIT])."""
    idx = np.clip(((log_odds + LIMIT) / BIN).astype(np.int64), 0, N_BINS - 1)
    return np.bincount(idx, weights=weights, minlength=N_BINS).astype(np.float64)


def quantile(hist: Floats, q: float) -> float:
    """The ``q`` quantile of a histogram's values (its bin's centre)."""
    cum = np.cumsum(hist)
    i = int(np.searchsorted(cum, q * cum[-1], side="left"))
    return -LIMIT + (min(i, N_BINS - 1) + 0.5) * BIN


@dataclass(slots=True)
class OnlineBaseline:
    """The forward (live) baseline: each track's histogram so far, updated reading by reading."""

    model: Baseline
    _hist: dict[int, Floats] = field(default_factory=dict)

    def correct(self, track: int, reading: Floats, weight: float) -> Floats:
        """This reading (>= 7 columns) corrected by the track's resting level so far (itself included)."""
        row = reading[None, :]
        seven = row[:, : len(_NEG)]
        hist = self._hist.get(track)
        if hist is None:
            hist = self._hist[track] = np.zeros(N_BINS)
        hist += histogram(self.model.log_odds(seven), self.model.counted(seven, np.array([weight])))
        out: Floats = self.model.apply(row, self.model.shift(hist))[0]
        return out

    def forget(self, track: int) -> None:
        self._hist.pop(track, None)


def participant_baseline(config: PipelineConfig) -> Baseline | None:
    """The configured baseline correction (None: off)."""
    return Baseline(max_shift=config.baseline_max_shift) if config.baseline_max_shift > 0 else None
