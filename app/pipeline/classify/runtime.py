"""Running the emotion networks on face crops: preprocessing, batching, model files, loading by name."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from app.pipeline.assets import FACEAPI_MANIFEST, MINIXCEPTION_WEIGHTS
from app.pipeline.classify.adapter import (
    ADAPTER_FORMAT,
    AdaptedClassifier,
    AdapterFile,
    holds_adapter,
    parse_adapter,
)
from app.pipeline.classify.ensemble import JOIN, EnsembleClassifier
from app.pipeline.classify.faceapi import FACEAPI_LABELS, FaceApiExpressionNet, faceapi_input, load_faceapi, normalise
from app.pipeline.classify.facerec import FaceRecEmotionNet
from app.pipeline.classify.minixception import MiniXception, fold_batchnorm
from app.pipeline.classify.vggface import VGGFACE_MEAN_RGB, VGGFace
from app.pipeline.classify.xception import BigXception
from app.pipeline.crops import to_input
from app.pipeline.models import ModelError, resolve_model
from app.pipeline.protocols import EmotionClassifier
from app.pipeline.types import EMOTIONS, Image

MODEL_FORMAT = "groupmood.model/1"
ARCHS: dict[str, type[nn.Module]] = {
    "minixception": MiniXception,
    "vggface": VGGFace,
    "faceapi": FaceApiExpressionNet,
    "facerec": FaceRecEmotionNet,
    "bigxception": BigXception,
}
#: how crops become network input. face-api pads the crop to a centred square itself (zeros), so
#: it sees the face box at its true aspect ratio; the others stretch the crop to a square.
PREPROCESS = {
    "minixception": {"size": 64, "color": "gray", "scale": "minus1_1"},
    "vggface": {"size": 224, "color": "rgb", "scale": "vggface_mean"},
    "faceapi": {"size": 112, "color": "rgb", "scale": "faceapi", "square": "pad"},
    "facerec": {"size": 150, "color": "rgb", "scale": "faceapi", "square": "pad"},
    "bigxception": {"size": 64, "color": "gray", "scale": "minus1_1"},
}


def _rgb(crop: Image) -> Image:
    return cv2.cvtColor(crop, cv2.COLOR_BGR2RGB) if crop.ndim == 3 else cv2.cvtColor(crop, cv2.COLOR_GRAY2RGB)


def _prepare(crops: Sequence[Image], preprocess: dict[str, Any]) -> torch.Tensor:
    """BGR (or grayscale) crops -> the network's (n, c, size, size) float32 input."""
    if preprocess["color"] == "gray":
        return torch.from_numpy(to_input(crops, preprocess["size"]))
    size = preprocess["size"]
    batch = np.empty((len(crops), size, size, 3), dtype=np.float32)
    if preprocess["scale"] == "faceapi":
        for i, crop in enumerate(crops):
            batch[i] = faceapi_input(_rgb(crop), size)
        normalise(batch)
    else:
        for i, crop in enumerate(crops):
            batch[i] = cv2.resize(_rgb(crop), (size, size), interpolation=cv2.INTER_AREA)
        batch -= np.asarray(VGGFACE_MEAN_RGB, dtype=np.float32)
    return torch.from_numpy(batch).permute(0, 3, 1, 2).contiguous()


class TorchEmotionClassifier:
    """Runs a face-emotion network on batches of face crops (BGR or grayscale) on the CPU.

    For speed the mini-Xception runs with BatchNorm folded into its convolutions and in
    channels-last memory layout (3-4x faster on CPU for this network); the outputs are unchanged.
    With ``flip`` each crop is also read mirrored and the two probability vectors averaged.
    """

    labels = EMOTIONS  # predict() always answers in the engine's 7-label order
    #: Crops per batch offline, by network. A batch's activations are a transient on top of the
    #: steady memory, ~1 MB a mini-Xception crop; `python -m benchmarks.classifier` measured
    #: 1.44 ms a crop and +16 MB at 16, 1.44 ms and +32 MB at 32, 1.97 ms and +5 MB at 8.
    #: face-api (112x112 RGB), measured on a loaded machine (`--model faceapi`): fastest a crop at
    #: 16 (177 ms against 215 at 8 and 250 at 32, minixception-ft 52 ms then), +38 MB at 16, +20 MB
    #: at 8, +55 MB at 32. VGG-16 at 224x224 takes tens of MB a crop.
    BATCH_SIZE = {
        "MiniXception": 16,
        "BigXception": 16,
        "VGGFace": 8,
        "FaceApiExpressionNet": 16,
        "FaceRecEmotionNet": 16,
    }

    def __init__(
        self,
        net: nn.Module,
        *,
        name: str,
        model_labels: tuple[str, ...] = EMOTIONS,
        preprocess: dict[str, Any] | None = None,
        flip: bool = False,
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
        self.flip = flip
        self._slots = [EMOTIONS.index(label) for label in model_labels]

    @classmethod
    def minixception(cls, weights: Path = MINIXCEPTION_WEIGHTS) -> TorchEmotionClassifier:
        net = MiniXception()
        net.load_state_dict(torch.load(weights, map_location="cpu", weights_only=True))
        return cls(net, name="minixception")

    @classmethod
    def faceapi(cls, manifest: Path = FACEAPI_MANIFEST) -> TorchEmotionClassifier:
        """The face-api.js expression network, from its tfjs weights manifest and binary."""
        return cls(
            load_faceapi(manifest), name="faceapi", model_labels=FACEAPI_LABELS, preprocess=PREPROCESS["faceapi"]
        )

    @classmethod
    def from_file(cls, path: Path) -> TorchEmotionClassifier:
        """A model written by ``groupmood train`` (format groupmood.model/1)."""
        blob = load_blob(path)
        if blob.get("format") == ADAPTER_FORMAT:
            raise ModelError(f"{path}: a site adapter, not a network; load it by name (make_classifier)")
        if blob.get("format") != MODEL_FORMAT:
            raise ModelError(
                f"{path}: not a groupmood model file (no '{MODEL_FORMAT}' header); train one with `groupmood train`"
            )
        arch = blob.get("arch")
        if arch not in ARCHS:
            raise ModelError(f"{path}: unknown architecture {arch!r}; known: {', '.join(ARCHS)}")
        labels = tuple(blob["labels"])
        shape = {k: int(v) for k, v in dict(blob.get("arch_args") or {}).items()}  # e.g. facerec's depth, grid
        try:
            net = ARCHS[arch](num_classes=len(labels), **shape)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{path}: a {arch} cannot be built with {shape} ({exc})") from None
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

    @property
    def input_key(self) -> tuple[tuple[str, Any], ...]:
        """What this network's input depends on: two networks with one key read the same
        :meth:`prepare` (an ensemble prepares it once; face-api and facerec both take 112 px)."""
        return tuple(sorted(self.preprocess.items()))

    def prepare(self, crops: Sequence[Image]) -> torch.Tensor:
        """The network's input for ``crops``: a power-of-two batch (padded with zeros), channels
        last. oneDNN builds and caches kernels and scratch memory per input shape, so arbitrary
        batch sizes made memory grow with each new size met (measured: +41 MB over a 10-minute video)."""
        n = len(crops)
        batch = _prepare(crops, self.preprocess)
        size = padded_batch(n)
        if size > n:
            batch = torch.cat([batch, batch.new_zeros((size - n, *batch.shape[1:]))])
        return batch.contiguous(memory_format=torch.channels_last)

    def predict(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        """Probabilities for ``crops``, (n, 7) in the engine's label order."""
        if not crops:
            return np.zeros((0, len(EMOTIONS)), dtype=np.float32)
        return self.predict_prepared(self.prepare(crops), len(crops))

    @torch.inference_mode()
    def predict_prepared(self, batch: torch.Tensor, n: int) -> npt.NDArray[np.float32]:
        """Probabilities for the first ``n`` crops of a :meth:`prepare`'d batch (the network
        does not change its input)."""
        out = np.zeros((n, len(EMOTIONS)), dtype=np.float32)
        probs = torch.softmax(self.net(batch), dim=1)[:n]
        if self.flip:
            mirrored = batch.flip(3).contiguous(memory_format=torch.channels_last)
            probs = (probs + torch.softmax(self.net(mirrored), dim=1)[:n]) / 2
        out[:, self._slots] = probs.numpy()
        return out


def load_blob(path: Path) -> dict[str, Any]:
    """A model file's dict (loaded with ``weights_only``: tensors, strings, numbers, lists, dicts only)."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ModelError(f"{path}: no such model file") from None
    except Exception as exc:
        raise ModelError(f"{path}: not a groupmood model file ({type(exc).__name__})") from None
    if not isinstance(blob, dict):
        raise ModelError(
            f"{path}: not a groupmood model file (no '{MODEL_FORMAT}' header); train one with `groupmood train`"
        )
    return blob


def padded_batch(n: int) -> int:
    """The batch size ``n`` crops run as: the next power of two (a small, fixed set of shapes)."""
    return 1 << max(n - 1, 0).bit_length()


def save_model(
    path: Path,
    net: nn.Module,
    *,
    arch: str,
    labels: Sequence[str],
    name: str,
    meta: dict[str, Any],
    arch_args: dict[str, int] | None = None,
    preprocess: dict[str, Any] | None = None,
) -> None:
    """Write a model file atomically: a reader never sees half a file. ``arch_args``: what the
    architecture is built with besides its classes (a ``facerec`` model's depth and grid);
    ``preprocess``: how crops become its input, if not the architecture's own (e.g. a smaller side)."""
    blob = {
        "format": MODEL_FORMAT,
        "arch": arch,
        "labels": list(labels),
        "name": name,
        "preprocess": dict(preprocess or PREPROCESS[arch]),
        "meta": meta,
        "arch_args": dict(arch_args or {}),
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
    if JOIN in model:  # an ensemble: "faceapi-ft+minixception-ft"
        return EnsembleClassifier([make_classifier(m, threads=None) for m in model.split(JOIN)])
    path = resolve_model(model)
    if path is None:
        return TorchEmotionClassifier.minixception()
    if path == FACEAPI_MANIFEST:
        return TorchEmotionClassifier.faceapi(path)
    blob = load_blob(path)
    if blob.get("format") == ADAPTER_FORMAT:
        return load_adapter(parse_adapter(blob, path), path)
    return TorchEmotionClassifier.from_file(path)


def load_adapter(adapter: AdapterFile, path: Path) -> AdaptedClassifier:
    """A site adapter over its parent, loaded by name; an adapter of an adapter is refused."""
    parent = make_classifier(adapter.parent, threads=None)
    if holds_adapter(parent):
        raise ModelError(
            f"{path}: adapter {adapter.name}'s parent {adapter.parent} is itself an adapter; adapt the site "
            "again from a bundled or trained model (groupmood adapt --site NAME --parent MODEL)"
        )
    return AdaptedClassifier(parent, adapter.W, adapter.b, name=adapter.name)
