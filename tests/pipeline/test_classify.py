from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from app.pipeline.classify import TorchEmotionClassifier, padded_batch
from app.pipeline.crops import crop_face, to_input
from app.pipeline.types import EMOTIONS, FaceBox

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
