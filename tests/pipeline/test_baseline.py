"""Each person's own baseline: a resting lean towards negative is corrected, real expressions are not."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from app.pipeline.baseline import Baseline, OnlineBaseline
from app.pipeline.smooth import ChangeModel, ForwardSmoother, two_sided
from app.pipeline.types import EMOTIONS, VALENCE_SUM

MODEL = Baseline()
NEG = [EMOTIONS.index(e) for e in ("angry", "disgust", "fear", "sad")]
NEUTRAL, HAPPY = EMOTIONS.index("neutral"), EMOTIONS.index("happy")


def reading(positive: float, neutral: float, negative: float, rng: np.random.Generator) -> np.ndarray:
    """A 7-vector with these valence masses, the negative mass spread over the four negatives."""
    p = np.zeros(len(EMOTIONS))
    p[HAPPY], p[NEUTRAL] = positive, neutral
    p[NEG] = negative * rng.dirichlet(np.ones(4))
    return p / p.sum()


def valences(p: np.ndarray) -> np.ndarray:
    return np.asarray((p[:, : len(EMOTIONS)] @ VALENCE_SUM).argmax(axis=1))


def track(kind: str, n: int, seed: int) -> np.ndarray:
    """n readings of one valence with no resting bias: clear smiles, clear neutral faces (negative
    at most a third of neutral), or clear negative faces held throughout (negative 20x neutral)."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        if kind == "positive":
            pos = rng.uniform(0.55, 1.0)
            rest = 1 - pos
            neu = rest * rng.uniform(0, 1)
            rows.append(reading(pos, neu, rest - neu + 1e-3, rng))
        elif kind == "neutral":
            neu = rng.uniform(0.5, 0.95)
            neg = neu * rng.uniform(0.0, np.exp(MODEL.target - 0.25))
            rows.append(reading(max(1 - neu - neg, 0.0) + 1e-3, neu, neg + 1e-3, rng))
        else:
            neg = rng.uniform(0.8, 0.97)
            neu = min(neg / np.exp(MODEL.cap + MODEL.max_shift + 0.3), 1 - neg)
            rows.append(reading(max(1 - neg - neu, 0.0) + 1e-4, neu, neg, rng))
    return np.array(rows)


@settings(max_examples=60, deadline=None)
@given(
    kind=st.sampled_from(["positive", "neutral", "negative"]),
    n=st.integers(1, 120),
    seed=st.integers(0, 10_000),
    weight=st.floats(0.05, 1.0),
)
def test_a_person_of_one_valence_with_no_resting_bias_is_left_as_they_are(
    kind: str, n: int, seed: int, weight: float
) -> None:
    readings = track(kind, n, seed)
    weights = np.full(n, weight)
    corrected, shift = MODEL.correct_track(readings, weights)
    assert shift == 0.0
    np.testing.assert_array_equal(corrected, readings)
    online = OnlineBaseline(MODEL)
    for i in range(n):
        np.testing.assert_array_equal(online.correct(1, readings[i], weight), readings[i])


def biased_then_changed(n_rest: int, n_change: int, lean: float, seed: int) -> np.ndarray:
    """A person whose resting face reads negative by ``lean`` log-odds (just past the boundary), who
    then shows a clear negative expression (negative at least 12x neutral)."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n_rest):
        neu = rng.uniform(0.3, 0.45)
        rows.append(reading(0.02, neu, neu * np.exp(lean + rng.normal(0, 0.2)), rng))
    for _ in range(n_change):
        neg = rng.uniform(0.85, 0.95)
        rows.append(reading(0.01, neg / rng.uniform(12, 40), neg, rng))
    return np.array(rows)


@settings(max_examples=60, deadline=None)
@given(
    n_rest=st.integers(20, 120),
    n_change=st.integers(5, 60),
    lean=st.floats(0.3, 1.5),
    seed=st.integers(0, 10_000),
)
def test_a_resting_lean_is_corrected_and_a_real_change_survives(
    n_rest: int, n_change: int, lean: float, seed: int
) -> None:
    # a resting expression is what a person shows most of the time: the model takes its level at the
    # 0.3 quantile, so a track whose change outlasts its rest has no resting level to find
    # (n_rest=20, n_change=47 found that: nothing shifts, rightly)
    assume(n_rest >= n_change)
    readings = biased_then_changed(n_rest, n_change, lean, seed)
    weights = np.ones(len(readings))
    corrected, shift = MODEL.correct_track(readings, weights)
    assert 0 < shift <= MODEL.max_shift
    before, after = valences(readings), valences(corrected)
    assert (after[n_rest:] == 2).all()  # the real negative expression is still negative
    assert (before[:n_rest] == 2).mean() > 0.5  # the resting face read negative before ...
    assert (after[:n_rest] == 2).mean() < (before[:n_rest] == 2).mean()  # ... and less often after
    # the same, read live (forward): the change survives there too
    online = OnlineBaseline(MODEL)
    live = np.array([online.correct(3, r, 1.0) for r in readings])
    assert (valences(live)[n_rest:] == 2).all()


def test_extra_columns_are_untouched_and_each_reading_stays_a_distribution() -> None:
    readings = biased_then_changed(40, 0, 1.0, 1)
    with_reliability = np.column_stack([readings, np.linspace(0.2, 0.9, 40)])
    corrected, shift = MODEL.correct_track(with_reliability, np.ones(40))
    assert shift > 0
    np.testing.assert_allclose(corrected[:, :7].sum(axis=1), 1.0)
    np.testing.assert_array_equal(corrected[:, 7], with_reliability[:, 7])
    assert (corrected[:, NEUTRAL] > readings[:, NEUTRAL]).all()


def test_a_short_track_moves_less_than_a_long_one() -> None:
    readings = biased_then_changed(100, 0, 1.0, 2)
    _, short = MODEL.correct_track(readings[:3], np.ones(3))
    _, long = MODEL.correct_track(readings, np.ones(100))
    assert 0 < short < long


def test_the_smoother_applies_it_both_ways_and_forward_only_when_configured() -> None:
    readings = biased_then_changed(60, 0, 0.8, 3)
    times, weights = np.arange(60) / 15.0, np.ones(60)
    plain, _ = two_sided(times, readings, weights, 2.0, ChangeModel(VALENCE_SUM, 8.0))
    corrected, _ = two_sided(times, readings, weights, 2.0, ChangeModel(VALENCE_SUM, 8.0), MODEL)
    assert (valences(plain) == 2).all() and (valences(corrected) == 1).mean() > 0.9
    live = ForwardSmoother(2.0, baseline=MODEL)
    out = np.array([live.update(5, float(t), r, 1.0) for t, r in zip(times, readings, strict=True)])
    assert (valences(out[30:]) == 1).all()  # once the track has shown its resting level
