"""Running one analysis job: claim it in the ledger, stream results to the writer, finish once."""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import replace
from datetime import timedelta
from pathlib import Path
from typing import Any

from app.db.models import utcnow
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.render import render
from app.pipeline.run import FrameAnalyzer, iter_results, summarise
from app.pipeline.sources import SourceError, open_source
from app.pipeline.store import FrameStore
from app.pipeline.types import FrameResult
from app.worker import persist
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.worker")

#: engine settings a job may carry (the REST API validates them)
JOB_SETTINGS = ("beta", "detector", "fusion", "method", "model")


class Interrupted(Exception):
    """The worker is stopping: the job goes back to the queue."""


def pipeline_config(settings: dict[str, Any]) -> PipelineConfig:
    chosen = {k: settings.get(k) for k in JOB_SETTINGS if k != "method"}
    return PipelineConfig.for_method(settings.get("method") or "default", **chosen)


def _heartbeat(ctx: WorkerContext, job_id: int, done: threading.Event) -> None:
    from app.db import repository as repo

    while not done.wait(ctx.settings.heartbeat_s):
        try:
            ctx.writer.call(repo.heartbeat, job_id=job_id, worker=ctx.worker_id)
        except Exception:  # a missed beat is not fatal; the next one may pass
            log.exception("heartbeat failed for job %s", job_id)


def run_job(ctx: WorkerContext, job_id: int) -> None:
    stale_before = utcnow() - timedelta(seconds=ctx.settings.stale_after_s)
    claim = ctx.writer.call(persist.start, job_id=job_id, worker=ctx.worker_id, stale_before=stale_before)
    if claim is None:
        log.info("job %s: nothing to do (done, cancelled or held by another worker)", job_id)
        return
    recording_id = claim["recording_id"]
    log.info("job %s: recording %s, attempt %s", job_id, recording_id, claim["attempt"])
    done = threading.Event()
    beat = threading.Thread(target=_heartbeat, args=(ctx, job_id, done), daemon=True, name=f"heartbeat-{job_id}")
    beat.start()
    ctx.current_job = job_id
    try:
        topic = claim["settings"].get("topic")
        _analyse(ctx, job_id, recording_id, Path(claim["path"]), pipeline_config(claim["settings"]), topic)
    except Interrupted:
        log.info("job %s: worker stopping, job re-queued", job_id)
        ctx.writer.call(persist.requeue, job_id=job_id)
        ctx.queue.enqueue(job_id)
    except SourceError as exc:
        ctx.writer.call(persist.fail, recording_id=recording_id, job_id=job_id, error=exc.reason)
    except Exception as exc:
        log.exception("job %s failed", job_id)
        ctx.writer.call(persist.fail, recording_id=recording_id, job_id=job_id, error=f"internal error: {exc}")
    finally:
        done.set()
        ctx.current_job = None


def _analyse(
    ctx: WorkerContext, job_id: int, recording_id: int, path: Path, config: PipelineConfig, topic: str | None = None
) -> None:
    source = open_source(path, max_pixels=ctx.settings.max_pixels, topic=topic)
    analyzer = FrameAnalyzer(config, make_detector(config), ctx.classifier(config.model))
    expected = source.info.frames or 0
    results = FrameStore()
    pending: list[FrameResult] = []
    last_flush = time.monotonic()

    def flush() -> None:
        nonlocal pending, last_flush
        progress = min(0.99, len(results) / expected) if expected else None
        ctx.writer.call(
            persist.write_frames,
            recording_id=recording_id,
            rows=pending,
            job_id=job_id,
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
    info = replace(source.info, frames=len(results), decode_errors=source.decode_errors)
    analysis = summarise(info, config, results)
    keyframes = write_keyframes(ctx, recording_id, path, analysis, topic)
    ctx.writer.call(
        persist.write_analysis, recording_id=recording_id, analysis=analysis, keyframes=keyframes, job_id=job_id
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
