"""A stopping worker does not claim a job: Huey's thread may take one more message before its stop
flag is set (often the job that has just re-queued itself), and a claim there counts an attempt that
never ran. A real ledger (SQLite) and a real queue (Huey's SQLite file)."""

from __future__ import annotations

from pathlib import Path

from app.db import repository as repo
from app.db.migrate import upgrade
from app.db.models import Job
from app.db.session import make_engine, make_sessionmaker, session_scope
from app.settings import Settings
from app.worker import jobs
from app.worker.queue import make_queue
from app.worker.runtime import WorkerContext
from app.worker.writer import Writer


def test_a_stopping_worker_hands_the_message_back_without_claiming(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(jobs, "HAND_BACK_PAUSE_S", 0.0)
    settings = Settings(data_dir=tmp_path)
    engine = make_engine(settings.db_url)
    upgrade(engine)
    sessions = make_sessionmaker(engine)
    with session_scope(sessions) as session:
        rec = repo.create_recording(
            session, title="walk", kind="upload", status="queued", site=None, source_path="/nowhere.mp4", settings={}
        )
        job_id = repo.create_job(session, recording=rec, settings={}).id
    queue = make_queue(settings)
    writer = Writer(sessions)
    ctx = WorkerContext(settings, sessions, writer, queue)
    try:
        ctx.stop.set()
        jobs.run_job(ctx, job_id)
        with sessions() as session:
            job = session.get(Job, job_id)
            assert job is not None
            assert (job.status, job.attempt, job.worker) == ("queued", 0, None)
        assert queue.huey.pending_count() == 1  # back in the queue for another worker

        ctx.stop.clear()  # a running worker claims it: the first attempt, and it fails on the missing file
        jobs.run_job(ctx, job_id)
        with sessions() as session:
            job = session.get(Job, job_id)
            assert job is not None and job.attempt == 1 and job.status == "failed"
    finally:
        writer.close()
        engine.dispose()
