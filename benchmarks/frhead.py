"""Fit a ``facerec`` emotion model: a linear head on the face recognition network's early layers
(app/pipeline/classify/facerec.py), on labelled photos seen as a robot's camera sees them.

    python -m benchmarks.frhead --heldout --out benchmarks/models/facerec-heldout.pt   # the held-out twin
    python -m benchmarks.frhead --everyone --out app/assets/models/facerec.pt          # every person

The photos are faces-dev and faces-extra (benchmarks.fertrain's crop cache: the biggest YuNet face,
margin 0.2). With ``--heldout`` only the training side of the benchmarks' split by person
(benchmarks.finetune: 30% of the people held out, seed 2022) is used; with ``--everyone`` every
photo. Each photo is seen as its bare box (the crop the engine cuts from a video frame) and
``--views`` times through the engine's training augmentation (app.training.augment: a scene crop
for half, distance down to 14-60 px, blur, JPEG, light, sensor noise for a fifth), a quarter of
them grey, half of them bare-boxed. The trunk is frozen: its pooled features are computed once,
then multinomial logistic regression (L-BFGS, square-root inverse class frequency weights, L2
``--l2`` on the standardised features; the standardisation is folded into the saved layer).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from app.pipeline.classify.facerec import DEFAULT_DEPTH, DEFAULT_GRID, FaceRecEmotionNet
from app.pipeline.classify.runtime import PREPROCESS, _prepare, save_model
from app.pipeline.identity import load_quantised
from app.pipeline.types import EMOTIONS, Image
from app.training.augment import augment
from app.training.mixed import fer_weights, load_fer, show_fer
from benchmarks.fertrain import DEFAULT_CACHE, held_out_split, photo_crops
from benchmarks.shared import shared_dir


def bare_box(crop: Image, margin: float = 0.2) -> Image:
    """The detector's box inside a crop cut with ``margin`` on each side."""
    h, w = crop.shape[:2]
    fh, fw = h / (1 + 2 * margin), w / (1 + 2 * margin)
    y0, x0 = int(round((h - fh) / 2)), int(round((w - fw) / 2))
    return crop[y0 : y0 + max(1, int(round(fh))), x0 : x0 + max(1, int(round(fw)))]


def grey(crop: Image) -> Image:
    return cv2.cvtColor(cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR) if crop.ndim == 3 else crop


def views(crop: Image, n: int, rng: np.random.Generator) -> list[Image]:
    """The bare box, then ``n`` augmented views of one labelled photo crop."""
    out = [bare_box(crop)]
    for _ in range(n):
        view = augment(crop, rng, scene_p=0.5, noise_p=0.2)
        if rng.random() < 0.25:
            view = grey(view)
        if rng.random() < 0.5:
            view = bare_box(view)
        out.append(view)
    return out


@torch.inference_mode()
def features(
    net: FaceRecEmotionNet, crops: list[Image], batch: int = 32, size: int = PREPROCESS["facerec"]["size"]
) -> np.ndarray:
    preprocess = {**PREPROCESS["facerec"], "size": size}
    parts = [net.features(_prepare(crops[k : k + batch], preprocess)).numpy() for k in range(0, len(crops), batch)]
    return np.concatenate(parts) if parts else np.empty((0, net.head.in_features), np.float32)


def fit_head(
    x: np.ndarray, y: np.ndarray, l2: float, sample_weight: np.ndarray | None = None, iterations: int = 300
) -> nn.Linear:
    """Multinomial logistic regression on standardised ``x``, folded back to raw features. Each
    sample counts ``sample_weight`` (default 1) times the square root of its class's inverse
    (weighted) frequency."""
    xt, yt = torch.tensor(x, dtype=torch.float32), torch.tensor(y)
    sw = torch.ones(len(y)) if sample_weight is None else torch.tensor(sample_weight, dtype=torch.float32)
    mu, sd = xt.mean(0), xt.std(0) + 1e-6
    xn = (xt - mu) / sd
    counts = torch.bincount(yt, weights=sw, minlength=len(EMOTIONS)).float().clamp(min=1)
    per_sample = ((counts.sum() / (len(EMOTIONS) * counts)) ** 0.5)[yt] * sw
    per_sample = per_sample / per_sample.mean()
    w = torch.zeros(x.shape[1], len(EMOTIONS), requires_grad=True)
    b = torch.zeros(len(EMOTIONS), requires_grad=True)
    opt = torch.optim.LBFGS([w, b], max_iter=iterations, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        opt.zero_grad()
        loss = (F.cross_entropy(xn @ w + b, yt, reduction="none") * per_sample).mean() + l2 * (w**2).sum()
        loss.backward()
        return loss

    opt.step(closure)  # type: ignore[no-untyped-call]
    layer = nn.Linear(x.shape[1], len(EMOTIONS))
    with torch.no_grad():
        scaled = w.detach() / sd[:, None]
        layer.weight.copy_(scaled.T)
        layer.bias.copy_(b.detach() - mu @ scaled)
    return layer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    side = parser.add_mutually_exclusive_group(required=True)
    side.add_argument("--heldout", action="store_true", help="train on the training side's people only")
    side.add_argument("--everyone", action="store_true", help="train on every person")
    parser.add_argument("--out", type=Path, required=True, help="the model file to write")
    parser.add_argument("--views", type=int, default=4, help="augmented views of each photo, besides its bare box")
    parser.add_argument("--l2", type=float, default=0.01, help="L2 on the standardised features' weights")
    parser.add_argument("--depth", type=int, default=DEFAULT_DEPTH, help="residual blocks of the trunk")
    parser.add_argument("--grid", type=int, default=DEFAULT_GRID, help="pooling grid (grid x grid)")
    parser.add_argument(
        "--size",
        type=int,
        default=PREPROCESS["facerec"]["size"],
        help="input side in px (the recognition network's own is 150; smaller is cheaper)",
    )
    parser.add_argument("--fer", type=int, default=0, help="FER2013 training faces to add (each seen plain and far)")
    parser.add_argument("--fer-weight", type=float, default=0.5, help="what a FER2013 face counts against a photo")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="benchmarks.fertrain's crop cache")
    args = parser.parse_args()
    torch.set_num_threads(1)
    photos = photo_crops(args.cache)
    train_i, _ = held_out_split(photos)
    chosen = train_i if args.heldout else list(range(len(photos)))
    recognition = load_quantised()
    net = FaceRecEmotionNet(len(EMOTIONS), args.depth, args.grid)
    trunk = FaceRecEmotionNet.from_recognition(recognition, net.head, args.depth, args.grid)
    rng = np.random.default_rng(args.seed)
    started = time.time()
    crops, labels = [], []
    for i in chosen:
        seen = views(photos[i][2], args.views, rng)
        crops += seen
        labels += [EMOTIONS.index(photos[i][1].label)] * len(seen)
    weights = [1.0] * len(crops)
    if args.fer:
        fer = load_fer(shared_dir() / "data" / "fer2013" / "fer2013.npz")
        images, fer_y = fer.train
        pick = rng.choice(len(fer_y), size=min(args.fer, len(fer_y)), replace=False)
        far, per_face = show_fer(), fer_weights(fer_y)
        for i in pick:
            plain = cv2.cvtColor(cv2.resize(images[i], (96, 96), interpolation=cv2.INTER_LINEAR), cv2.COLOR_GRAY2BGR)
            crops += [plain, far(images[i], rng)]
            labels += [int(fer_y[i])] * 2
            weights += [args.fer_weight * float(per_face[i])] * 2
    x = features(trunk, crops, size=args.size)
    print(
        f"{len(crops)} views of {len(chosen)} photos, features {x.shape[1]}: {time.time() - started:.0f} s", flush=True
    )
    head = fit_head(x, np.array(labels), args.l2, np.array(weights))
    model = FaceRecEmotionNet.from_recognition(recognition, head, args.depth, args.grid)
    meta = {
        "recipe": "benchmarks.frhead",
        "people": "training side of the benchmarks' split" if args.heldout else "everyone",
        "photos": len(chosen),
        "views": args.views,
        "l2": args.l2,
        "fer2013_faces": args.fer,
        "fer2013_weight": args.fer_weight,
        "seed": args.seed,
        "size": args.size,
    }
    save_model(
        args.out,
        model,
        arch="facerec",
        labels=EMOTIONS,
        name=args.out.stem,
        meta=meta,
        arch_args={"depth": args.depth, "grid": args.grid},
        preprocess={**PREPROCESS["facerec"], "size": args.size},
    )
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.2f} MB) in {time.time() - started:.0f} s")


if __name__ == "__main__":
    main()
