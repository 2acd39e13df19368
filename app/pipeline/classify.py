"""Per-face emotion classifiers. The only pipeline module that imports torch."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval

from app.pipeline.assets import MINIXCEPTION_WEIGHTS
from app.pipeline.crops import to_input
from app.pipeline.models import ModelError, resolve_model
from app.pipeline.protocols import EmotionClassifier
from app.pipeline.types import EMOTIONS, Image

# ---- the mini-Xception network (Arriaga et al. 2017), as trained on FER2013 ----------------------


class _MaxPoolSame(nn.Module):
    """3x3/2 max pooling with TensorFlow's 'same' padding (extra padding goes bottom/right)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        pad_h = max((-(-h // 2) - 1) * 2 + 3 - h, 0)
        pad_w = max((-(-w // 2) - 1) * 2 + 3 - w, 0)
        x = F.pad(x, (pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2), value=float("-inf"))
        out: torch.Tensor = F.max_pool2d(x, 3, 2)
        return out


def _bn(channels: int) -> nn.BatchNorm2d:
    return nn.BatchNorm2d(channels, eps=1e-3, momentum=0.01)


class _SeparableConv(nn.Module):
    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.depthwise = nn.Conv2d(cin, cin, 3, padding=1, groups=cin, bias=False)
        self.pointwise = nn.Conv2d(cin, cout, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.pointwise(self.depthwise(x))
        return out


class _ResidualBlock(nn.Module):
    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.shortcut = nn.Conv2d(cin, cout, 1, stride=2, bias=False)
        self.shortcut_bn: nn.Module = _bn(cout)  # nn.Identity once folded (as bn1, bn2)
        self.sep1, self.sep2 = _SeparableConv(cin, cout), _SeparableConv(cout, cout)
        self.bn1: nn.Module = _bn(cout)
        self.bn2: nn.Module = _bn(cout)
        self.pool = _MaxPoolSame()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        residual = self.shortcut_bn(self.shortcut(x))
        y = F.relu(self.bn1(self.sep1(x)))
        y = self.pool(self.bn2(self.sep2(y)))
        out: torch.Tensor = y + residual
        return out


class MiniXception(nn.Module):
    def __init__(self, num_classes: int = len(EMOTIONS)) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(1, 8, 3, bias=False)
        self.bn1: nn.Module = _bn(8)  # nn.Identity once folded into the convolution
        self.conv2 = nn.Conv2d(8, 8, 3, bias=False)
        self.bn2: nn.Module = _bn(8)
        self.blocks = nn.Sequential(*(_ResidualBlock(c, 2 * c if c > 8 else 16) for c in (8, 16, 32, 64)))
        self.head = nn.Conv2d(128, num_classes, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits; softmax gives the probabilities the Keras model outputs."""
        x = F.relu(self.bn1(self.conv1(x)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = self.blocks(x)
        out: torch.Tensor = self.head(x).mean(dim=(2, 3))
        return out


def _fold(conv: nn.Conv2d, bn: nn.Module) -> nn.Conv2d:
    assert isinstance(bn, nn.BatchNorm2d)
    return fuse_conv_bn_eval(conv, bn)


def fold_batchnorm(net: MiniXception) -> MiniXception:
    """An eval-mode copy of ``net`` with each BatchNorm folded into the convolution before it."""
    net = copy.deepcopy(net).eval()
    net.conv1, net.bn1 = _fold(net.conv1, net.bn1), nn.Identity()
    net.conv2, net.bn2 = _fold(net.conv2, net.bn2), nn.Identity()
    for block in net.blocks:
        assert isinstance(block, _ResidualBlock)
        block.shortcut, block.shortcut_bn = _fold(block.shortcut, block.shortcut_bn), nn.Identity()
        block.sep1.pointwise, block.bn1 = _fold(block.sep1.pointwise, block.bn1), nn.Identity()
        block.sep2.pointwise, block.bn2 = _fold(block.sep2.pointwise, block.bn2), nn.Identity()
    return net


class VGGFace(nn.Module):
    """VGG-16 as in the VGG-Face port (conv1_1 ... conv5_3), with the paper's head:
    fully connected 512 -> 512 -> n classes, dropout 0.5 (Quiroz et al. 2022, Section 3.3)."""

    CONVS = (
        (3, 64),
        (64, 64),
        (64, 128),
        (128, 128),
        (128, 256),
        (256, 256),
        (256, 256),
        (256, 512),
        (512, 512),
        (512, 512),
        (512, 512),
        (512, 512),
        (512, 512),
    )
    NAMES = (
        "conv1_1",
        "conv1_2",
        "conv2_1",
        "conv2_2",
        "conv3_1",
        "conv3_2",
        "conv3_3",
        "conv4_1",
        "conv4_2",
        "conv4_3",
        "conv5_1",
        "conv5_2",
        "conv5_3",
    )
    POOL_AFTER = frozenset({"conv1_2", "conv2_2", "conv3_3", "conv4_3", "conv5_3"})

    def __init__(self, num_classes: int = 6) -> None:
        super().__init__()
        for name, (cin, cout) in zip(self.NAMES, self.CONVS, strict=True):
            self.add_module(name, nn.Conv2d(cin, cout, 3, padding=1))
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(512, 512),
            nn.ReLU(),
            nn.Dropout(0.5),
            nn.Linear(512, 512),
            nn.ReLU(),
            nn.Dropout(0.5),
            nn.Linear(512, num_classes),
        )

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The backbone: (n, 3, 224, 224) -> (n, 512) after global average pooling."""
        for name in self.NAMES:
            x = F.relu(getattr(self, name)(x))
            if name in self.POOL_AFTER:
                x = F.max_pool2d(x, 2, 2)
        out: torch.Tensor = x.mean(dim=(2, 3))
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.head(self.features(x))
        return out

    def load_backbone(self, state: dict[str, torch.Tensor]) -> None:
        """Load conv weights from a VGG-Face port state dict (keys ``conv1_1.weight`` ...; fc* ignored)."""
        wanted = {f"{n}.{p}" for n in self.NAMES for p in ("weight", "bias")}
        missing = sorted(wanted - set(state))
        if missing:
            raise ModelError(
                f"not a VGG-Face state dict: missing {', '.join(missing[:4])}" + (" ..." if len(missing) > 4 else "")
            )
        own = self.state_dict()
        for key in wanted:
            if tuple(state[key].shape) != tuple(own[key].shape):
                raise ModelError(
                    f"not a VGG-Face state dict: {key} has shape {tuple(state[key].shape)}, "
                    f"expected {tuple(own[key].shape)}"
                )
        self.load_state_dict({k: state[k] for k in wanted}, strict=False)


MODEL_FORMAT = "groupmood.model/1"
ARCHS: dict[str, type[nn.Module]] = {"minixception": MiniXception, "vggface": VGGFace}
#: how crops become network input
PREPROCESS = {
    "minixception": {"size": 64, "color": "gray", "scale": "minus1_1"},
    "vggface": {"size": 224, "color": "rgb", "scale": "vggface_mean"},
}
VGGFACE_MEAN_RGB = (129.186279296875, 104.76238250732422, 93.59396362304688)


def _prepare(crops: Sequence[Image], preprocess: dict[str, Any]) -> torch.Tensor:
    if preprocess["color"] == "gray":
        return torch.from_numpy(to_input(crops, preprocess["size"]))
    size = preprocess["size"]
    batch = np.empty((len(crops), size, size, 3), dtype=np.float32)
    for i, crop in enumerate(crops):
        rgb = cv2.cvtColor(crop, cv2.COLOR_BGR2RGB) if crop.ndim == 3 else cv2.cvtColor(crop, cv2.COLOR_GRAY2RGB)
        batch[i] = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
    batch -= np.asarray(VGGFACE_MEAN_RGB, dtype=np.float32)
    return torch.from_numpy(batch).permute(0, 3, 1, 2).contiguous()


class TorchEmotionClassifier:
    """Runs a face-emotion network on batches of grayscale crops on the CPU.

    For speed the network runs with BatchNorm folded into its convolutions and in channels-last
    memory layout (3-4x faster on CPU for this network); the outputs are unchanged.
    """

    labels = EMOTIONS  # predict() always answers in the engine's 7-label order
    #: Crops per batch offline, by network. A batch's activations are a transient on top of the
    #: steady memory, ~1 MB a mini-Xception crop; `python -m benchmarks.classifier` measured
    #: 1.44 ms a crop and +16 MB at 16, 1.44 ms and +32 MB at 32, 1.97 ms and +5 MB at 8.
    #: VGG-16 at 224x224 takes tens of MB a crop.
    BATCH_SIZE = {"MiniXception": 16, "VGGFace": 8}

    def __init__(
        self,
        net: nn.Module,
        *,
        name: str,
        model_labels: tuple[str, ...] = EMOTIONS,
        preprocess: dict[str, Any] | None = None,
    ) -> None:
        unknown = [label for label in model_labels if label not in EMOTIONS]
        if unknown:
            raise ModelError(f"model {name}: labels {unknown} are not among {', '.join(EMOTIONS)}")
        fast = fold_batchnorm(net) if isinstance(net, MiniXception) else net.eval()
        self.net = fast.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.name = name
        self.model_labels = model_labels
        self.preprocess = preprocess or PREPROCESS["minixception"]
        self.batch_size = self.BATCH_SIZE.get(type(net).__name__, 8)
        self._slots = [EMOTIONS.index(label) for label in model_labels]

    @classmethod
    def minixception(cls, weights: Path = MINIXCEPTION_WEIGHTS) -> TorchEmotionClassifier:
        net = MiniXception()
        net.load_state_dict(torch.load(weights, map_location="cpu", weights_only=True))
        return cls(net, name="minixception")

    @classmethod
    def from_file(cls, path: Path) -> TorchEmotionClassifier:
        """A model written by ``groupmood train`` (format groupmood.model/1)."""
        try:
            blob = torch.load(path, map_location="cpu", weights_only=True)
        except FileNotFoundError:
            raise ModelError(f"{path}: no such model file") from None
        except Exception as exc:
            raise ModelError(f"{path}: not a groupmood model file ({type(exc).__name__})") from None
        if not isinstance(blob, dict) or blob.get("format") != MODEL_FORMAT:
            raise ModelError(
                f"{path}: not a groupmood model file (no '{MODEL_FORMAT}' header); train one with `groupmood train`"
            )
        arch = blob.get("arch")
        if arch not in ARCHS:
            raise ModelError(f"{path}: unknown architecture {arch!r}; known: {', '.join(ARCHS)}")
        labels = tuple(blob["labels"])
        net = ARCHS[arch](num_classes=len(labels))
        try:
            net.load_state_dict(blob["state_dict"])
        except RuntimeError as exc:
            raise ModelError(f"{path}: weights do not fit a {arch} with {len(labels)} labels ({exc})") from None
        return cls(
            net,
            name=str(blob.get("name") or path.stem),
            model_labels=labels,
            preprocess=dict(blob.get("preprocess") or PREPROCESS[arch]),
        )

    @torch.inference_mode()
    def predict(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        """Probabilities for ``crops``. The network always sees a power-of-two batch (padded with
        zeros): oneDNN builds and caches kernels and scratch memory per input shape, so arbitrary
        batch sizes made memory grow with each new size met (measured: +41 MB over a 10-minute video)."""
        n = len(crops)
        out = np.zeros((n, len(EMOTIONS)), dtype=np.float32)
        if not crops:
            return out
        batch = _prepare(crops, self.preprocess)
        size = padded_batch(n)
        if size > n:
            batch = torch.cat([batch, batch.new_zeros((size - n, *batch.shape[1:]))])
        batch = batch.contiguous(memory_format=torch.channels_last)
        out[:, self._slots] = torch.softmax(self.net(batch), dim=1)[:n].numpy()
        return out


def padded_batch(n: int) -> int:
    """The batch size ``n`` crops run as: the next power of two (a small, fixed set of shapes)."""
    return 1 << max(n - 1, 0).bit_length()


def save_model(
    path: Path, net: nn.Module, *, arch: str, labels: Sequence[str], name: str, meta: dict[str, Any]
) -> None:
    """Write a model file atomically: a reader never sees half a file."""
    blob = {
        "format": MODEL_FORMAT,
        "arch": arch,
        "labels": list(labels),
        "name": name,
        "preprocess": PREPROCESS[arch],
        "meta": meta,
        "state_dict": net.state_dict(),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(blob, tmp)
    tmp.replace(path)


def make_classifier(model: str, *, threads: int | None = 1) -> EmotionClassifier:
    """Load a model by name or path. Inference runs on ``threads`` torch threads (1 by default: the
    engine detects the next frames on the other core meanwhile; measured 5% faster end to end)."""
    if threads is not None:
        torch.set_num_threads(threads)
    path = resolve_model(model)
    return TorchEmotionClassifier.minixception() if path is None else TorchEmotionClassifier.from_file(path)
