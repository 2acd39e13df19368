"""Calibration of the frame, scene and recording confidence on held-out people, and the group
emotion table (scene and recording emotion right, share error, calibration error) of
docs/benchmarks/group-emotion.md.

    nice -n 10 python -m benchmarks.calibration                  # fit, then the table at 15 and 30 fps
    python -m benchmarks.calibration --fps 15 --videos 4 --fit-videos 3   # quicker

1. The held-out people (benchmarks/finetune.py's split: outside all training) are split in two
   halves by person. Walkthroughs of half A (``calA_*``) fit the logistic maps, walkthroughs of half
   B (``calB_*``) measure the expected calibration error (ECE, 10 bins) before and after, and a
   reliability diagram of both is drawn (``--out``/reliability.png). Both halves are filmed at each
   ``--fit-fps`` and fitted and measured together: one map serves every frame rate.
   - a frame's confidence: the logistic of the fused mass of its emotion (fuse.frame_confidence,
     ``PipelineConfig.frame_calibration``); "before" is the figure frames carried until then, the
     mean of their faces' reliability times mass (fuse.frame_weight, what the weighted rule weighs);
   - a scene's and a recording's: the logistic of the share of its frames with its emotion
     (``PipelineConfig.span_calibration``; the raw figure is the share itself).
2. The table: the standard walkthroughs of benchmarks/accuracy.py (all held-out people; half of
   them were in the fit, by person, in other walks) at each ``--fps``, the default (scene rule
   ``frames``) and the rule before (``weighted``), each with the maps the product ships
   (``--maps``: these instead).

The engine runs once per walkthrough; the scene rules differ only in the summary, which is
recomputed from the same frames (app.pipeline.run.summarise).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from app.pipeline.config import PipelineConfig, SceneRule
from app.pipeline.fuse import frame_weight
from app.pipeline.run import analyze, summarise
from app.pipeline.sources import open_source
from app.pipeline.types import Analysis
from benchmarks.accuracy import DEFAULT_FACES, OUT, Engines, WalkScore, ece, held_out, walkthroughs
from benchmarks.shared import HELDOUT_DEFAULT, use_heldout_models
from benchmarks.synth import Person, Walkthrough, load_people


def halves(people: list[Person]) -> tuple[list[Person], list[Person]]:
    """Held-out people in two halves, by person (every other one in name order)."""
    names = sorted({Path(p.file).name for p in people})
    a = set(names[0::2])
    return [p for p in people if Path(p.file).name in a], [p for p in people if Path(p.file).name not in a]


def fit_logistic(x: np.ndarray, y: np.ndarray, ridge: float = 1e-3) -> tuple[float, float]:
    """(a, b) of P(right) = 1 / (1 + exp(-(a x + b))), by Newton's method on the log-likelihood."""
    w = np.zeros(2)
    design = np.column_stack([x, np.ones_like(x)])
    for _ in range(100):
        p = 1.0 / (1.0 + np.exp(-(design @ w)))
        grad = design.T @ (p - y) + ridge * w
        hess = (design * (p * (1 - p))[:, None]).T @ design + ridge * np.eye(2)
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-9:
            break
    return (round(float(w[0]), 4), round(float(w[1]), 4))


def logistic(x: float, ab: tuple[float, float]) -> float:
    return 1.0 / (1.0 + math.exp(-(ab[0] * x + ab[1])))


def run_walks(walks: list[Walkthrough], config: PipelineConfig, engines: Engines) -> list[Analysis]:
    return [analyze(open_source(w.path), config, engines.detector(config), engines.classifier(config)) for w in walks]


def score(
    analyses: list[Analysis], walks: list[Walkthrough], config: PipelineConfig, frame_map: tuple[float, float] | None
) -> WalkScore:
    """The walkthroughs scored with ``config``'s scene rule and span calibration (the summary
    recomputed from the analysed frames); ``frame_map``: frame confidences through that logistic."""
    s = WalkScore()
    for a, w in zip(analyses, walks, strict=True):
        s.add(summarise(a.source, config, a.frames, a.timings), w)
    if frame_map is not None:
        s.frame_confidence = [(logistic(c, frame_map), r) for c, r in s.frame_confidence]
    return s


def weight_pairs(analyses: list[Analysis], walks: list[Walkthrough]) -> list[tuple[float, bool]]:
    """(fuse.frame_weight, right) of every frame with a face in sight: the frame confidence before
    it was calibrated, scored as a confidence."""
    pairs = []
    for a, w in zip(analyses, walks, strict=True):
        for f, truth in zip(a.frames, w.frames, strict=True):
            weight = frame_weight(f.faces, f.emotion)
            if truth.valence is not None and weight is not None:
                pairs.append((weight, f.emotion is truth.valence))
    return pairs


def reliability_points(pairs: list[tuple[float, bool]], bins: int = 10) -> tuple[list[float], list[float], list[int]]:
    conf = np.asarray([c for c, _ in pairs])
    right = np.asarray([r for _, r in pairs], dtype=float)
    which = np.minimum((conf * bins).astype(int), bins - 1)
    xs, ys, ns = [], [], []
    for b in range(bins):
        inside = which == b
        if inside.any():
            xs.append(float(conf[inside].mean()))
            ys.append(float(right[inside].mean()))
            ns.append(int(inside.sum()))
    return xs, ys, ns


def diagram(curves: dict[str, dict[str, list[tuple[float, bool]]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(5 * len(curves), 5.6))
    for ax, (title, series) in zip(np.atleast_1d(axes), curves.items(), strict=True):
        ax.plot([0, 1], [0, 1], color="#999", linestyle="--", linewidth=1, label="perfect")
        for name, pairs in series.items():
            xs, ys, ns = reliability_points(pairs)
            ax.plot(xs, ys, marker="o", label=f"{name} (ECE {ece(pairs):.3f})")
            for x, y, n in zip(xs, ys, ns, strict=True):
                ax.annotate(str(n), (x, y), fontsize=7, textcoords="offset points", xytext=(3, -9))
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.04)
        ax.set_xlabel("confidence (numbers: frames or spans in the bin)")
        ax.set_ylabel("share right")
        ax.set_title(title)
        # The curves fill the square (most bins sit high, a few spans fall to 0): the legend goes below it.
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table_row(name: str, fps: float, s: WalkScore) -> dict[str, object]:
    r = s.summary(fps)
    return {
        "run": name,
        "fps": fps,
        "scenes_right": r["scenes_right"],
        "recordings_right": r["videos_right"],
        "scene_share_mae": r["scene_share_mae"],
        "recording_share_mae": r["video_share_mae"],
        "frame_ece": r["frame_ece"],
        "span_ece": r["span_ece"],
        "frame_valence_acc": r["frame_valence_acc"],
        **s.mixed_summary(),
        "spans": s.spans,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=DEFAULT_FACES, help="faces-dev folder (labels.csv, images/)")
    parser.add_argument("--fps", type=float, nargs="+", default=[15.0, 30.0], help="frame rates of the table")
    parser.add_argument("--videos", type=int, default=10, help="walkthroughs of the table (3 groups each)")
    parser.add_argument("--fit-videos", type=int, default=5, help="walkthroughs of each half for the calibration")
    parser.add_argument(
        "--fit-fps", type=float, nargs="+", default=[15.0, 30.0], help="frame rates of the calibration walkthroughs"
    )
    parser.add_argument("--model", default=HELDOUT_DEFAULT, help="emotion model (default: the held-out twin)")
    parser.add_argument("--out", type=Path, default=OUT, help="videos, calibration.json and reliability.png")
    parser.add_argument(
        "--maps",
        type=float,
        nargs=4,
        default=None,
        metavar=("FRAME_A", "FRAME_B", "SPAN_A", "SPAN_B"),
        help="skip the fit (part 1): the table with these logistic maps (a run's calibration.json; 0 0: raw)",
    )
    args = parser.parse_args()
    if not (args.faces / "labels.csv").is_file():
        parser.error(f"{args.faces}: no labels.csv here; give the faces-dev folder with --faces")
    args.out.mkdir(parents=True, exist_ok=True)
    use_heldout_models()
    # the frames carry the raw mass (frame_calibration 0 0): the maps are applied when scoring
    default = replace(PipelineConfig.for_method("default", model=args.model), frame_calibration=(0.0, 0.0))
    engines = Engines()
    people = held_out(load_people(args.faces))

    report: dict[str, object] = {"model": default.model}
    frame_map: tuple[float, float] | None
    if args.maps:
        frame_map, span_map = (args.maps[0], args.maps[1]), (args.maps[2], args.maps[3])
        report |= {"frame_map": frame_map, "span_map": span_map, "fit": "given (--maps; 0 0: raw)"}
        frame_map = None if frame_map == (0.0, 0.0) else frame_map
    else:  # fit and report the maps; the table scores the product as it ships
        calibrate(args, default, engines, people, report)
        shipped = PipelineConfig()
        frame_map, span_map = shipped.frame_calibration, shipped.span_calibration
        report |= {"table_maps": {"frame": frame_map, "span": span_map, "from": "PipelineConfig (shipped)"}}
    calibrated = replace(default, span_calibration=span_map)
    # 2. the table: standard walkthroughs at each fps, both scene rules, calibrated spans
    rows = []
    for fps in args.fps:
        walks = walkthroughs(people, args.videos, args.out, fps=fps)
        runs = run_walks(walks, default, engines)
        for name, rule in (
            ("default (frames, each once)", SceneRule.FRAMES),
            ("weighted (the rule before)", SceneRule.WEIGHTED),
        ):
            config = replace(calibrated, scene_rule=rule)
            row = table_row(name, fps, score(runs, walks, config, frame_map))
            row["frame_ece_before"] = ece(weight_pairs(runs, walks))
            rows.append(row)
            print("  " + "  ".join(f"{k} {v}" for k, v in row.items() if k != "spans"), flush=True)
    report["table"] = rows
    name = "calibration.json" if not args.maps else f"calibration-{'-'.join(f'{f:g}' for f in args.fps)}fps.json"
    (args.out / name).write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out / name}")


def calibrate(
    args: argparse.Namespace,
    default: PipelineConfig,
    engines: Engines,
    people: list[Person],
    report: dict[str, object],
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Part 1: the logistic maps fitted on half A's walkthroughs, scored on half B's (ECE before
    and after, the reliability diagram)."""
    half_a, half_b = halves(people)
    print(f"held-out people: {len(people)} photos; half A {len(half_a)}, half B {len(half_b)}", flush=True)
    fit_walks, test_walks = [], []
    for fps in args.fit_fps:  # the same maps serve every frame rate: fitted on all of them together
        fit_walks += walkthroughs(half_a, args.fit_videos, args.out, prefix="calA", fps=fps)
        test_walks += walkthroughs(half_b, args.fit_videos, args.out, prefix="calB", fps=fps)
    fit_runs = run_walks(fit_walks, default, engines)
    test_runs = run_walks(test_walks, default, engines)
    raw = replace(default, span_calibration=(0.0, 0.0))
    fitted = score(fit_runs, fit_walks, raw, None)
    frame_map = fit_logistic(*_xy(fitted.frame_confidence))
    span_x = [(s, r) for s, r in fitted.span_confidence]  # raw: the share itself
    span_map = fit_logistic(*_xy(span_x))
    calibrated = replace(default, span_calibration=span_map)
    before = score(test_runs, test_walks, raw, None)
    shipped = PipelineConfig()
    current = score(
        test_runs, test_walks, replace(default, span_calibration=shipped.span_calibration), shipped.frame_calibration
    )
    after = score(test_runs, test_walks, calibrated, frame_map)
    by_fps = {}
    n = args.fit_videos
    for i, fps in enumerate(args.fit_fps):
        runs, walks = test_runs[i * n : (i + 1) * n], test_walks[i * n : (i + 1) * n]
        raw_fps, after_fps = score(runs, walks, raw, None), score(runs, walks, calibrated, frame_map)
        by_fps[f"{fps:g}"] = {
            "frames": len(raw_fps.frame_confidence),
            "frame_accuracy": round(float(np.mean([r for _, r in raw_fps.frame_confidence])), 4),
            "frame_ece_before": ece(weight_pairs(runs, walks)),
            "frame_ece_raw_mass": ece(raw_fps.frame_confidence),
            "frame_ece_after": ece(after_fps.frame_confidence),
            "span_ece_before": ece(raw_fps.span_confidence),
            "span_ece_after": ece(after_fps.span_confidence),
        }
    report |= {
        "frame_map": frame_map,
        "span_map": span_map,
        "fit": {"walks": len(fit_walks), "frames": len(fitted.frame_confidence), "spans": len(span_x)},
        "test": {
            "walks": len(test_walks),
            "frames": len(before.frame_confidence),
            "spans": len(before.span_confidence),
            "frame_ece_before": ece(weight_pairs(test_runs, test_walks)),
            "frame_ece_raw_mass": ece(before.frame_confidence),
            "frame_ece_after": ece(after.frame_confidence),
            "frame_ece_current_default": ece(current.frame_confidence),
            "span_ece_before": ece(before.span_confidence),
            "span_ece_current_default": ece(current.span_confidence),
            "span_ece_after": ece(after.span_confidence),
        },
        "test_by_fps": by_fps,
    }
    print(f"calibration (fit on half A, measured on half B): {json.dumps(report, indent=1)}", flush=True)
    diagram(
        {
            "frames (half B walkthroughs)": {
                "before (reliability x mass)": weight_pairs(test_runs, test_walks),
                "raw (fused mass)": before.frame_confidence,
                "calibrated": after.frame_confidence,
            },
            "scenes and recordings (half B)": {
                "raw (share of the emotion)": before.span_confidence,
                "the default's map": current.span_confidence,
                "refitted here": after.span_confidence,
            },
        },
        args.out / "reliability.png",
    )
    print(f"wrote {args.out / 'reliability.png'}", flush=True)
    return frame_map, span_map


def _xy(pairs: list[tuple[float, bool]]) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray([c for c, _ in pairs], dtype=np.float64), np.asarray([r for _, r in pairs], dtype=np.float64)


if __name__ == "__main__":
    main()
