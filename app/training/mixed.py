"""Training on labelled photos and FER2013 together: two sources, one network, each source's faults handled.

The photos (faces-dev, faces-extra: colour, LFW-style crops and film stills, people with names) and
FER2013 (40k grey 48x48 web faces, 16k of them negative, with noisy labels, disgust augmented about
x9 by its re-sharer) are kept as separate :class:`Pool` s. Each batch draws a fixed share from each
pool; every sample's loss is weighed by its class (square-root inverse frequency over both pools,
so negatives are not bought with neutrals) and by its pool's sample weight (FER2013's augmented
disgust copies count a fraction each), and FER2013's targets are label-smoothed (its labels are
noisy). Photos are also shown grey and at low resolution, FER2013 faces upsampled, blurred and
shrunk as a far face on a robot's camera is (:func:`show_photo`, :func:`show_fer`).
"""

from __future__ import annotations

import hashlib
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from app.pipeline.classify import PREPROCESS, _prepare
from app.pipeline.types import EMOTIONS, VALENCE_OF, Image
from app.training.augment import augment
from app.training.data import canonical_label
from app.training.train import TrainConfig, _build, _set_mode, _trainable

#: FER2013's own disgust faces (547 in all; the re-shared arrays hold about 9x as many)
FER_DISGUST_ORIGINAL = 547
#: the side FER2013's 48 px faces are upsampled to before augmentation (the networks read 64 / 112)
FER_SHOW_PX = 96


@dataclass
class Pool:
    """One source's crops (uint8, BGR or grey), labels (indices into EMOTIONS) and per-sample weights."""

    name: str
    crops: list[Image]
    y: npt.NDArray[np.int64]
    weight: npt.NDArray[np.float64]
    #: label smoothing of this source's targets (0: hard labels)
    smoothing: float = 0.0
    #: how a crop is shown in training (augmentation); identity at evaluation
    show: Callable[[Image, np.random.Generator], Image] = field(default=lambda c, _rng: c)

    def __len__(self) -> int:
        return len(self.y)


@dataclass(frozen=True)
class FerSplits:
    train: tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]
    validation: tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]
    test: tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]
    dropped: dict[str, int]


def load_fer(path: Path) -> FerSplits:
    """FER2013's arrays by its own split, cleaned: blank images dropped, exact duplicates kept once
    (the test copy wins, then validation: no training face is also a test face)."""
    data = np.load(path, allow_pickle=False)
    images, labels, splits = data["images"], data["label"], data["split"]
    y = np.array([EMOTIONS.index(canonical_label(str(lab)) or "neutral") for lab in labels], np.int64)
    seen: set[bytes] = set()
    keep: dict[str, list[int]] = {"train": [], "validation": [], "test": []}
    dropped = {"blank": 0, "duplicate": 0}
    for name in ("test", "validation", "train"):
        for i in np.flatnonzero(splits == name):
            img = images[i]
            if float(img.std()) < 2.0:
                dropped["blank"] += 1
                continue
            digest = hashlib.blake2b(img.tobytes(), digest_size=16).digest()
            if digest in seen:
                dropped["duplicate"] += 1
                continue
            seen.add(digest)
            keep[name].append(int(i))
    part = {name: (images[idx], y[idx]) for name, idx in ((n, np.asarray(v, np.int64)) for n, v in keep.items())}
    return FerSplits(part["train"], part["validation"], part["test"], dropped)


def fer_weights(y: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """Per-sample weights for FER2013 training faces: each augmented disgust copy counts a share of
    one of FER2013's own disgust faces (the whole class weighs about what the dataset had, times 2:
    the copies are not all the same face), every other face 1."""
    w = np.ones(len(y), np.float64)
    disgust = y == EMOTIONS.index("disgust")
    if disgust.any():
        w[disgust] = min(1.0, 2 * FER_DISGUST_ORIGINAL * 0.8 / int(disgust.sum()))
    return w


def show_photo(grey_p: float = 0.25, scene_p: float = 0.0) -> Callable[[Image, np.random.Generator], Image]:
    """A colour photo as the robot's camera may show it: the engine's augmentation (distance, blur,
    JPEG, light, tilt), and grey with probability ``grey_p`` (some cameras, low light)."""

    def show(crop: Image, rng: np.random.Generator) -> Image:
        out = augment(crop, rng, scene_p, 0.2)
        if out.ndim == 3 and rng.random() < grey_p:
            out = cv2.cvtColor(cv2.cvtColor(out, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
        return out

    return show


def show_fer(far_p: float = 0.5) -> Callable[[Image, np.random.Generator], Image]:
    """A FER2013 face upsampled to :data:`FER_SHOW_PX` as the engine upsamples a far face, then with
    probability ``far_p`` shrunk to 16-40 px and blurred (a face metres away), then the engine's
    augmentation."""

    def show(crop: Image, rng: np.random.Generator) -> Image:
        out = cv2.resize(crop, (FER_SHOW_PX, FER_SHOW_PX), interpolation=cv2.INTER_LINEAR)
        if rng.random() < far_p:
            side = int(rng.uniform(16, 40))
            small = cv2.resize(out, (side, side), interpolation=cv2.INTER_AREA)
            out = cv2.resize(small, (FER_SHOW_PX, FER_SHOW_PX), interpolation=cv2.INTER_LINEAR)
            out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.4, 1.5))
        out = augment(out, rng, 0.0, 0.2)
        return cv2.cvtColor(out, cv2.COLOR_GRAY2BGR) if out.ndim == 2 else out

    return show


def class_weights(pools: Sequence[Pool], power: float = 0.5) -> npt.NDArray[np.float64]:
    """(inverse class frequency) ** ``power`` over every pool's weighted counts, mean 1 over the
    classes present: 0.5 lifts the rare negatives without making neutral the cheapest mistake."""
    counts = np.zeros(len(EMOTIONS))
    for pool in pools:
        counts += np.bincount(pool.y, weights=pool.weight, minlength=len(EMOTIONS))
    w = np.where(counts > 0, (counts.sum() / (len(EMOTIONS) * np.maximum(counts, 1e-9))) ** power, 0.0)
    return np.asarray(w / w[counts > 0].mean(), np.float64)


@dataclass(frozen=True)
class MixConfig:
    #: share of each batch drawn from each pool, by pool name (the rest of the batch: the first pool)
    shares: dict[str, float]
    steps_per_epoch: int = 150
    epochs: int = 12
    batch_size: int = 48
    lr: float = 1e-4
    patience: int = 3
    seed: int = 0
    class_power: float = 0.5
    max_minutes: float | None = None
    threads: int = 1
    #: start from this model file (e.g. a fine-tuned twin) instead of the bundled weights
    init: Path | None = None


def _soft_loss(logits: torch.Tensor, y: torch.Tensor, smoothing: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted cross-entropy against label-smoothed targets (each sample its own smoothing)."""
    logp = torch.log_softmax(logits, dim=1)
    k = logits.shape[1]
    target = torch.nn.functional.one_hot(y, k).float() * (1 - smoothing[:, None]) + smoothing[:, None] / k
    per = -(target * logp).sum(dim=1)
    return (per * weight).sum() / weight.sum().clamp_min(1e-9)


@torch.no_grad()
def predict(net: nn.Module, crops: Sequence[Image], preprocess: dict[str, object], chunk: int = 128) -> np.ndarray:
    """Softmax probabilities of ``crops`` (eval mode)."""
    _set_mode(net, False)
    out = [
        torch.softmax(net(_prepare(crops[i : i + chunk], preprocess)), 1).numpy() for i in range(0, len(crops), chunk)
    ]
    return np.concatenate(out) if out else np.empty((0, len(EMOTIONS)), np.float32)


def accuracy(probs: np.ndarray, y: Sequence[int]) -> tuple[float, float]:
    """7-class and valence accuracy."""
    pred = probs.argmax(1)
    seven = float(np.mean(pred == np.asarray(y))) if len(y) else 0.0
    val = float(np.mean([VALENCE_OF[EMOTIONS[p]] is VALENCE_OF[EMOTIONS[t]] for p, t in zip(pred, y, strict=True)]))
    return seven, val


def fit_mixed(
    backbone: str,
    pools: Sequence[Pool],
    validation: dict[str, tuple[list[Image], npt.NDArray[np.int64]]],
    config: MixConfig,
    *,
    log: Callable[[str], None] = lambda s: print(s, file=sys.stderr, flush=True),
) -> tuple[nn.Module, list[dict[str, float]], int]:
    """Fine-tune every layer of ``backbone`` (from its bundled weights or ``config.init``) on ``pools``; after each
    epoch, the mean over ``validation``'s sources of their (unweighted, unsmoothed) loss picks the
    best epoch, whose weights are returned with the history."""
    torch.set_num_threads(config.threads)
    started = time.monotonic()
    net = _build(TrainConfig(backbone=backbone, freeze_backbone=False), EMOTIONS)
    if config.init is not None:  # continue from a fine-tuned model file (its 7 labels, same arch)
        blob = torch.load(config.init, map_location="cpu", weights_only=True)
        if blob.get("arch") != backbone or tuple(blob.get("labels", ())) != EMOTIONS:
            raise ValueError(f"{config.init}: not a 7-label {backbone} model file")
        net.load_state_dict(blob["state_dict"])
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    preprocess = PREPROCESS[backbone]
    optimiser = torch.optim.Adam(_trainable(net, False), lr=config.lr)
    cw = class_weights(pools, config.class_power)
    log(f"class weights {dict(zip(EMOTIONS, np.round(cw, 2), strict=True))}")
    counts = {p.name: max(1, round(config.batch_size * config.shares.get(p.name, 0.0))) for p in pools[1:]}
    counts[pools[0].name] = max(1, config.batch_size - sum(counts.values()))
    history: list[dict[str, float]] = []
    best: tuple[float, int, dict[str, torch.Tensor]] | None = None
    for epoch in range(1, config.epochs + 1):
        _set_mode(net, True)
        running = 0.0
        for _ in range(config.steps_per_epoch):
            crops, ys, smooth, weights = [], [], [], []
            for pool in pools:
                idx = rng.integers(0, len(pool), counts[pool.name])
                crops += [pool.show(pool.crops[i], rng) for i in idx]
                ys += pool.y[idx].tolist()
                smooth += [pool.smoothing] * len(idx)
                weights += (pool.weight[idx] * cw[pool.y[idx]]).tolist()
            logits = net(_prepare(crops, preprocess))
            loss = _soft_loss(
                logits, torch.tensor(ys), torch.tensor(smooth), torch.tensor(weights, dtype=torch.float32)
            )
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            running += float(loss.detach())
        row: dict[str, float] = {"epoch": epoch, "train_loss": running / config.steps_per_epoch}
        losses = []
        for name, (vcrops, vy) in validation.items():
            probs = predict(net, vcrops, preprocess)
            nll = float(-np.mean(np.log(np.maximum(probs[np.arange(len(vy)), vy], 1e-7))))
            seven, val = accuracy(probs, vy.tolist())
            row |= {f"{name}_loss": nll, f"{name}_acc": seven, f"{name}_valence": val}
            losses.append(nll)
        row["val_loss"] = float(np.mean(losses))
        row["seconds"] = time.monotonic() - started
        history.append(row)
        log(" ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
        if best is None or row["val_loss"] < best[0]:
            best = (row["val_loss"], epoch, {k: v.detach().clone() for k, v in net.state_dict().items()})
        elif epoch - best[1] >= config.patience:
            break
        if config.max_minutes is not None and time.monotonic() - started > 60 * config.max_minutes:
            break
    assert best is not None
    net.load_state_dict(best[2])
    return net, history, best[1]
