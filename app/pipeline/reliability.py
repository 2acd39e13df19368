"""How far one face reading can be trusted: P(its valence is right), from what predicts its error.

The model is a logistic regression on a few features of the reading: the face's height, the crop's
sharpness, the detector's score and the classifier's confidence (top probability, margin to the
second, entropy, top valence mass). Its coefficients are fitted per emotion model on labelled
walkthroughs (``python -m benchmarks.reliability --model NAME``) and shipped as
``app/assets/models/reliability-NAME.json``; a registered model (``$GROUPMOOD_MODELS_DIR/NAME.pt``)
may have its fit beside it (``reliability-NAME.json`` there); a model without one uses
``reliability-default.json``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import numpy.typing as npt

from app.pipeline.assets import ASSETS
from app.pipeline.model_store import sidecar
from app.pipeline.models import models_dir
from app.pipeline.types import EMOTIONS, VALENCE_OF, VALENCES

FEATURES: tuple[str, ...] = ("log2_height", "log_sharpness", "score", "p_max", "margin", "entropy", "valence_max")

_VALENCE_INDEX = np.asarray([VALENCES.index(VALENCE_OF[e]) for e in EMOTIONS])

Floats = npt.NDArray[np.float64]


def reading_features(heights: Floats, sharpness: Floats, scores: Floats, probs: Floats) -> Floats:
    """(n, len(FEATURES)) features of n readings; ``probs`` is (n, 7) in EMOTIONS order."""
    p = np.clip(np.asarray(probs, dtype=np.float64), 1e-9, 1.0)
    top2 = np.sort(p, axis=1)[:, -2:]
    valence = np.zeros((len(p), len(VALENCES)))
    for k in range(len(VALENCES)):
        valence[:, k] = p[:, k == _VALENCE_INDEX].sum(axis=1)
    return np.column_stack(
        [
            np.log2(np.maximum(np.asarray(heights, dtype=np.float64), 1.0)),
            np.log1p(np.maximum(np.asarray(sharpness, dtype=np.float64), 0.0)),
            np.asarray(scores, dtype=np.float64),
            top2[:, 1],
            top2[:, 1] - top2[:, 0],
            -(p * np.log(p)).sum(axis=1) / np.log(len(EMOTIONS)),
            valence.max(axis=1),
        ]
    )


@dataclass(frozen=True, slots=True)
class ReliabilityModel:
    """Logistic regression on standardised features; ``predict`` gives values in (0, 1)."""

    model: str
    mean: tuple[float, ...]
    scale: tuple[float, ...]
    coef: tuple[float, ...]
    intercept: float
    features: tuple[str, ...] = FEATURES

    def predict(self, features: Floats) -> Floats:
        z = (np.asarray(features, dtype=np.float64) - np.asarray(self.mean)) / np.asarray(self.scale)
        logit = z @ np.asarray(self.coef) + self.intercept
        out: Floats = 1.0 / (1.0 + np.exp(-np.clip(logit, -30.0, 30.0)))
        return out

    def to_json(self, **extra: object) -> str:
        doc = {
            "model": self.model,
            "features": list(self.features),
            "mean": list(self.mean),
            "scale": list(self.scale),
            "coef": list(self.coef),
            "intercept": self.intercept,
            **extra,
        }
        return json.dumps(doc, indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str) -> ReliabilityModel:
        doc = json.loads(text)
        features = tuple(doc["features"])
        if features != FEATURES:
            raise ValueError(f"reliability file has features {features}, this version expects {FEATURES}")
        return cls(
            doc["model"],
            tuple(doc["mean"]),
            tuple(doc["scale"]),
            tuple(doc["coef"]),
            float(doc["intercept"]),
            features,
        )


def reliability_path(model: str, folder: Path = ASSETS / "models") -> Path:
    """The shipped file for an emotion model name (or a model file's stem)."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(model).stem if model.endswith(".pt") else model)
    return folder / f"reliability-{stem}.json"


def load_reliability(model: str) -> ReliabilityModel:
    """The model's own reliability fit (beside the registered models, else shipped), else its
    parent's (a site adapter's, named in its ``NAME.json``), else the default one."""
    names = [model]
    parent = (sidecar(models_dir(), model) or {}).get("parent")
    if isinstance(parent, str) and parent != model:
        names.append(parent)
    paths = [p for name in names for p in (reliability_path(name, models_dir()), reliability_path(name))]
    for path in [*paths, reliability_path("default")]:
        if path.is_file():
            return _read_reliability(path)
    raise FileNotFoundError(reliability_path("default"))


@lru_cache(maxsize=8)
def _read_reliability(path: Path) -> ReliabilityModel:
    return ReliabilityModel.from_json(path.read_text(encoding="utf-8"))


def fit_logistic(
    x: Floats, y: npt.NDArray[np.bool_], *, l2: float = 1e-2, nonnegative: Sequence[int] = (), iterations: int = 50
) -> tuple[Floats, Floats, Floats, float]:
    """Newton-fitted L2 logistic regression on standardised x: (mean, scale, coef, intercept).

    Coefficients listed in ``nonnegative`` are clipped at 0 (then the rest refitted), so that, for
    example, reliability never falls as a face gets bigger.
    """
    mean, scale = x.mean(axis=0), x.std(axis=0)
    scale[scale == 0] = 1.0
    z = np.column_stack([(x - mean) / scale, np.ones(len(x))])
    target = y.astype(np.float64)
    free = np.ones(z.shape[1], dtype=bool)
    w = np.zeros(z.shape[1])
    for _ in range(2):
        w = np.zeros(z.shape[1])
        zf = z[:, free]
        wf = np.zeros(zf.shape[1])
        penalty = np.full(zf.shape[1], l2)
        penalty[-1] = 0.0  # no penalty on the intercept
        for _ in range(iterations):
            p = 1.0 / (1.0 + np.exp(-np.clip(zf @ wf, -30, 30)))
            grad = zf.T @ (p - target) / len(z) + penalty * wf
            hess = (zf * (p * (1 - p))[:, None]).T @ zf / len(z) + np.diag(penalty + 1e-9)
            step = np.linalg.solve(hess, grad)
            wf -= step
            if np.abs(step).max() < 1e-8:
                break
        w[free] = wf
        negative = [i for i in nonnegative if w[i] < 0]
        if not negative:
            break
        free[negative] = False
    return mean, scale, w[:-1], float(w[-1])
