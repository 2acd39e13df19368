"""Speed and memory of the engine on 640x480 video with 2-4 faces (2 CPU cores, no GPU).

    python -m benchmarks.speed                 # 1-minute video: decode / detect / full, per stage
    python -m benchmarks.speed --minutes 1 10  # also checks peak RSS stays flat with video length
    python -m benchmarks.speed --live 4        # also frame by frame (the live path), 4 passes
    python -m benchmarks.speed --repeat 3      # detect and full 3 times, alternating: speed drifts
    python -m benchmarks.speed --video W.mp4   # any video instead, e.g. a walkthrough of far groups

Each measurement runs in a fresh process, so peak RSS is that of one analysis. The test video
is made from the faces-dev photos (../shared, or --faces) and cached under benchmarks/out/.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.shared import faces_dev

OUT = Path(__file__).resolve().parent / "out"
DEFAULT_FACES = faces_dev()
FPS = 30.0


def make_video(minutes: float, faces: Path, out: Path = OUT) -> Path:
    import numpy as np

    from benchmarks.synth import load_people, make_groups, walk_frames, write_video

    out.mkdir(parents=True, exist_ok=True)
    path = out / f"speed_{minutes:g}min.mp4"
    if path.exists():
        return path
    frames = int(minutes * 60 * FPS)
    per_group = 90
    people = load_people(faces)
    groups = make_groups(people, -(-frames // per_group), np.random.default_rng(7))
    partial = path.with_name(f".partial-{path.name}")  # an interrupted run must not leave a broken cache
    write_video(walk_frames(groups, frames_per_group=per_group, start_px=60, end_px=150), partial, FPS)
    partial.replace(path)
    return path


def settings(pairs: list[str]) -> dict[str, object]:
    """``KEY=VALUE`` pairs as PipelineConfig overrides, each value of its field's type."""
    from app.pipeline.config import PipelineConfig

    defaults = PipelineConfig().as_dict()
    out: dict[str, object] = {}
    for pair in pairs:
        key, _, value = pair.partition("=")
        if key not in defaults or not value:
            raise SystemExit(f"--set {pair}: expected KEY=VALUE with KEY one of {', '.join(defaults)}")
        kind = type(defaults[key])
        out[key] = value.lower() in ("1", "true", "yes") if kind is bool else kind(value)
    return out


def child(mode: str, video: Path, method: str, model: str | None = None, overrides: list[str] = ()) -> dict[str, float]:
    """One measurement, in this process."""
    from app.pipeline.analyzer import FrameAnalyzer
    from app.pipeline.classify import make_classifier
    from app.pipeline.config import PipelineConfig
    from app.pipeline.detect import make_detector
    from app.pipeline.run import analyze
    from app.pipeline.sources import open_source
    from app.pipeline.types import Frame

    config = PipelineConfig.for_method(method, model=model, **settings(list(overrides)))
    source = open_source(video)
    result: dict[str, float] = {}
    t0 = time.perf_counter()
    if mode == "decode":
        n = sum(1 for _ in source)
    elif mode == "detect":
        detector = make_detector(config)
        n = faces = 0
        for frame in source:
            faces += len(detector.detect(frame.image))
            n += 1
        result["faces_per_frame"] = faces / n
    elif mode.startswith("live"):  # frame by frame, as a live stream is analysed, the video `passes` times
        config = config.for_live()
        analyzer = FrameAnalyzer(config, make_detector(config), make_classifier(config.model))
        n = 0
        for k in range(int(mode.removeprefix("live"))):
            for frame in open_source(video) if k else source:
                n += 1  # numbers go on across passes, as in one long live session
                analyzer.process([Frame(n, frame.image, frame.time_s)])
            result[f"peak_after_{k + 1}"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    else:
        samples: list[float] = []  # current RSS every 100 frames: flat in steady state, not only at the peak

        def sample(done: int, expected: int | None) -> None:
            if done % 100 == 0:
                samples.append(current_rss_mb())

        analysis = analyze(source, config, make_detector(config), make_classifier(config.model), progress=sample)
        samples = samples or [current_rss_mb()]  # a clip under 100 frames
        for share in (0.1, 0.5, 1.0):
            result[f"rss_at_{share:g}_mb"] = samples[max(0, round(share * len(samples)) - 1)]
        n = analysis.source.frames
        result.update({k: v for k, v in analysis.timings.items() if k != "wall_s"})
        result["faces_per_frame"] = sum(len(f.faces) for f in analysis.frames) / n
        result["scenes"] = len(analysis.scenes)
    wall = time.perf_counter() - t0
    result.update(
        frames=n, wall_s=wall, fps=n / wall, peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    )
    return result


def current_rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def measure(
    mode: str, video: Path, method: str, model: str | None = None, overrides: list[str] = ()
) -> dict[str, float]:
    cmd = [sys.executable, "-m", "benchmarks.speed", "--child", mode, str(video), "--method", method]
    cmd += ["--model", model] if model else []
    cmd += [f"--set={pair}" for pair in overrides]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{mode} on {video.name} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, nargs="+", default=[1.0])
    parser.add_argument("--method", default="default")
    parser.add_argument("--model", default=None, help="emotion model (default: the method's)")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a PipelineConfig setting, e.g. --set max_detects_per_s=0 (repeatable)",
    )
    parser.add_argument("--faces", type=Path, default=DEFAULT_FACES)
    parser.add_argument("--out", type=Path, default=OUT, help="where the test videos are made and kept")
    parser.add_argument(
        "--video", type=Path, default=None, help="time this video instead of the made ones (--minutes is ignored)"
    )
    parser.add_argument(
        "--live", type=int, default=0, metavar="N", help="also run the first video N times frame by frame (live path)"
    )
    parser.add_argument(
        "--repeat",
        type=int,
        default=1,
        metavar="N",
        help="run detect and full N times, alternating, on the first video; the ratio is the median of pairs",
    )
    parser.add_argument("--child", nargs=2, metavar=("MODE", "VIDEO"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child[0], Path(args.child[1]), args.method, args.model, args.set)))
        return
    settings(args.set)  # a bad --set fails here, not in each child
    if args.video is not None and not args.video.is_file():
        parser.error(f"--video {args.video}: no such file")
    if args.video is not None:
        args.minutes = [args.minutes[0]]
    rows = []
    for minutes in args.minutes:
        video = args.video or make_video(minutes, args.faces, args.out)
        modes = ["decode", *["detect", "full"] * max(1, args.repeat)] if minutes == args.minutes[0] else ["full"]
        for mode in modes:
            r = measure(mode, video, args.method, args.model, args.set)
            rows.append((minutes, mode, r))
            print(
                f"{minutes:g} min  {mode:<7} {r['frames']:>6.0f} frames  {r['fps']:7.1f} frames/s  "
                f"peak RSS {r['peak_rss_mb']:6.0f} MB",
                flush=True,
            )
            if mode == "full":
                n = r["frames"]
                print(
                    "         per frame: "
                    + ", ".join(
                        f"{k[:-2]} {1000 * r[k] / n:.2f} ms" for k in ("decode_s", "detect_s", "classify_s", "fuse_s")
                    )
                    + f"; {r['faces_per_frame']:.1f} faces/frame, {r['scenes']:.0f} scenes"
                )
                print(
                    "         RSS while running: "
                    + ", ".join(f"{share}% {r[f'rss_at_{share / 100:g}_mb']:.0f} MB" for share in (10, 50, 100))
                )
    if args.live:
        video = args.video or make_video(args.minutes[0], args.faces, args.out)
        r = measure(f"live{args.live}", video, args.method, args.model, args.set)
        peaks = ", ".join(f"{r[f'peak_after_{k}']:.0f}" for k in range(1, args.live + 1))
        print(
            f"{args.minutes[0]:g} min  live x{args.live} {r['frames']:>6.0f} frames  {r['fps']:7.1f} frames/s  "
            f"peak RSS after each pass: {peaks} MB"
        )
    by = {(m, mode): r for m, mode, r in rows}  # the last run of each
    first = args.minutes[0]
    detect = [r["fps"] for m, mode, r in rows if m == first and mode == "detect"]
    full = [r["fps"] for m, mode, r in rows if m == first and mode == "full"]
    ratios = [f / d for d, f in zip(detect, full, strict=True)]  # each full run against the detect run just before
    print(
        f"full / (decode + detect) = {statistics.median(ratios):.2f}"
        + (
            f" (median of {len(ratios)} pairs: {', '.join(f'{x:.2f}' for x in ratios)}; "
            f"full {statistics.median(full):.1f}, detect {statistics.median(detect):.1f} frames/s)"
            if len(ratios) > 1
            else ""
        )
    )
    if len(args.minutes) > 1:
        rss = [by[(m, "full")]["peak_rss_mb"] for m in args.minutes]
        print(
            "peak RSS by length: "
            + ", ".join(f"{m:g} min {r:.0f} MB" for m, r in zip(args.minutes, rss, strict=True))
            + f" ({100 * (rss[-1] / rss[0] - 1):+.1f}% from the first to the last)"
        )


if __name__ == "__main__":
    main()
