"""Frozen dataclasses passed between the pipeline stages."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from app.pipeline.people import Person
    from app.pipeline.shares import Shares

#: The classifier's seven labels, in the order of its output vector.
EMOTIONS: tuple[str, ...] = ("angry", "disgust", "fear", "happy", "sad", "surprise", "neutral")


class Valence(StrEnum):
    POSITIVE = "positive"
    NEUTRAL = "neutral"
    NEGATIVE = "negative"


#: Valence order used for 3-vectors of valence probabilities.
VALENCES: tuple[Valence, ...] = (Valence.POSITIVE, Valence.NEUTRAL, Valence.NEGATIVE)

#: The paper's Table 3.
VALENCE_OF: dict[str, Valence] = {
    "happy": Valence.POSITIVE,
    "surprise": Valence.NEUTRAL,
    "neutral": Valence.NEUTRAL,
    "sad": Valence.NEGATIVE,
    "fear": Valence.NEGATIVE,
    "disgust": Valence.NEGATIVE,
    "angry": Valence.NEGATIVE,
}

#: A decoded picture: BGR (H, W, 3) or grayscale (H, W), uint8.
Image = npt.NDArray[Any]


@dataclass(frozen=True, slots=True)
class Frame:
    """One decoded frame. ``number`` is 1-based, every frame of the source once, in order."""

    number: int
    image: Image  # BGR, H x W x 3
    time_s: float | None = None
    file: str | None = None


@dataclass(frozen=True, slots=True)
class FaceBox:
    x: float
    y: float
    w: float
    h: float
    score: float

    @property
    def area(self) -> float:
        return self.w * self.h

    @property
    def centre(self) -> tuple[float, float]:
        return (self.x + self.w / 2, self.y + self.h / 2)

    def same_face(self, other: FaceBox) -> bool:
        """Whether either box's centre lies in the other (one face found twice)."""

        def holds(a: FaceBox, b: FaceBox) -> bool:
            cx, cy = b.centre
            return a.x <= cx <= a.x + a.w and a.y <= cy <= a.y + a.h

        return holds(self, other) or holds(other, self)


@dataclass(frozen=True, slots=True)
class Face:
    """A detected face with its emotion probabilities (in :data:`EMOTIONS` order)."""

    box: FaceBox
    probs: tuple[float, ...]
    track: int | None = None
    #: How far this reading can be trusted, 0-1 (face size, sharpness, detector score, the
    #: classifier's confidence); None where the method computes none (the paper's).
    reliability: float | None = None

    @property
    def label(self) -> str:
        return EMOTIONS[int(np.argmax(self.probs))]

    @property
    def valence(self) -> Valence:
        return VALENCE_OF[self.label]

    @property
    def valence_probs(self) -> tuple[float, float, float]:
        return valence_mass(self.probs)


#: (7, 3): probabilities in :data:`EMOTIONS` order @ this = mass in :data:`VALENCES` order.
VALENCE_SUM: npt.NDArray[np.float64] = np.array(
    [[float(VALENCE_OF[label] is v) for v in VALENCES] for label in EMOTIONS], dtype=np.float64
)


#: the label indices of each valence, in VALENCES order
_VALENCE_SLOTS = tuple(tuple(i for i, label in enumerate(EMOTIONS) if VALENCE_OF[label] is v) for v in VALENCES)


def valence_mass(probs: tuple[float, ...] | npt.NDArray[np.float64]) -> tuple[float, float, float]:
    """Sum a 7-label probability vector into (positive, neutral, negative)."""
    p = probs.tolist() if isinstance(probs, np.ndarray) else probs
    if len(p) != len(EMOTIONS):
        raise ValueError(f"{len(p)} probabilities; one per label of {EMOTIONS}")
    pos, neu, neg = (sum((float(p[i]) for i in slots), 0.0) for slots in _VALENCE_SLOTS)  # in label order
    return (pos, neu, neg)


@dataclass(frozen=True, slots=True)
class FrameResult:
    """A frame after fusion. ``emotion`` is None when the frame has no face."""

    number: int
    time_s: float | None
    file: str | None
    faces: tuple[Face, ...]
    emotion: Valence | None
    #: Fused (positive, neutral, negative) mass, used to break ties between frames.
    valence_probs: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: Area of the biggest detected face, judged or not (scenes are cut on it); None: from ``faces``.
    detected_area: float | None = None
    #: How sure the fused frame emotion is, 0-1; None where the method computes none.
    confidence: float | None = None

    @property
    def biggest_face_area(self) -> float:
        if self.detected_area is not None:
            return self.detected_area
        return max((f.box.area for f in self.faces), default=0.0)


@dataclass(frozen=True, slots=True)
class Scene:
    number: int
    start_frame: int
    end_frame: int
    emotion: Valence | None
    key_frame: int
    #: People seen in the scene: its distinct face tracks that last (see scenes.count_people).
    people: int = 0
    #: Its valence and label shares (app/pipeline/shares.py); None where not computed.
    shares: Shares | None = None
    #: How likely ``emotion`` is right, 0-1 (shares.span_confidence); None without a face.
    confidence: float | None = None

    @property
    def frame_count(self) -> int:
        return self.end_frame - self.start_frame + 1


@dataclass(frozen=True, slots=True)
class SourceInfo:
    path: str
    frames: int
    fps: float | None
    width: int
    height: int
    decode_errors: int = 0
    #: frames the container announces (None when it announces none, as for a live stream)
    expected_frames: int | None = None

    #: "video", "frames" (a folder of a video's frames), "photos" (unrelated photos) or "image"
    kind: str = "video"

    @property
    def decode_warning(self) -> str | None:
        return decode_warning(self.frames, self.expected_frames, self.decode_errors)


#: containers often announce a frame or so more than they hold: that much missing is no warning
ANNOUNCED_SLACK = 1


def decode_warning(frames: int, expected: int | None, decode_errors: int) -> str | None:
    """One line when a recording was not read whole: truncated, or frames that failed to decode."""
    parts = []
    if expected and frames < expected - ANNOUNCED_SLACK:
        parts.append(f"only {frames} of the {expected} frames the file announces could be decoded (truncated?)")
    if decode_errors:
        were = "frame could not be decoded and was" if decode_errors == 1 else "frames could not be decoded and were"
        parts.append(f"{decode_errors} {were} skipped")
    return "; ".join(parts) or None


@dataclass(frozen=True, slots=True)
class Analysis:
    """Everything the engine knows about one recording."""

    source: SourceInfo
    settings: dict[str, str | int | float]
    frames: Sequence[FrameResult]  # a FrameStore for long recordings: compact, rebuilt on access
    scenes: tuple[Scene, ...]
    emotion: Valence | None
    timings: dict[str, float] = field(default_factory=dict)
    #: The recording's valence and label shares (its scenes' together); None where not computed.
    shares: Shares | None = None
    #: Each lasting face track, as a person (app/pipeline/people.py).
    people: tuple[Person, ...] = ()
    #: How likely ``emotion`` is right, 0-1 (shares.span_confidence); None without a face.
    confidence: float | None = None

    def scene_of(self) -> list[int]:
        """Scene number of each frame, indexed by frame number - 1."""
        out = [0] * len(self.frames)
        for s in self.scenes:
            for n in range(s.start_frame, s.end_frame + 1):
                out[n - 1] = s.number
        return out
