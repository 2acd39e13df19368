"""The reaper: jobs whose worker died go back to the queue.

It runs in the worker (at start-up and every ``reaper_every_s``) and in ``serve`` (each time its
worker dies, and on the same period), so a job whose worker was killed is re-queued even while no
worker is running.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from datetime import timedelta

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from app.db import repository as repo
from app.db.models import Job, JobStatus, Recording, RecordingStatus, utcnow
from app.db.session import session_scope
from app.worker import registry
from app.worker.queue import Queue
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.reaper")


def _local_pid(worker: str | None) -> int | None:
    """The pid of ``worker`` ("host:pid") when it runs on this host, else None."""
    if not worker or ":" not in worker:
        return None
    host, _, pid_text = worker.rpartition(":")
    if host != socket.gethostname() or not pid_text.isdigit():
        return None
    return int(pid_text)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return not _is_zombie(pid)


def worker_is_gone(worker: str | None) -> bool:
    """True when ``worker`` ("host:pid") ran on this host and that process no longer exists."""
    pid = _local_pid(worker)
    return pid is not None and pid != os.getpid() and not _alive(pid)


def worker_is_alive_here(worker: str | None) -> bool:
    """True when ``worker`` runs on this host and its process exists: slow, not dead."""
    pid = _local_pid(worker)
    return pid is not None and _alive(pid)


def _is_zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"
    except OSError:
        return False


def _requeue_from(session: Session, *, job_id: int, worker: str | None) -> bool:
    """Back to the queue only if ``worker`` still holds the running job (one conditional UPDATE:
    a job that finished or was taken over meanwhile is left alone)."""
    held = session.execute(
        update(Job)
        .where(
            Job.id == job_id,
            Job.status == JobStatus.RUNNING,
            Job.worker.is_(None) if worker is None else Job.worker == worker,
        )
        .values(status=JobStatus.QUEUED, worker=None, heartbeat_at=None)
    )
    if held.rowcount != 1:  # type: ignore[attr-defined]
        return False
    recording_id = select(Job.recording_id).where(Job.id == job_id).scalar_subquery()
    session.execute(update(Recording).where(Recording.id == recording_id).values(status=RecordingStatus.QUEUED))
    return True


def _requeue_dead(session: Session, *, stale_after_s: float, me: str) -> list[int]:
    stale_before = utcnow() - timedelta(seconds=stale_after_s)
    stale = repo.jobs_to_reap(session, stale_before=stale_before)
    dead = {(j.id, j.worker) for j in stale if j.worker != me and not worker_is_alive_here(j.worker)}
    dead |= {(j.id, j.worker) for j in repo.running_jobs(session) if worker_is_gone(j.worker)}
    requeued = [job_id for job_id, worker in sorted(dead) if _requeue_from(session, job_id=job_id, worker=worker)]
    registry.forget_stale(session, older_than_s=stale_after_s)
    return requeued


def _queued(session: Session) -> list[int]:
    return [j.id for j in repo.queued_jobs(session)]


def reap(ctx: WorkerContext, *, at_start: bool = False) -> list[int]:
    """Re-queue the jobs of dead workers; at start-up also re-send every queued job to the queue
    (the ledger is the truth: a lost queue message must not lose a job; duplicates are no-ops)."""
    ids = ctx.writer.call(_requeue_dead, stale_after_s=ctx.settings.stale_after_s, me=ctx.worker_id)
    for job_id in ids:
        log.warning("job %s: its worker is gone; re-queued", job_id)
    resend = ctx.writer.call(_queued) if at_start else ids
    for job_id in resend:
        ctx.queue.enqueue(job_id)
    return ids


def reap_without_worker(sessions: sessionmaker[Session], queue: Queue, *, stale_after_s: float) -> list[int]:
    """The reaper as ``serve`` runs it: its own transaction (no writer thread), no worker id of its own."""
    with session_scope(sessions) as session:
        ids = _requeue_dead(session, stale_after_s=stale_after_s, me="")
    for job_id in ids:
        log.warning("job %s: its worker is gone; re-queued", job_id)
        queue.enqueue(job_id)
    return ids


def start_reaper(ctx: WorkerContext) -> threading.Thread:
    def loop() -> None:
        while not ctx.stop.wait(ctx.settings.reaper_every_s):
            try:
                reap(ctx)
            except Exception:
                log.exception("reaper failed")

    thread = threading.Thread(target=loop, name="reaper", daemon=True)
    thread.start()
    return thread
