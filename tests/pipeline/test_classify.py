from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from app.pipeline.classify import (
    FACEAPI_LABELS,
    PREPROCESS,
    FaceApiExpressionNet,
    TorchEmotionClassifier,
    make_classifier,
    padded_batch,
)
from app.pipeline.classify.faceapi import faceapi_input, pad_to_square, resize_bilinear_tf
from app.pipeline.crops import crop_face, to_input
from app.pipeline.types import EMOTIONS, FaceBox
from app.training.data import canonical_label

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "keras_reference.npz"


@pytest.fixture(scope="module")
def classifier() -> TorchEmotionClassifier:
    return TorchEmotionClassifier.minixception()


def test_torch_port_matches_the_original_keras_model(classifier: TorchEmotionClassifier) -> None:
    """Outputs recorded once from the Keras model (scripts/record_keras_reference.py)."""
    ref = np.load(FIXTURE)
    probs = classifier.predict(list(ref["inputs"]))  # 64x64 already: resizing is the identity
    assert probs.shape == (len(ref["inputs"]), len(EMOTIONS))
    np.testing.assert_allclose(probs, ref["probs"], atol=1e-4)
    assert len(set(ref["probs"].argmax(1))) >= 4  # the fixture exercises several classes


def test_batched_equals_one_by_one(classifier: TorchEmotionClassifier) -> None:
    ref = np.load(FIXTURE)
    crops = list(ref["inputs"])
    batched = classifier.predict(crops)
    single = np.concatenate([classifier.predict([c]) for c in crops])
    np.testing.assert_allclose(batched, single, atol=1e-5)


def test_odd_batches_are_padded_without_changing_the_answers(classifier: TorchEmotionClassifier) -> None:
    crops = list(np.load(FIXTURE)["inputs"])
    single = np.concatenate([classifier.predict([c]) for c in crops])
    for n in (3, 5, 6):
        np.testing.assert_allclose(classifier.predict(crops[:n]), single[:n], atol=1e-5)


def test_batches_run_in_a_few_fixed_shapes() -> None:
    assert [padded_batch(n) for n in range(1, 10)] == [1, 2, 4, 4, 8, 8, 8, 8, 16]
    assert padded_batch(32) == 32 and padded_batch(33) == 64


def test_empty_batch(classifier: TorchEmotionClassifier) -> None:
    assert classifier.predict([]).shape == (0, len(EMOTIONS))


def test_preprocessing_scales_to_minus_one_one() -> None:
    crops = [np.zeros((30, 20), np.uint8), np.full((100, 100), 255, np.uint8)]
    x = to_input(crops)
    assert x.shape == (2, 1, 64, 64)
    assert x[0].min() == -1.0 and x[1].max() == 1.0
    assert torch.from_numpy(x).dtype == torch.float32


def test_crop_face_adds_margin_and_clips() -> None:
    gray = np.arange(100 * 100, dtype=np.uint32).reshape(100, 100).astype(np.uint8)
    crop = crop_face(gray, FaceBox(10, 20, 40, 50, 1.0), margin=0.1)
    assert crop.shape == (60, 48)  # 50 + 2*5 rows, 40 + 2*4 cols
    edge = crop_face(gray, FaceBox(90, 90, 20, 20, 1.0), margin=0.5)
    assert edge.shape == (20, 20)  # clipped to the image


# ---- the face-api.js expression network --------------------------------------------------------

FACEAPI_FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "faceapi_reference.npz"
SHARED_FACES = Path(os.environ.get("GROUPMOOD_SHARED", Path(__file__).resolve().parents[3] / "shared")) / (
    "data/faces-dev"
)


@pytest.fixture(scope="module")
def faceapi() -> TorchEmotionClassifier:
    return TorchEmotionClassifier.faceapi()


def _bgr(rgb: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(rgb[..., ::-1])


def _in_faceapi_order(probs: np.ndarray) -> np.ndarray:
    return probs[:, [EMOTIONS.index(label) for label in FACEAPI_LABELS]]


def test_faceapi_port_matches_the_original_tfjs_model(faceapi: TorchEmotionClassifier) -> None:
    """Outputs recorded once from face-api.js in node (scripts/record_faceapi_reference.py):
    112x112 inputs, which face-api feeds its network unchanged (largest difference seen: 8e-7)."""
    ref = np.load(FACEAPI_FIXTURE)
    probs = faceapi.predict([_bgr(s) for s in ref["squares"]])
    np.testing.assert_allclose(_in_faceapi_order(probs), ref["square_probs"], atol=1e-4)
    assert len(set(ref["square_probs"].argmax(1))) >= 3  # the fixture exercises several classes


def test_faceapi_preprocessing_matches_face_apis_own(faceapi: TorchEmotionClassifier) -> None:
    """Non-square crops: padded to a centred square and resized as face-api does it, then classified."""
    ref = np.load(FACEAPI_FIXTURE)
    for i, expected in enumerate(ref["crop_probs"]):
        crop = ref[f"crop{i}"]
        assert crop.shape[0] != crop.shape[1]
        np.testing.assert_allclose(faceapi_input(crop).reshape(-1)[ref["pre_index"]], ref[f"crop{i}_pre"], atol=1e-3)
        np.testing.assert_allclose(_in_faceapi_order(faceapi.predict([_bgr(crop)]))[0], expected, atol=1e-4)


def test_faceapi_pads_to_a_centred_square_and_resizes_like_tensorflow() -> None:
    tall = np.ones((5, 2, 3), np.float32)
    padded = pad_to_square(tall)
    assert padded.shape == (5, 5, 3)
    assert padded[:, :1].sum() == 0 and padded[:, 3:].sum() == 0  # 1 before, 2 after (JS rounds .5 up)
    assert padded[:, 1:3].min() == 1
    wide = pad_to_square(np.ones((2, 6, 3), np.float32))
    assert wide.shape == (6, 6, 3) and wide[:2].sum() == 0 and wide[4:].sum() == 0
    ramp = np.arange(4, dtype=np.float32)[None, :, None].repeat(4, 0).repeat(3, 2)
    up = resize_bilinear_tf(ramp, 8)  # no half-pixel centres: source x = out x * 4/8, clamped
    np.testing.assert_allclose(up[0, :, 0], [0, 0.5, 1, 1.5, 2, 2.5, 3, 3])


def test_faceapi_labels_land_in_the_engines_order() -> None:
    assert [canonical_label(n) for n in ("neutral", "happy", "sad", "angry", "fearful", "disgusted", "surprised")] == [
        *FACEAPI_LABELS
    ]
    for k, label in enumerate(FACEAPI_LABELS):
        net = FaceApiExpressionNet()
        with torch.no_grad():
            net.head.weight.zero_()
            net.head.bias.zero_()
            net.head.bias[k] = 20.0
        clf = TorchEmotionClassifier(net, name="t", model_labels=FACEAPI_LABELS, preprocess=PREPROCESS["faceapi"])
        probs = clf.predict([np.zeros((30, 24, 3), np.uint8)])
        assert EMOTIONS[int(probs.argmax())] == label and probs[0].max() > 0.99


def test_faceapi_batches_padding_and_flip(faceapi: TorchEmotionClassifier) -> None:
    ref = np.load(FACEAPI_FIXTURE)
    crops = [_bgr(s) for s in ref["squares"]] + [_bgr(ref["crop0"])]
    single = np.concatenate([faceapi.predict([c]) for c in crops])
    np.testing.assert_allclose(faceapi.predict(crops), single, atol=1e-5)
    np.testing.assert_allclose(faceapi.predict(crops[:3]), single[:3], atol=1e-5)
    flipped = TorchEmotionClassifier.faceapi()
    flipped.flip = True  # mirrors the network input: for 112x112 crops, the crop itself
    squares = crops[:-1]
    mirrored = np.concatenate([faceapi.predict([np.ascontiguousarray(c[:, ::-1])]) for c in squares])
    np.testing.assert_allclose(flipped.predict(squares), (single[:-1] + mirrored) / 2, atol=1e-5)


def test_make_classifier_faceapi_reads_real_faces() -> None:
    if not SHARED_FACES.is_dir():
        pytest.skip(f"needs the shared face photos in {SHARED_FACES}")
    from app.training.faces import FaceCropper

    clf = make_classifier("faceapi")
    assert clf.name == "faceapi" and clf.labels == EMOTIONS
    photos = {"Gray_Davis_0003.jpg": "happy", "Jayamadhuri_54.jpg": "happy", "Colin_Powell_0178.jpg": "neutral"}
    crops, unreadable = FaceCropper().crops([SHARED_FACES / "images" / name for name in photos])
    assert not unreadable
    probs = clf.predict(crops)
    assert [EMOTIONS[i] for i in probs.argmax(1)] == list(photos.values())
    np.testing.assert_allclose(probs.sum(1), 1, atol=1e-5)


def test_an_ensemble_reads_the_normalised_geometric_mean_of_its_members() -> None:
    from app.pipeline.classify.ensemble import EnsembleClassifier
    from app.pipeline.models import ModelError

    rng = np.random.default_rng(3)
    crops = [rng.integers(0, 255, (40 + 3 * i, 36, 3), dtype=np.uint8) for i in range(5)]
    ensemble = make_classifier("minixception+faceapi")
    assert isinstance(ensemble, EnsembleClassifier) and ensemble.labels == EMOTIONS
    assert ensemble.name == "minixception+faceapi"
    assert ensemble.batch_size == min(m.batch_size for m in ensemble.members)
    a, b = (m.predict(crops).astype(np.float64) for m in ensemble.members)
    expected = np.sqrt(np.maximum(a, 1e-6) * np.maximum(b, 1e-6))  # each floored at 1e-6
    expected /= expected.sum(axis=1, keepdims=True)
    got = ensemble.predict(crops)
    np.testing.assert_allclose(got, expected, atol=1e-5)
    assert got.shape == (5, 7) and ensemble.predict([]).shape == (0, 7)
    with pytest.raises(ModelError, match="unknown emotion model 'nosuch'"):
        make_classifier("minixception+nosuch")


def test_ensemble_members_with_one_input_prepare_it_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """face-api and facerec-ft both take 112 px padded RGB: the ensemble prepares it once, and
    reads what each member reads alone."""
    from app.pipeline.classify import runtime

    rng = np.random.default_rng(5)
    crops = [rng.integers(0, 255, (30 + 7 * i, 28 + 5 * i, 3), dtype=np.uint8) for i in range(3)]
    ensemble = make_classifier("faceapi-ft+minixception-ft+facerec-ft")
    members = [m.predict(crops).astype(np.float64) for m in ensemble.members]
    keys = [m.input_key for m in ensemble.members]
    assert keys[0] == keys[2] != keys[1]
    calls: list[int] = []
    real = runtime._prepare
    monkeypatch.setattr(runtime, "_prepare", lambda c, pre: calls.append(pre["size"]) or real(c, pre))
    got = ensemble.predict(crops)
    assert sorted(calls) == [64, 112]  # two preparations for three networks
    expected = np.exp(np.mean([np.log(np.maximum(p, 1e-6)) for p in members], axis=0))
    np.testing.assert_allclose(got, expected / expected.sum(axis=1, keepdims=True), atol=1e-5)
