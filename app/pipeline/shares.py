"""What a span of frames felt, told whole: its valence and label shares, whether it was mixed, and
an interval that counts people, not frames.

A span is a scene, a recording, a person, or an aggregate of them (a site, a day). Its **valence
shares** count the frames that have a face (an emotion), each frame once, by its fused valence; its
**label shares** count the face readings (a face in a frame) by their 7-class label. A span is
**mixed** when its top valence share is below one half or within 10 points of the second.

The **interval** of a share is a Wilson score interval whose sample size is the span's people
(``units``), not its frames: the frames of one person are not independent (a face read as happy in
one frame is read as happy in the next), so a recording of one smiling person is one observation,
not 400. This is the conservative end (every person's frames taken as one vote); sites and days
sum their scenes' people.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from app.pipeline.types import EMOTIONS, VALENCES, FrameResult, Valence

#: a span is mixed when its top share is below this...
MIXED_BELOW = 0.5
#: ...or within this of the second
MIXED_MARGIN = 0.10
#: a span (or frame) whose confidence is below this is marked as read with low confidence
LOW_CONFIDENCE = 0.6
#: coverage of the intervals
LEVEL = 0.95
#: the order in which ties between shares are broken (a polar reading is the more informative)
TIE_ORDER = (Valence.POSITIVE, Valence.NEGATIVE, Valence.NEUTRAL)


def wilson(share: float, n: int, level: float = LEVEL) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``share`` observed on ``n`` independent units.

    ``n = 0``: (0, 1), nothing is known. Unlike share +- z*se it stays inside [0, 1] and is not
    zero-wide at a share of 0 or 1.
    """
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"a share is between 0 and 1, got {share}")
    if n <= 0:
        return (0.0, 1.0)
    z = _z(level)
    z2 = z * z
    centre = (share + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(share * (1 - share) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def _z(level: float) -> float:
    """The two-sided normal quantile of ``level`` (0.95 -> 1.96)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be between 0 and 1, got {level}")
    from statistics import NormalDist

    return NormalDist().inv_cdf(0.5 + level / 2)


@dataclass(frozen=True, slots=True)
class Shares:
    """Counts of a span; every share and flag is derived from them (so spans add up)."""

    #: frames in the span, with a face or not
    frames: int
    #: frames with an emotion per valence, in :data:`VALENCES` order (positive, neutral, negative)
    valence: tuple[int, int, int]
    #: face readings per label, in :data:`EMOTIONS` order
    labels: tuple[int, ...]
    #: the independent units the interval counts (people); 0: none known (no interval)
    units: int = 0

    @property
    def with_face(self) -> int:
        return sum(self.valence)

    @property
    def faces(self) -> int:
        return sum(self.labels)

    def share(self, valence: Valence) -> float:
        """Share of the frames with a face that read ``valence`` (0 when none has a face)."""
        n = self.with_face
        return self.valence[VALENCES.index(valence)] / n if n else 0.0

    def label_share(self, label: str) -> float:
        n = self.faces
        return self.labels[EMOTIONS.index(label)] / n if n else 0.0

    @property
    def ranked(self) -> list[Valence]:
        """Valences by share, highest first (ties in :data:`TIE_ORDER`)."""
        return sorted(TIE_ORDER, key=lambda v: -self.valence[VALENCES.index(v)])

    @property
    def predominant(self) -> Valence | None:
        """The valence of most frames (the paper's rule); None without a face."""
        return self.ranked[0] if self.with_face else None

    @property
    def mixed(self) -> bool:
        """Top share below one half, or 10 points or less above the second (False without a face)."""
        if not self.with_face:
            return False
        first, second = (self.share(v) for v in self.ranked[:2])
        return first < MIXED_BELOW or first - second <= MIXED_MARGIN + 1e-9

    def interval(self, valence: Valence, level: float = LEVEL) -> tuple[float, float] | None:
        """Wilson interval of ``valence``'s share over the span's people; None without people or faces."""
        if not self.units or not self.with_face:
            return None
        return wilson(self.share(valence), self.units, level)

    def __add__(self, other: Shares) -> Shares:
        return Shares(
            self.frames + other.frames,
            _add(self.valence, other.valence),  # type: ignore[arg-type]
            _add(self.labels, other.labels),
            self.units + other.units,
        )


def _add(a: Sequence[int], b: Sequence[int]) -> tuple[int, ...]:
    return tuple(x + y for x, y in zip(a, b, strict=True))


EMPTY = Shares(0, (0, 0, 0), (0,) * len(EMOTIONS), 0)


def combine(spans: Iterable[Shares]) -> Shares:
    """The shares of spans taken together (a recording's scenes, a site's or a day's recordings):
    counts and people add up."""
    total = EMPTY
    for s in spans:
        total = total + s
    return total


def frame_shares(frames: Iterable[FrameResult], units: int = 0) -> Shares:
    """Shares of a span of frames: each frame with an emotion once, by its fused valence; each face
    reading once, by its label. ``units``: the span's people, for the interval."""
    valence = [0, 0, 0]
    labels = [0] * len(EMOTIONS)
    n = 0
    for f in frames:
        n += 1
        if f.emotion is not None:
            valence[VALENCES.index(f.emotion)] += 1
        for face in f.faces:
            labels[EMOTIONS.index(face.label)] += 1
    return Shares(n, (valence[0], valence[1], valence[2]), tuple(labels), units)


def from_mix(mix: dict[str, object], labels: dict[str, object] | None, units: int) -> Shares:
    """Shares from the stored counts of a scene: ``mix`` frames per valence (and ``none``),
    ``labels`` face readings per label (None: not stored, analysed before they were)."""

    def count(d: dict[str, object] | None, key: str) -> int:
        value = (d or {}).get(key, 0)
        return int(value) if isinstance(value, int | float) else 0

    valence = tuple(count(mix, str(v)) for v in VALENCES)
    frames = sum(valence) + count(mix, "none")
    return Shares(frames, valence, tuple(count(labels, e) for e in EMOTIONS), units)  # type: ignore[arg-type]


def span_confidence(shares: Shares, emotion: Valence | None, calibration: tuple[float, float]) -> float | None:
    """How likely the span's ``emotion`` is right, 0-1: the share of its frames with a face that
    read it, through the logistic ``calibration`` (a, b) fitted on held-out people; (0, 0): the raw
    share. None without a face."""
    if emotion is None or not shares.with_face:
        return None
    share = shares.share(emotion)
    a, b = calibration
    if a == 0 and b == 0:
        return share
    return 1.0 / (1.0 + math.exp(-(a * share + b)))


def is_low(confidence: float | None) -> bool:
    """Read with low confidence (below :data:`LOW_CONFIDENCE`); None (no face, no figure) is not."""
    return confidence is not None and confidence < LOW_CONFIDENCE


def percent(share: float) -> float:
    """A share as a percentage with one decimal (as every output writes it)."""
    return round(100.0 * share, 1)


def shares_document(s: Shares, level: float = LEVEL) -> dict[str, object]:
    """The ``shares`` object of the JSON document and of the REST answers (docs/reference/formats.md)."""
    intervals: dict[str, object] | None = None
    if s.units and s.with_face:
        intervals = {"unit": "people", "n": s.units, "level": level}
        for v in VALENCES:
            low, high = s.interval(v, level) or (0.0, 1.0)
            intervals[str(v)] = [percent(low), percent(high)]
    return {
        "frames": s.frames,
        "with_face": s.with_face,
        "counts": {str(v): s.valence[i] for i, v in enumerate(VALENCES)},
        "percent": {str(v): percent(s.share(v)) for v in VALENCES},
        "predominant": None if s.predominant is None else str(s.predominant),
        "mixed": s.mixed,
        "interval": intervals,
        "faces": s.faces,
        "label_counts": dict(zip(EMOTIONS, s.labels, strict=True)),
        "label_percent": {e: percent(s.label_share(e)) for e in EMOTIONS},
    }


def shares_from_document(doc: dict[str, object]) -> Shares:
    """A ``shares`` object read back (counts only; the rest is derived)."""
    counts = doc.get("counts") or {}
    labels = doc.get("label_counts") or {}
    interval = doc.get("interval")
    units = interval.get("n", 0) if isinstance(interval, dict) else 0
    assert isinstance(counts, dict) and isinstance(labels, dict)
    frames = doc.get("frames", 0)
    return Shares(
        int(frames) if isinstance(frames, int) else 0,
        tuple(int(counts.get(str(v), 0)) for v in VALENCES),  # type: ignore[arg-type]
        tuple(int(labels.get(e, 0)) for e in EMOTIONS),
        int(units),
    )


def text(s: Shares) -> str:
    """One line for a terminal: ``52% positive, 0% neutral, 48% negative (247/0/225 frames) mixed``."""
    if not s.with_face:
        return "no face"
    parts = ", ".join(f"{s.share(v):.0%} {v}" for v in VALENCES)
    counts = "/".join(str(c) for c in s.valence)
    return f"{parts} ({counts} frames)" + (" mixed" if s.mixed else "")
