"""``groupmood train``: fine-tune a face-emotion model on a labelled folder, on the CPU."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from app.pipeline.assets import FACEAPI_MANIFEST, MINIXCEPTION_WEIGHTS
from app.pipeline.classify import (
    FACEAPI_LABELS,
    PREPROCESS,
    FaceApiExpressionNet,
    MiniXception,
    VGGFace,
    _prepare,
    load_faceapi,
    save_model,
)
from app.pipeline.models import ModelError
from app.pipeline.types import EMOTIONS, Image
from app.training.augment import augment
from app.training.data import DatasetError, Folder, read_folder, split
from app.training.faces import FaceCropper
from app.training.metrics import confusion_png, curves_png, score


@dataclass(frozen=True)
class TrainConfig:
    backbone: str = "minixception"  # minixception | vggface | faceapi
    freeze_backbone: bool = True
    epochs: int = 20
    val_split: float = 0.18
    batch_size: int = 64
    lr: float | None = None  # default: 1e-3 for a frozen backbone, 3e-4 otherwise
    patience: int = 4
    seed: int = 0
    weights: str | None = None  # vggface: a VGG-Face port state dict (.pth)
    name: str | None = None
    #: loss weights by class: "balanced" (inverse frequency), "sqrt" (its square root) or "none"
    class_weights: str = "balanced"
    #: a frozen backbone's features are computed once, for the crop, its mirror and this many
    #: more augmented copies (faceapi, vggface)
    augmented_copies: int = 2
    #: stop after this many minutes (the best epoch so far is kept); None: no limit
    max_minutes: float | None = None
    #: share of training crops shown as the engine cuts faces from video frames (a tilted, tight
    #: window that may reach past the photo into a scene: app/training/augment.py)
    scene_p: float = 0.0
    #: share of training crops given sensor noise (Gaussian, sigma 2-8 grey levels)
    noise_p: float = 0.0


@dataclass(frozen=True)
class TrainReport:
    model: Path
    report_dir: Path
    labels: tuple[str, ...]
    epochs_run: int
    best_epoch: int
    val_accuracy: float
    val_valence_accuracy: float
    seconds: float


def _mirror(crop: Image) -> Image:
    return cv2.flip(crop, 1)


def _shrink(crop: Image, side: int) -> Image:
    """A crop no longer than ``side`` pixels (training keeps thousands in memory)."""
    h, w = crop.shape[:2]
    if max(h, w) <= side:
        return crop
    f = side / max(h, w)
    return cv2.resize(crop, (max(1, round(w * f)), max(1, round(h * f))), interpolation=cv2.INTER_AREA)


def _class_weights(labels: list[int], n_classes: int, kind: str = "balanced") -> torch.Tensor | None:
    if kind == "none":
        return None
    if kind not in ("balanced", "sqrt"):
        raise ModelError(f"unknown class weighting {kind!r}; use balanced, sqrt or none")
    counts = np.bincount(labels, minlength=n_classes).astype(np.float64)
    weights = counts.sum() / (n_classes * np.maximum(counts, 1))
    if kind == "sqrt":
        weights = np.sqrt(weights)
    return torch.tensor(weights / weights[counts > 0].mean(), dtype=torch.float32)


def _build(config: TrainConfig, labels: tuple[str, ...]) -> nn.Module:
    if config.backbone == "minixception":
        net = MiniXception(num_classes=len(labels))
        state = torch.load(MINIXCEPTION_WEIGHTS, map_location="cpu", weights_only=True)
        if labels == EMOTIONS:
            net.load_state_dict(state)  # start from the bundled FER2013 weights, head included
        else:  # another label set: keep the backbone, a fresh head
            net.load_state_dict({k: v for k, v in state.items() if not k.startswith("head.")}, strict=False)
        return net
    if config.backbone == "vggface":
        net = VGGFace(num_classes=len(labels))
        if config.weights:
            try:
                state = torch.load(config.weights, map_location="cpu", weights_only=True)
            except FileNotFoundError:
                raise ModelError(f"{config.weights}: no such VGG-Face weights file") from None
            except Exception as exc:
                raise ModelError(f"{config.weights}: not a PyTorch state dict ({type(exc).__name__})") from None
            net.load_backbone(state)
        elif config.freeze_backbone:
            raise ModelError(
                "--backbone vggface --freeze-backbone needs --weights PATH (the VGG-Face port's "
                "state dict): a frozen random backbone learns nothing"
            )
        return net
    if config.backbone == "faceapi":
        base = load_faceapi(FACEAPI_MANIFEST)
        net = FaceApiExpressionNet(num_classes=len(labels))
        state = base.state_dict()
        if set(labels) <= set(FACEAPI_LABELS):  # start from face-api's head, rows in the folder's order
            rows = [FACEAPI_LABELS.index(label) for label in labels]
            state["head.weight"], state["head.bias"] = state["head.weight"][rows], state["head.bias"][rows]
        else:
            state = {k: v for k, v in state.items() if not k.startswith("head.")}
        net.load_state_dict(state, strict=False)
        return net
    raise ModelError(f"unknown backbone {config.backbone!r}; use minixception, vggface or faceapi")


def _trainable(net: nn.Module, freeze: bool) -> list[nn.Parameter]:
    head = net.head
    for p in net.parameters():
        p.requires_grad = not freeze
    for p in head.parameters():
        p.requires_grad = True
    return [p for p in net.parameters() if p.requires_grad]


def _set_mode(net: nn.Module, training: bool) -> None:
    """Dropout follows ``training``; BatchNorm statistics stay as learnt on the large dataset."""
    net.train(training)
    for m in net.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.eval()


@dataclass
class Fitted:
    """A trained network (its best epoch's weights loaded) and how it got there."""

    net: nn.Module
    history: list[dict[str, float]]
    best_epoch: int
    #: the validation crops' predictions and the loss used, for the report
    val_predicted: list[int]


def train(data_dir: Path, out: Path, config: TrainConfig, *, quiet: bool = False) -> TrainReport:
    started = time.monotonic()
    folder: Folder = read_folder(data_dir)
    labels = folder.labels
    if len(labels) < 2:
        raise DatasetError(f"{data_dir}: needs at least two classes, found {list(labels)}")
    train_s, val_s = split(folder.samples, config.val_split, config.seed)
    if not train_s or not val_s:
        raise DatasetError(f"{data_dir}: too few groups of images to split {config.val_split:.0%} off for validation")
    cropper = FaceCropper()
    train_crops, bad_t = cropper.crops([s.path for s in train_s])
    val_crops, bad_v = cropper.crops([s.path for s in val_s])
    bad = set(bad_t + bad_v)
    train_y = [labels.index(s.label) for s in train_s if str(s.path) not in bad]
    val_y = [labels.index(s.label) for s in val_s if str(s.path) not in bad]
    fitted = fit(train_crops, train_y, val_crops, val_y, labels, config, quiet=quiet, started=started)
    net, history, best_epoch = fitted.net, fitted.history, fitted.best_epoch
    scores = score([labels[i] for i in val_y], [labels[i] for i in fitted.val_predicted], labels)
    report_dir = out.with_name(out.stem + ".report")
    report_dir.mkdir(parents=True, exist_ok=True)
    curves_png(history, report_dir / "curves.png")
    confusion_png(
        scores,
        f"validation, epoch {best_epoch}: {scores.accuracy:.1%} ({len(val_y)} faces)",
        report_dir / "confusion.png",
    )
    settings = {
        **asdict(config),
        "data": str(data_dir),
        "train_images": len(train_y),
        "val_images": len(val_y),
        "unreadable": sorted(bad),
        "counts": folder.counts(),
    }
    (report_dir / "metrics.json").write_text(
        json.dumps({"best_epoch": best_epoch, "history": history, "validation": scores.as_dict()}, indent=2)
    )
    (report_dir / "settings.json").write_text(json.dumps(settings, indent=2))
    (report_dir / "labels.txt").write_text("\n".join(labels) + "\n")
    name = config.name or out.stem
    save_model(
        out,
        net,
        arch=config.backbone,
        labels=labels,
        name=name,
        meta={"best_epoch": best_epoch, "val_accuracy": scores.accuracy, "settings": settings},
    )
    return TrainReport(
        out,
        report_dir,
        labels,
        len(history),
        best_epoch,
        scores.accuracy,
        scores.valence_accuracy,
        time.monotonic() - started,
    )


def fit(
    train_crops: list[Image],
    train_y: list[int],
    val_crops: list[Image],
    val_y: list[int],
    labels: tuple[str, ...],
    config: TrainConfig,
    *,
    quiet: bool = False,
    started: float | None = None,
) -> Fitted:
    """Fine-tune ``config.backbone`` on face crops (indices into ``labels``), early-stopped on the
    validation crops' loss; the best epoch's weights are kept."""
    started = time.monotonic() if started is None else started
    torch.set_num_threads(os.cpu_count() or 1)  # training has the machine to itself
    net = _build(config, labels)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    keep = max(128, int(PREPROCESS[config.backbone]["size"] * 1.5))
    train_crops, val_crops = [_shrink(c, keep) for c in train_crops], [_shrink(c, keep) for c in val_crops]
    preprocess = PREPROCESS[config.backbone]
    params = _trainable(net, config.freeze_backbone)
    optimiser = torch.optim.Adam(params, lr=config.lr or (1e-3 if config.freeze_backbone else 3e-4))
    loss_fn = nn.CrossEntropyLoss(weight=_class_weights(train_y, len(labels), config.class_weights))
    frozen_features = config.backbone in ("vggface", "faceapi") and config.freeze_backbone
    if frozen_features:  # the backbone never changes: its features once (mirrored and augmented copies too)
        feats_t = torch.cat(
            [_features(net, train_crops, preprocess, quiet), _features(net, train_crops, preprocess, quiet, _mirror)]
            + [
                _features(
                    net, train_crops, preprocess, quiet, lambda c: augment(c, rng, config.scene_p, config.noise_p)
                )
                for _ in range(config.augmented_copies)
            ]
        )
        train_y2 = train_y * (2 + config.augmented_copies)
        feats_v = _features(net, val_crops, preprocess, quiet)
    history: list[dict[str, float]] = []

    def out_of_time() -> bool:
        return config.max_minutes is not None and time.monotonic() - started > 60 * config.max_minutes

    best: tuple[float, int, dict[str, torch.Tensor]] | None = None
    bar = tqdm(range(1, config.epochs + 1), desc="training", unit="epoch", disable=quiet or None)
    for epoch in bar:
        _set_mode(net, True)
        order = rng.permutation(len(train_y2) if frozen_features else len(train_y))
        total = correct = 0
        running = 0.0
        for start in range(0, len(order), config.batch_size):
            if start and out_of_time():
                break  # the epoch is cut short; it is still validated
            idx = order[start : start + config.batch_size]
            if frozen_features:
                logits = net.head(feats_t[idx])
                y = torch.tensor([train_y2[i] for i in idx])
            else:
                batch = _prepare(
                    [augment(train_crops[i], rng, config.scene_p, config.noise_p) for i in idx], preprocess
                )
                logits = net(batch)
                y = torch.tensor([train_y[i] for i in idx])
            loss = loss_fn(logits, y)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            running += float(loss.detach()) * len(idx)
            correct += int((logits.argmax(1) == y).sum())
            total += len(idx)
        val_loss, val_acc, _ = _evaluate(
            net, val_crops, val_y, preprocess, loss_fn, feats_v if frozen_features else None
        )
        history.append(
            {
                "epoch": epoch,
                "train_loss": running / total,
                "train_acc": correct / total,
                "val_loss": val_loss,
                "val_acc": val_acc,
            }
        )
        bar.set_postfix(val_loss=f"{val_loss:.3f}", val_acc=f"{val_acc:.1%}")
        if bar.disable and not quiet:  # no terminal (a log file): a line an epoch instead of the bar
            print(
                f"epoch {epoch}: train loss {running / total:.3f}, val loss {val_loss:.3f}, val acc {val_acc:.1%} "
                f"({time.monotonic() - started:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
        if best is None or val_loss < best[0]:
            best = (val_loss, epoch, {k: v.detach().clone() for k, v in net.state_dict().items()})
        elif epoch - best[1] >= config.patience:
            break  # early stopping on validation loss
        if out_of_time():
            break  # keep the best epoch so far
    bar.close()
    assert best is not None
    net.load_state_dict(best[2])
    _, _, predicted = _evaluate(net, val_crops, val_y, preprocess, loss_fn, feats_v if frozen_features else None)
    return Fitted(net, history, best[1], predicted)


@torch.no_grad()
def _features(
    net: nn.Module,
    crops: list[Image],
    preprocess: dict[str, Any],
    quiet: bool,
    transform: Callable[[Image], Image] | None = None,
) -> torch.Tensor:
    """The backbone's features of ``crops`` (each transformed first, a chunk at a time)."""
    assert isinstance(net, VGGFace | FaceApiExpressionNet)
    net.eval()
    out = []
    for start in tqdm(range(0, len(crops), 32), desc="backbone features", disable=quiet or None, leave=False):
        chunk = crops[start : start + 32]
        out.append(net.features(_prepare([transform(c) for c in chunk] if transform else chunk, preprocess)))
    return torch.cat(out)


@torch.no_grad()
def _evaluate(
    net: nn.Module,
    crops: list[Image],
    y: list[int],
    preprocess: dict[str, Any],
    loss_fn: nn.Module,
    feats: torch.Tensor | None,
) -> tuple[float, float, list[int]]:
    _set_mode(net, False)
    logits = []
    for start in range(0, len(y), 128):
        if feats is not None:
            logits.append(net.head(feats[start : start + 128]))
        else:
            logits.append(net(_prepare(crops[start : start + 128], preprocess)))
    all_logits = torch.cat(logits)
    target = torch.tensor(y)
    predicted = all_logits.argmax(1)
    return float(loss_fn(all_logits, target)), float((predicted == target).float().mean()), predicted.tolist()
