from __future__ import annotations

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from app.pipeline.scenes import OnlineSegmenter, SceneSpan, biggest_face_per_block, segment_scenes


def online(areas: list[float], beta: int, min_drop: float = 0.0, stat: str = "max") -> list[SceneSpan]:
    seg = OnlineSegmenter(beta, min_drop, stat)
    spans = [s for a in areas for s in seg.push(a)]
    return spans + seg.finish()


def figure2_areas() -> list[float]:
    """The paper's Figure 2: faces grow through BOF 1-4 (peak at frame 32), then a new far group."""
    areas = [float(100 + 10 * i) for i in range(1, 33)]  # frames 1..32 grow
    areas += [float(50 + i) for i in range(1, 29)]  # frames 33..60: the next group, small and growing
    return areas


def test_figure2_first_scene_ends_at_frame_32() -> None:
    blocks = biggest_face_per_block(figure2_areas(), 10)
    assert [b.biggest_frame for b in blocks] == [10, 20, 30, 32, 50, 60]
    assert segment_scenes(figure2_areas(), 10) == [SceneSpan(1, 1, 32), SceneSpan(2, 33, 60)]


@pytest.mark.parametrize(
    ("areas", "beta", "expected"),
    [
        ([], 10, []),
        ([0.0] * 25, 10, [(1, 25)]),  # no face at all: one scene
        ([5.0] * 7, 10, [(1, 7)]),  # shorter than one block
        ([1, 2, 3, 9, 8, 7, 1, 2, 3], 3, [(1, 4), (5, 9)]),  # block 2 (9) > block 3 (3): cut at frame 4
        ([1, 2, 3, 3, 2, 1], 3, [(1, 6)]),  # tie between blocks: strict comparison, no cut
        ([4, 4, 1, 1, 1, 1], 3, [(1, 1), (2, 6)]),  # tie inside a block: earliest frame holds the max
        ([9, 0, 0, 0, 0, 0, 5, 0, 0], 3, [(1, 1), (2, 9)]),  # face-less blocks are skipped in the comparison
        ([1, 2, 3, 0, 0, 0, 4, 5, 6], 3, [(1, 9)]),  # a detector gap inside an approach does not cut
        ([9, 9, 9, 5, 5, 5, 1], 3, [(1, 1), (2, 4), (5, 7)]),  # the last partial block is a block
    ],
)
def test_algorithm1_table(areas: list[float], beta: int, expected: list[tuple[int, int]]) -> None:
    spans = segment_scenes([float(a) for a in areas], beta)
    assert [(s.start_frame, s.end_frame) for s in spans] == expected
    assert [s.number for s in spans] == list(range(1, len(expected) + 1))


def test_min_drop_ignores_small_shrinks_but_keeps_big_ones() -> None:
    areas = [100.0, 100, 100, 95, 95, 95, 40, 40, 40]
    assert [(s.start_frame, s.end_frame) for s in segment_scenes(areas, 3)] == [(1, 1), (2, 4), (5, 9)]
    assert [(s.start_frame, s.end_frame) for s in segment_scenes(areas, 3, 0.25)] == [(1, 4), (5, 9)]


def test_online_reports_a_scene_once_the_next_block_is_complete() -> None:
    seg = OnlineSegmenter(10)
    closed_at = {}
    for number, area in enumerate(figure2_areas(), start=1):
        for span in seg.push(area):
            closed_at[span.number] = number
    assert closed_at == {1: 50}  # the drop is known when block 5 (frames 41-50) is complete
    assert seg.finish() == [SceneSpan(2, 33, 60)]


@settings(max_examples=300, deadline=None)
@given(
    areas=st.lists(st.one_of(st.just(0.0), st.floats(1, 1e5)), max_size=120),
    beta=st.integers(1, 15),
    min_drop=st.sampled_from([0.0, 0.25]),
    stat=st.sampled_from(["max", "median"]),
)
# the median's cut on the last frame once gave offline an empty last scene (frames 5-4)
@example(areas=[0.0, 4.0, 1.0, 5.0], beta=2, min_drop=0.0, stat="median")
def test_online_equals_offline(areas: list[float], beta: int, min_drop: float, stat: str) -> None:
    offline = segment_scenes(areas, beta, min_drop, stat)
    assert online(areas, beta, min_drop, stat) == offline
    if areas:  # contiguous, non-overlapping, covering 1..n
        assert offline[0].start_frame == 1 and offline[-1].end_frame == len(areas)
        assert all(a.end_frame + 1 == b.start_frame for a, b in zip(offline, offline[1:], strict=False))
        assert all(s.start_frame <= s.end_frame for s in offline)


def test_blocks_compared_by_their_median_ignore_one_frames_spike_and_still_cut_at_the_biggest_face() -> None:
    areas = figure2_areas()
    areas[14] = 5000.0  # frame 15: a box that jumps for one frame (or a false face in the background)
    assert [(s.start_frame, s.end_frame) for s in segment_scenes(areas, 10, 0.25, "max")] == [
        (1, 15),
        (16, 32),
        (33, 60),
    ]
    median = segment_scenes(areas, 10, 0.25, "median")
    assert [(s.start_frame, s.end_frame) for s in median] == [(1, 32), (33, 60)]  # the true groups
    assert online(areas, 10, 0.25, "median") == median
    blocks = biggest_face_per_block(areas, 10, "median")
    assert (
        blocks[1].biggest_frame == 15 and blocks[1].biggest_area == 265.0 and blocks[1].peak_area == 5000.0
    )  # 250 is the spike
    with pytest.raises(ValueError, match="block statistic"):
        segment_scenes(areas, 10, 0.25, "mean")


def test_two_drops_in_a_row_under_the_median_cut_once_where_they_meet() -> None:
    areas = [100.0, 100.0, 100.0, 10.0, 10.0, 500.0, 1.0, 1.0, 1.0]  # block 2 peaks, then falls again
    spans = segment_scenes(areas, 3, 0.25, "median")
    assert [(s.start_frame, s.end_frame) for s in spans] == [(1, 6), (7, 9)]
    assert online(areas, 3, 0.25, "median") == spans
