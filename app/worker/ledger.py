"""The reaper: jobs whose worker died go back to the queue, analysis jobs and site adaptations alike
(:data:`KINDS`: each ledger's table and how its ids are queued).

It runs in the worker (at start-up and every ``reaper_every_s``) and in ``serve`` (each time its
worker dies, and on the same period), so a job whose worker was killed is re-queued even while no
worker is running.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass
from datetime import timedelta

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from app.db import repository as repo
from app.db.models import Adaptation, Job, JobStatus, Recording, RecordingStatus, utcnow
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


@dataclass(frozen=True)
class Kind:
    """One ledger the reaper watches: its table, how its ids go back to the queue, and what else
    goes back to queued with a job (an analysis job's recording)."""

    name: str  # as the log names one: "job 3", "adaptation 2"
    table: repo.Ledger
    enqueue: Callable[[Queue, int], None]
    also: Callable[[Session, int], None] | None = None


def _recording_queued(session: Session, job_id: int) -> None:
    recording_id = select(Job.recording_id).where(Job.id == job_id).scalar_subquery()
    session.execute(update(Recording).where(Recording.id == recording_id).values(status=RecordingStatus.QUEUED))


JOBS = Kind("job", Job, Queue.enqueue, _recording_queued)
ADAPTATIONS = Kind("adaptation", Adaptation, Queue.enqueue_adaptation)
#: every ledger the worker runs jobs of
KINDS = (JOBS, ADAPTATIONS)


def _requeue_from(session: Session, *, job_id: int, worker: str | None, kind: Kind = JOBS) -> bool:
    """Back to the queue only if ``worker`` still holds the running job (one conditional UPDATE:
    a job that finished or was taken over meanwhile is left alone)."""
    table = kind.table
    held = session.execute(
        update(table)
        .where(
            table.id == job_id,
            table.status == JobStatus.RUNNING,
            table.worker.is_(None) if worker is None else table.worker == worker,
        )
        .values(status=JobStatus.QUEUED, worker=None, heartbeat_at=None)
    )
    if held.rowcount != 1:  # type: ignore[attr-defined]
        return False
    if kind.also is not None:
        kind.also(session, job_id)
    return True


#: a job re-queued: its ledger's kind and its id
Requeued = list[tuple[Kind, int]]


def _requeue_dead(session: Session, *, stale_after_s: float, me: str) -> Requeued:
    stale_before = utcnow() - timedelta(seconds=stale_after_s)
    requeued: Requeued = []
    for kind in KINDS:
        stale = repo.jobs_to_reap(session, stale_before=stale_before, table=kind.table)
        dead = {(j.id, j.worker) for j in stale if j.worker != me and not worker_is_alive_here(j.worker)}
        running = repo.running_jobs(session, table=kind.table)
        dead |= {(j.id, j.worker) for j in running if worker_is_gone(j.worker)}
        for job_id, worker in sorted(dead):
            if _requeue_from(session, job_id=job_id, worker=worker, kind=kind):
                requeued.append((kind, job_id))
    registry.forget_stale(session, older_than_s=stale_after_s)
    return requeued


def _queued(session: Session) -> Requeued:
    return [(kind, j.id) for kind in KINDS for j in repo.queued_jobs(session, table=kind.table)]


def _send(queue: Queue, jobs: Requeued, *, gone: bool) -> list[int]:
    for kind, job_id in jobs:
        if gone:
            log.warning("%s %s: its worker is gone; re-queued", kind.name, job_id)
        kind.enqueue(queue, job_id)
    return [job_id for _, job_id in jobs]


def reap(ctx: WorkerContext, *, at_start: bool = False) -> list[int]:
    """Re-queue the jobs (analyses and adaptations) of dead workers; at start-up also re-send every
    queued job to the queue (the ledger is the truth: a lost queue message must not lose a job;
    duplicates are no-ops). Returns the ids re-queued."""
    dead = ctx.writer.call(_requeue_dead, stale_after_s=ctx.settings.stale_after_s, me=ctx.worker_id)
    if not at_start:
        return _send(ctx.queue, dead, gone=True)
    for kind, job_id in dead:
        log.warning("%s %s: its worker is gone; re-queued", kind.name, job_id)
    _send(ctx.queue, ctx.writer.call(_queued), gone=False)
    return [job_id for _, job_id in dead]


def reap_without_worker(sessions: sessionmaker[Session], queue: Queue, *, stale_after_s: float) -> list[int]:
    """The reaper as ``serve`` runs it: its own transaction (no writer thread), no worker id of its own."""
    with session_scope(sessions) as session:
        dead = _requeue_dead(session, stale_after_s=stale_after_s, me="")
    return _send(queue, dead, gone=True)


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
