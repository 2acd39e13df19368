"""The reliability-weighted smoother: two-sided for recordings, its forward half for live streams."""

from __future__ import annotations

import numpy as np
import pytest

from app.pipeline.smooth import ChangeModel, ForwardSmoother, reading_weight, two_sided, viterbi

FPS = 15.0
HAPPY, SAD = np.array([1.0, 0.0]), np.array([0.0, 1.0])


def approach(n: int, far_reading: np.ndarray, close_reading: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A track whose first half is far (reliability 0.3, read wrong) and second half close (0.9)."""
    times = np.arange(n) / FPS
    readings = np.array([far_reading if i < n // 2 else close_reading for i in range(n)])
    reliability = np.array([0.3 if i < n // 2 else 0.9 for i in range(n)])
    return times, readings, reliability


def test_far_frames_borrow_the_close_up_reading() -> None:
    times, readings, reliability = approach(30, SAD, HAPPY)  # 1 s far, 1 s close
    smoothed, _ = two_sided(times, readings, reliability**4, tau_s=1.0)
    assert (smoothed[:, 0] > smoothed[:, 1]).all()  # every frame reads happy, even the far ones


def test_a_reliable_change_shows_within_the_time_constant() -> None:
    n, change = 90, 45  # 6 s, the expression changes at 3 s, every reading as reliable
    times = np.arange(n) / FPS
    readings = np.array([HAPPY if i < change else SAD for i in range(n)])
    tau = 0.5
    smoothed, _ = two_sided(times, readings, np.ones(n), tau_s=tau)
    shows = next(i for i in range(n) if smoothed[i, 1] > smoothed[i, 0])
    assert abs(shows - change) <= tau * FPS
    assert (smoothed[: change - int(tau * FPS), 0] > 0.5).all() and (smoothed[change + int(tau * FPS) :, 1] > 0.5).all()


def test_frames_without_a_reading_take_their_neighbours_and_none_is_none() -> None:
    times = np.arange(5) / FPS
    readings = np.array([HAPPY, HAPPY, np.zeros(2), SAD, SAD])
    weights = np.array([1.0, 1.0, 0.0, 1.0, 1.0])
    smoothed, mass = two_sided(times, readings, weights, tau_s=0.5)
    assert smoothed[2] == pytest.approx([0.5, 0.5])
    assert mass[2] > 0
    _, mass = two_sided(times, np.zeros((5, 2)), np.zeros(5), tau_s=0.5)
    assert (mass == 0).all()


def test_the_live_forward_half_is_a_causal_weighted_exponential_filter() -> None:
    rng = np.random.default_rng(0)
    n, tau = 40, 0.7
    times = np.cumsum(rng.uniform(0.03, 0.12, n))  # uneven frame times, as a live stream has
    readings = rng.dirichlet(np.ones(3), n)
    weights = rng.uniform(0.0, 1.0, n)
    live = ForwardSmoother(tau)
    for i in range(n):
        out = live.update(7, float(times[i]), readings[i], float(weights[i]))
        k = np.exp(-(times[i] - times[: i + 1]) / tau) * weights[: i + 1]
        expected = (k[:, None] * readings[: i + 1]).sum(0) / k.sum()
        np.testing.assert_allclose(out, expected, rtol=1e-9)
        # causal: the answer at frame i never changes with what comes after (a second filter fed
        # the same prefix gives the same value)
    again = ForwardSmoother(tau)
    for i in range(n // 2):
        prefix = again.update(7, float(times[i]), readings[i], float(weights[i]))
    replay = ForwardSmoother(tau)
    for i in range(n // 2):
        first = replay.update(7, float(times[i]), readings[i], float(weights[i]))
    np.testing.assert_allclose(prefix, first)


def test_forward_has_nothing_before_the_first_reading_and_keeps_tracks_apart() -> None:
    live = ForwardSmoother(1.0)
    assert live.update(1, 0.0, None, 0.0) is None
    np.testing.assert_allclose(live.update(1, 0.1, HAPPY, 1.0), HAPPY)
    np.testing.assert_allclose(live.update(2, 0.1, SAD, 1.0), SAD)
    np.testing.assert_allclose(live.update(1, 0.2, None, 0.0), HAPPY)  # an unread frame keeps the track's


@pytest.mark.parametrize(("reliability", "power", "weight"), [(0.5, 1.0, 0.5), (0.5, 2.0, 0.25), (0.0, 2.0, 0.0)])
def test_reading_weight(reliability: float, power: float, weight: float) -> None:
    assert reading_weight(reliability, power) == pytest.approx(weight)


# --- where a track's expression changes ------------------------------------------------------

TWO_STATES = ChangeModel(np.eye(2), penalty=6.0)


def change(n: int, at: int, weight: float = 0.9**4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A track that reads happy, then from frame ``at`` sad, every reading as sure (0.95)."""
    times = np.arange(n) / FPS
    readings = np.array([[0.95, 0.05] if i < at else [0.05, 0.95] for i in range(n)])
    return times, readings, np.full(n, weight)


def test_viterbi_pays_the_penalty_only_for_a_change_worth_it() -> None:
    evidence = np.log(np.array([[0.9, 0.1]] * 5 + [[0.1, 0.9]] * 5))
    np.testing.assert_array_equal(viterbi(evidence, penalty=1.0), [0] * 5 + [1] * 5)
    np.testing.assert_array_equal(viterbi(evidence, penalty=100.0), [0] * 10)  # not worth a switch
    blip = np.log(np.array([[0.9, 0.1]] * 4 + [[0.1, 0.9]] + [[0.9, 0.1]] * 4))
    np.testing.assert_array_equal(viterbi(blip, penalty=3.0), [0] * 9)  # one odd reading is not a change
    assert len(viterbi(np.zeros((0, 2)), 1.0)) == 0


def test_a_long_kernel_cut_at_the_change_keeps_both_sides_clean() -> None:
    n, at, tau = 90, 45, 3.0
    times, readings, weights = change(n, at)
    smeared, _ = two_sided(times, readings, weights, tau_s=tau)
    assert (smeared[at - 5 : at, 1] > 0.3).all()  # without the cut, sadness leaks seconds early
    cut, mass = two_sided(times, readings, weights, tau_s=tau, changes=TWO_STATES)
    assert (cut[:at, 0] > 0.9).all() and (cut[at:, 1] > 0.9).all()
    assert (mass > 0).all()


def test_far_flicker_is_no_change_and_still_borrows_the_close_up_reading() -> None:
    times, _, reliability = approach(60, SAD, HAPPY)
    rng = np.random.default_rng(1)
    far = np.where(rng.random(30)[:, None] < 0.5, [[0.3, 0.7]], [[0.6, 0.4]])  # unsure, flickering
    readings = np.vstack([far, np.tile([0.9, 0.1], (30, 1))])
    smoothed, _ = two_sided(times, readings, reliability**4, tau_s=3.0, changes=TWO_STATES)
    np.testing.assert_array_equal(TWO_STATES.cuts(readings, reliability**4), [])
    assert (smoothed[:, 0] > smoothed[:, 1]).all()


def test_live_smoother_restarts_at_a_change_and_not_at_a_blip() -> None:
    n, at, tau = 90, 45, 3.0
    times, readings, weights = change(n, at)
    plain, restarting = ForwardSmoother(tau), ForwardSmoother(tau, changes=TWO_STATES)
    out_plain = [plain.update(1, float(t), r, float(w)) for t, r, w in zip(times, readings, weights, strict=True)]
    out = [restarting.update(1, float(t), r, float(w)) for t, r, w in zip(times, readings, weights, strict=True)]
    shows = next(i for i in range(n) if out[i] is not None and out[i][1] > out[i][0])
    shows_plain = next(i for i in range(n) if out_plain[i] is not None and out_plain[i][1] > out_plain[i][0])
    assert at <= shows <= at + 5 < shows_plain  # within a third of a second, not seconds
    assert all(o is not None and o[1] > 0.9 for o in out[shows:])
    blip = ForwardSmoother(tau, changes=TWO_STATES)
    for i in range(30):
        last = blip.update(1, i / FPS, np.array([0.05, 0.95] if i == 20 else [0.95, 0.05]), weights[0])
    assert last is not None and last[0] > 0.9  # one odd reading did not restart the filter
