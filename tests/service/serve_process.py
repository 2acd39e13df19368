"""A real `groupmood serve` process (web server + supervised worker) on a free loopback port, and
small stdlib HTTP helpers to talk to it (real sockets, no test client)."""

from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pid_alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


class ServeProcess:
    def __init__(self, data: Path, **env: str) -> None:
        self.data = data
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = data.parent / f"serve-{self.port}.log"
        self.env = {
            **os.environ,
            "GROUPMOOD_HEARTBEAT_S": "0.5",
            "GROUPMOOD_STALE_AFTER_S": "3",
            "GROUPMOOD_REAPER_EVERY_S": "1",
            "GROUPMOOD_WORKER_RESTART_MIN_S": "0.5",
            "PYTHONPATH": str(ROOT),
            **env,
        }
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self, timeout: float = 90) -> ServeProcess:
        self.data.parent.mkdir(parents=True, exist_ok=True)
        with self.log.open("ab") as out:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "app.cli", "serve", "--data", str(self.data), "--port", str(self.port)],
                cwd=ROOT,
                stdout=out,
                stderr=subprocess.STDOUT,
                env=self.env,
            )
        self.wait_healthy(timeout)
        return self

    def wait_healthy(self, timeout: float = 90) -> dict[str, Any]:
        assert self.proc is not None
        deadline = time.monotonic() + timeout
        while True:
            try:
                status, body = self.get("/api/v1/health", timeout=2)
                if status == 200 and body["worker"]:
                    return body
            except OSError:
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"serve is not healthy:\n{self.log.read_text()[-4000:]}")
            time.sleep(0.2)

    def worker_pid(self) -> int:
        detail = self.wait_healthy()["detail"]["worker"]  # "host:pid (job N)"
        return int(detail.split(" ")[0].rpartition(":")[2])

    def request(
        self, method: str, path: str, body: bytes | None = None, headers: dict[str, str] | None = None, timeout=30.0
    ) -> tuple[int, Any]:
        req = urllib.request.Request(self.url + path, data=body, method=method, headers=headers or {})
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                raw, status = r.read(), r.status
        except urllib.error.HTTPError as err:
            raw, status = err.read(), err.code
        try:
            return status, json.loads(raw)
        except ValueError:
            return status, raw

    def get(self, path: str, timeout: float = 30.0) -> tuple[int, Any]:
        return self.request("GET", path, timeout=timeout)

    def upload(self, video: Path, **fields: str) -> dict[str, Any]:
        body, content_type = multipart(video.name, video.read_bytes(), fields)
        status, answer = self.request("POST", "/api/v1/recordings", body, {"Content-Type": content_type})
        assert status == 201, answer
        return answer  # type: ignore[no-any-return]

    def wait_for(self, rid: int, statuses: set[str], timeout: float = 120) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while True:
            _, body = self.get(f"/api/v1/recordings/{rid}")
            if body["status"] in statuses:
                return body  # type: ignore[no-any-return]
            if time.monotonic() > deadline:
                raise AssertionError(f"recording {rid} stayed {body['status']}: {body}")
            time.sleep(0.2)

    def signal(self, sig: int) -> None:
        assert self.proc is not None
        self.proc.send_signal(sig)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


def multipart(filename: str, content: bytes, fields: dict[str, str] | None = None) -> tuple[bytes, str]:
    boundary = "gm" + secrets.token_hex(12)
    parts = [
        f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n{value}\r\n'.encode()
        for name, value in (fields or {}).items()
    ]
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{filename}"\r\n'
        "Content-Type: application/octet-stream\r\n\r\n"
    ).encode()
    body = b"".join(parts) + head + content + f"\r\n--{boundary}--\r\n".encode()
    return body, f"multipart/form-data; boundary={boundary}"
