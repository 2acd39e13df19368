"""ROS bag reading speed: frames/s from bags of each kind, against decoding the same frames from mp4.

    python -m benchmarks.rosbag                  # 360 frames (the demo clip five times), 640x360
    python -m benchmarks.rosbag --frames 1000 --repeat 3

Each bag is written with rosbags' writers (tests/bags.py) into a temporary folder, then read
through `open_source` as the engine reads it (topic choice, header stamps, conversion to BGR).
The reading includes the first pass that measures fps on up to FPS_SAMPLE stamps.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

KINDS = {
    "ROS 1 raw bgr8": {"ros": 1},
    "ROS 1 raw yuv422 (padded step)": {"ros": 1, "encoding": "yuv422", "pad": 8},
    "ROS 1 raw mono16": {"ros": 1, "encoding": "mono16"},
    "ROS 1 png, lz4 chunks": {"ros": 1, "kind": "png", "compress": True},
    "ROS 2 sqlite3 raw rgb8": {"ros": 2, "encoding": "rgb8"},
    "ROS 2 mcap jpeg": {"ros": 2, "storage": "mcap", "kind": "jpeg"},
}


def _read(path: Path) -> tuple[int, float]:
    from app.pipeline.sources import open_source

    t = time.perf_counter()
    n = sum(1 for _ in open_source(path))
    return n, time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=360, help="frames per bag (the demo clip repeated)")
    parser.add_argument("--repeat", type=int, default=3, help="reads per bag; the median is shown")
    args = parser.parse_args()

    import cv2

    from tests.bags import DEMO_CLIP, video_frames, write_bag

    clip = video_frames()
    frames = [clip[i % len(clip)] for i in range(args.frames)]
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        mp4 = d / "clip.mp4"
        out = cv2.VideoWriter(str(mp4), cv2.VideoWriter_fourcc(*"mp4v"), 30, (frames[0].shape[1], frames[0].shape[0]))
        for f in frames:
            out.write(f)
        out.release()
        rows = [("mp4 (mp4v), OpenCV/FFmpeg", mp4)]
        for name, options in KINDS.items():
            path = d / (name.replace(" ", "_").replace(",", "").replace("(", "").replace(")", ""))
            if options["ros"] == 1:
                path = path.with_suffix(".bag")
            rows.append((name, write_bag(path, frames, **options)))  # type: ignore[arg-type]
        print(
            f"{args.frames} frames of {DEMO_CLIP.name} ({frames[0].shape[1]}x{frames[0].shape[0]}), "
            f"median of {args.repeat} reads"
        )
        print(f"{'source':<34} {'MB':>7} {'frames/s':>9} {'ms/frame':>9}")
        for name, path in rows:
            size = sum(p.stat().st_size for p in path.rglob("*")) if path.is_dir() else path.stat().st_size
            times = []
            for _ in range(args.repeat):
                n, seconds = _read(path)
                assert n == args.frames, (name, n)
                times.append(seconds)
            s = statistics.median(times)
            print(f"{name:<34} {size / 1e6:>7.1f} {n / s:>9.0f} {1000 * s / n:>9.2f}")


if __name__ == "__main__":
    main()
