"""Fit the reliability of a face reading, P(its valence is right), for one emotion model.

    python -m benchmarks.reliability                     # the default model
    python -m benchmarks.reliability --model minixception --videos 6
    python -m benchmarks.reliability --model faceapi --also-default   # and make it the fallback

Walkthroughs (benchmarks/synth.py) are made of the **training-side** people of faces-dev (never
the held-out ones the accuracy benchmark scores); every face the detector finds is read, with the
quality gate off, and each reading's features (app/pipeline/reliability.py: face height,
sharpness, detector score, the classifier's confidence) are paired with whether its valence
matches the truth. A logistic regression on them (the face-height coefficient kept >= 0, so
reliability never falls as a face gets bigger) is written to
app/assets/models/reliability-MODEL.json, which the pipeline loads for that model. The fit is
checked on the held-out walkthroughs of the accuracy benchmark when they exist (calibration by
decile and the log-loss against a constant).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from app.pipeline.analyzer import DetectedFrame, FrameAnalyzer
from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.reliability import FEATURES, ReliabilityModel, fit_logistic, reliability_path
from app.pipeline.run import iter_results
from app.pipeline.sources import open_source
from app.pipeline.types import EMOTIONS, VALENCE_OF
from benchmarks.accuracy import DEFAULT_FACES, OUT, held_out, match, walkthroughs
from benchmarks.shared import use_heldout_models
from benchmarks.synth import Walkthrough, load_people


class _Recording(FrameAnalyzer):
    """The pipeline's analyser, keeping each reading's features (in the order it computes them)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.readings: list[tuple[np.ndarray, np.ndarray]] = []  # (features, probs) per judged face

    def _reliabilities(self, found: DetectedFrame, probs: np.ndarray) -> list[float | None]:
        from app.pipeline.reliability import reading_features

        judged = [i for i, ok in enumerate(found.judged) if ok]
        if judged:
            features = reading_features(
                np.asarray([found.boxes[i].h for i in judged]),
                np.asarray([found.sharpness[i] for i in judged]),
                np.asarray([found.boxes[i].score for i in judged]),
                probs,
            )
            self.readings.extend(zip(features, probs, strict=True))
        return super()._reliabilities(found, probs)


def readings(walks: list[Walkthrough], config: PipelineConfig) -> tuple[np.ndarray, np.ndarray]:
    """Features of every reading matched to a true face, and whether its valence is right."""
    detector, classifier = make_detector(config), make_classifier(config.model)
    xs, ys = [], []
    for walk in walks:
        analyzer = _Recording(config, detector, classifier, fps=walk.fps)
        results = list(iter_results(open_source(walk.path), analyzer, batch=config.batch_frames))
        rows = iter(analyzer.readings)
        for result, truth in zip(results, walk.frames, strict=True):
            # with tracking and smoothing off, a frame's faces are its judged boxes, in order
            frame_rows = [next(rows) for _ in result.faces]
            matched = match(truth.faces, [f.box for f in result.faces])
            by_person = {t.person: t for t in truth.faces}
            for person, i in matched.items():
                features, probs = frame_rows[i]
                xs.append(features)
                ys.append(VALENCE_OF[EMOTIONS[int(np.argmax(probs))]] is by_person[person].valence)
    return np.asarray(xs), np.asarray(ys, dtype=bool)


def calibration(model: ReliabilityModel, x: np.ndarray, y: np.ndarray) -> dict[str, object]:
    p = model.predict(x)
    order = np.argsort(p)
    deciles = [
        {"predicted": round(float(p[idx].mean()), 3), "observed": round(float(y[idx].mean()), 3), "n": len(idx)}
        for idx in np.array_split(order, 10)
        if len(idx)
    ]
    eps = 1e-9
    loss = float(-np.mean(y * np.log(p + eps) + (~y) * np.log(1 - p + eps)))
    base = float(y.mean())
    constant = float(-np.mean(y * np.log(base + eps) + (~y) * np.log(1 - base + eps)))
    return {
        "readings": len(y),
        "right": round(base, 3),
        "log_loss": round(loss, 4),
        "log_loss_constant": round(constant, 4),
        "deciles": deciles,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=DEFAULT_FACES, help="faces-dev folder (labels.csv, images/)")
    parser.add_argument("--model", default=None, help="emotion model to fit for (default: the default method's)")
    parser.add_argument("--videos", type=int, default=6, help="training-side walkthroughs of 3 groups each")
    parser.add_argument("--check-videos", type=int, default=2, help="held-out walkthroughs to check the fit on")
    parser.add_argument("--also-default", action="store_true", help="also write it as reliability-default.json")
    parser.add_argument("--out", type=Path, default=OUT, help="where the walkthroughs and reliability.json go")
    parser.add_argument("--assets", type=Path, default=reliability_path("default").parent, help="where the fit goes")
    args = parser.parse_args()
    if not (args.faces / "labels.csv").is_file():
        parser.error(f"{args.faces}: no labels.csv here; give the faces-dev folder with --faces")
    args.out.mkdir(parents=True, exist_ok=True)
    use_heldout_models()  # the held-out twins by name too (--model faceapi-ft-heldout --assets benchmarks/models)
    base = PipelineConfig.for_method("default", model=args.model)
    # every face the detector finds is read, each on its own: the raw readings the smoother weighs
    config = replace(base, min_judge_px=0, min_sharpness=0.0, tracking=False, smooth_tau_s=0.0)
    training = held_out(load_people(args.faces), keep=False)
    walks = walkthroughs(training, args.videos, args.out, prefix="fit")
    x, y = readings(walks, config)
    mean, scale, coef, intercept = fit_logistic(x, y, nonnegative=[FEATURES.index("log2_height")])
    model = ReliabilityModel(
        base.model, tuple(map(float, mean)), tuple(map(float, scale)), tuple(map(float, coef)), intercept
    )
    note = f"fitted by benchmarks/reliability.py on {len(y)} readings of {args.videos} training-side walkthroughs"
    text = model.to_json(note=note)
    targets = [reliability_path(base.model, args.assets)]
    if args.also_default:
        targets.append(reliability_path("default", args.assets))
    for target in targets:
        target.write_text(text)
        print(f"wrote {target}")
    report: dict[str, object] = {"model": base.model, "training": calibration(model, x, y)}
    held = sorted(args.out.glob("walk_*_6s.mp4"))[: args.check_videos]
    if held:
        hx, hy = readings([Walkthrough.read(p) for p in held], config)
        report["held_out"] = calibration(model, hx, hy)
    print(json.dumps(report, indent=1))
    print("coefficients (standardised):", dict(zip(FEATURES, np.round(coef, 3).tolist(), strict=True)))
    (args.out / f"reliability-{Path(base.model).stem}.json").write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
