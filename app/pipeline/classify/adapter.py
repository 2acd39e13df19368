"""A site adapter: a parent model's reading, re-mapped for one site (``groupmood adapt``).

The file (format ``groupmood.adapter/1``) is a ``torch.save`` dict that ``weights_only=True`` loads:
``{"format", "name", "parent", "W", "b", "meta"}``. ``parent`` is a bundled or registered model
*name* (or several joined by ``+``), never a path; an adapter's parent is never an adapter. The
adapted reading of a face is ``softmax(W z + b)`` where ``z`` are the parent's log-probabilities.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from app.pipeline.models import BUNDLED, REGISTERED_NAME, ModelError
from app.pipeline.protocols import EmotionClassifier
from app.pipeline.types import EMOTIONS, Image

ADAPTER_FORMAT = "groupmood.adapter/1"
#: the parent's probabilities are floored here before their log is taken (as the ensemble does)
LOG_FLOOR = 1e-6

Floats = npt.NDArray[np.float64]


def log_probs(probs: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """A model's probabilities -> the log-probabilities an adapter reads (floored at LOG_FLOOR)."""
    p = np.maximum(np.asarray(probs, dtype=np.float64), LOG_FLOOR)
    out: npt.NDArray[np.float32] = np.log(p / p.sum(axis=-1, keepdims=True)).astype(np.float32)
    return out


def adapted_probs(W: npt.ArrayLike, b: npt.ArrayLike, z: npt.ArrayLike) -> Floats:
    """``softmax(W z + b)`` row by row: (n, 7) log-probabilities -> (n, 7) probabilities."""
    logits = np.asarray(z, dtype=np.float64) @ np.asarray(W, dtype=np.float64).T + np.asarray(b, dtype=np.float64)
    logits -= logits.max(axis=1, keepdims=True)
    p = np.exp(logits)
    out: Floats = p / p.sum(axis=1, keepdims=True)
    return out


class AdaptedClassifier:
    """The parent classifier's reading of each crop, passed through the site adapter."""

    labels = EMOTIONS

    def __init__(self, parent: EmotionClassifier, W: npt.ArrayLike, b: npt.ArrayLike, *, name: str) -> None:
        self.W = np.asarray(W, dtype=np.float64)
        self.b = np.asarray(b, dtype=np.float64)
        k = len(EMOTIONS)
        if self.W.shape != (k, k) or self.b.shape != (k,):
            raise ModelError(f"adapter {name}: W must be {k}x{k} and b {k} long, got {self.W.shape} and {self.b.shape}")
        if tuple(parent.labels) != EMOTIONS:
            raise ModelError(f"adapter {name}: its parent {parent.name} must answer the seven labels {EMOTIONS}")
        self.parent = parent
        self.name = name
        self.batch_size = parent.batch_size

    def predict(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        if not crops:
            return np.empty((0, len(EMOTIONS)), np.float32)
        out: npt.NDArray[np.float32] = adapted_probs(self.W, self.b, log_probs(self.parent.predict(crops))).astype(
            np.float32
        )
        return out


@dataclass(frozen=True)
class AdapterFile:
    name: str
    parent: str
    W: Floats
    b: Floats
    meta: dict[str, Any]


def check_parent(parent: str, *, adapter: str) -> str:
    """An adapter's parent as its file may name it: bundled or registered names joined by ``+``, never a path."""
    for member in parent.split("+"):
        if member in BUNDLED:
            continue
        if not REGISTERED_NAME.fullmatch(member) or member.endswith(".pt"):
            raise ModelError(
                f"adapter {adapter}: its parent {parent!r} must be a model name (bundled or registered), "
                "not a path; adapt again from a named model"
            )
    return parent


def save_adapter(
    path: Path, *, name: str, parent: str, W: npt.ArrayLike, b: npt.ArrayLike, meta: dict[str, Any]
) -> None:
    """Write an adapter file atomically (a reader never sees half a file)."""
    check_parent(parent, adapter=name)
    blob = {
        "format": ADAPTER_FORMAT,
        "name": name,
        "parent": parent,
        "W": torch.as_tensor(np.asarray(W, dtype=np.float32)),
        "b": torch.as_tensor(np.asarray(b, dtype=np.float32)),
        "meta": meta,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(blob, tmp)
    tmp.replace(path)


def parse_adapter(blob: dict[str, Any], path: Path) -> AdapterFile:
    """A loaded ``groupmood.adapter/1`` dict -> its parts; ModelError saying what is wrong."""
    fix = "adapt the site again (groupmood adapt --site NAME) or remove the model (groupmood models remove NAME)"
    try:
        name, parent = str(blob.get("name") or path.stem), blob["parent"]
        W, b = blob["W"], blob["b"]
    except KeyError as exc:
        raise ModelError(f"{path}: a broken adapter file (no {exc.args[0]!r}); {fix}") from None
    if not isinstance(parent, str) or not isinstance(W, torch.Tensor) or not isinstance(b, torch.Tensor):
        raise ModelError(f"{path}: a broken adapter file (parent, W or b of the wrong type); {fix}")
    k = len(EMOTIONS)
    if tuple(W.shape) != (k, k) or tuple(b.shape) != (k,):
        raise ModelError(f"{path}: a broken adapter file (W is {tuple(W.shape)}, b {tuple(b.shape)}); {fix}")
    meta = blob.get("meta") or {}
    return AdapterFile(name, check_parent(parent, adapter=name), W.double().numpy(), b.double().numpy(), dict(meta))


def holds_adapter(classifier: EmotionClassifier) -> bool:
    """Whether a classifier is, or is made of, an adapter (an adapter's parent must not be)."""
    if isinstance(classifier, AdaptedClassifier):
        return True
    return any(holds_adapter(m) for m in getattr(classifier, "members", ()))
