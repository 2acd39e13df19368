"""Service latency: the live websocket at 15 fps of 640x480 JPEGs, and REST reads of a
54,000-frame recording (an hour at 15 fps). Starts its own `groupmood serve` on 127.0.0.1.

    python -m benchmarks.service                # both
    python -m benchmarks.service --seconds 40   # a longer stream

Traffic goes only to 127.0.0.1, bounded in count and time.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[1]


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def start_server(data: Path) -> tuple[subprocess.Popen[bytes], str]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = (data.parent / "serve.log").open("wb")
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "serve", "--data", str(data), "--port", str(port)],
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url + "/api/v1/health", timeout=2) as r:
                if b'"worker":true' in r.read():
                    return proc, url
        except OSError:
            time.sleep(0.3)
    proc.kill()
    raise SystemExit("the server did not start")


def stream_latency(url: str, video: Path, seconds: float, fps: float) -> dict[str, float]:
    from websockets.sync.client import connect

    cap = cv2.VideoCapture(str(video))
    jpegs = []
    while len(jpegs) < int(seconds * fps):
        ok, image = cap.read()
        if not ok:
            break
        jpegs.append(cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes())
    cap.release()
    sent: dict[int, float] = {}
    rtt: list[float] = []
    server_ms: list[float] = []
    closed: dict[str, object] = {}
    with connect(url.replace("http", "ws") + "/api/v1/stream", max_size=None) as ws:
        ws.send(json.dumps({"site": "benchmark", "robot": "bench", "fps": fps}))
        json.loads(ws.recv())

        def receive() -> None:
            while True:
                msg = json.loads(ws.recv())
                if msg["type"] == "closed":
                    closed.update(msg)
                    return
                if msg["type"] == "frame":
                    rtt.append(1000 * (time.perf_counter() - sent[msg["frame"] + msg["dropped"]]))
                    server_ms.append(msg["latency_ms"])

        reader = threading.Thread(target=receive, daemon=True)
        reader.start()
        start = time.perf_counter()
        for i, jpeg in enumerate(jpegs, start=1):
            time.sleep(max(0.0, start + (i - 1) / fps - time.perf_counter()))
            sent[i] = time.perf_counter()
            ws.send(jpeg)
        ws.send("end")
        reader.join(60)
    return {
        "frames_sent": len(jpegs),
        "answered": len(rtt),
        "dropped": float(closed.get("dropped", 0)),  # type: ignore[arg-type]
        "rtt_p50_ms": percentile(rtt, 0.5),
        "rtt_p95_ms": percentile(rtt, 0.95),
        "server_p50_ms": percentile(server_ms, 0.5),
        "server_p95_ms": percentile(server_ms, 0.95),
    }


def seed_long_recording(data: Path, frames: int) -> int:
    """A done recording of ``frames`` frames (2-4 faces each), written straight through the repository."""
    from app.db import repository as repo
    from app.db.models import RecordingStatus
    from app.db.session import make_engine, make_sessionmaker, session_scope
    from app.settings import Settings

    sessions = make_sessionmaker(make_engine(Settings(data_dir=data).db_url))
    rng = random.Random(1)
    labels = ["angry", "disgust", "fear", "happy", "sad", "surprise", "neutral"]
    valence = {"happy": "positive", "surprise": "neutral", "neutral": "neutral"}
    with session_scope(sessions) as s:
        rec = repo.create_recording(
            s,
            title="one hour",
            kind="upload",
            status=RecordingStatus.DONE,
            site="bench",
            settings={"beta": 10, "method": "default"},
        )
        rec.frames, rec.fps, rec.width, rec.height, rec.emotion = frames, 15.0, 640, 480, "positive"
        rid = rec.id
    batch = []
    for n in range(1, frames + 1):
        faces = []
        for _ in range(rng.randint(2, 4)):
            label = rng.choice(labels)
            probs = {k: (0.7 if k == label else 0.05) for k in labels}
            faces.append(
                {
                    "x": 100.0,
                    "y": 80.0,
                    "w": 90.0,
                    "h": 90.0,
                    "score": 0.9,
                    "track": rng.randint(1, 9),
                    "label": label,
                    "valence": valence.get(label, "negative"),
                    "probs": probs,
                }
            )
        batch.append(
            {
                "number": n,
                "time_s": (n - 1) / 15,
                "file": None,
                "emotion": faces[0]["valence"],
                "scene": 1 + (n - 1) // 900,
                "biggest_area": 8100.0,
                "faces": faces,
            }
        )
        if len(batch) == 2000:
            with session_scope(sessions) as s:
                repo.upsert_frames(s, recording_id=rid, rows=batch)
            batch = []
    with session_scope(sessions) as s:
        repo.upsert_frames(s, recording_id=rid, rows=batch)
        repo.replace_scenes(
            s,
            recording_id=rid,
            rows=[
                {
                    "number": k + 1,
                    "start_frame": 900 * k + 1,
                    "end_frame": min(frames, 900 * (k + 1)),
                    "emotion": "positive",
                    "key_frame": 900 * k + 450,
                    "keyframe_path": None,
                    "people": 3,
                    "mix": {},
                    "start_s": None,
                    "end_s": None,
                }
                for k in range(-(-frames // 900))
            ],
        )
    return rid


def rest_latency(url: str, rid: int, repeat: int, frames: int) -> dict[str, dict[str, float]]:
    mid = frames // 2
    every = f"all frames ({frames:,})"
    paths = {
        "recording": f"/api/v1/recordings/{rid}",
        "frames window (1,000)": f"/api/v1/recordings/{rid}/frames?start={mid}&end={mid + 999}",
        "scenes": f"/api/v1/recordings/{rid}/scenes",
        every: f"/api/v1/recordings/{rid}/frames",
        "export.csv": f"/api/v1/recordings/{rid}/export.csv",
        "export.json": f"/api/v1/recordings/{rid}/export.json",
        "list recordings": "/api/v1/recordings",
    }
    out = {}
    for name, path in paths.items():
        times, size = [], 0
        for _ in range(repeat if name != every and "export" not in name else max(3, repeat // 5)):
            t0 = time.perf_counter()
            with urllib.request.urlopen(url + path, timeout=120) as r:
                size = len(r.read())
            times.append(1000 * (time.perf_counter() - t0))
        out[name] = {"p50_ms": statistics.median(times), "p95_ms": percentile(times, 0.95), "bytes": size}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--fps", type=float, default=15.0)
    parser.add_argument("--frames", type=int, default=54_000)
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    video = ROOT / "benchmarks" / "out" / "speed_1min.mp4"
    if not video.exists():
        from benchmarks.speed import DEFAULT_FACES, make_video

        video = make_video(1.0, DEFAULT_FACES)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        proc, url = start_server(data)
        try:
            ws = stream_latency(url, video, args.seconds, args.fps)
            print(
                f"websocket, {args.fps:g} fps of 640x480 JPEGs for {args.seconds:g} s: {ws['answered']}/"
                f"{ws['frames_sent']} answered, {ws['dropped']:.0f} dropped; receive->answer p50 "
                f"{ws['rtt_p50_ms']:.1f} ms, p95 {ws['rtt_p95_ms']:.1f} ms (server side p50 "
                f"{ws['server_p50_ms']:.1f}, p95 {ws['server_p95_ms']:.1f} ms)",
                flush=True,
            )
            t0 = time.perf_counter()
            rid = seed_long_recording(data, args.frames)
            print(f"seeded a {args.frames}-frame recording in {time.perf_counter() - t0:.1f} s", flush=True)
            for name, r in rest_latency(url, rid, args.repeat, args.frames).items():
                print(
                    f"  GET {name:<22} p50 {r['p50_ms']:8.1f} ms  p95 {r['p95_ms']:8.1f} ms  {r['bytes'] / 1e6:7.2f} MB"
                )
        finally:
            proc.terminate()
            proc.wait(60)
    os.environ.pop("GROUPMOOD_DATA_DIR", None)


if __name__ == "__main__":
    main()
