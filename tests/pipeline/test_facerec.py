"""The emotion head on the face recognition network's early layers (app/pipeline/classify/facerec.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn
from torch.nn import functional as F

from app.pipeline.classify import make_classifier, save_model
from app.pipeline.classify.facerec import FaceRecEmotionNet
from app.pipeline.classify.runtime import PREPROCESS, TorchEmotionClassifier, _prepare
from app.pipeline.identity import load_quantised
from app.pipeline.models import ModelError
from app.pipeline.types import EMOTIONS


def _input(n: int = 2) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(0).uniform(-0.5, 0.5, (n, 3, 150, 150)).astype(np.float32))


def test_the_trunk_is_the_recognition_networks_first_blocks() -> None:
    recognition = load_quantised()
    net = FaceRecEmotionNet.from_recognition(recognition, nn.Linear(64 * 9, 7), depth=7, grid=3)
    x = _input()
    with torch.no_grad():
        y = F.max_pool2d(F.relu(recognition.stem(x)), 3, 2)
        for block in recognition.blocks[:7]:
            y = block(y)
        expected = F.adaptive_avg_pool2d(y, 3).flatten(1)
        got = net.features(x)
    assert got.shape == (2, 64 * 9)
    assert torch.allclose(got, expected, atol=1e-5)


@pytest.mark.parametrize("depth", [0, 15])
def test_a_depth_outside_the_network_is_refused(depth: int) -> None:
    with pytest.raises(ValueError, match="depth"):
        FaceRecEmotionNet(depth=depth)


def test_a_model_file_keeps_its_depth_and_grid(tmp_path: Path) -> None:
    recognition = load_quantised()
    head = nn.Linear(128 * 4, len(EMOTIONS))
    net = FaceRecEmotionNet.from_recognition(recognition, head, depth=10, grid=2)
    path = tmp_path / "fr.pt"
    save_model(path, net, arch="facerec", labels=EMOTIONS, name="fr", meta={}, arch_args={"depth": 10, "grid": 2})
    classifier = make_classifier(str(path))
    crops = [np.random.default_rng(1).integers(0, 255, (60, 48, 3), dtype=np.uint8) for _ in range(3)]
    probs = classifier.predict(crops)
    assert probs.shape == (3, len(EMOTIONS))
    assert np.allclose(probs.sum(1), 1.0, atol=1e-5)
    blob = torch.load(path, weights_only=True)
    blob["arch_args"] = {"depth": 99}
    torch.save(blob, path)
    with pytest.raises(ModelError, match="cannot be built"):
        make_classifier(str(path))


def test_a_model_file_saved_at_a_smaller_side_reads_crops_at_that_side(tmp_path: Path) -> None:
    recognition = load_quantised()
    net = FaceRecEmotionNet.from_recognition(recognition, nn.Linear(576, len(EMOTIONS)), depth=7, grid=3)
    crops = [np.random.default_rng(2).integers(0, 255, (70, 56, 3), dtype=np.uint8) for _ in range(2)]
    read = {}
    for side in (150, 112):
        path = tmp_path / f"fr{side}.pt"
        preprocess = {**PREPROCESS["facerec"], "size": side}
        save_model(path, net, arch="facerec", labels=EMOTIONS, name="fr", meta={}, preprocess=preprocess)
        classifier = make_classifier(str(path))
        assert isinstance(classifier, TorchEmotionClassifier) and classifier.preprocess["size"] == side
        read[side] = classifier.predict(crops)
        with torch.inference_mode():  # the same as the network on crops prepared at that side
            expected = torch.softmax(net(_prepare(crops, preprocess)), dim=1).numpy()
        assert np.allclose(read[side], expected, atol=1e-5)
    assert not np.allclose(read[150], read[112], atol=1e-4)
