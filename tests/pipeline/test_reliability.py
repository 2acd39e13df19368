"""Reliability of a reading: bounded, never lower for a bigger face, loaded per model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.pipeline.reliability import (
    FEATURES,
    ReliabilityModel,
    fit_logistic,
    load_reliability,
    reading_features,
    reliability_path,
)
from app.pipeline.types import EMOTIONS
from tests.fakes import one_hot


def features_for(heights: list[float], confidence: float = 0.6) -> np.ndarray:
    n = len(heights)
    probs = np.asarray([one_hot("happy", confidence)] * n)
    return reading_features(np.asarray(heights), np.full(n, 80.0), np.full(n, 0.85), probs)


def test_the_shipped_fits_are_bounded_and_monotone_in_face_size() -> None:
    heights = [12.0, 20.0, 30.0, 45.0, 70.0, 100.0, 140.0, 300.0]
    for name in ("default", "minixception-ft", "faceapi-ft+minixception-ft"):
        model = load_reliability(name)
        r = model.predict(features_for(heights))
        assert ((r > 0) & (r < 1)).all()
        assert (np.diff(r) >= 0).all(), f"{name}: reliability falls as faces grow: {r}"


def test_a_model_without_its_own_fit_uses_the_default() -> None:
    assert not reliability_path("no-such-model").exists()
    assert load_reliability("no-such-model") == load_reliability("default")


def test_features_read_the_classifier_confidence() -> None:
    sure, unsure = features_for([60.0], 0.95)[0], features_for([60.0], 0.3)[0]
    i = FEATURES.index
    assert sure[i("p_max")] > unsure[i("p_max")] and sure[i("margin")] > unsure[i("margin")]
    assert sure[i("entropy")] < unsure[i("entropy")] <= 1.0
    assert features_for([64.0])[0][i("log2_height")] == 6.0
    assert len(EMOTIONS) == 7


def test_the_fit_learns_what_predicts_error_and_keeps_size_nonnegative() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(4000, 3))
    right = rng.random(4000) < 1 / (1 + np.exp(-(2.0 * x[:, 1] - 0.5 * x[:, 0])))
    _, _, coef, _ = fit_logistic(x, right)
    assert coef[1] > 1.5 and coef[0] < 0
    _, _, coef, _ = fit_logistic(x, right, nonnegative=[0])
    assert coef[0] == 0 and coef[1] > 1.5


def test_the_default_model_ships_its_own_fit() -> None:
    from app.pipeline.config import PipelineConfig

    model = PipelineConfig().model
    assert reliability_path(model).is_file(), f"{model} has no reliability fit of its own"
    assert load_reliability(model).model == model


def test_a_registered_model_s_own_fit_beside_it_comes_first(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GROUPMOOD_MODELS_DIR", str(tmp_path))
    shipped = load_reliability("minixception-ft")
    assert load_reliability("mine") == load_reliability("default")  # no fit of its own yet
    own = ReliabilityModel("mine", shipped.mean, shipped.scale, tuple(-c for c in shipped.coef), shipped.intercept)
    (tmp_path / "reliability-mine.json").write_text(own.to_json())
    assert load_reliability("mine") == own
    assert load_reliability("minixception-ft") == shipped  # a shipped model without one there keeps its own
