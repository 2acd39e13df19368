"""The site adapter on real readings: the mini-Xception's log-probabilities on faces-dev photos."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.pipeline.classify import make_classifier
from app.pipeline.classify.adapter import AdaptedClassifier, adapted_probs
from app.pipeline.model_store import register_adapter, site_model_name
from app.pipeline.models import DEFAULT_MODEL
from app.pipeline.types import EMOTIONS
from app.training.adapt import (
    AdaptConfig,
    AdaptError,
    AdaptResult,
    AdaptStopped,
    SiteFace,
    adapt,
    anchors_path,
    group_folds,
    group_keys,
    load_anchors,
)
from app.training.anchors import read_crops
from app.training.data import read_image
from benchmarks.synth import FACES_DEV_LABELS, identity

#: the paper's FER2013 network: it never saw faces-dev (the fine-tuned ones learnt these very photos)
PARENT = "minixception"
N_PHOTOS = 240


@pytest.fixture(scope="module")
def readings(shared: Path) -> tuple[list[str], list[str], np.ndarray]:
    """(identity, true label, the parent's log-probabilities) of a seeded sample of faces-dev photos,
    read whole (they are face crops already)."""
    folder = shared / "data" / "faces-dev"
    with (folder / "labels.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["emotion"].strip().lower() in FACES_DEV_LABELS]
    rows = [rows[i] for i in sorted(np.random.default_rng(0).permutation(len(rows))[:N_PHOTOS])]
    paths = [folder / "images" / r["image"] for r in rows]
    logp = read_crops(make_classifier(PARENT), lambda i: read_image(paths[i]), len(paths))
    keep = np.isfinite(logp).all(axis=1)
    people = [identity(r["image"]) for r, k in zip(rows, keep, strict=True) if k]
    labels = [FACES_DEV_LABELS[r["emotion"].strip().lower()] for r, k in zip(rows, keep, strict=True) if k]
    return people, labels, logp[keep]


def site(people: list[str], labels: list[str], logp: np.ndarray) -> list[SiteFace]:
    """Faces of 3 recordings: a person's faces all in one recording, each person one track."""
    ids = {p: i for i, p in enumerate(dict.fromkeys(people))}
    return [
        SiteFace(ids[p] % 3, ids[p], i, (0, 0, 64, 64), label, z)
        for i, (p, label, z) in enumerate(zip(people, labels, logp, strict=True))
    ]


def test_a_consistent_site_relabelling_wins_and_registers(
    readings: tuple[list[str], list[str], np.ndarray], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """This site's staff call sad what the parent reads as neutral: the adapter learns it, wins, and
    the registered model reads the faces the adapted way."""
    people, labels, logp = readings
    relabelled = [
        "sad" if EMOTIONS[int(z.argmax())] == "neutral" else label for label, z in zip(labels, logp, strict=True)
    ]
    assert 0.08 < np.mean([a != b for a, b in zip(labels, relabelled, strict=True)]) < 0.6
    result = adapt(site(people, relabelled, logp), None)
    assert result.won, result.reason
    assert result.gain > 0.05 and result.p_no_gain < 0.10
    assert result.adapted.balanced_valence > result.parent.balanced_valence
    assert (
        result.by_recording is not None
        and result.by_recording[1].balanced_valence > result.by_recording[0].balanced_valence
    )
    assert "reads this site better" in result.reason
    assert np.allclose(result.W, np.eye(7))  # under 500 labels only the bias is fitted (the default)
    # with W too, the fitted adapter turns the parent's neutral readings into sad ones
    full = adapt(site(people, relabelled, logp), None, AdaptConfig(bias_only_below=0))
    assert full.won, full.reason
    neutral = logp[:, EMOTIONS.index("neutral")] == logp.max(axis=1)
    read = adapted_probs(full.W, full.b, logp[neutral]).argmax(axis=1)
    assert np.mean(read == EMOTIONS.index("sad")) > 0.5

    monkeypatch.setenv("GROUPMOOD_MODELS_DIR", str(tmp_path))
    name = site_model_name("Science Museum")
    info = register_adapter(tmp_path, name, result, PARENT, "Science Museum", {"recordings": [0, 1, 2]})
    assert (info.kind, info.parent, info.site, info.score["won"]) == ("adapted", PARENT, "Science Museum", True)
    model = make_classifier(name)
    assert isinstance(model, AdaptedClassifier) and model.name == name
    crop = np.full((64, 64, 3), 128, np.uint8)
    parent_logp = np.log(np.maximum(make_classifier(PARENT).predict([crop]), 1e-6))
    np.testing.assert_allclose(model.predict([crop]), adapted_probs(result.W, result.b, parent_logp), atol=1e-5)


def test_shuffled_labels_do_not_win(readings: tuple[list[str], list[str], np.ndarray]) -> None:
    people, labels, logp = readings
    for seed in (1, 2):
        shuffled = [labels[i] for i in np.random.default_rng(seed).permutation(len(labels))]
        result = adapt(site(people, shuffled, logp), None, AdaptConfig(seed=seed))
        assert not result.won, result.reason
        assert "nothing was registered" in result.reason


def test_true_labels_are_scored_for_both_models_on_the_same_folds(
    readings: tuple[list[str], list[str], np.ndarray],
) -> None:
    people, labels, logp = readings
    result: AdaptResult = adapt(site(people, labels, logp), None, AdaptConfig(bootstrap=200))
    assert result.parent.n == result.adapted.n == len(labels) == result.n_labels
    assert result.parent.emotion is not None and 0.3 < result.parent.emotion < 0.95
    assert result.n_recordings == 3 and result.n_people == len(set(people))
    assert sum(result.counts.values()) == len(labels)
    assert result.W.shape == (7, 7) and result.b.shape == (7,)


def test_valence_labels_fit_through_the_summed_probability(readings: tuple[list[str], list[str], np.ndarray]) -> None:
    """Staff who only say positive or negative (and call this site's neutral faces negative): no
    7-class score, a valence score all the same."""
    people, labels, logp = readings
    valence = {"happy": "positive", "neutral": "negative", "sad": "negative", "angry": "negative", "fear": "negative"}
    kept = [i for i, label in enumerate(labels) if label in valence]
    people, logp = [people[i] for i in kept], logp[kept]
    valences = [valence[labels[i]] for i in kept]
    result = adapt(site(people, valences, logp), None, AdaptConfig(bootstrap=200))
    assert result.parent.emotion is None and result.adapted.emotion is None
    assert result.won, result.reason


def test_too_few_labels_say_how_many_more(readings: tuple[list[str], list[str], np.ndarray]) -> None:
    people, labels, logp = readings
    faces = site(people, labels, logp)
    with pytest.raises(AdaptError, match=r"at least 20 labelled faces and this site has 12: label 8 more"):
        adapt(faces[:12], None)
    happy = [f for f in faces if f.label == "happy"][:30]
    with pytest.raises(AdaptError, match=r"two valences .* label more faces that look neutral or negative"):
        adapt(happy, None)
    one_person = [SiteFace(0, 7, i, f.box, f.label, f.logp) for i, f in enumerate(faces[:40])]
    with pytest.raises(AdaptError, match=r"at least 5 different people .* show 1"):
        adapt(one_person, None)


def _faces(groups: list[tuple[int, int | None]]) -> list[SiteFace]:
    z = np.zeros(7, np.float32)
    return [SiteFace(r, p, i, (0, 0, 1, 1), "happy", z) for i, (r, p) in enumerate(groups)]


@settings(max_examples=60, deadline=None)
@given(
    groups=st.lists(st.tuples(st.integers(0, 3), st.one_of(st.none(), st.integers(0, 6))), min_size=1, max_size=60),
    k=st.integers(1, 8),
    seed=st.integers(0, 1000),
)
def test_group_folds_never_put_a_person_in_train_and_test(
    groups: list[tuple[int, int | None]], k: int, seed: int
) -> None:
    faces = _faces(groups)
    keys = group_keys(faces)
    folds = group_folds(faces, k, seed)
    assert 1 <= len(folds) <= k
    tested = np.concatenate([test for _, test in folds])
    assert sorted(tested.tolist()) == list(range(len(faces)))  # every face scored exactly once
    for train, test in folds:
        assert not {keys[i] for i in train} & {keys[i] for i in test}
        assert len(set(train.tolist()) | set(test.tolist())) == len(faces)


def test_the_default_model_ships_its_anchors() -> None:
    anchors = load_anchors(DEFAULT_MODEL)
    assert anchors is not None and anchors.parent == DEFAULT_MODEL
    assert anchors.logp.shape == (len(anchors), 7) and 1000 < len(anchors) < 10_000
    assert set(anchors.label.tolist()) == set(range(7))
    np.testing.assert_allclose(np.exp(anchors.logp.astype(np.float64)).sum(axis=1), 1.0, atol=0.02)  # float16
    path = anchors_path(DEFAULT_MODEL)
    assert path.stat().st_size < 2_000_000 and path.with_name(f"LICENSE.{path.stem}").is_file()
    assert load_anchors("minixception") is None  # a parent without anchors adapts on the site's faces alone


def test_progress_rises_to_one_and_stop_interrupts(readings: tuple[list[str], list[str], np.ndarray]) -> None:
    people, labels, logp = readings
    faces = site(people, labels, logp)
    seen: list[tuple[float, str]] = []
    adapt(faces, None, AdaptConfig(bootstrap=100), progress=lambda f, m: seen.append((f, m)))
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and fractions[-1] == 1.0
    assert "people" in seen[0][1] and all(m for _, m in seen)
    calls = iter(range(100))
    with pytest.raises(AdaptStopped):
        adapt(faces, None, stop=lambda: next(calls) >= 2)  # stops after two steps
