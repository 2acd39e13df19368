"""Could a span's valence shares be estimated better than by counting its frames? Quantification
estimators against the product's count, on held-out people's walkthroughs (issue #25).

    nice -n 5 python -m benchmarks.share_estimators                 # 15 and 30 fps, 8 standard walks
    python -m benchmarks.share_estimators --fps 15 --videos 4 --fit-videos 3   # quicker

A scene's or recording's shares are, in the product, the counts of its frames with a face by
their (smoothed, fused) valence: "classify and count". The quantification literature offers two
corrections, each tried here:

- **soft counts** ("probabilistic classify and count"): the mean of each frame's fused valence
  mass instead of its top valence, the mass sharpened or flattened by a temperature T
  (``mass ** (1 / T)``, renormalised; T = 1 the raw mass);
- **adjusted counts** ("adjusted classify and count"): the counted shares corrected by the
  inverse of the frame confusion matrix P(read j | true i), estimated on other people's
  walkthroughs, then clipped at 0 and renormalised.

Both need a fit on people other than those scored: half A of the held-out people (the calibration's
``calA_*`` walkthroughs at 15 and 30 fps, benchmarks/calibration.py) fits T (the lowest share error
per scene among ``--temperatures``) and the confusion matrix; the standard walkthroughs of
benchmarks/accuracy.py at each ``--fps`` are scored, each span as benchmarks/accuracy.py scores it
(a group's scene: the engine's scene holding most of its frames). Reported per estimator: share
error per scene and per recording (the mean over the three valences of |estimated % - true %|),
scenes and recordings whose predominant valence is right.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from app.pipeline.config import PipelineConfig
from app.pipeline.shares import TIE_ORDER
from app.pipeline.types import VALENCES, Analysis, FrameResult, Valence
from benchmarks.accuracy import DEFAULT_FACES, OUT, Engines, held_out, true_shares, walkthroughs
from benchmarks.calibration import halves, run_walks
from benchmarks.shared import HELDOUT_DEFAULT, use_heldout_models
from benchmarks.synth import Walkthrough, load_people

Estimator = Callable[[Sequence[FrameResult]], np.ndarray | None]
#: a span: (scene or recording, the engine's frames counted for it, the true valences of its frames)
Span = tuple[str, list[FrameResult], list[Valence | None]]


def counted(frames: Sequence[FrameResult]) -> np.ndarray | None:
    """The product's shares: each frame with an emotion once, by its valence."""
    read = [f.emotion for f in frames if f.emotion is not None]
    if not read:
        return None
    c = Counter(read)
    return np.array([c[v] for v in VALENCES], dtype=np.float64) / len(read)


def soft(temperature: float) -> Estimator:
    """The mean fused valence mass of the frames with an emotion, through ``temperature``."""

    def estimate(frames: Sequence[FrameResult]) -> np.ndarray | None:
        masses = [np.maximum(np.asarray(f.valence_probs, np.float64), 1e-6) for f in frames if f.emotion is not None]
        if not masses:
            return None
        p = np.array(masses) ** (1.0 / temperature)
        return np.asarray((p / p.sum(1, keepdims=True)).mean(0))

    return estimate


def adjusted(confusion: np.ndarray) -> Estimator:
    """Counted shares corrected by ``confusion`` (rows: truth, columns: read, each row summing to 1)."""

    def estimate(frames: Sequence[FrameResult]) -> np.ndarray | None:
        read = counted(frames)
        if read is None:
            return None
        q = np.clip(np.linalg.lstsq(confusion.T, read, rcond=None)[0], 0.0, None)
        return q / q.sum() if q.sum() > 0 else read

    return estimate


def confusion_of(analyses: Sequence[Analysis], walks: Sequence[Walkthrough]) -> np.ndarray:
    """P(read j | true i) over the frames with a true valence and an emotion."""
    m = np.zeros((3, 3))
    for a, w in zip(analyses, walks, strict=True):
        for f, t in zip(a.frames, w.frames, strict=True):
            if t.valence is not None and f.emotion is not None:
                m[VALENCES.index(t.valence), VALENCES.index(f.emotion)] += 1
    return np.asarray(m / np.maximum(m.sum(1, keepdims=True), 1))


def spans(analysis: Analysis, walk: Walkthrough) -> list[Span]:
    """Each true group's scene (the engine's scene with most of its frames) and the recording."""
    scene_of = analysis.scene_of()
    out: list[Span] = []
    for g in sorted({f.group for f in walk.frames}):
        members = [k for k, f in enumerate(walk.frames) if f.group == g]
        scene = Counter(scene_of[k] for k in members).most_common(1)[0][0]
        frames = [f for k, f in enumerate(analysis.frames) if scene_of[k] == scene]
        out.append(("scene", frames, [walk.frames[k].valence for k in members]))
    out.append(("recording", list(analysis.frames), [f.valence for f in walk.frames]))
    return out


def predominant(shares: np.ndarray | tuple[float, ...]) -> Valence:
    """The valence of the highest share, ties broken as the product breaks them."""
    return max(TIE_ORDER, key=lambda v: (shares[VALENCES.index(v)], -TIE_ORDER.index(v)))


def score(all_spans: Sequence[Span], estimate: Estimator) -> dict[str, object]:
    errors: dict[str, list[float]] = {"scene": [], "recording": []}
    right: Counter[str] = Counter()
    for kind, frames, truth in all_spans:
        shares = estimate(frames)
        if shares is None:
            continue
        true = np.array(true_shares(truth))
        errors[kind].append(float(100 * np.abs(shares - true).mean()))
        right[kind] += predominant(shares) is predominant(tuple(true))
    return {
        "scene_share_mae": round(float(np.mean(errors["scene"])), 2),
        "recording_share_mae": round(float(np.mean(errors["recording"])), 2),
        "scenes_right": f"{right['scene']}/{len(errors['scene'])}",
        "recordings_right": f"{right['recording']}/{len(errors['recording'])}",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=DEFAULT_FACES, help="faces-dev folder (labels.csv, images/)")
    parser.add_argument("--fps", type=float, nargs="+", default=[15.0, 30.0], help="frame rates scored")
    parser.add_argument("--videos", type=int, default=8, help="standard walkthroughs scored at each rate")
    parser.add_argument("--fit-videos", type=int, default=5, help="half A's walkthroughs at each rate for the fit")
    parser.add_argument("--temperatures", type=float, nargs="+", default=[0.25, 0.5, 1.0, 2.0])
    parser.add_argument("--model", default=HELDOUT_DEFAULT, help="emotion model (default: the held-out twin)")
    parser.add_argument("--out", type=Path, default=OUT, help="where the walkthroughs and share_estimators.json go")
    args = parser.parse_args()
    if not (args.faces / "labels.csv").is_file():
        parser.error(f"{args.faces}: no labels.csv here; give the faces-dev folder with --faces")
    args.out.mkdir(parents=True, exist_ok=True)
    use_heldout_models()
    config = PipelineConfig.for_method("default", model=args.model)
    engines = Engines()
    people = held_out(load_people(args.faces))
    half_a, _ = halves(people)
    fit_walks = [w for fps in args.fps for w in walkthroughs(half_a, args.fit_videos, args.out, prefix="calA", fps=fps)]
    fit_runs = run_walks(fit_walks, config, engines)
    fit_spans = [s for a, w in zip(fit_runs, fit_walks, strict=True) for s in spans(a, w)]
    by_t = {t: score(fit_spans, soft(t))["scene_share_mae"] for t in args.temperatures}
    best_t = min(by_t, key=lambda t: float(by_t[t]))  # type: ignore[arg-type]
    confusion = confusion_of(fit_runs, fit_walks)
    print(f"fit on half A ({len(fit_walks)} walkthroughs): share error per scene by T {by_t}; T = {best_t}")
    print(f"frame confusion on half A (rows truth, columns read; {', '.join(map(str, VALENCES))}):")
    print(np.array2string(confusion, precision=3))
    estimators: dict[str, Estimator] = {
        "counted (the product)": counted,
        "soft counts, raw mass (T 1)": soft(1.0),
        f"soft counts, T {best_t:g} (fitted on half A)": soft(best_t),
        "adjusted counts (half A's confusion)": adjusted(confusion),
    }
    report: dict[str, object] = {
        "model": config.model,
        "fit": {"walks": len(fit_walks), "share_error_by_temperature": by_t, "temperature": best_t},
        "confusion_half_a": confusion.round(4).tolist(),
        "table": [],
    }
    for fps in args.fps:
        walks = walkthroughs(people, args.videos, args.out, fps=fps)
        runs = run_walks(walks, config, engines)
        all_spans = [s for a, w in zip(runs, walks, strict=True) for s in spans(a, w)]
        for name, estimate in estimators.items():
            row = {"fps": fps, "estimator": name, **score(all_spans, estimate)}
            report["table"].append(row)  # type: ignore[attr-defined]
            print("  " + "  ".join(f"{k} {v}" for k, v in row.items()), flush=True)
    path = args.out / "share_estimators.json"
    path.write_text(json.dumps(report, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
