from __future__ import annotations

from collections import Counter

from app.training.pick import FaceRow, pick


def probs(top: float, at: int = 6) -> tuple[float, ...]:
    rest = (1.0 - top) / 6
    return tuple(top if i == at else rest for i in range(7))


def track(
    recording: int, person: int, frames: range, *, fps: float = 10.0, height: int = 60, top: float = 0.5, scene: int = 0
) -> list[FaceRow]:
    return [
        FaceRow(recording, f, f / fps, (10 * person, 0, height + f % 3, height + f % 3), person, scene, probs(top))
        for f in frames
    ]


def test_one_crop_a_person_second_its_biggest_face() -> None:
    rows = track(1, 0, range(30))  # 3 seconds of one person at 10 fps
    out = pick(rows, limit=10, fps=10.0)
    assert len(out) == 3
    assert sorted({c.frame // 10 for c in out}) == [0, 1, 2]
    by_frame = {r.frame: r for r in rows}
    for c in out:
        second = [r for r in rows if r.frame // 10 == c.frame // 10]
        assert c.height == max(r.box[3] for r in second) == by_frame[c.frame].box[3]


def test_without_a_clock_fps_makes_the_seconds() -> None:
    rows = [FaceRow(1, f, None, (0, 0, 50, 50), 3, None, probs(0.5)) for f in range(50)]
    assert len(pick(rows, limit=100, fps=25.0)) == 2
    assert len(pick(rows, limit=100, fps=None)) == 50  # no clock at all: each frame its own second


def test_least_certain_first_within_one_person() -> None:
    rows = [FaceRow(1, s * 10, float(s), (0, 0, 50, 50), 0, 0, probs(top)) for s, top in enumerate((0.9, 0.3, 0.6))]
    out = pick(rows, limit=3, fps=10.0)
    assert [c.uncertainty for c in out] == sorted((c.uncertainty for c in out), reverse=True)
    assert out[0].frame == 10 and out[0].suggestion == "neutral"


def test_spread_over_people_before_a_second_face_of_anyone() -> None:
    rows = track(1, 0, range(100), top=0.2) + track(1, 1, range(100), top=0.9) + track(2, 0, range(100), top=0.5)
    out = pick(rows, limit=6, fps=10.0)
    people = [(c.recording_id, c.person) for c in out]
    assert set(people[:3]) == {(1, 0), (1, 1), (2, 0)}  # everyone once (recording 2's person 0 is someone else)
    assert people[0] == (1, 0)  # the least certain first
    assert Counter(people) == {(1, 0): 2, (1, 1): 2, (2, 0): 2}


def test_spread_over_scenes_and_face_sizes() -> None:
    rows = []
    for p in range(8):  # 8 people: 4 in scene 0 with small faces, 4 in scene 1 with big ones
        scene, height = (0, 30) if p < 4 else (1, 150)
        rows += track(1, p, range(10 * p, 10 * p + 10), height=height, scene=scene, top=0.2 if p < 4 else 0.8)
    out = pick(rows, limit=4, fps=10.0)
    assert Counter(c.scene for c in out) == {0: 2, 1: 2}  # not the 4 least certain, all of scene 0
    assert {c.height >= 140 for c in out} == {True, False}


def test_labelled_faces_are_skipped_and_labelled_people_come_last() -> None:
    rows = track(1, 0, range(30)) + track(1, 1, range(30))
    out = pick(rows, limit=10, fps=10.0, labelled=[(1, 5, 0), (1, 12, 0)])
    seconds = {(c.person, c.frame // 10) for c in out}
    assert (0, 0) not in seconds and (0, 1) not in seconds and (0, 2) in seconds
    assert len(out) == 4
    assert out[0].person == 1  # the unlabelled person first


def test_faces_without_a_person_are_each_their_own() -> None:
    rows = [FaceRow(1, f, f / 10, (0, 0, 40, 40), None, None, probs(0.5)) for f in range(5)]
    out = pick(rows, limit=10, fps=10.0, labelled=[(1, 2, None)])
    assert sorted(c.frame for c in out) == [0, 1, 3, 4]
    assert pick(rows, limit=0, fps=10.0) == []
