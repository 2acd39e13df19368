"""Several emotion models read each face; their answers are combined (``a+b`` model names)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from app.pipeline.protocols import EmotionClassifier
from app.pipeline.types import EMOTIONS, Image

#: how model names are joined into an ensemble's name: ``faceapi-ft+minixception-ft``
JOIN = "+"


@runtime_checkable
class PreparedInput(Protocol):
    """A member whose input can be prepared once for every member with the same ``input_key``
    (app/pipeline/classify/runtime.py's TorchEmotionClassifier)."""

    @property
    def input_key(self) -> Any: ...

    def prepare(self, crops: Sequence[Image]) -> Any: ...

    def predict_prepared(self, batch: Any, n: int) -> npt.NDArray[np.float32]: ...


class EnsembleClassifier:
    """The normalised geometric mean of its members' probabilities (the mean of their log
    probabilities, each floored at 1e-6): a face is read as what all members find likely, so a
    member's bias (one towards neutral, another towards negative) is damped by the other's."""

    def __init__(self, members: Sequence[EmotionClassifier]) -> None:
        if len(members) < 2:
            raise ValueError("an ensemble needs at least two models")
        for m in members:
            if tuple(m.labels) != EMOTIONS:
                raise ValueError(f"{m.name}: an ensemble member must answer the seven labels {EMOTIONS}")
        self.members = tuple(members)
        self.name = JOIN.join(m.name for m in members)
        self.labels = EMOTIONS
        self.batch_size = min(m.batch_size for m in members)

    def predict(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        if not crops:
            return np.empty((0, len(EMOTIONS)), np.float32)
        logp: npt.NDArray[np.float64] = np.mean(
            [np.log(np.maximum(p, 1e-6)) for p in self._member_probs(crops)], axis=0
        )
        p = np.exp(logp - logp.max(axis=1, keepdims=True))
        out: npt.NDArray[np.float32] = (p / p.sum(axis=1, keepdims=True)).astype(np.float32)
        return out

    def _member_probs(self, crops: Sequence[Image]) -> list[npt.NDArray[np.float32]]:
        """Each member's probabilities; members that take the same input share its preparation."""
        prepared: dict[Any, Any] = {}
        out = []
        for m in self.members:
            if isinstance(m, PreparedInput):
                key = m.input_key
                if key not in prepared:
                    prepared[key] = m.prepare(crops)
                out.append(m.predict_prepared(prepared[key], len(crops)))
            else:
                out.append(m.predict(crops))
        return out
