"""The reaper: jobs whose worker died go back to the queue. Runs at start-up and every minute."""

from __future__ import annotations

import logging
import os
import socket
import threading
from datetime import timedelta

from sqlalchemy.orm import Session

from app.db import repository as repo
from app.db.models import utcnow
from app.worker import persist, registry
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.reaper")


def worker_is_gone(worker: str | None) -> bool:
    """True when ``worker`` ("host:pid") ran on this host and that process no longer exists."""
    if not worker or ":" not in worker:
        return False
    host, _, pid_text = worker.rpartition(":")
    if host != socket.gethostname() or not pid_text.isdigit():
        return False
    pid = int(pid_text)
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return _is_zombie(pid)


def _is_zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"
    except OSError:
        return False


def _requeue_dead(session: Session, *, stale_after_s: float, me: str) -> list[int]:
    stale_before = utcnow() - timedelta(seconds=stale_after_s)
    dead = {j.id for j in repo.jobs_to_reap(session, stale_before=stale_before) if j.worker != me}
    dead |= {j.id for j in repo.running_jobs(session) if worker_is_gone(j.worker)}
    for job_id in sorted(dead):
        persist.requeue(session, job_id=job_id)
    registry.forget_stale(session, older_than_s=stale_after_s)
    return sorted(dead)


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
