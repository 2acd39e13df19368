"""Running one analysis job: claim it in the ledger, stream results to the writer, finish once."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from datetime import timedelta
from pathlib import Path
from typing import Any

from sqlalchemy import update
from sqlalchemy.orm import Session

from app.db.models import Job, JobStatus, utcnow
from app.db.repository import Ledger
from app.pipeline.analyzer import FrameAnalyzer
from app.pipeline.config import SUMMARY_KEYS, PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.render import render
from app.pipeline.run import iter_results, smooth_recording, summarise
from app.pipeline.sources import SourceError, open_source, without_paths
from app.pipeline.store import FrameStore
from app.pipeline.types import FrameResult
from app.worker import persist
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.worker")

#: engine settings a job may carry (the REST API validates them): those the JSON reports
JOB_SETTINGS = SUMMARY_KEYS


class Interrupted(Exception):
    """The worker is stopping: the job goes back to the queue."""


class Lost(Exception):
    """Another worker holds the job now (this one looked dead to a reaper): stop, write nothing."""


def as_owner(
    session: Session, *, fn: Callable[..., Any], owner: str, job_id: int, table: Ledger = Job, **kwargs: Any
) -> Any:
    """Run ``fn`` in this transaction only while ``owner`` still holds the running job (of ``table``).

    The check is a write (the heartbeat) on the job row: PostgreSQL keeps that row locked and
    SQLite the database until commit, so a reaper's conditional re-queue waits for this
    transaction and then finds the job no longer running, or runs first and this finds it lost.
    """
    held = session.execute(
        update(table)
        .where(table.id == job_id, table.status == JobStatus.RUNNING, table.worker == owner)
        .values(heartbeat_at=utcnow())
    )
    if held.rowcount != 1:  # type: ignore[attr-defined]
        raise Lost(job_id)
    return fn(session, job_id=job_id, **kwargs)


def write_as_owner(
    ctx: WorkerContext, fn: Callable[..., Any], job_id: int, *, table: Ledger = Job, **kwargs: Any
) -> Any:
    """``fn(session, job_id=..., **kwargs)`` on the writer, if this worker still holds the job."""
    return ctx.writer.call(as_owner, fn=fn, owner=ctx.worker_id, job_id=job_id, table=table, **kwargs)


def pipeline_config(settings: dict[str, Any]) -> PipelineConfig:
    chosen = {k: settings.get(k) for k in JOB_SETTINGS if k != "method"}
    return PipelineConfig.for_method(settings.get("method") or "default", **chosen)


def _heartbeat(ctx: WorkerContext, job_id: int, done: threading.Event, table: Ledger = Job) -> None:
    from app.db import repository as repo

    while not done.wait(ctx.settings.heartbeat_s):
        try:
            ctx.writer.call(repo.heartbeat, job_id=job_id, worker=ctx.worker_id, table=table)
        except Exception:  # a missed beat is not fatal; the next one may pass
            log.exception("heartbeat failed for %s %s", table.__tablename__, job_id)


def start_heartbeat(ctx: WorkerContext, job_id: int, table: Ledger = Job) -> threading.Event:
    """Beat for the job from a thread until the returned event is set."""
    done = threading.Event()
    name = f"heartbeat-{table.__tablename__}-{job_id}"
    threading.Thread(target=_heartbeat, args=(ctx, job_id, done, table), daemon=True, name=name).start()
    return done


def hand_back_if_stopping(ctx: WorkerContext, job_id: int, enqueue: Callable[[int], None]) -> bool:
    """True when the worker is stopping: the message went back to the queue unclaimed.

    Huey's thread may still take one more message before its own stop flag is set: often the very
    job that has just re-queued itself. Claiming it would count an attempt that never ran (a
    restart then says attempt 3 for a job that ran twice). The message goes back to the queue for
    another worker; the ledger still says queued."""
    if not ctx.stop.is_set():
        return False
    log.debug("job %s: worker stopping, message handed back unclaimed", job_id)
    enqueue(job_id)
    time.sleep(HAND_BACK_PAUSE_S)
    return True


#: how long a stopping worker waits after handing a message back, so that Huey's stop flag (set
#: within 0.1 s of the signal, later on a crowded machine) ends its loop before it takes the message again
HAND_BACK_PAUSE_S = 0.5


def run_job(ctx: WorkerContext, job_id: int) -> None:
    if hand_back_if_stopping(ctx, job_id, ctx.queue.enqueue):
        return
    stale_before = utcnow() - timedelta(seconds=ctx.settings.stale_after_s)
    claim = ctx.writer.call(persist.start, job_id=job_id, worker=ctx.worker_id, stale_before=stale_before)
    if claim is None:
        # a duplicate message (start-up re-sends every queued job: the ledger is the truth) or a job
        # another worker holds; not news for the log beside "job N: done"
        log.debug("job %s: nothing to do (done, cancelled or held by another worker)", job_id)
        return
    recording_id = claim["recording_id"]
    log.info("job %s: recording %s, attempt %s", job_id, recording_id, claim["attempt"])
    done = start_heartbeat(ctx, job_id)
    ctx.current_job = job_id
    try:
        try:
            topic = claim["settings"].get("topic")
            _analyse(ctx, job_id, recording_id, Path(claim["path"]), pipeline_config(claim["settings"]), topic)
        except Interrupted:
            log.info("job %s: worker stopping, job re-queued", job_id)
            write_as_owner(ctx, persist.requeue, job_id)
            ctx.queue.enqueue(job_id)
        except SourceError as exc:
            write_as_owner(ctx, persist.fail, job_id, recording_id=recording_id, error=without_paths(exc.reason))
        except Lost:
            raise
        except Exception as exc:
            log.exception("job %s failed", job_id)
            error = without_paths(f"internal error: {exc}")
            write_as_owner(ctx, persist.fail, job_id, recording_id=recording_id, error=error)
    except Lost:
        log.warning("job %s: another worker took it over (this one looked dead); stopped without writing", job_id)
    finally:
        done.set()
        ctx.current_job = None


def _analyse(
    ctx: WorkerContext, job_id: int, recording_id: int, path: Path, config: PipelineConfig, topic: str | None = None
) -> None:
    source = open_source(path, max_pixels=ctx.settings.max_pixels, topic=topic)
    # the same engine as `groupmood analyze`: readings stored as they come, then, once the whole
    # recording is read, each track smoothed both ways and its frames stored again
    fps = source.info.fps or config.default_fps
    two_way = config.smoothing and config.smooth_two_sided
    analyzer = FrameAnalyzer(config, make_detector(config), ctx.classifier(config.model), fps=fps, two_sided=two_way)
    expected = source.info.frames or 0
    results = FrameStore()
    pending: list[FrameResult] = []
    last_flush = time.monotonic()

    def flush() -> None:
        nonlocal pending, last_flush
        progress = min(0.99, len(results) / expected) if expected else None
        write_as_owner(
            ctx,
            persist.write_frames,
            job_id,
            recording_id=recording_id,
            rows=pending,
            worker=ctx.worker_id,
            progress=progress,
            frames=len(results),
        )
        pending, last_flush = [], time.monotonic()

    for result in iter_results(source, analyzer, batch=config.batch_frames):
        results.append(result)
        pending.append(result)
        if len(pending) >= ctx.settings.frame_batch or time.monotonic() - last_flush > 1.0:
            flush()
        if ctx.stop.is_set():
            raise Interrupted
    flush()
    if two_way:
        results = smooth_recording(results, config, fps, analyzer.appearance)
        for start in range(0, len(results), ctx.settings.frame_batch):
            pending = [results[i] for i in range(start, min(start + ctx.settings.frame_batch, len(results)))]
            flush()
            if ctx.stop.is_set():
                raise Interrupted
    info = replace(source.info, frames=len(results), decode_errors=source.decode_errors)
    analysis = summarise(info, config, results)
    keyframes = write_keyframes(ctx, recording_id, path, analysis, topic)
    write_as_owner(
        ctx, persist.write_analysis, job_id, recording_id=recording_id, analysis=analysis, keyframes=keyframes
    )
    log.info("job %s: done, %s frames, %s scenes", job_id, len(results), len(analysis.scenes))
    if ctx.settings.delete_uploads:
        delete_upload(ctx, recording_id, path)


def delete_upload(ctx: WorkerContext, recording_id: int, path: Path) -> None:
    """Privacy: the analysed video goes; its results and (blurred, if set) key frames stay."""
    if ctx.settings.uploads_dir.resolve() not in path.resolve().parents:
        log.warning("job for recording %s: %s is not under the uploads folder; not deleted", recording_id, path)
        return
    path.unlink(missing_ok=True)
    ctx.writer.call(persist.forget_source, recording_id=recording_id)
    log.info("recording %s: uploaded video deleted after analysis (delete_uploads)", recording_id)


def write_keyframes(
    ctx: WorkerContext, recording_id: int, path: Path, analysis: Any, topic: str | None = None
) -> dict[int, str]:
    out = ctx.settings.keyframes_dir / str(recording_id)
    written = render(
        open_source(path, max_pixels=ctx.settings.max_pixels, topic=topic),
        analysis,
        keyframes_dir=out,
        blur=ctx.settings.blur_faces,
    )
    return {int(p.stem.split("_")[1]): str(p) for p in written}
