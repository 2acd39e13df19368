"""What the commands share: engine options, running an analysis with a progress bar, the summary."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from app.pipeline.config import DetectorName, Fusion, Method, PipelineConfig
from app.pipeline.types import Analysis

EXIT_USAGE = 2
DEFAULTS = PipelineConfig()  # the default method's settings, for the help texts


def add_engine_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--beta", type=int, default=None, help="frames per block for scene detection (default 10)")
    p.add_argument(
        "--detector",
        choices=[d.value for d in DetectorName],
        default=None,
        help="face detector (default: yunet; haar with --method paper)",
    )
    p.add_argument(
        "--fusion",
        choices=[f.value for f in Fusion],
        default=None,
        help="how faces of a frame are fused (default predominant)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="emotion model: faceapi-ft+minixception-ft+facerec-ft (default: the two fine-tuned networks and a "
        "head on the face recognition network), faceapi-ft+minixception-ft (the default before: about 10%% faster, "
        "reads unseen people's walk-ups worse, far faces most), faceapi-ft, minixception-ft, facerec-ft, "
        "minixception (FER2013, the paper method's), faceapi (face-api.js as published), a file, a registered "
        "name, or several joined by + (an ensemble)",
    )
    p.add_argument(
        "--min-face",
        type=int,
        default=None,
        metavar="PX",
        help="ignore faces whose shorter side is below PX pixels (default 16: faces about 20 px tall are kept)",
    )
    p.add_argument(
        "--min-score",
        type=float,
        default=None,
        metavar="S",
        help="YuNet detector confidence, 0-1, a face needs (default 0.4; haar gives no score)",
    )
    p.add_argument(
        "--detect-fps",
        type=float,
        default=None,
        metavar="N",
        help="detect faces at most N times a second, the tracks carrying faces across the frames between "
        "(default 15: every other frame of 30 fps video; 0: every frame, slower, a little more accurate)",
    )
    p.add_argument(
        "--far-search",
        type=float,
        default=None,
        metavar="X",
        help="when a frame shows no face of 40 px or more, look again on the frame scaled up X times, where "
        "faces of 10-20 px become findable (default 2; a live stream at most 1.5; 0: never, faster)",
    )
    p.add_argument(
        "--smooth",
        type=float,
        default=None,
        metavar="S",
        help="time constant, in seconds, of each face track's smoothing: far, unsure readings borrow the "
        f"close-up ones within about S seconds (default {DEFAULTS.smooth_tau_s:g}; 0: every reading "
        "on its own)",
    )
    p.add_argument(
        "--change-penalty",
        type=float,
        default=None,
        metavar="E",
        help="evidence a track's readings need before its valence is taken to have changed; the smoothing "
        f"never reaches across a change (default {DEFAULTS.smooth_change_penalty:g}: a few sure readings "
        "or many unsure ones; higher: fewer, later changes; 0: the smoothing runs across changes)",
    )
    p.add_argument(
        "--identity-every",
        type=float,
        default=None,
        metavar="S",
        help="how often, in seconds, each face track's face is described to catch another person taking "
        "an earlier one's place (the track is cut there and its smoothing restarts; faces of 32 px or "
        f"more; default {DEFAULTS.identity_every_s:g}; 0: never, a little faster)",
    )
    p.add_argument(
        "--fill-gaps",
        type=float,
        default=None,
        metavar="S",
        help="where the detector misses a tracked face for at most S seconds and finds it again, put it "
        "back, its box and reading taken between the two sides (recordings, once read; default "
        f"{DEFAULTS.fill_gaps_s:g}; 0: only faces detected or followed between detections)",
    )
    p.add_argument(
        "--method",
        choices=[m.value for m in Method],
        default="default",
        help="default (better) or paper (reproduces Quiroz et al. 2022)",
    )


IMAGES_HELP = (
    "what a folder of images is: frames (one video's frames: faces tracked and smoothed across them), "
    "photos (unrelated photos, each read on its own), or auto (the default: frames only when every "
    "name is one prefix and a consecutive number, e.g. frame_0001.jpg, frame_0002.jpg..., and every "
    "image has the same size; otherwise photos)"
)


def add_images_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--images", choices=["auto", "frames", "photos"], default="auto", help=IMAGES_HELP)


#: the engine settings the options set, for errors that name the option the user typed
OPTION_OF = {
    "score_threshold": "--min-score",
    "min_face_px": "--min-face",
    "max_detects_per_s": "--detect-fps",
    "far_search_scale": "--far-search",
    "smooth_tau_s": "--smooth",
    "smooth_change_penalty": "--change-penalty",
    "identity_every_s": "--identity-every",
    "fill_gaps_s": "--fill-gaps",
    "beta": "--beta",
}


def engine_config(args: argparse.Namespace) -> PipelineConfig:
    try:
        return _engine_config(args)
    except ValueError as exc:
        message = str(exc)
        for setting, option in OPTION_OF.items():
            message = message.replace(setting, option)
        raise ValueError(message) from None


def _engine_config(args: argparse.Namespace) -> PipelineConfig:
    return PipelineConfig.for_method(
        args.method,
        beta=args.beta,
        detector=args.detector,
        fusion=args.fusion,
        model=args.model,
        min_face_px=args.min_face,
        score_threshold=args.min_score,
        max_detects_per_s=args.detect_fps,
        far_search_scale=args.far_search,
        smooth_tau_s=args.smooth,
        smooth_change_penalty=args.change_penalty,
        identity_every_s=args.identity_every,
        fill_gaps_s=args.fill_gaps,
    )


def run_analysis(
    path: Path, config: PipelineConfig, *, quiet: bool, topic: str | None = None, images: str = "auto"
) -> Analysis:
    from tqdm import tqdm

    from app.pipeline.classify import make_classifier
    from app.pipeline.detect import make_detector
    from app.pipeline.run import analyze
    from app.pipeline.sources import open_source

    source = open_source(path, topic=topic, images=images)
    detector, classifier = make_detector(config), make_classifier(config.model)
    bar = tqdm(
        total=source.info.frames or None,
        unit="frame",
        desc=path.name,
        disable=quiet or None,
        file=sys.stderr,
        leave=False,
    )

    def progress(done: int, _total: int | None) -> None:
        bar.update(done - bar.n)

    try:
        return analyze(source, config, detector, classifier, progress=progress)
    finally:
        bar.close()


def service_settings(args: argparse.Namespace) -> Any:
    from app.settings import Settings

    overrides = {
        k: v
        for k, v in {
            "data_dir": args.data,
            "host": getattr(args, "host", None),
            "port": getattr(args, "port", None),
        }.items()
        if v is not None
    }
    settings = Settings(**overrides)
    # the engine (app/pipeline/models.py) finds registered models where the service looks: under --data
    os.environ["GROUPMOOD_MODELS_DIR"] = str(settings.registry.resolve())
    return settings
