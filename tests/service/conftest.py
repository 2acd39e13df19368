"""A real worker process (a Huey consumer) and the web app on a temporary data dir; on SQLite, or
on PostgreSQL + Redis when GROUPMOOD_TEST_DATABASE_URL / _QUEUE_URL are set (see backends.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import text

from app.db.session import make_engine
from app.main import create_app
from app.settings import Settings
from tests.service.adapt_site import hall  # noqa: F401  (a site of real faces to adapt to, made once)
from tests.service.backends import backend  # noqa: F401  (autouse: each test's own database and queue)

ROOT = Path(__file__).resolve().parents[2]


class WorkerProcess:
    def __init__(self, data: Path, **env: str) -> None:
        self.data = data
        self.env = {
            **os.environ,
            "GROUPMOOD_DATA_DIR": str(data),
            "GROUPMOOD_HEARTBEAT_S": "0.5",
            "GROUPMOOD_STALE_AFTER_S": "3",
            "GROUPMOOD_REAPER_EVERY_S": "1",
            **env,
        }
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = data / f"worker-{time.monotonic_ns()}.log"

    def start(self, until: bytes = b" ready: ") -> WorkerProcess:
        """Start it and wait for ``until`` in its log (default: registered, listening, consuming)."""
        self.data.mkdir(parents=True, exist_ok=True)
        with self.log.open("wb") as out:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "app.cli", "worker"],
                cwd=ROOT,
                env=self.env,
                stdout=out,
                stderr=subprocess.STDOUT,
            )
        deadline = time.monotonic() + 60
        while until not in self.log.read_bytes():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"worker did not start:\n{self.log.read_text()}")
            time.sleep(0.05)
        return self

    def kill(self, sig: int = signal.SIGKILL, timeout: float = 30) -> int:
        assert self.proc is not None
        self.proc.send_signal(sig)
        return self.proc.wait(timeout)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


def query(data_dir: Path, sql: str, **params: object) -> list[tuple]:  # type: ignore[type-arg]
    """Rows of ``sql`` on the test's database, whichever it is."""
    engine = make_engine(Settings(data_dir=data_dir).db_url)
    try:
        with engine.connect() as conn:
            return [tuple(r) for r in conn.execute(text(sql), params)]
    finally:
        engine.dispose()


def frame_counts(data_dir: Path, rid: int) -> tuple[int, int]:
    """(frames stored, distinct frame numbers) of a recording, read from the packed chunks."""
    from app.db import repository as repo
    from app.db.session import make_sessionmaker

    engine = make_engine(Settings(data_dir=data_dir).db_url)
    try:
        with make_sessionmaker(engine)() as session:
            numbers = repo.frames(session, recording_id=rid).frames["number"].tolist()
    finally:
        engine.dispose()
    return len(numbers), len(set(numbers))


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
    return tmp_path / "data"


@pytest.fixture
def worker(data_dir: Path) -> Iterator[WorkerProcess]:
    w = WorkerProcess(data_dir).start()
    yield w
    w.stop()


def make_client(data_dir: Path, **settings: object) -> TestClient:
    app = create_app(Settings(data_dir=data_dir, **settings))  # type: ignore[arg-type]
    return TestClient(app)  # its exit runs the app's shutdown, which closes the app's connections


@pytest.fixture
def client(data_dir: Path) -> Iterator[TestClient]:
    with make_client(data_dir) as c:
        yield c


def wait_for(client: TestClient, recording_id: int, statuses: set[str], timeout: float = 120) -> dict:  # type: ignore[type-arg]
    deadline = time.monotonic() + timeout
    while True:
        body = client.get(f"/api/v1/recordings/{recording_id}").json()
        if body["status"] in statuses:
            return body  # type: ignore[no-any-return]
        if time.monotonic() > deadline:
            raise AssertionError(f"recording {recording_id} stayed {body['status']}: {body}")
        time.sleep(0.2)


def upload(client: TestClient, path: Path, **fields: str) -> dict:  # type: ignore[type-arg]
    with path.open("rb") as f:
        response = client.post("/api/v1/recordings", files={"file": (path.name, f, "video/mp4")}, data=fields)
    assert response.status_code == 201, response.text
    return response.json()  # type: ignore[no-any-return]
