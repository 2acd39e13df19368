"""The arithmetic of a site adapter: fitting ``softmax(W z + b)`` on the parent's log-probabilities,
and scoring readings on labels that may be emotions or valences (numpy + torch, nothing else).

A label is one of the 7 emotions or one of the 3 valences; each becomes a 0/1 mask over the 7
emotions (the emotion itself, or the emotions of that valence), and its loss is ``-log`` of the
probability mass the adapter puts on the mask.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from app.pipeline.labels import LABELS as LABEL_NAMES
from app.pipeline.types import EMOTIONS, VALENCE_OF, VALENCES

Floats = npt.NDArray[np.float64]
Ints = npt.NDArray[np.int64]

#: what a site label may be: an emotion, or (when staff can only tell that much) a valence
VALENCE_NAMES: tuple[str, ...] = tuple(v.value for v in VALENCES)
#: "neutral" is both an emotion and a valence: it is taken as the emotion (as app.pipeline.labels does)
LABELS: tuple[str, ...] = LABEL_NAMES
#: the valence index (in VALENCES order) of each emotion, in EMOTIONS order
EMOTION_VALENCE = np.asarray([VALENCES.index(VALENCE_OF[e]) for e in EMOTIONS], dtype=np.int64)


def label_mask(label: str) -> Floats:
    """The 7 emotions a label allows: itself, or all the emotions of a valence."""
    if label in EMOTIONS:
        return np.asarray([float(e == label) for e in EMOTIONS])
    if label in VALENCE_NAMES:
        allowed: Floats = (EMOTION_VALENCE == VALENCE_NAMES.index(label)).astype(np.float64)  # noqa: SIM300
        return allowed
    raise ValueError(f"label {label!r} is not one of {', '.join(LABELS)}")


def label_valence(label: str) -> int:
    """The valence index (VALENCES order) a label names."""
    if label in EMOTIONS:
        return int(EMOTION_VALENCE[EMOTIONS.index(label)])
    return VALENCE_NAMES.index(label)


@dataclass(frozen=True)
class FitData:
    """What one fit sees: log-probabilities, label masks and each row's weight in the loss."""

    z: Floats  # (n, 7)
    mask: Floats  # (n, 7)
    weight: Floats  # (n,), summing to the data's share of the loss


def row_weights(masks: Floats, *, balance: bool) -> Floats:
    """Weights summing to 1: equal, or (``balance``) each valence's labels sharing an equal part, so
    the fit aims at the balanced valence accuracy it is judged by (a site of mostly neutral faces
    would otherwise teach the adapter to say neutral)."""
    n = len(masks)
    if not balance:
        return np.full(n, 1.0 / n)
    valence = EMOTION_VALENCE[masks.argmax(axis=1)]  # a label's emotions share one valence
    counts = np.bincount(valence, minlength=len(VALENCES)).astype(np.float64)
    w = 1.0 / counts[valence]
    out: Floats = w / w.sum()
    return out


def fit_data(
    site_z: Floats,
    site_masks: Floats,
    anchor_z: Floats | None,
    anchor_masks: Floats | None,
    site_weight: float,
    *,
    balance: bool = True,
) -> FitData:
    """Site rows weighted to ``site_weight`` in total, anchor rows to 1 in total (site alone: 1)."""
    site_w = row_weights(site_masks, balance=balance)
    if anchor_z is None or anchor_masks is None or not len(anchor_z):
        return FitData(site_z, site_masks, site_w)
    return FitData(
        np.concatenate([site_z, anchor_z]),
        np.concatenate([site_masks, anchor_masks]),
        np.concatenate([site_weight * site_w, row_weights(anchor_masks, balance=balance)]),
    )


def fit(data: FitData, *, l2: float, bias_only: bool = False, iterations: int = 100) -> tuple[Floats, Floats]:
    """W (7x7) and b (7,) minimising the weighted masked log-loss + ``l2`` (|W - I|^2 + |b|^2),
    full-batch L-BFGS from (I, 0); ``bias_only`` keeps W = I (7 parameters, for few labels)."""
    k = len(EMOTIONS)
    z = torch.from_numpy(data.z)
    log_mask = torch.from_numpy(np.where(data.mask > 0, 0.0, -np.inf))
    weight = torch.from_numpy(data.weight)
    eye = torch.eye(k, dtype=torch.float64)
    dW = torch.zeros((k, k), dtype=torch.float64, requires_grad=not bias_only)
    b = torch.zeros(k, dtype=torch.float64, requires_grad=True)
    params = [b] if bias_only else [dW, b]
    opt = torch.optim.LBFGS(params, lr=1.0, max_iter=iterations, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        opt.zero_grad()
        logits = z @ (eye + dW).T + b
        nll = torch.logsumexp(logits, dim=1) - torch.logsumexp(logits + log_mask, dim=1)
        loss = (weight * nll).sum() + l2 * ((dW**2).sum() + (b**2).sum())
        loss.backward()  # type: ignore[no-untyped-call]
        return loss

    with torch.enable_grad():
        opt.step(closure)  # type: ignore[no-untyped-call]
    return (eye + dW).detach().numpy().copy(), b.detach().numpy().copy()


@dataclass(frozen=True)
class Readings:
    """Per face: whether a model's reading is right, for the valence and (7-class labels) the emotion."""

    valence_true: Ints  # (n,) valence index of the label
    valence_right: npt.NDArray[np.bool_]
    emotion_labelled: npt.NDArray[np.bool_]  # the label is an emotion, not only a valence
    emotion_right: npt.NDArray[np.bool_]


def readings(probs: Floats, labels: Sequence[str]) -> Readings:
    """A face is read as its top emotion, and that emotion's valence (as the dashboard shows it)."""
    top = probs.argmax(axis=1)
    true_v = np.asarray([label_valence(label) for label in labels], dtype=np.int64)
    is_emotion = np.asarray([label in EMOTIONS for label in labels], dtype=bool)
    true_e = np.asarray([EMOTIONS.index(label) if label in EMOTIONS else -1 for label in labels], dtype=np.int64)
    return Readings(true_v, EMOTION_VALENCE[top] == true_v, is_emotion, (top == true_e) & is_emotion)


def balanced(valence_true: Ints, right: npt.NDArray[np.bool_]) -> float:
    """Mean recall over the valences present (a site of neutral faces is not won by saying neutral)."""
    recalls = [float(right[valence_true == v].mean()) for v in range(len(VALENCES)) if (valence_true == v).any()]
    return float(np.mean(recalls)) if recalls else 0.0


def bootstrap_gain(
    groups: Ints,
    valence_true: Ints,
    parent_right: npt.NDArray[np.bool_],
    adapted_right: npt.NDArray[np.bool_],
    *,
    rounds: int,
    seed: int,
) -> Floats:
    """The gain in balanced valence accuracy (adapted - parent) on ``rounds`` resamples of the groups
    (people): the same resample scores both models (a paired bootstrap)."""
    _, g = np.unique(groups, return_inverse=True)
    n_groups, n_val = int(g.max()) + 1, len(VALENCES)
    total = np.zeros((n_groups, n_val))
    hits = {name: np.zeros((n_groups, n_val)) for name in ("parent", "adapted")}
    np.add.at(total, (g, valence_true), 1.0)
    np.add.at(hits["parent"], (g, valence_true), parent_right.astype(np.float64))
    np.add.at(hits["adapted"], (g, valence_true), adapted_right.astype(np.float64))
    rng = np.random.default_rng(seed)
    counts = rng.multinomial(n_groups, np.full(n_groups, 1.0 / n_groups), size=rounds).astype(np.float64)
    seen = counts @ total  # (rounds, 3)
    present = seen > 0
    n_present = np.maximum(present.sum(axis=1), 1)
    recall = {k: np.where(present, (counts @ h) / np.maximum(seen, 1.0), 0.0) for k, h in hits.items()}
    out: Floats = (recall["adapted"].sum(axis=1) - recall["parent"].sum(axis=1)) / n_present
    return out
