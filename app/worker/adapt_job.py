"""Running one site adaptation (the ``adapt_site`` task): claimed, beaten, cancelled, re-queued on a
stop and reaped when its worker dies exactly as analysis jobs are (:mod:`app.worker.jobs`,
:mod:`app.worker.ledger`); its steps are :func:`app.worker.adapt_steps.run_steps`.

Every write goes through the worker's single writer, and only while this worker holds the
adaptation (``write_as_owner``). A cancel (the API sets the status) is seen between two steps.
"""

from __future__ import annotations

import logging
import time
from datetime import timedelta
from typing import Any

from sqlalchemy import update
from sqlalchemy.orm import Session

from app.db import repository as repo
from app.db.models import Adaptation, JobStatus, Site, utcnow
from app.pipeline.sources import without_paths
from app.worker.adapt_steps import Stopped, run_steps
from app.worker.jobs import Lost, hand_back_if_stopping, start_heartbeat, write_as_owner
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.worker")

#: lines an adaptation's log keeps (the newest)
LOG_LINES = 50
#: how often a running adaptation looks whether it was cancelled, at most
CANCEL_CHECK_S = 0.5


def _append(row: Adaptation, line: str) -> None:
    stamp = utcnow().strftime("%H:%M:%S")
    lines = [*(row.log.splitlines() if row.log else []), f"{stamp} {line}"]
    row.log = "\n".join(lines[-LOG_LINES:])


# ---- writes (on the writer thread) --------------------------------------------------------------


def start(session: Session, *, job_id: int, worker: str, stale_before: Any) -> dict[str, Any] | None:
    """Claim the adaptation; what the runner needs, or None when it is done, cancelled or held."""
    row = repo.claim_job(session, job_id=job_id, worker=worker, stale_before=stale_before, table=Adaptation)
    if row is None:
        return None
    assert isinstance(row, Adaptation)
    _append(row, f"attempt {row.attempt} on worker {worker}: adapting {row.parent} to site {row.site.name!r}")
    return {"site_id": row.site_id, "parent": row.parent, "attempt": row.attempt}


def step(session: Session, *, job_id: int, progress: float, line: str = "") -> None:
    row = session.get(Adaptation, job_id)
    if row is not None:
        row.progress = max(row.progress, min(progress, 0.99))
        if line:
            _append(row, line)


def finish(session: Session, *, job_id: int, result: dict[str, Any], model: str | None, lines: list[str]) -> None:
    row = session.get(Adaptation, job_id)
    if row is not None:
        for line in lines:
            _append(row, line)
        row.status, row.progress, row.finished_at = JobStatus.DONE, 1.0, utcnow()
        row.result, row.model, row.error = result, model, None


def fail(session: Session, *, job_id: int, error: str) -> None:
    row = session.get(Adaptation, job_id)
    if row is not None:
        _append(row, f"failed: {error}")
        row.status, row.error, row.finished_at = JobStatus.FAILED, error, utcnow()


def requeue(session: Session, *, job_id: int) -> None:
    row = session.get(Adaptation, job_id)
    if row is not None and row.status == JobStatus.RUNNING:
        _append(row, "the worker is stopping: back to the queue")
        row.status, row.worker, row.heartbeat_at = JobStatus.QUEUED, None, None


def note_cancelled(session: Session, *, job_id: int, worker: str) -> None:
    """The API cancelled it while this worker ran it: say so in its log (nothing was registered)."""
    row = session.get(Adaptation, job_id)
    if row is not None and row.status == JobStatus.CANCELLED and row.worker == worker:
        _append(row, "cancelled: stopped before its end; nothing was registered")
        session.execute(update(Adaptation).where(Adaptation.id == job_id).values(heartbeat_at=None))


# ---- the job ------------------------------------------------------------------------------------


class _Watch:
    """``stop()`` for the steps: the worker is stopping, or the adaptation was cancelled (read at
    most every CANCEL_CHECK_S)."""

    def __init__(self, ctx: WorkerContext, job_id: int) -> None:
        self.ctx, self.job_id = ctx, job_id
        self.cancelled = False
        self._checked = 0.0

    def __call__(self, *, now: bool = False) -> bool:
        if self.ctx.stop.is_set():
            return True
        if now or time.monotonic() - self._checked >= CANCEL_CHECK_S:
            self._checked = time.monotonic()
            with self.ctx.sessions() as session:
                row = session.get(Adaptation, self.job_id)
                self.cancelled = row is None or row.status == JobStatus.CANCELLED
        return self.cancelled


def run_adaptation(ctx: WorkerContext, job_id: int) -> None:
    if hand_back_if_stopping(ctx, job_id, ctx.queue.enqueue_adaptation):
        return
    stale_before = utcnow() - timedelta(seconds=ctx.settings.stale_after_s)
    claim = ctx.writer.call(start, job_id=job_id, worker=ctx.worker_id, stale_before=stale_before)
    if claim is None:
        log.debug("adaptation %s: nothing to do (done, cancelled or held by another worker)", job_id)
        return
    log.info("adaptation %s: site %s from %s, attempt %s", job_id, claim["site_id"], claim["parent"], claim["attempt"])
    done = start_heartbeat(ctx, job_id, Adaptation)
    watch = _Watch(ctx, job_id)
    last_write = [0.0]

    def progress(share: float, line: str) -> None:
        if line or time.monotonic() - last_write[0] > 1.0:  # lines always; progress alone once a second
            write_as_owner(ctx, step, job_id, table=Adaptation, progress=share, line=line)
            last_write[0] = time.monotonic()

    ctx.current_job = job_id
    try:
        try:
            outcome = _adapt(ctx, claim, progress, watch)
            write_as_owner(ctx, finish, job_id, table=Adaptation, **outcome)
            log.info("adaptation %s: done (%s)", job_id, outcome["model"] or "nothing registered")
        except Stopped:
            if watch.cancelled and not ctx.stop.is_set():
                ctx.writer.call(note_cancelled, job_id=job_id, worker=ctx.worker_id)
                log.info("adaptation %s: cancelled", job_id)
            else:
                log.info("adaptation %s: worker stopping, re-queued", job_id)
                write_as_owner(ctx, requeue, job_id, table=Adaptation)
                ctx.queue.enqueue_adaptation(job_id)
        except Lost:
            raise
        except Exception as exc:
            error = _reason(exc)
            if error is None:
                log.exception("adaptation %s failed", job_id)
                error = without_paths(f"internal error: {exc}")
            write_as_owner(ctx, fail, job_id, table=Adaptation, error=error)
    except Lost:
        if watch(now=True):  # cancelled while it wrote: not news
            ctx.writer.call(note_cancelled, job_id=job_id, worker=ctx.worker_id)
        else:
            log.warning("adaptation %s: another worker took it over (this one looked dead); stopped", job_id)
    finally:
        done.set()
        ctx.current_job = None


def _reason(exc: Exception) -> str | None:
    """The user's fix for the errors they can meet (too few labels, a parent that cannot be used)."""
    from app.pipeline.models import ModelError
    from app.training.adapt import AdaptError

    if isinstance(exc, AdaptError | ModelError):
        return without_paths(str(exc))
    return None


def _adapt(ctx: WorkerContext, claim: dict[str, Any], progress: Any, watch: _Watch) -> dict[str, Any]:
    with ctx.sessions() as session:
        site = session.get(Site, claim["site_id"])
        if site is None:  # the site is gone, and its adaptations with it
            watch.cancelled = True
            raise Stopped
        outcome = run_steps(
            session,
            site,
            claim["parent"],
            classifier=ctx.classifier,
            registry=ctx.settings.registry,
            progress=progress,
            stop=watch,
        )
    return {"result": outcome.result, "model": outcome.model, "lines": outcome.lines}
