"""Real clips of people no model here was trained on, shrunk until their faces are far away.

    python -m benchmarks.real_clip                                  # the default, and each variant
    python -m benchmarks.real_clip --scales 1 0.2 --configs default "margin 0.1:frame_crop_margin=0.1"

Two clips of ../shared/data/videos (MIT, py-feat's test data), labelled by eye from their frames:

- `WolfgangLanger_Pexels.mp4`: a woman, 472 frames at 23.98 fps; 1-144 negative (crying), 247-472
  positive (smiling); 145-246 (a hand over her mouth, looking up, the smile forming) left out.
- `single_face.mp4`: a man, 72 frames at 30 fps; 1-17 neutral, 20-72 positive (smiling); 18-19
  (the smile starting) left out.

Each --scale shrinks every frame and sets it in the middle of a grey 640x480 frame with a little
sensor noise (MPEG-4), so the face keeps its real surroundings (hair, shoulders, the wall behind)
at every size: 1.0 gives faces of about 300 and 210 px, 0.09 about 26 and 19. Each copy is analysed by
the whole method with each --configs entry (``NAME:field=value,field=value`` of PipelineConfig;
``default`` alone is the default); scored: labelled frames whose valence is right (a frame with no
emotion is wrong), by clip and label. Two people and one change each: a check on real footage
beside the synthetic walkthroughs (whose people each hold one photo's expression), not a
benchmark of its own weight.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.run import analyze
from app.pipeline.sources import open_source
from app.pipeline.types import Valence
from benchmarks.shared import shared_dir

#: each clip's labels, by 1-based frame number (inclusive ranges); the frames between are unclear
LABELS: dict[str, tuple[tuple[int, int, Valence], ...]] = {
    "WolfgangLanger_Pexels.mp4": ((1, 144, "negative"), (247, 472, "positive")),
    "single_face.mp4": ((1, 17, "neutral"), (20, 72, "positive")),
}
CONFIGS = (
    "default",
    "margin 0.1:frame_crop_margin=0.1",
    "margin 0.2:frame_crop_margin=0.2",
    "no smoothing:smooth_tau_s=0",
    "no change cuts:smooth_change_penalty=0",
    "change penalty 8 (the default before):smooth_change_penalty=8",
    "reliability power 2:reliability_power=2",
)


def truth(clip: str, number: int) -> Valence | None:
    return next((v for first, last, v in LABELS[clip] if first <= number <= last), None)


def parse_config(spec: str, base: PipelineConfig) -> tuple[str, PipelineConfig]:
    """``NAME:field=value,...`` -> (NAME, the base with those fields); ``default`` -> the base."""
    name, _, fields = spec.partition(":")
    changes: dict[str, object] = {}
    for item in filter(None, fields.split(",")):
        key, _, value = item.partition("=")
        current = getattr(base, key.strip())  # an unknown field is an AttributeError, said plainly
        changes[key.strip()] = type(current)(value) if not isinstance(current, bool) else value == "true"
    return name, replace(base, **changes)  # type: ignore[arg-type]


def far_copy(source: Path, scale: float, out: Path) -> Path:
    """The clip with every frame shrunk by ``scale`` and set in a grey 640x480 frame."""
    cap = cv2.VideoCapture(str(source))
    fps = cap.get(cv2.CAP_PROP_FPS) or 24.0
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), fps, (640, 480))
    rng = np.random.default_rng(0)
    try:
        while True:
            ok, image = cap.read()
            if not ok:
                break
            small = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)[:480, :640]
            frame = np.full((480, 640, 3), 90, np.uint8)
            h, w = small.shape[:2]
            y0, x0 = (480 - h) // 2, (640 - w) // 2
            frame[y0 : y0 + h, x0 : x0 + w] = small
            writer.write(np.clip(frame + rng.normal(0, 3, frame.shape), 0, 255).astype(np.uint8))
    finally:
        cap.release()
        writer.release()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clips", nargs="+", default=list(LABELS), choices=list(LABELS))
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 0.5, 0.3, 0.2, 0.13, 0.09])
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), help="NAME:field=value,... or default")
    parser.add_argument("--model", default=PipelineConfig().model, help="emotion model of every config")
    parser.add_argument("--out", type=Path, default=None, help="also write the figures as JSON here")
    args = parser.parse_args()
    folder = shared_dir() / "data" / "videos"
    missing = [c for c in args.clips if not (folder / c).is_file()]
    if missing:
        raise SystemExit(f"{folder}: {', '.join(missing)} not found (the shared data folder holds the real clips)")
    started = time.monotonic()
    base = replace(PipelineConfig(), model=args.model)
    configs = [parse_config(spec, base) for spec in args.configs]
    detector = make_detector(base)
    classifier = make_classifier(args.model)
    rows = []
    print(f"{'clip':<26} {'scale':>5} {'face px':>7}  {'config':<22} {'right':>7}  by label")
    with tempfile.TemporaryDirectory() as tmp:
        for clip in args.clips:
            for scale in args.scales:
                path = far_copy(folder / clip, scale, Path(tmp) / f"far_{scale:g}.mp4")
                for name, config in configs:
                    frames = analyze(open_source(path), config, detector, classifier).frames
                    right: dict[str, list[int]] = {label: [0, 0] for _, _, label in LABELS[clip]}
                    heights = [max(f.box.h for f in fr.faces) for fr in frames if fr.faces]
                    for fr in frames:
                        label = truth(clip, fr.number)
                        if label is not None:
                            right[label][1] += 1
                            right[label][0] += fr.emotion == label
                    share = sum(r[0] for r in right.values()) / sum(r[1] for r in right.values())
                    px = float(np.median(heights)) if heights else 0.0
                    by_label = {k: f"{a}/{n}" for k, (a, n) in right.items()}
                    row = {"clip": clip, "scale": scale, "face_px": px, "config": name, "right": share}
                    rows.append(row | by_label)
                    labels = "  ".join(f"{k} {v}" for k, v in by_label.items())
                    print(f"{clip:<26} {scale:>5g} {px:>7.0f}  {name:<22} {share:>7.1%}  {labels}", flush=True)
    if args.out is not None:
        args.out.write_text(json.dumps({"labels": LABELS, "model": args.model, "rows": rows}, indent=1))
    print(f"{time.monotonic() - started:.0f} s")


if __name__ == "__main__":
    main()
