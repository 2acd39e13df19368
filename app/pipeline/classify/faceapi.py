"""The face-api.js face-expression network (FaceExpressionNet), ported from TensorFlow.js.

The weights ship as published in the npm package ``@vladmandic/face-api`` (MIT): a weights manifest
and one binary file whose kernels are uint8-quantised (value = q * scale + min) and whose biases
are float32. They are read and dequantised at load, as tfjs' ``io.decodeWeights`` does.

Network (face-api's ``FaceFeatureExtractor`` + ``FaceProcessor``): four dense blocks of 32, 64, 128,
256 channels, each halving the resolution (its first convolution has stride 2: a plain 3x3 in the
first block, depthwise-separable 3x3 elsewhere; then three stride-1 separable 3x3 convolutions
whose inputs are the ReLU of the sum of all earlier outputs in the block); TensorFlow 'same'
padding; 7x7 average pooling (112 -> 7 -> 1); a fully connected 256 -> 7 layer; softmax.

Input (face-api's ``NetInput.toBatchTensor(112, true)``): the RGB crop zero-padded to a centred
square (the odd pixel of padding goes after: bottom or right), resized to 112x112 by TensorFlow's
legacy bilinear resize (no half-pixel centres), then (x - [122.782, 117.001, 104.298]) / 255.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import nn
from torch.nn import functional as F

from app.pipeline.types import Image

#: face-api's output order (FACE_EXPRESSION_LABELS), mapped to the engine's label names
FACEAPI_LABELS: tuple[str, ...] = ("neutral", "happy", "sad", "angry", "fear", "disgust", "surprise")
INPUT_SIZE = 112
MEAN_RGB = (122.782, 117.001, 104.298)


def _same_pad(x: torch.Tensor, stride: int) -> torch.Tensor:
    """TensorFlow 'same' padding for a 3x3 kernel: the odd pixel goes bottom/right."""
    h, w = x.shape[-2:]
    pad_h = max((-(-h // stride) - 1) * stride + 3 - h, 0)
    pad_w = max((-(-w // stride) - 1) * stride + 3 - w, 0)
    return F.pad(x, (pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2))


class _SepConv(nn.Module):
    """tf.separableConv2d (depthwise 3x3, then pointwise 1x1) plus a bias."""

    def __init__(self, cin: int, cout: int, stride: int = 1) -> None:
        super().__init__()
        self.stride = stride
        # stride 1: 'same' is one pixel on every side, which the convolution pads itself (no copy)
        self.depthwise = nn.Conv2d(cin, cin, 3, stride=stride, groups=cin, bias=False, padding=int(stride == 1))
        self.pointwise = nn.Conv2d(cin, cout, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.pointwise(self.depthwise(x if self.stride == 1 else _same_pad(x, self.stride)))
        return out


class _Conv(nn.Module):
    """tf.conv2d 3x3 with 'same' padding, plus a bias (the first block's first convolution)."""

    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.stride = stride
        self.conv = nn.Conv2d(cin, cout, 3, stride=stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.conv(_same_pad(x, self.stride))
        return out


class _DenseBlock(nn.Module):
    """face-api's denseBlock4: out_k = conv_k(relu(out_1 + ... + out_{k-1}))."""

    def __init__(self, cin: int, cout: int, first: bool = False) -> None:
        super().__init__()
        self.conv0: nn.Module = _Conv(cin, cout, 2) if first else _SepConv(cin, cout, 2)
        self.conv1, self.conv2, self.conv3 = (_SepConv(cout, cout) for _ in range(3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out1 = F.relu(self.conv0(x))
        total = out1 + self.conv1(out1)
        total = total + self.conv2(F.relu(total))
        total = total + self.conv3(F.relu(total))
        return F.relu(total)


class FaceApiExpressionNet(nn.Module):
    """(n, 3, 112, 112) normalised RGB -> (n, num_classes) logits (softmax gives face-api's output)."""

    def __init__(self, num_classes: int = len(FACEAPI_LABELS)) -> None:
        super().__init__()
        self.dense0 = _DenseBlock(3, 32, first=True)
        self.dense1 = _DenseBlock(32, 64)
        self.dense2 = _DenseBlock(64, 128)
        self.dense3 = _DenseBlock(128, 256)
        self.head = nn.Linear(256, num_classes)  # face-api's "fc"

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The backbone: (n, 3, 112, 112) -> (n, 256) after the 7x7 average pooling."""
        x = self.dense3(self.dense2(self.dense1(self.dense0(x))))
        out: torch.Tensor = F.avg_pool2d(x, 7, 2).flatten(1)
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.head(self.features(x))
        return out


def read_tfjs_weights(manifest: Path) -> dict[str, npt.NDArray[np.float32]]:
    """A tfjs weights manifest and its binary shards -> float32 arrays by name (dequantised)."""
    groups = json.loads(manifest.read_text())
    out: dict[str, npt.NDArray[np.float32]] = {}
    for group in groups:
        data = b"".join((manifest.parent / p).read_bytes() for p in group["paths"])
        offset = 0
        for spec in group["weights"]:
            shape = tuple(spec["shape"])
            count = int(np.prod(shape)) if shape else 1
            quant: dict[str, Any] | None = spec.get("quantization")
            if quant is None:
                if spec["dtype"] != "float32":
                    raise ValueError(f"{manifest}: {spec['name']} has dtype {spec['dtype']}, expected float32")
                values = np.frombuffer(data, np.float32, count, offset)
                offset += 4 * count
            else:
                if quant["dtype"] != "uint8":
                    raise ValueError(f"{manifest}: {spec['name']} is quantised to {quant['dtype']}, expected uint8")
                q = np.frombuffer(data, np.uint8, count, offset)
                values = (q.astype(np.float64) * quant["scale"] + quant["min"]).astype(np.float32)
                offset += count
            out[spec["name"]] = values.reshape(shape)
        if offset != len(data):
            raise ValueError(f"{manifest}: the weights use {offset} bytes of {len(data)}")
    return out


def state_dict_from_tfjs(weights: dict[str, npt.NDArray[np.float32]]) -> dict[str, torch.Tensor]:
    """face-api's weight names and TensorFlow layouts -> this module's state dict."""

    def t(a: npt.NDArray[np.float32], *axes: int) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a.transpose(axes)))

    state: dict[str, torch.Tensor] = {}
    for b in range(4):
        block = f"dense{b}"
        for c in range(4):
            tf_name, name = f"{block}/conv{c}", f"{block}.conv{c}"
            if b == 0 and c == 0:
                state[f"{name}.conv.weight"] = t(weights[f"{tf_name}/filters"], 3, 2, 0, 1)  # (kh,kw,in,out)
                state[f"{name}.conv.bias"] = torch.from_numpy(weights[f"{tf_name}/bias"].copy())
                continue
            state[f"{name}.depthwise.weight"] = t(weights[f"{tf_name}/depthwise_filter"], 2, 3, 0, 1)  # (kh,kw,in,1)
            state[f"{name}.pointwise.weight"] = t(weights[f"{tf_name}/pointwise_filter"], 3, 2, 0, 1)  # (1,1,in,out)
            state[f"{name}.pointwise.bias"] = torch.from_numpy(weights[f"{tf_name}/bias"].copy())
    state["head.weight"] = t(weights["fc/weights"], 1, 0)  # (in, out)
    state["head.bias"] = torch.from_numpy(weights["fc/bias"].copy())
    return state


def load_faceapi(manifest: Path) -> FaceApiExpressionNet:
    net = FaceApiExpressionNet()
    net.load_state_dict(state_dict_from_tfjs(read_tfjs_weights(manifest)), strict=True)
    return net.eval()


def pad_to_square(rgb: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """face-api's padToSquare(x, isCenterImage=true): zeros on both sides of the shorter axis,
    round(diff / 2) after (JavaScript rounds .5 up) and the rest before."""
    h, w = rgb.shape[:2]
    if h == w:
        return rgb
    diff = abs(h - w)
    after = int(np.floor(diff / 2 + 0.5))
    before = diff - after
    pads = ((0, 0), (before, after), (0, 0)) if h > w else ((before, after), (0, 0), (0, 0))
    return np.pad(rgb, pads)


def resize_bilinear_tf(image: npt.NDArray[np.float32], size: int) -> npt.NDArray[np.float32]:
    """tf.image.resizeBilinear(x, [size, size], alignCorners=false, halfPixelCenters=false), as the
    tfjs CPU kernel computes it (source position = output index * in/out; double, stored float32)."""
    h, w = image.shape[:2]

    def axis(n_in: int) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], npt.NDArray[np.float64]]:
        src = (n_in / size) * np.arange(size, dtype=np.float64)
        lo = np.maximum(0, np.floor(src)).astype(np.intp)
        hi = np.minimum(n_in - 1, np.ceil(src)).astype(np.intp)
        return lo, hi, src - lo

    y0, y1, fy = axis(h)
    x0, x1, fx = axis(w)
    # separable: the output's rows first (from two source rows each), then its columns; the same
    # bilinear weights as the four-corner form, in a third of the work
    img = image.astype(np.float64)
    top, bottom = img[y0], img[y1]
    rows = top + (bottom - top) * fy[:, None, None]
    left, right = rows[:, x0], rows[:, x1]
    out: npt.NDArray[np.float32] = (left + (right - left) * fx[None, :, None]).astype(np.float32)
    return out


def faceapi_input(rgb: Image, size: int = INPUT_SIZE) -> npt.NDArray[np.float32]:
    """One RGB uint8 crop (h, w, 3) -> the size x size x 3 float32 tensor face-api feeds its network
    (NetInput.toBatchTensor(size, true)), before normalisation (values 0..255)."""
    square = pad_to_square(rgb.astype(np.float32))
    if square.shape[0] == size:
        return square
    return resize_bilinear_tf(square, size)


def normalise(batch: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """(n, 112, 112, 3) in 0..255 -> (x - mean RGB) / 255, in place."""
    batch -= np.asarray(MEAN_RGB, dtype=np.float32)
    batch /= np.float32(255.0)
    return batch
