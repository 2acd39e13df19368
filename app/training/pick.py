"""Which faces to ask staff to label first: the ones that teach an adapter most.

One crop a person-second (that second's biggest face: 30 near-copies of one face teach no more
than one), the parent's least certain readings first, dealt round-robin over people, scenes and
face sizes so that a few labels already cover the site's variety. Faces already labelled are
skipped and people already labelled come after the others.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable
from dataclasses import dataclass

import numpy as np

from app.pipeline.types import EMOTIONS

#: face heights (px) that split candidates into size bins: far, middle, near, close
SIZE_BINS: tuple[int, ...] = (40, 80, 140)


@dataclass(frozen=True)
class FaceRow:
    """One stored face of an analysed frame."""

    recording_id: int
    frame: int
    time_s: float | None
    box: tuple[int, int, int, int]  # x, y, w, h
    person: int | None
    scene: int | None
    probs: tuple[float, ...]  # the parent's reading, EMOTIONS order


@dataclass(frozen=True)
class Candidate:
    """A face to show for labelling."""

    recording_id: int
    frame: int
    box: tuple[int, int, int, int]
    person: int | None
    scene: int | None
    height: int
    uncertainty: float  # 1 - the parent's top probability
    suggestion: str  # the parent's reading (its top emotion)


def _second(row: FaceRow, fps: float | None) -> float:
    if row.time_s is not None:
        return float(np.floor(row.time_s))
    if fps:
        return float(np.floor(row.frame / fps))
    return float(row.frame)  # no clock: every frame is its own "second"


def _candidate(row: FaceRow) -> Candidate:
    probs = np.asarray(row.probs, dtype=np.float64)
    return Candidate(
        row.recording_id,
        row.frame,
        row.box,
        row.person,
        row.scene,
        int(row.box[3]),
        round(float(1.0 - probs.max()), 4),
        EMOTIONS[int(probs.argmax())],
    )


def pick(
    rows: Iterable[FaceRow],
    *,
    limit: int,
    labelled: Collection[tuple[int, int, int | None]] = (),
    fps: float | None,
    size_bins: tuple[int, ...] = SIZE_BINS,
) -> list[Candidate]:
    """Up to ``limit`` faces to label, best first. ``labelled`` holds (recording, frame, person) of
    the faces labelled already: their person-second is skipped, their person comes after unlabelled ones."""
    rows = list(rows)
    labelled_people = {(r, p) for r, _, p in labelled if p is not None}
    labelled_frames = {(r, f) for r, f, _ in labelled}
    time_of = {(row.recording_id, row.frame): row.time_s for row in rows}
    labelled_seconds = set()
    for r, f, p in labelled:
        if p is not None:
            probe = FaceRow(r, f, time_of.get((r, f)), (0, 0, 0, 0), p, None, ())
            labelled_seconds.add((r, p, _second(probe, fps)))

    best: dict[tuple[object, ...], FaceRow] = {}
    for i, row in enumerate(rows):
        if row.person is None:
            if (row.recording_id, row.frame) in labelled_frames:
                continue
            key: tuple[object, ...] = ("face", i)
        else:
            second = _second(row, fps)
            if (row.recording_id, row.person, second) in labelled_seconds:
                continue
            key = (row.recording_id, row.person, second)
        if key not in best or row.box[3] > best[key].box[3]:
            best[key] = row
    found = [_candidate(row) for row in best.values()]
    if not found or limit <= 0:
        return []
    return _spread(found, limit, labelled_people, size_bins)


def _spread(
    found: list[Candidate], limit: int, labelled_people: set[tuple[int, int]], size_bins: tuple[int, ...]
) -> list[Candidate]:
    """Greedy round-robin: each next pick is the least certain face among those whose person, then
    scene, then size bin has been picked least so far."""

    def index(keys: list[object]) -> np.ndarray:
        ids = {k: i for i, k in enumerate(dict.fromkeys(keys))}
        return np.asarray([ids[k] for k in keys], dtype=np.int64)

    person = index([(c.recording_id, c.person) if c.person is not None else ("face", i) for i, c in enumerate(found)])
    scene = index([(c.recording_id, c.scene) for c in found])
    size = np.searchsorted(np.asarray(size_bins), np.asarray([c.height for c in found]), side="right")
    uncertainty = np.asarray([c.uncertainty for c in found])
    person_n = np.zeros(person.max() + 1)
    for i, c in enumerate(found):
        if c.person is not None and (c.recording_id, c.person) in labelled_people:
            person_n[person[i]] = 1.0  # a labelled person counts as picked once already
    scene_n = np.zeros(scene.max() + 1)
    size_n = np.zeros(len(size_bins) + 1)
    free = np.ones(len(found), dtype=bool)
    out: list[Candidate] = []
    while len(out) < limit and free.any():
        order = np.lexsort((-uncertainty, size_n[size], scene_n[scene], person_n[person], ~free))
        i = int(order[0])
        free[i] = False
        person_n[person[i]] += 1
        scene_n[scene[i]] += 1
        size_n[size[i]] += 1
        out.append(found[i])
    return out
