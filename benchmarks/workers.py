"""Jobs per hour with 1, 2 and 3 workers: a real `groupmood serve --no-worker` and N
`groupmood worker` processes on PostgreSQL + Redis, fed N warm-up jobs then --jobs short uploads
(the bundled 72-frame demo clip by default). Each worker count gets a fresh database and queue.

    python -m benchmarks.workers                          # starts its own PostgreSQL + Redis
    python -m benchmarks.workers --workers 1 2 --jobs 6
    python -m benchmarks.workers --database-url postgresql+psycopg://u@host/db --queue-url redis://host:6379/0

The database URL names a server where the benchmark may CREATE and DROP databases. Without URLs it
runs `scripts/services start` in a temporary folder and stops it afterwards. Traffic goes only to
the given servers and 127.0.0.1, bounded in count and time.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
import uuid
from pathlib import Path
from typing import Any

from sqlalchemy import make_url, text

from app.db.session import make_engine
from app.pipeline.assets import DEMO_VIDEO

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_services(folder: Path) -> dict[str, str]:
    out = subprocess.run(
        ["bash", str(ROOT / "scripts" / "services"), "start", str(folder)], capture_output=True, text=True, check=True
    ).stdout
    env = {}
    for line in out.splitlines():
        for pair in line.removeprefix("export ").split():
            name, _, value = pair.partition("=")
            env[name] = value
    return env


def upload(url: str, video: Path, title: str) -> int:
    boundary = uuid.uuid4().hex
    body = b"".join(
        [
            f'--{boundary}\r\nContent-Disposition: form-data; name="title"\r\n\r\n{title}\r\n'.encode(),
            f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{video.name}"\r\n'.encode(),
            b"Content-Type: video/mp4\r\n\r\n",
            video.read_bytes(),
            f"\r\n--{boundary}--\r\n".encode(),
        ]
    )
    request = urllib.request.Request(
        url + "/api/v1/recordings", data=body, headers={"Content-Type": f"multipart/form-data; boundary={boundary}"}
    )
    with urllib.request.urlopen(request, timeout=60) as r:
        return int(json.loads(r.read())["id"])


def get(url: str) -> Any:
    with urllib.request.urlopen(url, timeout=30) as r:
        return json.loads(r.read())


def wait_done(url: str, ids: list[int], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    waiting = set(ids)
    while waiting:
        for rid in sorted(waiting):
            status = get(f"{url}/api/v1/recordings/{rid}")["status"]
            if status == "failed":
                raise SystemExit(f"recording {rid} failed: {get(f'{url}/api/v1/recordings/{rid}')['error']}")
            if status == "done":
                waiting.discard(rid)
        if time.monotonic() > deadline:
            raise SystemExit(f"{len(waiting)} jobs not done after {timeout:.0f} s")
        time.sleep(0.1)


class Deployment:
    """One web process without a worker and N worker processes, as on separate machines: each has
    its own data folder; they share only the database, the queue, the media folder and the secret."""

    def __init__(self, root: Path, db_url: str, queue_url: str, workers: int) -> None:
        self.env = {
            **os.environ,
            "PYTHONPATH": str(ROOT),
            "GROUPMOOD_DATABASE_URL": db_url,
            "GROUPMOOD_QUEUE_URL": queue_url,
            "GROUPMOOD_QUEUE_NAME": f"bench-{uuid.uuid4().hex[:8]}",
            "GROUPMOOD_MEDIA_DIR": str(root / "media"),
            "GROUPMOOD_LIVE_SECRET": secrets.token_urlsafe(16),
        }
        self.procs: list[subprocess.Popen[bytes]] = []
        port = free_port()
        self.url = f"http://127.0.0.1:{port}"
        self._spawn(root / "web", "serve", "--no-worker", "--port", str(port))
        for i in range(workers):
            self._spawn(root / f"worker-{i + 1}", "worker")
        deadline = time.monotonic() + 600  # a loaded 2-core machine starts 3 workers slowly
        while time.monotonic() < deadline:
            try:
                detail = get(self.url + "/api/v1/health")["detail"].get("worker", "")
                if detail.endswith(f"; {workers} live"):
                    return
            except OSError:
                pass
            time.sleep(0.3)
        self.stop()
        tails = "\n".join(f"--- {log}\n{log.read_text()[-1500:]}" for log in sorted(root.glob("*/log.txt")))
        raise SystemExit(f"the deployment did not start:\n{tails}")

    def _spawn(self, data: Path, *args: str) -> None:
        data.mkdir(parents=True)
        log = (data / "log.txt").open("wb")
        cmd = [sys.executable, "-m", "app.cli", *args, "--data", str(data)]
        self.procs.append(subprocess.Popen(cmd, cwd=ROOT, env=self.env, stdout=log, stderr=subprocess.STDOUT))

    def stop(self) -> None:
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(40)
            except subprocess.TimeoutExpired:
                p.kill()


def measure(server_url: str, queue_url: str, workers: int, jobs: int, video: Path) -> dict[str, float]:
    name = f"gm_bench_{uuid.uuid4().hex[:8]}"
    admin = make_engine(server_url).execution_options(isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    db_url = make_url(server_url).set(database=name).render_as_string(hide_password=False)
    try:
        with tempfile.TemporaryDirectory(prefix="groupmood-bench-") as tmp:
            deployment = Deployment(Path(tmp), db_url, queue_url, workers)
            try:
                warm = [upload(deployment.url, video, f"warm-up {i}") for i in range(workers)]
                wait_done(deployment.url, warm, 600)  # every worker has loaded its models
                start = time.perf_counter()
                ids = [upload(deployment.url, video, f"job {i}") for i in range(jobs)]
                wait_done(deployment.url, ids, 1800)
                seconds = time.perf_counter() - start
            finally:
                deployment.stop()
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()
    return {
        "workers": workers,
        "jobs": jobs,
        "seconds": round(seconds, 2),
        "jobs_per_hour": round(jobs / seconds * 3600),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.workers",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2, 3], help="worker counts to measure")
    parser.add_argument("--jobs", type=int, default=12, help="timed jobs per worker count (after N warm-up jobs)")
    parser.add_argument("--video", type=Path, default=DEMO_VIDEO, help="the clip each job analyses")
    parser.add_argument("--database-url", default="", help="a PostgreSQL server URL (default: start one)")
    parser.add_argument("--queue-url", default="", help="a Redis URL (default: start one)")
    parser.add_argument("--out", type=Path, help="also write the figures as JSON here")
    args = parser.parse_args(argv)
    if bool(args.database_url) != bool(args.queue_url):
        parser.error("give both --database-url and --queue-url, or neither (to start local servers)")
    services = None
    db_url, queue_url = args.database_url, args.queue_url
    if not db_url:
        services = Path(tempfile.mkdtemp(prefix="groupmood-services-"))
        env = start_services(services)
        db_url, queue_url = env["GROUPMOOD_DATABASE_URL"], env["GROUPMOOD_QUEUE_URL"]
    rows = []
    try:
        print(f"{args.jobs} jobs of {args.video.name} through serve --no-worker + N workers; {os.cpu_count()} CPUs")
        print(f"{'workers':>7} {'seconds':>8} {'jobs/hour':>10}")
        for n in args.workers:
            row = measure(db_url, queue_url, n, args.jobs, args.video)
            rows.append(row)
            print(f"{row['workers']:>7} {row['seconds']:>8.1f} {row['jobs_per_hour']:>10}", flush=True)
    finally:
        if services is not None:
            subprocess.run(["bash", str(ROOT / "scripts" / "services"), "stop", str(services)], check=False)
    if args.out:
        args.out.write_text(json.dumps({"cpus": os.cpu_count(), "video": str(args.video), "runs": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
