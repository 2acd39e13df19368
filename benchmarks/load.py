"""Reads under load: one analysis job kept running while N concurrent readers GET
`/api/v1/recordings/{id}` and `/api/v1/scenes`; p50/p95/p99 of each. Starts its own
`groupmood serve` on 127.0.0.1 for each worker priority given (GROUPMOOD_WORKER_NICE).

    python -m benchmarks.load                           # 30 readers, 2 minutes, worker nice 0 then 10
    python -m benchmarks.load --seconds 20 --nice 10     # a short run, the default priority only

The job is the shared 472-frame clip, analysed again each time it finishes, so exactly one job is
running all along. The readers run in this process (threads), on the same 2 cores: their own
time is in the figures, as a real client's would be. Traffic goes only to 127.0.0.1, bounded in
count and time.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

from benchmarks.service import percentile

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("GROUPMOOD_SHARED", ROOT.parent / "shared"))
VIDEO = SHARED / "data" / "videos" / "WolfgangLanger_Pexels.mp4"
GOAL_P95_MS = 250.0


def _get(url: str, timeout: float = 30) -> Any:
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return json.loads(r.read())


def _post(url: str, body: bytes, content_type: str) -> Any:
    req = urllib.request.Request(url, data=body, method="POST", headers={"Content-Type": content_type})
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def _upload(url: str, video: Path) -> int:
    boundary = "loadbench0123456789"
    body = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{video.name}"\r\n\r\n'.encode()
        + video.read_bytes()
        + f"\r\n--{boundary}--\r\n".encode()
    )
    return int(_post(url + "/api/v1/recordings", body, f"multipart/form-data; boundary={boundary}")["id"])


def _wait_status(url: str, rid: int, statuses: set[str], timeout: float = 300) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        body: dict[str, Any] = _get(f"{url}/api/v1/recordings/{rid}")
        if body["status"] in statuses:
            return body
        time.sleep(0.3)
    raise SystemExit(f"recording {rid} never reached {statuses}")


class Service:
    def __init__(self, data: Path, nice: int) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        self.url = f"http://127.0.0.1:{port}"
        env = {**os.environ, "GROUPMOOD_WORKER_NICE": str(nice), "PYTHONPATH": str(ROOT)}
        self.log = (data.parent / f"serve-nice{nice}.log").open("wb")
        cmd = [sys.executable, "-m", "app.cli", "serve", "--data", str(data), "--port", str(port)]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                if _get(self.url + "/api/v1/health", timeout=2)["worker"]:
                    return
            except OSError:
                pass
            time.sleep(0.3)
        self.stop()
        raise SystemExit("the server did not start")

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()


def _keep_one_job_running(url: str, rid: int, stop: threading.Event, jobs: list[int]) -> None:
    """Re-analyse the recording each time its job ends, so one job runs all along."""
    while not stop.is_set():
        status = _get(f"{url}/api/v1/recordings/{rid}")["status"]
        if status in ("done", "failed"):
            req = urllib.request.Request(
                f"{url}/api/v1/recordings/{rid}/reanalyze",
                data=b"{}",
                method="POST",
                headers={"Content-Type": "application/json"},
            )
            with urllib.request.urlopen(req, timeout=30):
                jobs.append(rid)
        stop.wait(0.2)


def _reader(paths: list[str], until: float, out: dict[str, list[float]], errors: list[str]) -> None:
    i = 0
    while time.monotonic() < until:
        path = paths[i % len(paths)]
        i += 1
        t0 = time.perf_counter()
        try:
            with urllib.request.urlopen(path, timeout=30) as r:
                r.read()
            out[path].append((time.perf_counter() - t0) * 1000)
        except OSError as exc:
            errors.append(f"{path}: {exc}")


def run(nice: int, readers: int, seconds: float, video: Path) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="groupmood-load-") as tmp:
        service = Service(Path(tmp) / "data", nice)
        try:
            target = _upload(service.url, video)  # the recording the readers read, done first
            _wait_status(service.url, target, {"done"})
            busy = _upload(service.url, video)  # the one kept running
            _wait_status(service.url, busy, {"running", "done"})
            stop, jobs = threading.Event(), []
            keeper = threading.Thread(target=_keep_one_job_running, args=(service.url, busy, stop, jobs), daemon=True)
            keeper.start()
            paths = [f"{service.url}/api/v1/recordings/{target}", f"{service.url}/api/v1/scenes"]
            times: dict[str, list[float]] = {p: [] for p in paths}
            errors: list[str] = []
            until = time.monotonic() + seconds
            threads = [
                threading.Thread(target=_reader, args=(paths, until, times, errors), daemon=True)
                for _ in range(readers)
            ]
            for t in threads:
                t.start()
            for t in threads:
                t.join(seconds + 60)
            stop.set()
            keeper.join(10)
        finally:
            service.stop()
    result: dict[str, Any] = {"worker_nice": nice, "readers": readers, "seconds": seconds, "errors": len(errors)}
    result["analyses_started_during_run"] = len(jobs)
    for path, values in times.items():
        name = "/recordings/{id}" if "/recordings/" in path else "/scenes"
        result[name] = {
            "requests": len(values),
            "p50_ms": round(percentile(values, 0.5), 1),
            "p95_ms": round(percentile(values, 0.95), 1),
            "p99_ms": round(percentile(values, 0.99), 1),
        }
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=120.0, help="how long the readers read (default 120)")
    parser.add_argument("--readers", type=int, default=30, help="concurrent readers (default 30)")
    parser.add_argument(
        "--nice",
        type=int,
        nargs="+",
        default=[0, 10],
        help="worker niceness to measure, one serve each (default: 0 = as before, then 10 = the default)",
    )
    parser.add_argument("--video", type=Path, default=VIDEO, help="the clip the job analyses (default: shared)")
    parser.add_argument("--out", type=Path, default=None, help="also write the results as JSON here")
    args = parser.parse_args()
    if not args.video.is_file():
        raise SystemExit(f"{args.video}: no such video (set --video, or put the shared data beside the project)")
    if not 1 <= args.readers <= 100 or not 0 < args.seconds <= 600:
        raise SystemExit("--readers 1-100 and --seconds up to 600: the load stays bounded")
    results = []
    for nice in args.nice:
        result = run(nice, args.readers, args.seconds, args.video)
        results.append(result)
        print(json.dumps(result), flush=True)
    for r in results:
        p95 = max(r["/recordings/{id}"]["p95_ms"], r["/scenes"]["p95_ms"])
        verdict = "meets" if p95 <= GOAL_P95_MS else "misses"
        print(
            f"worker nice {r['worker_nice']:>2}: p95 /recordings/{{id}} {r['/recordings/{id}']['p95_ms']} ms, "
            f"/scenes {r['/scenes']['p95_ms']} ms ({verdict} the {GOAL_P95_MS:.0f} ms goal); "
            f"{r['/recordings/{id}']['requests'] + r['/scenes']['requests']} requests, {r['errors']} errors"
        )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
