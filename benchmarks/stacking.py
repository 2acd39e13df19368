"""A learned combination of the ensemble's networks (stacking) against their equal geometric mean.

    python -m benchmarks.stacking                          # fit on walkthroughs, 12 test walks a half
    python -m benchmarks.stacking --kind member --fit-on photos
    python -m benchmarks.stacking --walks DIR --test-walks 5

The default reader averages its three networks' log probabilities with equal weights
(app/pipeline/classify/ensemble.py). A stacker learns instead, for each network and label, how much
that network's log probability counts, plus a bias per label ("class"; "member": one weight per
network, a bias per label). Valences weigh equally in its loss, so it cannot win by reading every
face as the commonest one.

The held-out people (benchmarks/finetune.py's split) are halved by identity (every other identity in
name order, over faces-dev and faces-extra). A stacker is fitted on one half and scored on the
other, then the other way round:

- ``--fit-on walks`` (default): the raw readings (tracking and smoothing off, every face read) of
  --fit-walks walkthroughs made of the half's faces-dev people, each matched to its true label. Each
  reader (equal mean and stacked) also gets a reliability fit (app/pipeline/reliability.py) on those
  same readings, so neither is scored with a fit made for the other's outputs.
- ``--fit-on photos``: the half's held-out photos as they are and shrunk to faces of 48, 32 and
  24 px (blur, sensor noise, JPEG).

Scored: the other half's --test-walks walkthroughs through the whole default method (per frame,
per face, the valence confusion; benchmarks.reader's measures), with the held-out twins' shipped
reliability fit as a third row, and the other half's photos by source and face height (7-class /
valence). A measurement: the product's reader is unchanged.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import numpy.typing as npt

import app.pipeline.analyzer as analyzer_module
from app.pipeline.classify import make_classifier
from app.pipeline.classify.ensemble import EnsembleClassifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.reliability import FEATURES, ReliabilityModel, fit_logistic, reading_features
from app.pipeline.run import analyze, iter_results
from app.pipeline.sources import open_source
from app.pipeline.types import EMOTIONS, VALENCE_OF, FaceBox, Image, Valence
from app.training.data import Sample
from benchmarks.accuracy import held_out, match, walkthroughs
from benchmarks.far_photos import far
from benchmarks.fertrain import DEFAULT_CACHE, held_out_parts, held_out_split, model_probs, photo_crops
from benchmarks.reader import Confusion
from benchmarks.reliability import _Recording
from benchmarks.shared import HELDOUT_DEFAULT, faces_dev, use_heldout_models
from benchmarks.synth import Person, Walkthrough, load_people

#: each label's valence as 0 positive, 1 neutral, 2 negative
VALENCE_INDEX = np.array([(Valence.POSITIVE, Valence.NEUTRAL, Valence.NEGATIVE).index(VALENCE_OF[e]) for e in EMOTIONS])
PHOTO_HEIGHTS = (0, 48, 32, 24)  # 0: the photo's crop as it is
KINDS = ("class", "member")


@dataclass(frozen=True)
class Stacker:
    """z = sum over networks of weight * log p, plus a bias per label; softmax(z) is the reading.
    ``weights`` is (networks, 1) for "member" or (networks, 7) for "class"; the equal mean is
    weights 1/networks and bias 0."""

    weights: npt.NDArray[np.float64]
    bias: npt.NDArray[np.float64]

    @classmethod
    def equal(cls, networks: int) -> Stacker:
        return cls(np.full((networks, 1), 1.0 / networks), np.zeros(len(EMOTIONS)))

    def combine(self, logp: npt.NDArray[np.floating[Any]]) -> npt.NDArray[np.float64]:
        """(n, networks, 7) log probabilities -> (n, 7) probabilities."""
        z = (np.asarray(logp, np.float64) * self.weights).sum(axis=1) + self.bias
        p = np.exp(z - z.max(axis=1, keepdims=True))
        out: npt.NDArray[np.float64] = p / p.sum(axis=1, keepdims=True)
        return out


def fit_stacker(
    logp: npt.NDArray[np.floating[Any]], labels: npt.NDArray[np.int_], kind: str, l2: float = 1e-2
) -> Stacker:
    """Cross-entropy with every valence weighing the same in total, an L2 pull towards the equal
    mean (weights 1/networks, bias 0); L-BFGS."""
    import torch

    if kind not in KINDS:
        raise ValueError(f"kind is one of {KINDS}, got {kind!r}")
    x = torch.tensor(np.asarray(logp), dtype=torch.float64)
    target = torch.tensor(np.asarray(labels), dtype=torch.long)
    valence = VALENCE_INDEX[np.asarray(labels)]
    sample_w = np.zeros(len(labels))
    for k in range(3):
        if (valence == k).any():
            sample_w[valence == k] = 1.0 / (valence == k).sum()
    ws = torch.tensor(sample_w / sample_w.sum())
    networks = x.shape[1]
    w = torch.full((networks, 1 if kind == "member" else len(EMOTIONS)), 1.0 / networks, dtype=torch.float64)
    w.requires_grad_(True)
    b = torch.zeros(len(EMOTIONS), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w, b], max_iter=200, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        opt.zero_grad()
        z = (x * w).sum(1) + b
        loss = (torch.nn.functional.cross_entropy(z, target, reduction="none") * ws).sum()
        loss = loss + l2 * ((w - 1.0 / networks) ** 2).sum() + l2 * (b**2).sum()
        loss.backward()  # type: ignore[no-untyped-call]
        return loss

    opt.step(closure)  # type: ignore[no-untyped-call]
    return Stacker(w.detach().numpy(), b.detach().numpy())


def member_logp(ensemble: EnsembleClassifier, crops: Sequence[Image]) -> npt.NDArray[np.float64]:
    return np.stack([np.log(np.maximum(p, 1e-6)) for p in ensemble._member_probs(crops)], axis=1)


class StackedReader:
    """The ensemble's networks combined by a :class:`Stacker` (an EmotionClassifier)."""

    def __init__(self, ensemble: EnsembleClassifier, stacker: Stacker) -> None:
        self.ensemble, self.stacker = ensemble, stacker
        self.name, self.labels, self.batch_size = ensemble.name, ensemble.labels, ensemble.batch_size

    def predict(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        if not crops:
            return np.empty((0, len(EMOTIONS)), np.float32)
        return self.stacker.combine(member_logp(self.ensemble, crops)).astype(np.float32)


class _MemberRecorder:
    """The ensemble as the engine reads with it, remembering each reading's networks' log probabilities."""

    def __init__(self, ensemble: EnsembleClassifier) -> None:
        self.ensemble, self.name, self.labels, self.batch_size = (
            ensemble,
            ensemble.name,
            ensemble.labels,
            ensemble.batch_size,
        )
        self.rows: dict[bytes, npt.NDArray[np.float64]] = {}

    def predict(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        out = self.ensemble.predict(crops)
        if crops:
            for p, row in zip(out, member_logp(self.ensemble, crops), strict=True):
                self.rows[p.astype(np.float32).tobytes()] = row
        return out


def walk_readings(walks: Sequence[Walkthrough], config: PipelineConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every raw reading matched to a true face: (its first three reliability features: height,
    sharpness, detector score), its networks' log probabilities, its true label index."""
    raw = replace(config, min_judge_px=0, min_sharpness=0.0, tracking=False, smooth_tau_s=0.0)
    ensemble = make_classifier(raw.model)
    if not isinstance(ensemble, EnsembleClassifier):
        raise SystemExit(f"{raw.model}: stacking needs an ensemble (models joined by +)")
    detector, recorder = make_detector(raw), _MemberRecorder(ensemble)
    geometry, logps, labels = [], [], []
    for walk in walks:
        analyzer = _Recording(raw, detector, recorder, fps=walk.fps)
        results = list(iter_results(open_source(walk.path), analyzer, batch=raw.batch_frames))
        rows = iter(analyzer.readings)
        for result, truth in zip(results, walk.frames, strict=True):
            frame_rows = [next(rows) for _ in result.faces]  # tracking off: a frame's faces are its readings
            by_person = {t.person: t for t in truth.faces}
            for person, i in match(truth.faces, [f.box for f in result.faces]).items():
                features, probs = frame_rows[i]
                geometry.append(features[:3])
                logps.append(recorder.rows[probs.astype(np.float32).tobytes()])
                labels.append(EMOTIONS.index(by_person[person].label))
    return np.asarray(geometry), np.asarray(logps), np.asarray(labels)


def reliability_for(
    geometry: np.ndarray, logp: np.ndarray, labels: np.ndarray, stacker: Stacker, model: str
) -> ReliabilityModel:
    """A reliability fit for the reader ``stacker`` makes (as benchmarks.reliability fits one)."""
    probs = stacker.combine(logp)
    right = VALENCE_INDEX[probs.argmax(1)] == VALENCE_INDEX[labels]
    n = len(labels)
    confidence = reading_features(np.ones(n), np.zeros(n), np.zeros(n), probs)[:, 3:]
    mean, scale, coef, intercept = fit_logistic(
        np.column_stack([geometry, confidence]), right, nonnegative=[FEATURES.index("log2_height")]
    )
    return ReliabilityModel(
        model, tuple(map(float, mean)), tuple(map(float, scale)), tuple(map(float, coef)), intercept
    )


def far_crop(crop: Image, height: int, rng: np.random.Generator) -> Image:
    """A photo's face crop as a far camera sees it (benchmarks.far_photos): ``height`` px high,
    blurred, noisy, JPEG; 0: as it is."""
    if height == 0:
        return crop
    return far(crop, FaceBox(0.0, 0.0, float(crop.shape[1]), float(crop.shape[0]), 1.0), height, rng)[0]


def _height(h: int) -> str:
    return f"{h}px" if h else "as is"


def _rates(probs: np.ndarray, labels: np.ndarray) -> dict[str, float]:
    pred = probs.argmax(1)
    vt, vp = VALENCE_INDEX[labels], VALENCE_INDEX[pred]
    return {
        "n": int(len(labels)),
        "acc7": round(float(np.mean(pred == labels)), 4),
        "valence": round(float(np.mean(vt == vp)), 4),
        "neutral_as_negative": round(float(np.mean(vp[vt == 1] == 2)), 4) if (vt == 1).any() else 0.0,
        "negative_as_neutral": round(float(np.mean(vp[vt == 2] == 1)), 4) if (vt == 2).any() else 0.0,
    }


def _walk_row(walks: Sequence[Walkthrough], config: PipelineConfig, reader: Any, detector: Any) -> dict[str, Any]:
    total = Confusion()
    for walk in walks:
        total.add(analyze(open_source(walk.path), config, detector, reader), walk)
    r = total.summary()
    confusion: dict[str, dict[str, int]] = r["confusion all"]  # type: ignore[assignment]
    negatives = max(1, sum(confusion["neg"].values()))
    return {
        "frames": r["frames all"],
        "faces": r["faces all"],
        "neutral read negative": r["neutral read negative, all"],
        "negative read neutral": round(confusion["neg"]["neu"] / negatives, 4),
        "faces by height": r["faces by height, all"],
    }


def identity_halves(people: list[Person], groups: Sequence[str]) -> dict[str, list[Person]]:
    """Walkthrough people by half: A holds every other identity of ``groups`` in name order."""
    half_a = set(sorted(groups)[0::2])
    in_a = [Sample(Path(p.file), p.label).group in half_a for p in people]
    return {
        "A": [p for p, a in zip(people, in_a, strict=True) if a],
        "B": [p for p, a in zip(people, in_a, strict=True) if not a],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=HELDOUT_DEFAULT, help="an ensemble (the default's held-out twin)")
    parser.add_argument("--kind", choices=KINDS, default="class")
    parser.add_argument("--l2", type=float, default=1e-2, help="pull towards the equal mean")
    parser.add_argument("--fit-on", choices=("walks", "photos"), default="walks")
    parser.add_argument(
        "--fit-walks", type=int, default=8, help="walkthroughs a half to fit on (numbered after the test ones)"
    )
    parser.add_argument("--test-walks", type=int, default=12, help="walkthroughs a half to score on")
    parser.add_argument("--fps", type=float, default=15.0, help="the walkthroughs' frame rate (fit and test)")
    parser.add_argument("--walks", type=Path, default=DEFAULT_CACHE / "stacking")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args()
    started = time.monotonic()
    use_heldout_models()
    photos = photo_crops(DEFAULT_CACHE)
    _, test_i = held_out_split(photos)
    groups = sorted({photos[i][1].group for i in test_i})
    half_a = set(groups[0::2])
    in_a = np.array([photos[i][1].group in half_a for i in test_i])
    labels = np.array([EMOTIONS.index(photos[i][1].label) for i in test_i])
    members = args.model.split("+")
    photo_logp = {}
    for h in PHOTO_HEIGHTS:
        rng = np.random.default_rng(100 + h)
        crops = [far_crop(photos[i][2], h, rng) for i in test_i]
        photo_logp[h] = np.stack(
            [
                np.log(np.maximum(model_probs(m, crops, DEFAULT_CACHE, f"stacking photos at {h} px"), 1e-6))
                for m in members
            ],
            1,
        )
    people = identity_halves(held_out(load_people(faces_dev())), groups)
    print(
        f"held-out photos: half A {in_a.sum()}, half B {(~in_a).sum()}; "
        f"walkthrough people A {len(people['A'])}, B {len(people['B'])}",
        flush=True,
    )
    args.walks.mkdir(parents=True, exist_ok=True)
    config = PipelineConfig.for_method("default", model=args.model)
    equal = Stacker.equal(len(members))
    fitted: dict[str, dict[str, tuple[Stacker, ReliabilityModel | None]]] = {}
    for half in ("A", "B"):
        mask = in_a if half == "A" else ~in_a
        if args.fit_on == "photos":
            stacker = fit_stacker(
                np.concatenate([photo_logp[h][mask] for h in PHOTO_HEIGHTS]),
                np.tile(labels[mask], len(PHOTO_HEIGHTS)),
                args.kind,
                args.l2,
            )
            fitted[half] = {"equal": (equal, None), "stacked": (stacker, None)}
        else:
            walks = walkthroughs(
                people[half], args.fit_walks, args.walks, prefix=f"half{half}", first=args.test_walks + 1, fps=args.fps
            )
            geometry, logp, y = walk_readings(walks, config)
            stacker = fit_stacker(logp, y, args.kind, args.l2)
            fitted[half] = {
                "equal": (equal, reliability_for(geometry, logp, y, equal, args.model)),
                "stacked": (stacker, reliability_for(geometry, logp, y, stacker, args.model)),
            }
            print(f"half {half}: fitted on {len(y)} readings of {len(walks)} walkthroughs", flush=True)
        print(
            f"half {half} stacker: weights {np.round(stacker.weights.T, 2).tolist()} "
            f"bias {np.round(stacker.bias, 2).tolist()}",
            flush=True,
        )
    results: dict[str, Any] = {}
    ensemble = make_classifier(args.model)
    assert isinstance(ensemble, EnsembleClassifier)
    detector = make_detector(config)
    parts = held_out_parts(photos, test_i)
    position = {i: k for k, i in enumerate(test_i)}
    for test, fit_half in (("A", "B"), ("B", "A")):
        mask = in_a if test == "A" else ~in_a
        walks = walkthroughs(people[test], args.test_walks, args.walks, prefix=f"half{test}", fps=args.fps)
        rows: dict[str, Any] = {}
        names = ["equal", "stacked"] if args.fit_on == "photos" else ["equal, shipped reliability", "equal", "stacked"]
        for name in names:
            stacker, reliability = fitted[fit_half]["stacked" if name == "stacked" else "equal"]
            reader = StackedReader(ensemble, stacker)
            if reliability is None or name.endswith("shipped reliability"):
                walk_row = _walk_row(walks, config, reader, detector)
            else:  # the reader's own reliability fit, where the engine would load the shipped one
                with mock.patch.object(analyzer_module, "load_reliability", lambda model, fit=reliability: fit):
                    walk_row = _walk_row(walks, config, reader, detector)
            row: dict[str, Any] = {"walks": walk_row}
            for h in PHOTO_HEIGHTS:
                for part in ("faces-dev", "faces-extra", "all"):
                    sel = np.array([position[i] for i in parts[part] if mask[position[i]]])
                    row[f"photos {part} {_height(h)}"] = _rates(stacker.combine(photo_logp[h][sel]), labels[sel])
            rows[name] = row
            print(
                f"half {test} (fitted on {fit_half}), {name}: walks frames {walk_row['frames']:.1%} "
                f"faces {walk_row['faces']:.1%} neutral->negative {walk_row['neutral read negative']:.1%} "
                f"negative->neutral {walk_row['negative read neutral']:.1%}; photos valence "
                + " ".join(f"{_height(h)} {row[f'photos all {_height(h)}']['valence']:.1%}" for h in PHOTO_HEIGHTS),
                flush=True,
            )
        results[f"half {test}"] = rows
    if args.json:
        meta = {
            "model": args.model,
            "kind": args.kind,
            "l2": args.l2,
            "fit on": args.fit_on,
            "fit walks": args.fit_walks,
            "test walks": args.test_walks,
            "fps": args.fps,
        }
        args.json.write_text(
            json.dumps({**meta, "results": results, "seconds": round(time.monotonic() - started)}, indent=1)
        )
    print(f"done in {time.monotonic() - started:.0f} s")


if __name__ == "__main__":
    main()
