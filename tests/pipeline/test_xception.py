"""The larger Xception's port from a tfjs graph (app/pipeline/classify/xception.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from app.pipeline.classify import make_classifier, save_model
from app.pipeline.classify.xception import _TFJS_ORDER, BigXception, load_tfjs
from app.pipeline.types import EMOTIONS

PREFIX = "StatefulPartitionedCall/model_1/"


def _fake_graph(folder: Path) -> tuple[Path, dict[str, np.ndarray]]:
    """A manifest + binary shaped as Human's emotion.json, random values, names in a shuffled order."""
    rng = np.random.default_rng(0)
    torch_shapes = {k: tuple(v.shape) for k, v in BigXception().state_dict().items()}
    tensors = {}
    for key, ending in _TFJS_ORDER.items():
        shape = torch_shapes[key]
        if len(shape) == 4:  # OIHW -> HWIO; depthwise (C, 1, 3, 3) -> (3, 3, C, 1)
            o, i, h, w = shape
            shape = (h, w, o, i) if "depthwise" in key else (h, w, i, o)
        tensors[PREFIX + ending] = rng.standard_normal(shape).astype(np.float32)
    names = list(tensors)
    rng.shuffle(names)
    weights = [{"name": n, "shape": list(tensors[n].shape), "dtype": "float32"} for n in names]
    (folder / "emotion.bin").write_bytes(b"".join(tensors[n].tobytes() for n in names))
    manifest = folder / "emotion.json"
    manifest.write_text(json.dumps({"weightsManifest": [{"paths": ["emotion.bin"], "weights": weights}]}))
    return manifest, tensors


def test_each_tfjs_tensor_lands_in_its_torch_parameter(tmp_path: Path) -> None:
    manifest, tensors = _fake_graph(tmp_path)
    net = load_tfjs(manifest)
    conv1 = tensors[PREFIX + _TFJS_ORDER["conv1.weight"]]  # HWIO
    assert torch.equal(net.conv1.weight[5, 0, 1, 2], torch.tensor(conv1[1, 2, 0, 5]))
    depthwise = tensors[PREFIX + _TFJS_ORDER["block2.sep1.depthwise.weight"]]  # H W C 1
    assert torch.equal(net.block2.sep1.depthwise.weight[17, 0, 2, 0], torch.tensor(depthwise[2, 0, 17, 0]))
    head = tensors[PREFIX + _TFJS_ORDER["head.conv.weight"]]
    assert torch.equal(net.head.conv.weight[3, 200, 0, 1], torch.tensor(head[0, 1, 200, 3]))


def test_the_forward_pass_is_the_graph_of_the_published_network(tmp_path: Path) -> None:
    """Against the graph written out by hand: valid stride-2 and valid convolutions, then two
    blocks whose shortcut reads the block's input before its ReLU, a head averaged over the map."""
    manifest, _ = _fake_graph(tmp_path)
    net = load_tfjs(manifest)
    x = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (2, 1, 64, 64)).astype(np.float32))

    def sep(conv: torch.nn.Module, y: torch.Tensor) -> torch.Tensor:
        return conv.pointwise(conv.depthwise(y))

    with torch.no_grad():
        y = F.relu(net.conv2(F.relu(net.conv1(x))))
        assert y.shape[-1] == 29  # 64 -> 31 -> 29
        for block, relu_first in ((net.block1, False), (net.block2, True)):
            z = F.relu(y) if relu_first else y
            z = sep(block.sep2, F.relu(sep(block.sep1, z)))
            z = F.max_pool2d(F.pad(z, (1, 1, 1, 1), value=float("-inf")), 3, 2)  # 'same' on an odd side
            y = z + block.shortcut(y)
        expected = net.head.conv(y).mean(dim=(2, 3))
        assert torch.allclose(net(x), expected, atol=1e-5)


def test_a_converted_file_loads_and_reads_crops(tmp_path: Path) -> None:
    manifest, _ = _fake_graph(tmp_path)
    path = tmp_path / "bx.pt"
    save_model(path, load_tfjs(manifest), arch="bigxception", labels=EMOTIONS, name="bx", meta={})
    classifier = make_classifier(str(path))
    crops = [np.random.default_rng(2).integers(0, 255, (70, 56, 3), dtype=np.uint8) for _ in range(3)]
    probs = classifier.predict(crops)
    assert probs.shape == (3, len(EMOTIONS))
    assert np.allclose(probs.sum(1), 1.0, atol=1e-5)
