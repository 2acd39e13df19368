"""Who a face is: face-api.js's face recognition network (FaceRecognitionNet), ported from TensorFlow.js.

A 128-number descriptor per face crop; two crops of one person lie close (Euclidean distance),
two people far apart. The network is dlib's face recognition ResNet as face-api.js re-published
it (npm ``@vladmandic/face-api``, MIT; ``app/assets/models/LICENSE.face-recognition``): a 7x7
stride-2 convolution, 3x3 max pooling, residual blocks of 32, 64, 128 and 256 channels (each
block's first one halves the resolution: a stride-2 'valid' convolution beside a 2x2 average
pooling of its input, zero-padded to the wider channels), a global average, and a 256 -> 128
matrix. Every convolution is followed by a per-channel scale and shift (folded into it here).

Input (face-api's ``NetInput.toBatchTensor(150, true)``): the RGB crop zero-padded to a centred
square, resized to 150x150 as TensorFlow's legacy bilinear resize does, then
(x - [122.782, 117.001, 104.298]) / 255 — the expression network's preprocessing at another size.

The weights ship quantised (``scripts/convert_face_recognition.py``): int8 per output channel,
symmetric, with float32 scales and biases, in shards of under 2 MB (4 MB in all; 4 bits would
still be 2.3 MB and moves distances by up to 0.1, too much against a 0.6 threshold). ``load_tfjs``
reads face-api's own manifest and binary (float32 after its uint8 dequantisation), which the
quantised weights are checked against.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import torch
from torch import nn
from torch.nn import functional as F

from app.pipeline.assets import FACE_RECOGNITION_WEIGHTS
from app.pipeline.classify.faceapi import faceapi_input, normalise, read_tfjs_weights
from app.pipeline.types import Image

INPUT_SIZE = 150
DESCRIPTOR_SIZE = 128
#: face-api's usual "same person" cut on the Euclidean distance (FaceMatcher's default)
FACEAPI_THRESHOLD = 0.6
#: (name, input channels, output channels, halves the resolution) of the residual blocks, in order
BLOCKS: tuple[tuple[str, int, int, bool], ...] = (
    ("conv32_1", 32, 32, False),
    ("conv32_2", 32, 32, False),
    ("conv32_3", 32, 32, False),
    ("conv64_down", 32, 64, True),
    ("conv64_1", 64, 64, False),
    ("conv64_2", 64, 64, False),
    ("conv64_3", 64, 64, False),
    ("conv128_down", 64, 128, True),
    ("conv128_1", 128, 128, False),
    ("conv128_2", 128, 128, False),
    ("conv256_down", 128, 256, True),
    ("conv256_1", 256, 256, False),
    ("conv256_2", 256, 256, False),
    ("conv256_down_out", 256, 256, True),
)
#: every weighted layer: face-api's name prefix (the final matrix is "fc")
LAYERS: tuple[str, ...] = ("conv32_down", *(f"{b}/conv{i}" for b, *_ in BLOCKS for i in (1, 2)), "fc")

Folded = dict[str, tuple[npt.NDArray[np.float32], npt.NDArray[np.float32] | None]]


class _Residual(nn.Module):
    """face-api's residual / residualDown: relu(conv2(relu(conv1(x))) + shortcut(x))."""

    def __init__(self, cin: int, cout: int, down: bool) -> None:
        super().__init__()
        self.down = down
        # stride 2 is TensorFlow 'valid' (no padding); stride 1 'same' pads one pixel on every side
        self.conv1 = nn.Conv2d(cin, cout, 3, stride=2 if down else 1, padding=0 if down else 1)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.conv2(F.relu(self.conv1(x)))
        if not self.down:
            return F.relu(out + x)
        pooled = F.avg_pool2d(x, 2, 2)
        # 'valid' stride 2 can come out one pixel short of the pooling (3 vs 4, 1 vs 2): face-api
        # appends a row and a column of zeros; the pooled input gains zero channels
        dh, dw = pooled.shape[2] - out.shape[2], pooled.shape[3] - out.shape[3]
        if dh or dw:
            out = F.pad(out, (0, dw, 0, dh))
        pooled = F.pad(pooled, (0, 0, 0, 0, 0, out.shape[1] - pooled.shape[1]))
        return F.relu(out + pooled)


class FaceRecognitionNet(nn.Module):
    """(n, 3, 150, 150) normalised RGB -> (n, 128) descriptors."""

    def __init__(self) -> None:
        super().__init__()
        self.stem = nn.Conv2d(3, 32, 7, stride=2)  # face-api's conv32_down ('valid')
        self.blocks = nn.Sequential(*(_Residual(cin, cout, down) for _, cin, cout, down in BLOCKS))
        self.fc = nn.Linear(256, DESCRIPTOR_SIZE, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.max_pool2d(F.relu(self.stem(x)), 3, 2)
        x = self.blocks(x).mean((2, 3))
        out: torch.Tensor = self.fc(x)
        return out

    def load_folded(self, folded: Folded) -> FaceRecognitionNet:
        """Load weights by face-api's layer names (OIHW / (out, in) float32, bias or None)."""
        modules: list[nn.Conv2d | nn.Linear] = [self.stem]
        for block in self.blocks:
            assert isinstance(block, _Residual)
            modules += [block.conv1, block.conv2]
        modules.append(self.fc)
        missing = set(LAYERS) - set(folded)
        if missing:
            raise ValueError(f"face recognition weights lack {sorted(missing)}")
        with torch.no_grad():
            for name, module in zip(LAYERS, modules, strict=True):
                weight, bias = folded[name]
                if tuple(weight.shape) != tuple(module.weight.shape):
                    raise ValueError(
                        f"face recognition weights: {name} is {weight.shape}, expected {module.weight.shape}"
                    )
                module.weight.copy_(torch.from_numpy(weight))
                if module.bias is not None:
                    assert bias is not None, name
                    module.bias.copy_(torch.from_numpy(bias))
        return self.eval()


def fold_tfjs(weights: dict[str, npt.NDArray[np.float32]]) -> Folded:
    """face-api's weights (conv filters (kh, kw, in, out) + bias, then scale weights/biases) ->
    one convolution per layer: W * s in OIHW, b * s + shift."""
    folded: Folded = {}
    for name in LAYERS[:-1]:
        filters = weights[f"{name}/conv/filters"].astype(np.float64)
        s = weights[f"{name}/scale/weights"].astype(np.float64)
        w = (filters * s).transpose(3, 2, 0, 1)
        b = weights[f"{name}/conv/bias"] * s + weights[f"{name}/scale/biases"]
        folded[name] = (np.ascontiguousarray(w, dtype=np.float32), b.astype(np.float32))
    folded["fc"] = (np.ascontiguousarray(weights["fc"].T, dtype=np.float32), None)  # (in, out) -> (out, in)
    return folded


def quantise(folded: Folded, bits: dict[str, int]) -> dict[str, npt.NDArray[np.generic]]:
    """Per-output-channel symmetric quantisation of every layer's weights to ``bits[name]`` bits
    (8 or 4; 4-bit codes packed two to a byte), each channel's scale chosen to least squares from
    a grid of clipping fractions. Biases stay float32. The arrays ``dequantise`` reads."""
    out: dict[str, npt.NDArray[np.generic]] = {}
    for name, (w, b) in folded.items():
        n_bits = bits[name]
        if n_bits not in (4, 8):
            raise ValueError(f"{name}: {n_bits} bits; 4 or 8 are supported")
        top = 2 ** (n_bits - 1) - 1
        rows = w.reshape(w.shape[0], -1).astype(np.float64)
        peak = np.abs(rows).max(1, keepdims=True)
        peak[peak == 0] = 1.0
        best_q, best_scale, best_err = None, None, np.full(rows.shape[0], np.inf)
        for fraction in np.linspace(0.5, 1.0, 26):
            scale = peak * fraction / top
            q = np.clip(np.round(rows / scale), -top, top)
            err = ((q * scale - rows) ** 2).sum(1)
            better = err < best_err
            if best_q is None or best_scale is None:
                best_q, best_scale = q.copy(), scale.copy()
            best_q[better], best_scale[better], best_err[better] = q[better], scale[better], err[better]
        assert best_q is not None and best_scale is not None
        codes = best_q.astype(np.int8).reshape(-1)
        if n_bits == 4:
            nibbles = (codes + 8).astype(np.uint8)
            if nibbles.size % 2:
                nibbles = np.append(nibbles, np.uint8(8))
            out[f"{name}.codes"] = nibbles[0::2] | (nibbles[1::2] << 4)
        else:
            out[f"{name}.codes"] = codes
        out[f"{name}.bits"] = np.array(n_bits, np.int8)
        out[f"{name}.shape"] = np.array(w.shape, np.int32)
        out[f"{name}.scale"] = best_scale[:, 0].astype(np.float32)
        if b is not None:
            out[f"{name}.bias"] = b.astype(np.float32)
    return out


def dequantise(arrays: dict[str, npt.NDArray[np.generic]]) -> Folded:
    """The arrays of ``quantise`` -> float32 weights by layer name."""
    folded: Folded = {}
    for name in LAYERS:
        try:
            shape = tuple(int(d) for d in arrays[f"{name}.shape"])
            n_bits = int(arrays[f"{name}.bits"])
            codes, scale = np.asarray(arrays[f"{name}.codes"]), np.asarray(arrays[f"{name}.scale"], np.float32)
        except KeyError as e:
            raise ValueError(
                f"face recognition weights lack {e.args[0]}; remake them with scripts/convert_face_recognition.py"
            ) from e
        count = int(np.prod(shape))
        if n_bits == 4:
            packed = codes.astype(np.uint8)
            q = np.stack([packed & 0x0F, packed >> 4], 1).reshape(-1)[:count].astype(np.int8) - 8
        else:
            q = codes.astype(np.int8)
        w = q.reshape(shape[0], -1).astype(np.float32) * scale[:, None]
        bias = np.asarray(arrays[f"{name}.bias"], np.float32) if f"{name}.bias" in arrays else None
        folded[name] = (np.ascontiguousarray(w.reshape(shape)), bias)
    return folded


def load_tfjs(manifest: Path) -> FaceRecognitionNet:
    """face-api's own manifest + binary (face_recognition_model-weights_manifest.json)."""
    return FaceRecognitionNet().load_folded(fold_tfjs(read_tfjs_weights(manifest)))


def shards(prefix: Path = FACE_RECOGNITION_WEIGHTS) -> list[Path]:
    """The .npz files of quantised weights: PREFIX.1.npz, PREFIX.2.npz, ... in order."""
    found = [p for p in prefix.parent.glob(f"{prefix.name}.*.npz") if p.name[len(prefix.name) + 1 : -4].isdigit()]
    return sorted(found, key=lambda p: int(p.name[len(prefix.name) + 1 : -4]))


def load_quantised(prefix: Path = FACE_RECOGNITION_WEIGHTS) -> FaceRecognitionNet:
    """The shipped quantised weights (or other shards PREFIX.N.npz of ``quantise``'s arrays)."""
    files = shards(prefix)
    if not files:
        raise FileNotFoundError(
            f"{prefix}.1.npz: no face recognition weights; make them with scripts/convert_face_recognition.py"
        )
    arrays: dict[str, npt.NDArray[np.generic]] = {}
    for path in files:
        with np.load(path) as part:
            arrays.update({k: part[k] for k in part.files})
    return FaceRecognitionNet().load_folded(dequantise(arrays))


def describer_input(crops: Sequence[Image]) -> npt.NDArray[np.float32]:
    """BGR (or grayscale) uint8 crops -> face-api's normalised (n, 150, 150, 3) RGB batch."""
    batch = np.empty((len(crops), INPUT_SIZE, INPUT_SIZE, 3), dtype=np.float32)
    for i, crop in enumerate(crops):
        if crop.ndim not in (2, 3) or crop.shape[0] == 0 or crop.shape[1] == 0:
            raise ValueError(
                f"face crop {i} has shape {crop.shape}; expected a non-empty (h, w, 3) BGR or (h, w) grey image"
            )
        rgb = cv2.cvtColor(crop, cv2.COLOR_BGR2RGB if crop.ndim == 3 else cv2.COLOR_GRAY2RGB)
        batch[i] = faceapi_input(rgb, INPUT_SIZE)
    return normalise(batch)


class FaceDescriber:
    """Face crops -> 128-d descriptors (face-api's computeFaceDescriptor), on the CPU.

    ``threads``: torch threads (1 by default, as the classifiers: the pipeline sets them; None
    leaves torch's setting alone).
    """

    def __init__(self, net: FaceRecognitionNet | None = None, *, threads: int | None = 1) -> None:
        if threads is not None:
            torch.set_num_threads(threads)
        # channels-last runs this network's 3x3 convolutions about a fifth faster on the CPU
        self.net = (net if net is not None else load_quantised()).to(memory_format=torch.channels_last)  # type: ignore[call-overload]

    def describe(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        """(n, 128) float32 descriptors of n BGR (or grey) crops, any size (one batch)."""
        if not crops:
            return np.empty((0, DESCRIPTOR_SIZE), np.float32)
        with torch.inference_mode():
            x = torch.from_numpy(describer_input(crops)).permute(0, 3, 1, 2)  # (n, h, w, c) memory: channels-last
            out: npt.NDArray[np.float32] = self.net(x).numpy()
        return out


@functools.cache
def default_describer() -> FaceDescriber:
    """The shipped network, loaded once per process (the analyzer of every recording shares it)."""
    return FaceDescriber()


def distance(a: npt.ArrayLike, b: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Euclidean distance between descriptors (face-api's euclideanDistance), broadcast over
    leading axes: (128,) and (128,) -> a scalar array; (n, 128) and (m, 1, 128) -> (m, n)."""
    diff = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    out: npt.NDArray[np.float64] = np.sqrt((diff * diff).sum(-1))
    return out
