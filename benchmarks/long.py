"""Long recordings: day-long recordings must open in a second. For recordings of 1 h and 8 h at 15 fps
(54,000 / 432,000 frames, 2-4 faces a frame), made directly in the database through the worker's writer
(no engine run), against a fresh `groupmood serve` on 127.0.0.1 for each length:

- write throughput of the synthetic frames (frames/s through the single writer);
- every request the timeline page makes on opening (recording, timeline bins, scenes, analyses, the
  inspector's first frame), alone and all together as the page sends them;
- zoom and pan requests (/timeline of random windows), p50 and p95;
- /frames of a 1,000-frame range, p50 and p95, and its size;
- export.csv and export.json: time to the first byte, total time, MB/s and frames/s;
- peak RSS of the web process (VmHWM of /proc/PID/status) after all of it.

    python -m benchmarks.long                   # 1 h and 8 h
    python -m benchmarks.long --hours 0.05      # a quick run
    python -m benchmarks.long --hours 1 --zooms 100 --out benchmarks/out/long.json

Traffic goes only to 127.0.0.1, bounded in count and time.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import tempfile
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from app.pipeline.types import EMOTIONS, VALENCES, Face, FaceBox, FrameResult

ROOT = Path(__file__).resolve().parents[1]
SCENE_FRAMES = 900  # a group a minute at 15 fps
BINS = 1200  # what the page asks for at 1366 px


def synthetic_results(frames: int, fps: float, seed: int = 1, start: int = 1) -> Iterator[FrameResult]:
    """A robot walking up to a new group every minute: 2-4 faces that grow from 40 to 170 px."""
    rng = random.Random(seed)
    for n in range(start, start + frames):
        k = (n - 1) % SCENE_FRAMES
        side = 40 + 130 * k / SCENE_FRAMES + rng.uniform(-3, 3)
        mood = ((n - 1) // SCENE_FRAMES) % 3
        faces = []
        for j in range(rng.randint(2, 4)):
            label = EMOTIONS[(3, 6, 4)[mood]] if rng.random() < 0.6 else rng.choice(EMOTIONS)
            probs = tuple(0.7 if e == label else 0.05 for e in EMOTIONS)
            box = FaceBox(60.0 + 140 * j + rng.uniform(0, 5), 80.0 + rng.uniform(0, 5), side, side * 1.1, 0.9)
            faces.append(Face(box, probs, 1 + j + 4 * ((n - 1) // SCENE_FRAMES), round(rng.random(), 3)))
        area = max(f.box.area for f in faces)
        yield FrameResult(n, (n - 1) / fps, None, tuple(faces), VALENCES[mood], detected_area=area, confidence=0.8)


def seed_recording(data: Path, frames: int, fps: float = 15.0, batch: int = 2000) -> tuple[int, float]:
    """A done recording of ``frames`` frames written through the writer (persist.write_frames, in the
    batches the job runner flushes), its scenes and an analysis row; returns (id, seconds writing)."""
    from app.db import repository as repo
    from app.db.migrate import upgrade
    from app.db.models import AnalysisRow, Recording, RecordingStatus
    from app.db.session import make_engine, make_sessionmaker
    from app.settings import Settings
    from app.worker import persist
    from app.worker.writer import Writer

    data.mkdir(parents=True, exist_ok=True)
    engine = make_engine(Settings(data_dir=data).db_url)
    upgrade(engine)
    writer = Writer(make_sessionmaker(engine))

    def create(session: Any) -> int:
        rec = repo.create_recording(
            session,
            title=f"synthetic, {frames:,} frames",
            kind="upload",
            status=RecordingStatus.RUNNING,
            site="bench",
            settings={
                "beta": 10,
                "method": "default",
                "detector": "yunet",
                "fusion": "predominant",
                "model": "synthetic",
            },
        )
        rec.fps, rec.width, rec.height = fps, 640, 480
        return rec.id

    def finish(session: Any, *, rid: int) -> None:
        scenes = [
            {
                "number": k + 1,
                "start_frame": SCENE_FRAMES * k + 1,
                "end_frame": min(frames, SCENE_FRAMES * (k + 1)),
                "emotion": str(VALENCES[k % 3]),
                "key_frame": min(frames, SCENE_FRAMES * (k + 1)),
                "keyframe_path": None,
                "people": 4,
                "mix": {},
                "start_s": SCENE_FRAMES * k / fps,
                "end_s": (min(frames, SCENE_FRAMES * (k + 1)) - 1) / fps,
            }
            for k in range(-(-frames // SCENE_FRAMES))
        ]
        repo.replace_scenes(session, recording_id=rid, rows=scenes)
        emotions = [str(VALENCES[((n - 1) // SCENE_FRAMES) % 3]) for n in range(1, frames + 1)]
        session.add(AnalysisRow(recording_id=rid, settings={"beta": 10}, emotion="positive", frame_emotions=emotions))
        rec = session.get(Recording, rid)
        rec.status, rec.emotion, rec.frames = RecordingStatus.DONE, "positive", frames

    try:
        rid = writer.call(create)
        t0 = time.perf_counter()
        pending: list[FrameResult] = []
        for result in synthetic_results(frames, fps):
            pending.append(result)
            if len(pending) == batch:
                writer.call(persist.write_frames, recording_id=rid, rows=pending, frames=result.number)
                pending = []
        writer.call(persist.write_frames, recording_id=rid, rows=pending, frames=frames)
        seconds = time.perf_counter() - t0
        writer.call(finish, rid=rid)
    finally:
        writer.close()
        engine.dispose()
    return rid, seconds


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def get(url: str) -> tuple[float, int, float]:
    """(ms to the whole body, bytes, ms to the first byte)."""
    t0 = time.perf_counter()
    with urllib.request.urlopen(url, timeout=600) as r:
        first = r.read(1)
        ttfb = 1000 * (time.perf_counter() - t0)
        size = len(first)
        while block := r.read(1 << 20):
            size += len(block)
    return 1000 * (time.perf_counter() - t0), size, ttfb


def opening_paths(rid: int, first_frame: int) -> dict[str, str]:
    base = f"/api/v1/recordings/{rid}"
    return {
        "recording": base,
        "timeline (whole)": f"{base}/timeline?bins={BINS}",
        "scenes": f"{base}/scenes",
        "analyses": f"{base}/analyses?frame_emotions=false",
        "first frame": f"{base}/frames/{first_frame}",
    }


def page_open(url: str, paths: dict[str, str]) -> float:
    """The page's order: the recording, then timeline + scenes + analyses at once, then the first frame."""
    t0 = time.perf_counter()
    get(url + paths["recording"])
    threads = [threading.Thread(target=get, args=(url + paths[k],)) for k in ("timeline (whole)", "scenes", "analyses")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    get(url + paths["first frame"])
    return 1000 * (time.perf_counter() - t0)


def zoom_windows(frames: int, count: int, seed: int = 2) -> list[tuple[int, int]]:
    """Windows a person zooming and panning would show: spans from the whole to 60 frames."""
    rng = random.Random(seed)
    out = []
    for _ in range(count):
        span = max(60, int(frames * 10 ** rng.uniform(-3.5, 0)))
        start = rng.randint(1, max(1, frames - span + 1))
        out.append((start, min(frames, start + span - 1)))
    return out


def vm_hwm_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def bench_length(hours: float, fps: float, repeat: int, zooms: int) -> dict[str, Any]:
    from benchmarks.service import start_server

    frames = round(hours * 3600 * fps)
    out: dict[str, Any] = {"hours": hours, "frames": frames}
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        rid, seconds = seed_recording(data, frames, fps)
        out["write_s"], out["write_fps"] = seconds, frames / seconds
        out["db_mb"] = sum(p.stat().st_size for p in data.glob("groupmood.db*")) / 1e6
        print(f"{hours:g} h: wrote {frames:,} frames in {seconds:.1f} s ({frames / seconds:,.0f} frames/s)", flush=True)
        proc, url = start_server(data)
        try:
            out["rss_start_mb"] = vm_hwm_mb(proc.pid)
            paths = opening_paths(rid, 1)
            get(url + paths["timeline (whole)"])  # warm the OS cache and the app once, as a page reload would find it
            out["open"] = {}
            for name, path in paths.items():
                times = [get(url + path)[0] for _ in range(repeat)]
                out["open"][name] = {"p50_ms": statistics.median(times), "bytes": get(url + path)[1]}
            page = [page_open(url, paths) for _ in range(repeat)]
            out["open_all"] = {"p50_ms": statistics.median(page), "max_ms": max(page)}
            zoom_ms = [
                get(f"{url}/api/v1/recordings/{rid}/timeline?start={s}&end={e}&bins={BINS}")[0]
                for s, e in zoom_windows(frames, zooms)
            ]
            out["zoom"] = {"n": zooms, "p50_ms": statistics.median(zoom_ms), "p95_ms": percentile(zoom_ms, 0.95)}
            mid = frames // 2
            window = [get(f"{url}/api/v1/recordings/{rid}/frames?start={mid}&end={mid + 999}") for _ in range(repeat)]
            out["frames_1000"] = {
                "p50_ms": statistics.median(w[0] for w in window),
                "p95_ms": percentile([w[0] for w in window], 0.95),
                "mb": window[0][1] / 1e6,
            }
            for kind in ("csv", "json"):
                ms, size, ttfb = get(f"{url}/api/v1/recordings/{rid}/export.{kind}")
                out[f"export_{kind}"] = {
                    "s": ms / 1000,
                    "mb": size / 1e6,
                    "mb_s": size / 1e6 / (ms / 1000),
                    "frames_s": frames / (ms / 1000),
                    "ttfb_ms": ttfb,
                }
            out["rss_peak_mb"] = vm_hwm_mb(proc.pid)
        finally:
            proc.terminate()
            proc.wait(60)
    return out


def report(r: dict[str, Any]) -> None:
    print(f"{r['hours']:g} h ({r['frames']:,} frames), database {r['db_mb']:.0f} MB:")
    for name, v in r["open"].items():
        print(f"  open: GET {name:<18} p50 {v['p50_ms']:7.1f} ms  {v['bytes'] / 1e3:8.1f} kB")
    print(
        f"  open: all, as the page sends them   p50 {r['open_all']['p50_ms']:7.1f} ms"
        f"  max {r['open_all']['max_ms']:.1f} ms"
    )
    z = r["zoom"]
    print(f"  zoom/pan: {z['n']} timeline windows  p50 {z['p50_ms']:.1f} ms  p95 {z['p95_ms']:.1f} ms")
    f = r["frames_1000"]
    print(f"  GET /frames of 1,000 frames  p50 {f['p50_ms']:.1f} ms  p95 {f['p95_ms']:.1f} ms  {f['mb']:.2f} MB")
    for kind in ("csv", "json"):
        e = r[f"export_{kind}"]
        print(
            f"  export.{kind}: {e['s']:.2f} s, {e['mb']:.0f} MB, {e['mb_s']:.0f} MB/s, {e['frames_s']:,.0f} frames/s, "
            f"first byte {e['ttfb_ms']:.0f} ms"
        )
    print(
        f"  web process peak RSS (VmHWM): {r['rss_peak_mb']:.0f} MB (after start {r['rss_start_mb']:.0f} MB)",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hours", type=float, nargs="+", default=[1.0, 8.0], help="recording lengths (default 1 8)")
    parser.add_argument("--fps", type=float, default=15.0, help="frames per second of the recordings (default 15)")
    parser.add_argument("--repeat", type=int, default=10, help="requests of each kind on opening (default 10)")
    parser.add_argument("--zooms", type=int, default=60, help="random zoom/pan windows asked for (default 60)")
    parser.add_argument("--out", type=Path, help="also write the figures as JSON here")
    args = parser.parse_args()
    results = []
    for hours in args.hours:
        r = bench_length(hours, args.fps, args.repeat, args.zooms)
        report(r)
        results.append(r)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
