"""The face reader trained on the photos and FER2013 together, chosen by held-out people.

    python -m benchmarks.fertrain --backbone minixception --out M.pt        # held-out twin, scored
    python -m benchmarks.fertrain --backbone faceapi --init benchmarks/models/faceapi-ft-heldout.pt --out F.pt
    python -m benchmarks.fertrain ... --everyone --init app/assets/models/faceapi_ft.pt   # the shipped weights
    python -m benchmarks.fertrain --score A.pt B.pt A.pt+B.pt                # score models only

Data: faces-dev + faces-extra (split by person as benchmarks/finetune.py does: HELD_OUT of the
people, SPLIT_SEED; the held-out people are never trained on) and FER2013's Training split
(cleaned: app/training/mixed.py). Validation (the best epoch): 18% of the training side's people
and FER2013's PublicTest. Scores: the held-out people's photos by source (faces-dev, its
LFW-style photos, its film stills, faces-extra, all; each photo's biggest YuNet face with the
photo margin, as benchmarks.heldout crops them) and FER2013's PrivateTest, 7-class / valence, plus
the neutral faces read negative and the negative faces read neutral. ``--everyone`` trains on every
person (the shipped recipe), scores nothing. Crops are cached under --cache (not in the repo).

FER2013 has no licence from its authors: it is trained on and scored on here, never shipped.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pickle
import resource
import time
from pathlib import Path

import numpy as np

from app.pipeline.types import EMOTIONS, VALENCE_OF, Image, Valence
from app.training.data import Sample, read_labels_csv, split
from app.training.mixed import MixConfig, Pool, fer_weights, fit_mixed, load_fer, show_fer, show_photo
from benchmarks.faces import LFW_NAME
from benchmarks.finetune import HELD_OUT, SPLIT_SEED
from benchmarks.shared import faces_dev, shared_dir

DEFAULT_CACHE = Path("/work/cache-reader")
VAL_SPLIT = 0.18


def photo_crops(cache: Path) -> list[tuple[str, Sample, Image]]:
    """Every faces-dev and faces-extra photo's crop (source, sample, crop), cached."""
    path = cache / "photos.pkl"
    if path.is_file():
        with path.open("rb") as f:
            return pickle.load(f)  # type: ignore[no-any-return]
    from app.training.faces import FaceCropper
    from app.training.train import _shrink

    cropper = FaceCropper()
    out = []
    for source in ("faces-dev", "faces-extra"):
        root = faces_dev().parent / source
        samples, _ = read_labels_csv(root / "labels.csv", root / "images")
        crops, bad = cropper.crops([s.path for s in samples])
        good = [s for s in samples if str(s.path) not in set(bad)]
        out += [(source, s, _shrink(c, 168)) for s, c in zip(good, crops, strict=True)]
    cache.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as f:
        pickle.dump(out, f)
    return out


def held_out_split(photos: list[tuple[str, Sample, Image]]) -> tuple[list[int], list[int]]:
    """Indices of the training side and the held-out side, split per source as benchmarks.finetune does."""
    train_i, test_i = [], []
    for source in ("faces-dev", "faces-extra"):
        idx = [i for i, (src, _, _) in enumerate(photos) if src == source]
        tr, te = split([photos[i][1] for i in idx], HELD_OUT, SPLIT_SEED)
        keep = {id(s) for s in te}
        for i in idx:
            (test_i if id(photos[i][1]) in keep else train_i).append(i)
        assert len(te) == sum(1 for i in idx if id(photos[i][1]) in keep) and len(tr) + len(te) == len(idx)
    return train_i, test_i


def held_out_parts(photos: list[tuple[str, Sample, Image]], test_i: list[int]) -> dict[str, list[int]]:
    dev = [i for i in test_i if photos[i][0] == "faces-dev"]
    return {
        "faces-dev": dev,
        "lfw-style": [i for i in dev if LFW_NAME.search(photos[i][1].path.stem)],
        "film-stills": [i for i in dev if not LFW_NAME.search(photos[i][1].path.stem)],
        "faces-extra": [i for i in test_i if photos[i][0] == "faces-extra"],
        "all": test_i,
    }


def rates(probs: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """7-class, valence, neutral read negative, negative read neutral."""
    pred = probs.argmax(1)
    v_true = np.array([VALENCE_OF[EMOTIONS[t]] for t in y])
    v_pred = np.array([VALENCE_OF[EMOTIONS[p]] for p in pred])
    neutral, negative = v_true == Valence.NEUTRAL, v_true == Valence.NEGATIVE
    return {
        "n": int(len(y)),
        "acc": float(np.mean(pred == y)),
        "valence": float(np.mean(v_true == v_pred)),
        "neutral_as_negative": float(np.mean(v_pred[neutral] == Valence.NEGATIVE)) if neutral.any() else 0.0,
        "negative_as_neutral": float(np.mean(v_pred[negative] == Valence.NEUTRAL)) if negative.any() else 0.0,
    }


def model_probs(model: str, crops: list[Image], cache: Path | None = None, key: str = "") -> np.ndarray:
    """Probabilities of a model (a name, a file, or an ensemble a+b) on crops, as the engine reads
    them; an ensemble combines its members' as EnsembleClassifier does (normalised geometric mean),
    each member's probabilities cached under ``cache`` (by model file and ``key``)."""
    from app.pipeline.classify import make_classifier
    from app.pipeline.classify.ensemble import JOIN

    if JOIN in model:
        logp = np.mean([np.log(np.maximum(model_probs(m, crops, cache, key), 1e-6)) for m in model.split(JOIN)], 0)
        p = np.exp(logp - logp.max(axis=1, keepdims=True))
        return np.asarray(p / p.sum(axis=1, keepdims=True))
    stored = None
    if cache is not None:
        from app.pipeline.models import resolve_model

        path = resolve_model(model)
        stamp = f"{path.stat().st_mtime_ns}" if path is not None and path.exists() else "bundled"
        digest = hashlib.sha1(f"{model}:{path}:{stamp}:{key}:{len(crops)}".encode()).hexdigest()[:16]
        stored = cache / "probs" / f"{Path(model).stem}-{digest}.npy"
        if stored.is_file():
            return np.load(stored)
    classifier = make_classifier(model)
    size = classifier.batch_size
    probs = np.concatenate([classifier.predict(crops[i : i + size]) for i in range(0, len(crops), size)])
    if stored is not None:
        stored.parent.mkdir(parents=True, exist_ok=True)
        np.save(stored, probs)
    return probs


def score_models(models: list[str], cache: Path) -> dict[str, dict[str, dict[str, float]]]:
    from benchmarks.shared import use_heldout_models

    use_heldout_models()
    photos = photo_crops(cache)
    _, test_i = held_out_split(photos)
    parts = held_out_parts(photos, test_i)
    fer = load_fer(shared_dir() / "data" / "fer2013" / "fer2013.npz")
    fer_crops = list(fer.test[0])
    y = np.array([EMOTIONS.index(photos[i][1].label) for i in range(len(photos))])
    table: dict[str, dict[str, dict[str, float]]] = {}
    for model in models:
        probs = model_probs(model, [photos[i][2] for i in test_i], cache, "held-out photos")
        by_index = dict(zip(test_i, probs, strict=True))
        row = {name: rates(np.array([by_index[i] for i in idx]), y[idx]) for name, idx in parts.items()}
        row["fer2013-test"] = rates(model_probs(model, fer_crops, cache, "fer2013 test"), fer.test[1])
        table[model] = row
        print(
            f"{model}: "
            + " | ".join(
                f"{k} {v['acc']:.1%}/{v['valence']:.1%} (n→neg {v['neutral_as_negative']:.0%})" for k, v in row.items()
            ),
            flush=True,
        )
    return table


FIXTURES = Path(__file__).resolve().parents[1] / "tests" / "data" / "faces"


def fixture_scores(model: str) -> tuple[float, float, int]:
    """7-class and valence accuracy of ``model`` on the shipped face fixtures (tests/data/faces), and
    how many photos: the figure tests/training/test_shipped_models.py checks the packaged weights against."""
    from app.cli.faces import evaluate_model_on_faces

    samples, _ = read_labels_csv(FIXTURES / "labels.csv", FIXTURES / "images")
    scores, unreadable = evaluate_model_on_faces(model, [s.path for s in samples], [s.label for s in samples])
    return scores.accuracy, scores.valence_accuracy, len(samples) - len(unreadable)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--backbone", choices=["minixception", "faceapi"], default="minixception")
    parser.add_argument("--init", type=Path, default=None, help="start from this model file (default: bundled)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/out/fertrain.pt"))
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--steps", type=int, default=150, help="batches an epoch")
    parser.add_argument("--batch", type=int, default=48)
    parser.add_argument("--fer-share", type=float, default=0.4, help="share of each batch from FER2013")
    parser.add_argument("--fer-smoothing", type=float, default=0.15, help="label smoothing of FER2013's targets")
    parser.add_argument("--photo-smoothing", type=float, default=0.05)
    parser.add_argument("--grey-p", type=float, default=0.25, help="share of colour photos shown grey")
    parser.add_argument("--class-power", type=float, default=0.5, help="class weights: inverse frequency ** this")
    parser.add_argument("--lr", type=float, default=1e-4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--max-minutes", type=float, default=None)
    parser.add_argument("--everyone", action="store_true", help="train on every person (the shipped weights)")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    parser.add_argument("--score", nargs="+", default=None, help="only score these models")
    parser.add_argument("--compare", nargs="*", default=[], help="models to score beside the trained one")
    parser.add_argument("--fixtures", nargs="+", default=None, help="only score these models on tests/data/faces")
    args = parser.parse_args()
    if args.fixtures:
        for model in args.fixtures:
            seven, valence, n = fixture_scores(model)
            print(f"{model} on the {n} fixture faces: 7-class {seven:.4f}, valence {valence:.4f}")
        return
    if args.score:
        table = score_models(args.score, args.cache)
        (args.cache / "scores.json").write_text(json.dumps(table, indent=2))
        return
    from app.pipeline.classify import save_model

    photos = photo_crops(args.cache)
    train_i, _ = held_out_split(photos)
    if args.everyone:
        train_i = list(range(len(photos)))
    fit_s, val_s = split([photos[i][1] for i in train_i], VAL_SPLIT, args.seed)
    val_ids = {id(s) for s in val_s}
    fit_i = [i for i in train_i if id(photos[i][1]) not in val_ids]
    val_i = [i for i in train_i if id(photos[i][1]) in val_ids]
    fer = load_fer(shared_dir() / "data" / "fer2013" / "fer2013.npz")
    print(f"FER2013 cleaned: dropped {fer.dropped}; train {len(fer.train[1])}, validation {len(fer.validation[1])}")
    label = np.array([EMOTIONS.index(photos[i][1].label) for i in range(len(photos))])
    pools = [
        Pool(
            "photos",
            [photos[i][2] for i in fit_i],
            label[fit_i],
            np.ones(len(fit_i)),
            args.photo_smoothing,
            show_photo(args.grey_p),
        ),
        Pool(
            "fer2013",
            list(fer.train[0]),
            fer.train[1],
            fer_weights(fer.train[1]),
            args.fer_smoothing,
            show_fer(),
        ),
    ]
    rng = np.random.default_rng(1)
    fer_val = rng.choice(len(fer.validation[1]), size=min(1500, len(fer.validation[1])), replace=False)
    validation = {
        "photos": ([photos[i][2] for i in val_i], label[val_i]),
        "fer": ([fer.validation[0][i] for i in fer_val], fer.validation[1][fer_val]),
    }
    config = MixConfig(
        shares={"fer2013": args.fer_share},
        steps_per_epoch=args.steps,
        epochs=args.epochs,
        batch_size=args.batch,
        lr=args.lr,
        seed=args.seed,
        class_power=args.class_power,
        max_minutes=args.max_minutes,
        threads=args.threads,
        init=args.init,
    )
    who = "every person" if args.everyone else "held-out people left out"
    print(f"training {args.backbone} on {len(fit_i)} photos + {len(fer.train[1])} FER2013 faces ({who})", flush=True)
    t0, cpu0 = time.monotonic(), time.process_time()
    net, history, best = fit_mixed(args.backbone, pools, validation, config)
    seconds, cpu = time.monotonic() - t0, time.process_time() - cpu0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    trained_on = "faces-dev + faces-extra" + (" (every person)" if args.everyone else " (held-out people left out)")
    meta = {
        "best_epoch": best,
        "history": history,
        "trained_on": f"{trained_on} + FER2013 Training split",
        "settings": {k: str(v) for k, v in vars(args).items()},
    }
    save_model(args.out, net, arch=args.backbone, labels=EMOTIONS, name=args.out.stem, meta=meta)
    print(
        f"trained: {len(history)} epochs (best {best}) in {seconds:.0f} s wall, {cpu:.0f} CPU-s, "
        f"peak RSS {rss:.0f} MB -> {args.out}",
        flush=True,
    )
    report = {"seconds": seconds, "cpu_seconds": cpu, "peak_rss_mb": rss, "best_epoch": best, "history": history}
    if not args.everyone:
        report["scores"] = score_models([str(args.out), *args.compare], args.cache)
    args.out.with_suffix(".json").write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
