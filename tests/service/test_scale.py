"""Many machines: N real worker processes on one database and queue (SQLite here, PostgreSQL +
Redis when GROUPMOOD_TEST_DATABASE_URL / _QUEUE_URL are set), job claims, a worker SIGKILLed
mid-job, and the live stream routed over TCP to a registered worker with a shared secret."""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from fastapi.testclient import TestClient

from app.db.migrate import upgrade
from app.db.models import Base
from app.db.session import make_engine
from app.settings import Settings
from tests.conftest import VIDEOS
from tests.service.conftest import WorkerProcess, frame_counts, make_client, query, upload, wait_for
from tests.service.test_stream import jpeg_frames

CLIP, CLIP_FRAMES = VIDEOS / "single_face.mp4", 72  # short jobs: the one-visitor clip


@pytest.fixture
def three_workers(data_dir: Path) -> Iterator[list[WorkerProcess]]:
    workers = [WorkerProcess(data_dir) for _ in range(3)]
    try:
        for w in workers:
            w.start()
        yield workers
    finally:
        for w in workers:
            w.stop()


def _name(worker: WorkerProcess) -> str:
    ((name,),) = query(worker.data, "select name from worker where name like :pid", pid=f"%:{worker.proc.pid}")  # type: ignore[union-attr]
    return str(name)


def test_migrations_match_the_models_on_the_configured_database(tmp_path: Path) -> None:
    engine = make_engine(Settings(data_dir=tmp_path).db_url)
    upgrade(engine)
    upgrade(engine)  # idempotent
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata)
    engine.dispose()
    assert diff == []


def test_three_workers_ten_jobs_each_analysed_once(
    client: TestClient, three_workers: list[WorkerProcess], data_dir: Path
) -> None:
    registered = query(data_dir, "select name, address from worker order by name")
    assert len(registered) == 3 and len({a for _, a in registered}) == 3  # three TCP listeners
    ids = [upload(client, CLIP, site="Scale", title=f"clip {i}")["id"] for i in range(10)]
    done = [wait_for(client, rid, {"done", "failed"}, timeout=300) for rid in ids]
    assert [d["status"] for d in done] == ["done"] * 10
    assert all(d["job"]["status"] == "done" and d["job"]["attempt"] == 1 for d in done)
    assert [frame_counts(data_dir, rid) for rid in ids] == [(CLIP_FRAMES, CLIP_FRAMES)] * 10
    analyses = query(
        data_dir, "select recording_id, count(*) from analysis group by recording_id order by recording_id"
    )
    assert analyses == [(rid, 1) for rid in ids]  # no job analysed twice
    jobs = query(data_dir, "select recording_id, count(*), min(worker) from job group by recording_id")
    assert all(n == 1 for _, n, _ in jobs)
    assert len({w for _, _, w in jobs}) >= 2  # the work was shared
    starts = sum(w.log.read_text().count(": recording ") for w in three_workers)
    assert starts == 10  # each job started once, in one worker


def test_a_worker_killed_mid_job_its_job_is_done_once_by_another(
    client: TestClient, three_workers: list[WorkerProcess], data_dir: Path, shared: Path
) -> None:
    rid = upload(client, VIDEOS / "WolfgangLanger_Pexels.mp4")["id"]
    deadline = time.monotonic() + 120
    while True:
        n = frame_counts(data_dir, rid)[0]
        ((holder,),) = query(
            data_dir, "select worker from job where recording_id = :rid and status = 'running'", rid=rid
        ) or [(None,)]
        if n >= 40 and holder:
            break
        assert time.monotonic() < deadline, "the job never got going"
        time.sleep(0.05)
    (victim,) = [w for w in three_workers if holder.endswith(f":{w.proc.pid}")]  # type: ignore[union-attr]
    assert victim.kill(signal.SIGKILL) == -signal.SIGKILL
    done = wait_for(client, rid, {"done", "failed"}, timeout=240)
    assert done["status"] == "done" and done["job"]["attempt"] == 2
    assert frame_counts(data_dir, rid) == (472, 472)
    assert query(data_dir, "select status, count(*) from job group by status") == [("done", 1)]
    assert query(data_dir, "select count(*) from analysis") == [(1,)]
    ((finisher,),) = query(data_dir, "select worker from job where recording_id = :rid", rid=rid)
    assert finisher != holder
    survivors = [w for w in three_workers if w is not victim]
    assert any("its worker is gone; re-queued" in w.log.read_text() for w in survivors)


def _stream(client: TestClient, frames: list[bytes]) -> tuple[dict, list[dict], dict]:  # type: ignore[type-arg]
    with client.websocket_connect("/api/v1/stream") as ws:
        ws.send_text(json.dumps({"site": "Hall", "robot": "pepper-2", "fps": 25}))
        ready = ws.receive_json()
        answers = []
        for jpeg in frames:
            ws.send_bytes(jpeg)
            answers.append(ws.receive_json())
        ws.send_text("end")
        closed = ws.receive_json()
    return ready, answers, closed


def test_live_stream_reaches_a_worker_on_another_data_dir_over_tcp(
    tmp_path: Path, data_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The web process and the worker share only the database, the media folder and the secret."""
    media = tmp_path / "media"
    data_dir.mkdir(parents=True)
    monkeypatch.setenv("GROUPMOOD_DATABASE_URL", Settings(data_dir=data_dir).db_url)
    monkeypatch.setenv("GROUPMOOD_MEDIA_DIR", str(media))
    worker_dir = tmp_path / "worker-machine"
    worker = WorkerProcess(worker_dir, GROUPMOOD_LIVE_SECRET="s3cret", GROUPMOOD_LIVE_HOST="127.0.0.1").start()
    try:
        assert not (data_dir / "live.key").exists() and not (worker_dir / "live.key").exists()
        ((address,),) = query(data_dir, "select address from worker")
        assert address.startswith("127.0.0.1:") and not address.endswith(":0")
        frames = jpeg_frames(CLIP, limit=30)
        with make_client(data_dir, live_secret="s3cret") as client:
            assert client.get("/api/v1/health").json()["worker"] is True
            ready, answers, closed = _stream(client, frames)
            assert ready["type"] == "ready"
            assert [a["frame"] for a in answers] == list(range(1, 31))
            assert closed["type"] == "closed" and closed["frames"] == 30
            rec = client.get(f"/api/v1/recordings/{ready['recording']}").json()
            assert rec["status"] == "done" and rec["frames"] == 30
            key = client.get(f"/api/v1/recordings/{ready['recording']}/scenes/1/keyframe.jpg")
            assert key.status_code == 200 and key.content[:2] == b"\xff\xd8"  # written into the shared media
        assert list((media / "keyframes" / str(ready["recording"])).glob("scene_*.jpg"))

        with make_client(data_dir, live_secret="wrong") as client:
            assert client.get("/api/v1/health").json()["worker"] is False
            with client.websocket_connect("/api/v1/stream") as ws:
                ws.send_text(json.dumps({"fps": 25}))
                error = ws.receive_json()
            assert error["type"] == "error" and "wrong secret" in error["message"] and address in error["message"]
    finally:
        worker.stop()
    assert query(data_dir, "select count(*) from worker") == [(0,)]  # unregistered on a clean stop


def test_without_a_registered_worker_the_stream_says_so(client: TestClient) -> None:
    with client.websocket_connect("/api/v1/stream") as ws:
        ws.send_text(json.dumps({"fps": 25}))
        error = ws.receive_json()
    assert error == {"type": "error", "message": error["message"], "retry_after_s": 2}  # a client retries
    assert "no analysis worker is running" in error["message"] and "groupmood worker" in error["message"]


def _open(client: TestClient, stack: ExitStack) -> object:
    ws = stack.enter_context(client.websocket_connect("/api/v1/stream"))
    ws.send_text(json.dumps({"fps": 25}))
    assert ws.receive_json()["type"] == "ready"
    return ws


def _wait_streams(data_dir: Path, expected: list[tuple[int]]) -> None:
    deadline = time.monotonic() + 30
    while query(data_dir, "select streams from worker order by streams") != expected:  # the next beats tell
        assert time.monotonic() < deadline, f"the workers never reported {expected} streams"
        time.sleep(0.1)


def test_streams_go_to_the_least_busy_worker(client: TestClient, data_dir: Path) -> None:
    workers = [WorkerProcess(data_dir).start() for _ in range(2)]
    try:
        with ExitStack() as stack:
            _open(client, stack)
            _wait_streams(data_dir, [(0,), (1,)])
            _open(client, stack)
            _wait_streams(data_dir, [(1,), (1,)])  # one on each, not two on the first
        assert query(data_dir, "select count(*) from recording where kind = 'live'") == [(2,)]
    finally:
        for w in workers:
            w.stop()


def test_a_taken_over_job_refuses_its_old_owner(tmp_path: Path) -> None:
    """The worker that looked dead cannot write once another holds the job, nor be re-queued from."""
    from app.db import repository as repo
    from app.db.models import utcnow
    from app.db.session import make_sessionmaker, session_scope
    from app.worker import persist
    from app.worker.jobs import Lost, as_owner
    from app.worker.ledger import _requeue_from

    engine = make_engine(Settings(data_dir=tmp_path).db_url)
    upgrade(engine)
    sessions = make_sessionmaker(engine)
    with session_scope(sessions) as s:
        rec = repo.create_recording(s, title="t", kind="upload", status="queued", site=None, settings={})
        job_id = repo.create_job(s, recording=rec, settings={}).id
    with session_scope(sessions) as s:
        assert repo.claim_job(s, job_id=job_id, worker="host-a:1", stale_before=utcnow()) is not None
    with session_scope(sessions) as s:
        assert _requeue_from(s, job_id=job_id, worker="host-a:1")  # a looked dead
    with session_scope(sessions) as s:
        assert repo.claim_job(s, job_id=job_id, worker="host-b:2", stale_before=utcnow()) is not None
    with session_scope(sessions) as s:
        assert not _requeue_from(s, job_id=job_id, worker="host-a:1")  # b holds it now
    with pytest.raises(Lost), session_scope(sessions) as s:
        as_owner(s, fn=persist.fail, owner="host-a:1", job_id=job_id, recording_id=rec.id, error="late")
    with session_scope(sessions) as s:
        as_owner(s, fn=persist.fail, owner="host-b:2", job_id=job_id, recording_id=rec.id, error="b's")
    assert query(tmp_path, "select status, worker, error, attempt from job") == [("failed", "host-b:2", "b's", 2)]
    engine.dispose()


def test_processes_starting_together_migrate_one_at_a_time(tmp_path: Path) -> None:
    """A web process and workers on several machines start at once on a fresh database."""
    import subprocess
    import sys

    from tests.service.conftest import ROOT

    url = Settings(data_dir=tmp_path).db_url
    code = "import sys; from app.db.migrate import upgrade; from app.db.session import make_engine; "
    code += "upgrade(make_engine(sys.argv[1])); print('migrated')"
    procs = [
        subprocess.Popen([sys.executable, "-c", code, url], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        for _ in range(4)
    ]
    outputs = [p.communicate(timeout=120)[0].decode() for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, outputs
    from alembic.script import ScriptDirectory

    from app.db.migrate import alembic_config

    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert query(tmp_path, "select version_num from alembic_version") == [(head,)]
