"""Crash safety with real processes: SIGKILL mid-job, SIGTERM mid-job."""

from __future__ import annotations

import signal
import time
from pathlib import Path

from fastapi.testclient import TestClient

from tests.conftest import VIDEOS
from tests.service.conftest import WorkerProcess, frame_counts, query, upload, wait_for


def _wait_running_with_frames(client: TestClient, rid: int, data: Path, timeout: float = 60) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        n = frame_counts(data, rid)[0]
        if n >= 40 and client.get(f"/api/v1/recordings/{rid}").json()["status"] == "running":
            return int(n)
        time.sleep(0.05)
    raise AssertionError("the job never got going")


def _frame_rows(data: Path, rid: int) -> tuple[int, int]:
    """(frames stored, distinct frame numbers), from the packed chunks."""
    return frame_counts(data, rid)


def test_sigkill_mid_job_ends_done_exactly_once(client: TestClient, data_dir: Path) -> None:
    first = WorkerProcess(data_dir).start()
    rid = upload(client, VIDEOS / "WolfgangLanger_Pexels.mp4")["id"]
    partial = _wait_running_with_frames(client, rid, data_dir)
    assert first.kill(signal.SIGKILL) == -signal.SIGKILL
    assert partial < 472
    second = WorkerProcess(data_dir).start()
    try:
        done = wait_for(client, rid, {"done", "failed"}, timeout=180)
    finally:
        second.stop()
    assert done["status"] == "done", done
    assert done["job"]["status"] == "done" and done["job"]["attempt"] == 2
    assert _frame_rows(data_dir, rid) == (472, 472)  # no duplicate frame rows
    jobs = query(data_dir, "select status, count(*) from job where recording_id = :rid group by status", rid=rid)
    assert jobs == [("done", 1)]
    assert "re-queued" in second.log.read_text()


def test_sigterm_mid_job_requeues_cleanly(client: TestClient, data_dir: Path) -> None:
    first = WorkerProcess(data_dir).start()
    rid = upload(client, VIDEOS / "WolfgangLanger_Pexels.mp4")["id"]
    _wait_running_with_frames(client, rid, data_dir)
    assert first.kill(signal.SIGTERM) == 0  # a clean exit
    body = client.get(f"/api/v1/recordings/{rid}").json()
    assert body["status"] == "queued" and body["job"]["status"] == "queued"
    second = WorkerProcess(data_dir).start()
    try:
        done = wait_for(client, rid, {"done", "failed"}, timeout=180)
    finally:
        second.stop()
    assert done["status"] == "done" and done["job"]["attempt"] == 2
    assert _frame_rows(data_dir, rid) == (472, 472)


def test_a_burst_of_sigterms_mid_job_still_stops_cleanly(client: TestClient, data_dir: Path) -> None:
    """`serve` stopping sends SIGTERM and its death sends another (PR_SET_PDEATHSIG): a worker once
    deadlocked in its own signal handler on the second, and outlived `serve`."""
    worker = WorkerProcess(data_dir).start()
    rid = upload(client, VIDEOS / "WolfgangLanger_Pexels.mp4")["id"]
    _wait_running_with_frames(client, rid, data_dir)
    assert worker.proc is not None
    for _ in range(5):
        worker.proc.send_signal(signal.SIGTERM)
        time.sleep(0.002)
    assert worker.proc.wait(30) == 0  # a clean exit, not killed by a repeated signal
    assert "stopped" in worker.log.read_text()
    body = client.get(f"/api/v1/recordings/{rid}").json()
    assert body["status"] == "queued" and body["job"]["status"] == "queued"


def test_sigterm_while_the_worker_starts_ends_it_cleanly(data_dir: Path) -> None:
    """A stop asked for before the consumer runs (a deploy restarting at once) is kept, not fatal."""
    worker = WorkerProcess(data_dir).start(until=b"worker runs at niceness")  # the first thing it does
    assert worker.kill(signal.SIGTERM) == 0
    log = worker.log.read_text()
    assert "asked to stop while starting" in log and " stopped" in log, log
