"""Convert the FER2013 mini-Xception Keras 2 HDF5 file into the torch state dict the package ships.

    python scripts/convert_minixception.py ../shared/models/fer-minixception/emotion_model.hdf5 \
        app/assets/models/fer_minixception.pt

Reads the weights with h5py (no TensorFlow needed). Keras layouts: Conv2D kernels are
(kh, kw, in, out), depthwise kernels (kh, kw, in, multiplier), pointwise (1, 1, in, out).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import h5py
import numpy as np
import torch

from app.pipeline.classify import MiniXception


def _weights(f: h5py.File, layer: str) -> dict[str, np.ndarray]:
    group = f["model_weights"][layer]
    out: dict[str, np.ndarray] = {}
    group.visititems(
        lambda name, obj: (
            out.__setitem__(name.split("/")[-1].split(":")[0], obj[()]) if isinstance(obj, h5py.Dataset) else None
        )
    )
    return out


def _conv(w: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(w.transpose(3, 2, 0, 1)))


def _depthwise(w: np.ndarray) -> torch.Tensor:
    kh, kw, cin, mult = w.shape
    return torch.from_numpy(np.ascontiguousarray(w.transpose(2, 3, 0, 1).reshape(cin * mult, 1, kh, kw)))


def _bn(state: dict[str, torch.Tensor], prefix: str, w: dict[str, np.ndarray]) -> None:
    state[f"{prefix}.weight"] = torch.from_numpy(w["gamma"])
    state[f"{prefix}.bias"] = torch.from_numpy(w["beta"])
    state[f"{prefix}.running_mean"] = torch.from_numpy(w["moving_mean"])
    state[f"{prefix}.running_var"] = torch.from_numpy(w["moving_variance"])
    state[f"{prefix}.num_batches_tracked"] = torch.tensor(0)


def convert(hdf5: Path) -> dict[str, torch.Tensor]:
    """Keras layer names follow the build order of the original model (see its model_config)."""
    state: dict[str, torch.Tensor] = {}
    with h5py.File(hdf5, "r") as f:
        state["conv1.weight"] = _conv(_weights(f, "conv2d_1")["kernel"])
        _bn(state, "bn1", _weights(f, "batch_normalization_1"))
        state["conv2.weight"] = _conv(_weights(f, "conv2d_2")["kernel"])
        _bn(state, "bn2", _weights(f, "batch_normalization_2"))
        for i in range(4):
            p = f"blocks.{i}"
            state[f"{p}.shortcut.weight"] = _conv(_weights(f, f"conv2d_{3 + i}")["kernel"])
            _bn(state, f"{p}.shortcut_bn", _weights(f, f"batch_normalization_{3 + 3 * i}"))
            for j, sep in ((1, 1 + 2 * i), (2, 2 + 2 * i)):
                w = _weights(f, f"separable_conv2d_{sep}")
                state[f"{p}.sep{j}.depthwise.weight"] = _depthwise(w["depthwise_kernel"])
                state[f"{p}.sep{j}.pointwise.weight"] = _conv(w["pointwise_kernel"])
                _bn(state, f"{p}.bn{j}", _weights(f, f"batch_normalization_{3 + 3 * i + j}"))
        head = _weights(f, "conv2d_7")
        state["head.weight"] = _conv(head["kernel"])
        state["head.bias"] = torch.from_numpy(head["bias"])
    net = MiniXception()
    net.load_state_dict(state, strict=True)  # proves every tensor has its place and shape
    return {k: v.contiguous() for k, v in net.state_dict().items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("hdf5", type=Path)
    parser.add_argument("out", type=Path)
    args = parser.parse_args()
    torch.save(convert(args.hdf5), args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} KB)")


if __name__ == "__main__":
    main()
