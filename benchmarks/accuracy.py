"""Accuracy of the engine: per face on faces-dev, per frame and per scene on robot-walk videos.

    python -m benchmarks.accuracy                # both parts, default vs paper
    python -m benchmarks.accuracy --videos 2     # fewer synthetic videos (faster)

Part 1 classifies every faces-dev photo (the biggest detected face, or the whole photo when the
detector finds none) and writes a confusion-matrix PNG. Part 2 makes "robot walks up to a group"
videos from the same photos (benchmarks/synth.py) and scores per-frame valence like the paper's
Tables 5/6, and the scene cuts against the true group changes. Figures go to benchmarks/out/.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from app.pipeline.classify import make_classifier
from app.pipeline.config import Fusion, PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.evaluate import evaluate
from app.pipeline.run import analyze
from app.pipeline.sources import open_source
from app.pipeline.types import EMOTIONS, VALENCES, Analysis
from app.training.data import Sample, split
from app.training.faces import FaceCropper
from app.training.metrics import confusion_png, score
from benchmarks.finetune import HELD_OUT, SPLIT_SEED
from benchmarks.shared import faces_dev
from benchmarks.synth import Person, TruthFrame, load_people, make_groups, walk_frames, write_video

OUT = Path(__file__).resolve().parent / "out"
DEFAULT_FACES = faces_dev()


def held_out(people: list[Person]) -> list[Person]:
    """The people the default model's fine-tuning never saw (the split of benchmarks/finetune.py)."""
    samples = [Sample(Path(p.file), p.label) for p in people]
    _, test = split(samples, HELD_OUT, SPLIT_SEED)
    keep = {s.path.name for s in test}
    return [p for p in people if p.file in keep]


def faces_dev(faces: Path, method: str, out: Path = OUT) -> dict[str, float]:
    """Per face, as `groupmood evaluate-faces` does it, with the method's detector and model."""
    config = PipelineConfig.for_method(method)
    people = held_out(load_people(faces))
    paths = [faces / "images" / p.file for p in people]
    cropper = FaceCropper(config)
    crops, _ = cropper.crops(paths)
    found = cropper.found
    classifier = make_classifier(config.model)
    size = classifier.batch_size
    probs = np.concatenate([classifier.predict(crops[i : i + size]) for i in range(0, len(crops), size)])
    scores = score([p.label for p in people], [EMOTIONS[i] for i in probs.argmax(1)], EMOTIONS)
    acc7, accv = scores.accuracy, scores.valence_accuracy
    confusion_png(
        scores,
        f"faces-dev held out, {method} ({config.detector} + {config.model}): {acc7:.1%} 7-class, {accv:.1%} valence",
        out / f"confusion_faces_dev_{method}.png",
    )
    return {"faces": len(people), "face_found": found, "acc7": acc7, "acc_valence": accv}


def scene_boundary_f1(analysis: Analysis, truth: list[TruthFrame], tolerance: int) -> tuple[float, float, float]:
    """Precision, recall, F1 of predicted scene starts against true group changes (within tolerance)."""
    true_cuts = [t.number for a, t in zip(truth, truth[1:], strict=False) if a.group != t.group]
    pred_cuts = [s.start_frame for s in analysis.scenes[1:]]
    matched, used = 0, set()
    for p in pred_cuts:
        best = min((abs(p - c), c) for c in true_cuts if c not in used) if len(used) < len(true_cuts) else None
        if best is not None and best[0] <= tolerance:
            used.add(best[1])
            matched += 1
    precision = matched / len(pred_cuts) if pred_cuts else 1.0
    recall = matched / len(true_cuts) if true_cuts else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, f1


def walks(
    faces: Path,
    n_videos: int,
    configs: dict[str, PipelineConfig],
    out: Path = OUT,
    frames_per_group: int = 75,
) -> dict[str, dict[str, float]]:
    people = held_out(load_people(faces))
    results: dict[str, dict[str, float]] = {}
    videos = []
    for v in range(n_videos):
        path = out / f"walk_heldout_{v + 1}.mp4"
        groups = make_groups(people, 6, np.random.default_rng(100 + v))
        truth = write_video(walk_frames(groups, frames_per_group=frames_per_group, seed=200 + v), path, 15.0)
        videos.append((path, truth))
    for name, config in configs.items():
        detector, classifier = make_detector(config), make_classifier(config.model)
        correct = labelled = scenes = groups = 0
        scene_right = scene_total = 0
        f1s = []
        confusion = np.zeros((3, 4), dtype=int)
        for path, truth in videos:
            analysis = analyze(open_source(path), config, detector, classifier)
            ev = evaluate(analysis, {t.number: t.valence for t in truth}, polar_weight=config.polar_weight)
            correct += ev.frames_correct
            labelled += ev.frames_labelled
            scenes += len(analysis.scenes)
            groups += truth[-1].group
            f1s.append(scene_boundary_f1(analysis, truth, tolerance=config.beta)[2])
            # scene emotion judged per true group: the predicted scene holding most of the group's frames
            for g in range(1, truth[-1].group + 1):
                members = [t.number for t in truth if t.group == g]
                scene_of = analysis.scene_of()
                majority = max({scene_of[n - 1] for n in members}, key=[scene_of[n - 1] for n in members].count)
                scene_total += 1
                scene_right += analysis.scenes[majority - 1].emotion is truth[members[0] - 1].valence
            for t, row in ev.confusion.items():
                confusion[[str(v) for v in VALENCES].index(t)] += [
                    row[c] for c in ("positive", "neutral", "negative", "none")
                ]
        results[name] = {
            "frames": labelled,
            "frame_acc": correct / labelled,
            "scenes_found": scenes,
            "true_groups": groups,
            "boundary_f1": float(np.mean(f1s)),
            "group_emotion_acc": scene_right / scene_total,
            "confusion": confusion.tolist(),  # type: ignore[dict-item]
        }
        print(
            f"  {name:<22} per-frame {correct / labelled:6.1%}  scenes {scenes:>3} (true {groups})  "
            f"cut F1 {np.mean(f1s):.2f}  group emotion {scene_right}/{scene_total}",
            flush=True,
        )
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=DEFAULT_FACES)
    parser.add_argument("--videos", type=int, default=4)
    parser.add_argument("--ablation", action="store_true", help="also score each improvement on its own")
    parser.add_argument("--frames-per-group", type=int, default=75, help="frames of each group's walk-up")
    parser.add_argument("--out", type=Path, default=OUT, help="where videos, figures and accuracy.json go")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    report: dict[str, object] = {}
    print("faces-dev, people held out of fine-tuning, per face:")
    for method in ("default", "paper"):
        r = faces_dev(args.faces, method, args.out)
        report[f"faces_dev_{method}"] = r
        print(
            f"  {method:<8} {r['faces']} faces ({r['face_found']} detected): 7-class {r['acc7']:.1%}, "
            f"valence {r['acc_valence']:.1%}"
        )
    default, paper = PipelineConfig.for_method("default"), PipelineConfig.for_method("paper")
    configs = {"default": default, "paper": paper}
    if args.ablation:
        configs |= {
            "default, FER2013 model": replace(default, model="minixception"),
            "paper, fine-tuned model": replace(paper, model=default.model),
            "default, no smoothing": replace(default, smoothing_alpha=1.0),
            "default, mean fusion": replace(default, fusion=Fusion.MEAN),
            "default, paper scenes": replace(default, scene_min_drop=0.0),
        }
    size = f"{args.videos} x 6 groups x {args.frames_per_group} frames"
    print(f"robot-walk videos of held-out people ({size}), per frame and per scene:")
    report["walks"] = walks(args.faces, args.videos, configs, args.out, args.frames_per_group)
    (args.out / "accuracy.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out / 'accuracy.json'} and the confusion matrices in {args.out}")


if __name__ == "__main__":
    main()
