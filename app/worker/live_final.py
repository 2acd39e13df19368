"""A live stream's key frames, and its last pass once it has ended.

A stream is answered frame by frame with readings smoothed forward (a frame cannot wait for the
frames after it). Once it ends, its stored analysis gets what an uploaded recording gets: each
track smoothed both ways over the readings the analyzer kept (``FrameAnalyzer(record_raw=True)``),
the frames stored again, the scenes' emotions taken from them and their key frames drawn again
with the final readings (each key frame's unannotated JPEG is kept beside it until then).
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.config import PipelineConfig
from app.pipeline.privacy import blur_faces
from app.pipeline.render import annotate
from app.pipeline.run import smooth_recording
from app.pipeline.store import FrameStore
from app.pipeline.types import Analysis, FrameResult, Scene
from app.worker import persist
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.live")

#: frames stored again per writer call after the two-sided pass
REWRITE_CHUNK = 512


def key_frame_path(ctx: WorkerContext, recording_id: int, scene: int) -> Path:
    return ctx.settings.keyframes_dir / str(recording_id) / f"scene_{scene:03d}.jpg"


def _source_path(key_frame: Path, frame: int) -> Path:
    """The unannotated JPEG of a key frame (frame number ``frame``), kept for the final pass."""
    return key_frame.with_name(f".{key_frame.stem}.{frame}.source.jpg")


def write_key_frame(
    ctx: WorkerContext, recording_id: int, scene: Scene, frame: FrameResult, jpeg: bytes, *, keep_source: bool
) -> str:
    out = key_frame_path(ctx, recording_id, scene.number)
    out.parent.mkdir(parents=True, exist_ok=True)
    _draw(ctx, out, jpeg, frame, scene)
    if keep_source:
        if ctx.settings.blur_faces:  # privacy: no unblurred face on disk, not even for a while
            image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
            if image is None:
                return str(out)
            jpeg = cv2.imencode(
                ".jpg", blur_faces(image, (f.box for f in frame.faces)), [cv2.IMWRITE_JPEG_QUALITY, 95]
            )[1].tobytes()
        _source_path(out, frame.number).write_bytes(jpeg)
    return str(out)


def _draw(ctx: WorkerContext, out: Path, jpeg: bytes, frame: FrameResult, scene: Scene) -> None:
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if image is None:  # the frame decoded once already: only a damaged file on disk gets here
        log.warning("key frame %s: its JPEG no longer decodes; left as it was", out)
        return
    annotated = annotate(image, frame, scene, blur=ctx.settings.blur_faces)
    cv2.imwrite(str(out), annotated, [cv2.IMWRITE_JPEG_QUALITY, 88])


def two_sided_pass(
    ctx: WorkerContext, recording_id: int, raw: FrameStore, config: PipelineConfig, fps: float
) -> FrameStore:
    """Each track smoothed both ways (app/pipeline/run.py), the frames stored again."""
    frames = smooth_recording(raw, config, fps)
    for start in range(0, len(frames), REWRITE_CHUNK):
        rows = [frames[i] for i in range(start, min(start + REWRITE_CHUNK, len(frames)))]
        ctx.writer.call(persist.write_frames, recording_id=recording_id, rows=rows, frames=len(frames))
    return frames


def redraw_key_frames(ctx: WorkerContext, recording_id: int, analysis: Analysis) -> None:
    """Each scene's key frame drawn again with the final readings; the kept sources removed."""
    for scene in analysis.scenes:
        out = key_frame_path(ctx, recording_id, scene.number)
        for source in out.parent.glob(f".{out.stem}.*.source.jpg"):
            frame = int(source.name.split(".")[2])
            if 0 < frame <= len(analysis.frames):
                _draw(ctx, out, source.read_bytes(), analysis.frames[frame - 1], scene)
    forget_sources(ctx, recording_id)


def forget_sources(ctx: WorkerContext, recording_id: int) -> None:
    folder = ctx.settings.keyframes_dir / str(recording_id)
    for source in folder.glob(".scene_*.source.jpg") if folder.is_dir() else ():
        source.unlink(missing_ok=True)
