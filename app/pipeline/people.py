"""People, not only frames: each face track that lasts is a person, with their own time span, face
sizes, shares and predominant emotion, and the frame where their face was biggest (the key face).

The JSON document (``people``), ``GET /recordings/{id}/people`` and the long-format faces CSV all
build people with :class:`PeopleBuilder` over the same frames, so their tracks match. Without tracks
(the paper's method, unrelated photos) a recording has no people.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from app.pipeline.scenes import PEOPLE_MIN_FRAMES
from app.pipeline.shares import Shares
from app.pipeline.types import EMOTIONS, VALENCES, FaceBox, FrameResult, Valence


@dataclass(frozen=True, slots=True)
class Person:
    track: int
    first_frame: int
    last_frame: int
    start_s: float | None
    end_s: float | None
    #: the smallest and biggest face height (px) the person was seen with
    min_face_px: float
    max_face_px: float
    #: frames the person is seen in, by their face's valence; face readings by label
    shares: Shares
    #: scenes the person is seen in
    scenes: tuple[int, ...]
    #: the frame of their biggest face and that face's box (the key face crop)
    key_frame: int
    key_box: FaceBox
    #: mean reliability of their readings (None where the method computes none)
    reliability: float | None

    @property
    def emotion(self) -> Valence | None:
        """The person's predominant valence: that of most of their frames."""
        return self.shares.predominant


@dataclass
class _Track:
    first: int
    last: int
    start_s: float | None
    end_s: float | None
    min_h: float
    max_h: float
    key_frame: int
    key_box: FaceBox
    valence: list[int] = field(default_factory=lambda: [0, 0, 0])
    labels: list[int] = field(default_factory=lambda: [0] * len(EMOTIONS))
    scenes: set[int] = field(default_factory=set)
    reliability_sum: float = 0.0
    reliabilities: int = 0
    frames: int = 0


class PeopleBuilder:
    """Fed frames in order (with their scene numbers), yields the people of the recording."""

    def __init__(self, min_frames: int = PEOPLE_MIN_FRAMES) -> None:
        self.min_frames = min_frames
        self._tracks: dict[int, _Track] = {}

    def add(self, frame: FrameResult, scene: int) -> None:
        for face in frame.faces:
            if face.track is None:
                continue
            t = self._tracks.get(face.track)
            b = face.box
            if t is None:
                t = _Track(frame.number, frame.number, frame.time_s, frame.time_s, b.h, b.h, frame.number, b)
                self._tracks[face.track] = t
            t.last, t.end_s = frame.number, frame.time_s
            t.min_h, t.max_h = min(t.min_h, b.h), max(t.max_h, b.h)
            if b.area > t.key_box.area:
                t.key_frame, t.key_box = frame.number, b
            t.valence[VALENCES.index(face.valence)] += 1
            t.labels[EMOTIONS.index(face.label)] += 1
            t.scenes.add(scene)
            t.frames += 1
            if face.reliability is not None:
                t.reliability_sum += face.reliability
                t.reliabilities += 1

    def people(self) -> list[Person]:
        """Tracks seen in at least ``min_frames`` frames, by first appearance (a one-off false
        detection is nobody, as in scenes.count_people)."""
        out = []
        for track, t in sorted(self._tracks.items(), key=lambda kv: (kv[1].first, kv[0])):
            if t.frames < self.min_frames:
                continue
            shares = Shares(t.frames, (t.valence[0], t.valence[1], t.valence[2]), tuple(t.labels), 0)
            out.append(
                Person(
                    track=track,
                    first_frame=t.first,
                    last_frame=t.last,
                    start_s=t.start_s,
                    end_s=t.end_s,
                    min_face_px=t.min_h,
                    max_face_px=t.max_h,
                    shares=shares,
                    scenes=tuple(sorted(t.scenes)),
                    key_frame=t.key_frame,
                    key_box=t.key_box,
                    reliability=t.reliability_sum / t.reliabilities if t.reliabilities else None,
                )
            )
        return out


def people_of(frames: Iterable[FrameResult], scene_of: list[int]) -> list[Person]:
    """The people of a recording's frames (``scene_of[number - 1]``: each frame's scene)."""
    builder = PeopleBuilder()
    for f in frames:
        builder.add(f, scene_of[f.number - 1])
    return builder.people()
