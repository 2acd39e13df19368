"""`groupmood serve` heals itself: a killed worker is replaced and its job finishes; SIGTERM and
SIGINT stop it cleanly (exit 0, no process left) and the job finishes after a restart."""

from __future__ import annotations

import signal
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest
from sqlalchemy.exc import SQLAlchemyError

from tests.conftest import VIDEOS
from tests.service.conftest import frame_counts, query
from tests.service.serve_process import ServeProcess, pid_alive

VIDEO = "WolfgangLanger_Pexels.mp4"  # 472 frames


def _frames(data: Path, rid: int) -> tuple[int, int]:
    try:
        return frame_counts(data, rid)
    except SQLAlchemyError:  # serve has not made the database yet
        return 0, 0


def _wait_mid_job(serve: ServeProcess, rid: int, timeout: float = 90) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        n = _frames(serve.data, rid)[0]
        if n >= 40:
            _, body = serve.get(f"/api/v1/recordings/{rid}")
            if body["status"] == "running":
                return n
        time.sleep(0.05)
    raise AssertionError("the job never got going")


@pytest.fixture
def serve(tmp_path: Path, shared: Path) -> ServeProcess:
    s = ServeProcess(tmp_path / "data").start()
    yield s  # type: ignore[misc]
    s.stop()


def test_kill_9_of_the_worker_mid_job_is_healed_without_an_operator(serve: ServeProcess) -> None:
    rid = serve.upload(VIDEOS / VIDEO)["id"]
    _wait_mid_job(serve, rid)
    first = serve.worker_pid()
    killed_at = datetime.now(UTC)
    signal_pid(first, signal.SIGKILL)
    # healed within a minute: re-queued and taken up again by a new worker; the analysis itself
    # then takes what the machine gives it (8 s on a quiet one, minutes on a crowded one)
    done = serve.wait_for(rid, {"done", "failed"}, timeout=240)
    assert done["status"] == "done", done
    assert done["job"]["status"] == "done" and done["job"]["attempt"] == 2
    assert datetime.fromisoformat(done["job"]["started_at"]) - killed_at < timedelta(seconds=60)
    assert done["frames"] == 472 and _frames(serve.data, rid) == (472, 472)
    second = serve.worker_pid()
    assert second != first and not pid_alive(first)
    log = serve.log.read_text()
    assert f"worker {first} exited with status -9; restarting it" in log
    assert f"job {done['job']['id']}: its worker is gone; re-queued" in log
    _, health = serve.get("/api/v1/health")
    assert health["status"] == "ok"


def test_a_worker_that_keeps_dying_is_restarted_with_a_growing_back_off(serve: ServeProcess) -> None:
    for _ in range(3):
        pid = serve.worker_pid()
        signal_pid(pid, signal.SIGKILL)
        deadline = time.monotonic() + 60
        while serve.worker_pid() == pid:
            assert time.monotonic() < deadline
            time.sleep(0.1)
    log = serve.log.read_text()
    assert "restarting it in 0.5 s" in log and "restarting it in 1.0 s" in log and "restarting it in 2.0 s" in log


def signal_pid(pid: int, sig: int) -> None:
    import os

    os.kill(pid, sig)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_mid_job_exits_0_leaves_no_process_and_the_job_finishes_after_a_restart(
    tmp_path: Path, shared: Path, sig: int
) -> None:
    serve = ServeProcess(tmp_path / "data").start()
    try:
        rid = serve.upload(VIDEOS / VIDEO)["id"]
        _wait_mid_job(serve, rid)
        worker = serve.worker_pid()
        serve.signal(sig)
        assert serve.proc is not None
        assert serve.proc.wait(60) == 0
    finally:
        serve.stop()
    assert not pid_alive(worker)
    log = serve.log.read_text()
    assert "worker stopped (status 0)" in log
    ((status,),) = query(serve.data, "select status from job where recording_id = :rid", rid=rid)
    assert status == "queued"  # handed back by the worker within its grace period

    again = ServeProcess(serve.data).start()
    try:
        done = again.wait_for(rid, {"done", "failed"}, timeout=240)
    finally:
        again.stop()
    assert done["status"] == "done" and done["job"]["attempt"] == 2
    assert _frames(serve.data, rid) == (472, 472)
