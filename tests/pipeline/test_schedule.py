"""The scheduling policy (app/pipeline/schedule.py): when to detect, search for far faces, read."""

from __future__ import annotations

from hypothesis import example, given
from hypothesis import strategies as st

from app.pipeline import schedule
from app.pipeline.schedule import (
    BackPressure,
    FarPolicy,
    FarSearch,
    LiveAnswer,
    ReadPolicy,
    Stability,
    after_reading,
    far_regions,
    far_search,
    far_search_after,
    far_targets,
    frame_to_read,
    live_answer,
    read_due,
    suggested_fps,
)
from app.pipeline.types import FaceBox


def test_due_keeps_the_rate_on_frame_times() -> None:
    fps = 15.0
    times = [n / fps for n in range(60)]
    # 15 a second on 15 fps video: every frame, despite rounding of the frame times
    last = None
    done = []
    for t in times:
        if schedule.due(t, last, 15.0):
            done.append(t)
            last = t
    assert len(done) == 60
    # 7.5 a second: every other frame
    last, done = None, []
    for t in times:
        if schedule.due(t, last, 7.5):
            done.append(t)
            last = t
    assert len(done) == 30


def test_due_every_time_without_a_rate_or_after_the_clock_went_back() -> None:
    assert schedule.due(1.0, 0.99, 0.0)
    assert schedule.due(1.0, None, 5.0)
    assert schedule.due(1.0, 2.0, 5.0)  # a new stream started its clock again
    assert not schedule.due(1.1, 1.0, 5.0)


def test_detect_due_on_the_next_frame_after_a_miss() -> None:
    assert not schedule.detect_due(0.1, 0.0, 5.0, steady=True)
    assert schedule.detect_due(0.1, 0.0, 5.0, steady=False)


def test_a_stable_reliable_track_is_read_less_often() -> None:
    policy = ReadPolicy(per_s=15.0, stable_per_s=3.0, stable_after=3, stable_reliability=0.8)
    state = Stability()
    for _ in range(3):
        state = after_reading(state, 2, 0.9, policy)
    assert state.stable(policy)
    read = Stability(state.valence, state.run, 1.0)
    assert not read_due(1.0 + 1 / 15, read, policy)  # stable: read at most 3 times a second
    assert read_due(1.0 + 0.34, read, policy)
    # a reading of another valence, or an unreliable one, starts the run again: full rate
    for flip in (after_reading(state, 0, 0.9, policy), after_reading(state, 2, 0.5, policy)):
        assert not flip.stable(policy)
        assert read_due(1.0 + 1 / 15, Stability(flip.valence, flip.run, 1.0), policy)


def test_without_a_stable_rate_every_track_is_read_alike() -> None:
    policy = ReadPolicy(per_s=15.0, stable_per_s=0.0)
    state = Stability(1, 100, 1.0)
    assert read_due(1.0 + 1 / 15, state, policy)
    assert read_due(0.0, None, policy)  # a new face is always read


@given(st.lists(st.tuples(st.integers(0, 2), st.floats(0.0, 1.0)), max_size=30))
def test_stability_run_counts_reliable_readings_of_one_valence(readings: list[tuple[int, float]]) -> None:
    policy = ReadPolicy(stable_after=3, stable_reliability=0.8)
    state = Stability()
    for valence, reliability in readings:
        state = after_reading(state, valence, reliability, policy)
    run = 0
    for i in range(len(readings) - 1, -1, -1):
        valence, reliability = readings[i]
        if reliability < 0.8 or valence != readings[-1][0]:
            break
        run += 1
    assert state.run == run


def test_far_search_of_the_whole_frame_is_rate_limited_between_region_searches() -> None:
    policy = FarPolicy(below_px=40, frame_per_s=2.0)
    assert far_search(0.0, None, 25.0, policy) is FarSearch.FRAME
    assert far_search(0.1, 0.0, 25.0, policy) is FarSearch.REGIONS
    assert far_search(0.5, 0.0, 25.0, policy) is FarSearch.FRAME
    assert far_search(0.1, 0.0, 60.0, policy) is FarSearch.NONE  # every tracked face is near
    assert far_search(0.1, 0.0, None, policy) is FarSearch.NONE
    # without a rate: the whole frame each time, as before the schedule
    assert far_search(0.1, 0.0, 25.0, FarPolicy(frame_per_s=0.0)) is FarSearch.FRAME


def test_far_search_after_the_detector_only_when_nobody_is_near() -> None:
    policy = FarPolicy(below_px=40, frame_per_s=2.0)
    assert far_search_after(0.0, None, None, policy)
    assert far_search_after(0.0, None, 30.0, policy)
    assert not far_search_after(0.0, None, 80.0, policy)
    assert not far_search_after(0.2, 0.0, 30.0, policy)
    assert far_search_after(0.2, 0.0, 30.0, FarPolicy(frame_per_s=0.0))


def test_far_targets_keep_the_small_faces_a_whole_frame_search_found_for_a_moment() -> None:
    policy = FarPolicy(below_px=40.0, frame_per_s=7.5, found_keep_s=0.5)
    tracked = [FaceBox(100, 100, 24, 30, 0.9)]
    found = [
        FaceBox(101, 102, 24, 30, 0.9),  # the tracked face, found again: not twice
        FaceBox(400, 120, 22, 26, 0.45),  # weak: no track started, yet a far face
        FaceBox(300, 200, 80, 90, 0.9),  # near: the plain detector finds it
    ]
    targets = far_targets(tracked, found, now=1.2, found_at=1.0, policy=policy)
    assert targets == [tracked[0], found[1]]
    assert far_targets(tracked, found, now=1.6, found_at=1.0, policy=policy) == tracked  # too long ago
    assert far_targets(tracked, found, now=0.9, found_at=1.0, policy=policy) == tracked  # the clock went back
    assert far_targets([], found, now=1.0, found_at=None, policy=policy) == []


def test_far_regions_cover_each_small_face_and_merge_a_group() -> None:
    group = [FaceBox(100, 200, 20, 24, 0.9), FaceBox(140, 205, 20, 24, 0.9), FaceBox(180, 198, 22, 26, 0.9)]
    alone = FaceBox(500, 50, 20, 24, 0.9)
    near = FaceBox(300, 300, 80, 100, 0.9)
    regions = far_regions([*group, alone, near], 640, 480, 1.5, below_px=40)
    assert len(regions) == 2  # the group in one region, the lone face in another, the near face in none
    for face in [*group, alone]:
        cx, cy = face.centre
        assert any(r.x + face.h <= cx <= r.x + r.w - face.h and r.y <= cy <= r.y + r.h for r in regions)
    assert not any(r.x <= near.centre[0] <= r.x + r.w and r.y <= near.centre[1] <= r.y + r.h for r in regions)
    for r in regions:
        assert r.x >= 0 and r.y >= 0 and r.x + r.w <= 640 and r.y + r.h <= 480
        assert r.w % 32 == 0 and r.h % 32 == 0
    assert sum(r.area for r in regions) < 640 * 480 / 4


@given(
    st.lists(
        st.tuples(st.floats(-50, 700), st.floats(-50, 500), st.floats(8, 39)),
        max_size=12,
    )
)
@example([(700.0, -50.0, 39.0), (700.0, -50.0, 8.0)])  # beyond the frame's corner: they nested once clipped
def test_far_regions_stay_in_the_frame_and_never_overlap(faces: list[tuple[float, float, float]]) -> None:
    boxes = [FaceBox(x, y, h * 0.8, h, 0.9) for x, y, h in faces]
    regions = far_regions(boxes, 640, 480, 1.5, below_px=40)
    for r in regions:
        assert r.x >= 0 and r.y >= 0 and r.x + r.w <= 640 and r.y + r.h <= 480 and r.w > 0 and r.h > 0
    for i, a in enumerate(regions):
        for b in regions[i + 1 :]:  # rounded regions may touch, never overlap (nor nest)
            assert not (a.x < b.x + b.w and b.x < a.x + a.w and a.y < b.y + b.h and b.y < a.y + a.h)


def _answer(**kw: object) -> LiveAnswer | None:
    state = {"read": False, "reading": False, "superseded": False, "tracks": True, "waited_s": 0.0, "within_s": 0.05}
    return live_answer(**{**state, **kw})  # type: ignore[arg-type]


def test_a_live_frame_waits_for_its_reading_until_its_time_is_up() -> None:
    assert _answer(read=True) is LiveAnswer.READ
    assert _answer(read=True, waited_s=9.0) is LiveAnswer.READ  # done is done, however late
    assert _answer(reading=True, waited_s=0.01) is None  # being read, still in time: wait
    assert _answer(reading=True, waited_s=0.05) is LiveAnswer.TRACKS  # time is up: from the tracks
    assert _answer(waited_s=0.01) is None  # the engine may still take it
    assert _answer(reading=True, waited_s=9.0, within_s=0.0) is None  # no time limit: wait for it


def test_a_live_frame_that_will_not_be_read_is_answered_from_the_tracks_at_once() -> None:
    assert _answer(superseded=True) is LiveAnswer.TRACKS
    assert _answer(superseded=True, within_s=0.0) is LiveAnswer.TRACKS


def test_before_the_first_reading_there_is_nothing_to_answer_from() -> None:
    assert _answer(tracks=False, superseded=True, waited_s=9.0) is None
    assert _answer(tracks=False, read=True) is LiveAnswer.READ


def test_the_engine_reads_the_first_frame_then_always_the_newest() -> None:
    assert frame_to_read(1, 5, 0, any_read=False) == 1  # no frame answered from a later one's readings
    assert frame_to_read(3, 9, 1, any_read=True) == 9  # 3..8 are answered from the tracks 9 leaves
    assert frame_to_read(3, 9, 9, any_read=True) is None  # 9 taken already: wait for a newer one
    assert frame_to_read(None, None, 0, any_read=False) is None


def test_back_pressure_asks_for_the_read_rate_only_after_a_long_shortfall() -> None:
    policy = BackPressure(window=10, max_share=0.5, max_stale_s=0.5, factor=0.7, min_fps=2.0)
    fresh, old = 0.1, 0.9
    assert suggested_fps([old] * 9, 30.0, 5.0, policy) is None  # not long enough yet
    assert suggested_fps([fresh, old] * 5, 30.0, 15.0, policy) is None  # half fresh: answered well enough
    assert suggested_fps([fresh] * 10, 30.0, 8.0, policy) is None  # from the tracks, but fresh ones
    assert suggested_fps([fresh] + [old] * 9, 30.0, 8.0, policy) == 8.0  # the rate the engine reads at
    assert suggested_fps([fresh] + [old] * 9, 10.0, 9.0, policy) == 7.0  # at most 0.7 of what it sent
    assert suggested_fps([old] * 10, 3.0, 0.5, policy) == 2.0  # never under min_fps


def test_the_whole_frame_far_search_rate_follows_the_frame_rate_and_the_stricter_cap() -> None:
    from app.pipeline.config import PipelineConfig

    default = PipelineConfig()
    assert default.far_policy(15.0).frame_per_s == 7.5  # every other frame
    assert default.far_policy(30.0).frame_per_s == 15.0
    assert PipelineConfig(far_frame_per_s=3.0).far_policy(30.0).frame_per_s == 3.0  # the per-second cap is stricter
    assert PipelineConfig(far_frame_per_s=20.0).far_policy(30.0).frame_per_s == 15.0
    assert PipelineConfig(far_frame_every=1).far_policy(15.0).frame_per_s == 0.0  # every frame that calls for it
    fps = 15.0
    searched, last = [], None
    for n in range(30):  # a far group in sight throughout: the whole frame on every other frame
        now = n / fps
        if far_search(now, last, 24.0, default.far_policy(fps)) is FarSearch.FRAME:
            searched.append(n)
            last = now
    assert searched == list(range(0, 30, 2))
