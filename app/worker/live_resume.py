"""Resuming a live recording after its stream broke (network, server restart).

A stream that ends without ``"end"`` is closed as ``ended: abrupt``; a worker that died leaves
its recording ``live``. Either can be resumed: a new connection whose hello carries
``"resume": RECORDING_ID`` continues that recording, its frames numbered on, its scenes going on
from the stored frames (the online Algorithm 1 is replayed over their biggest-face areas).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

from app.db import repository as repo
from app.db.chunks import frame_result
from app.db.models import Recording, RecordingStatus
from app.pipeline.types import FrameResult

#: recordings a live session is streaming into right now (in this worker)
_active: set[int] = set()
_lock = threading.Lock()


@dataclass(frozen=True)
class ResumePoint:
    recording_id: int
    frames: tuple[FrameResult, ...]


class NotResumable(Exception):
    """The reason a recording cannot be continued; the stream then starts a new recording."""


def claim(recording_id: int, *, wait_s: float = 0.0) -> bool:
    """Mark a recording as being streamed into; False when another session still is after ``wait_s``
    (a broken stream's session may still be closing when its client comes back)."""
    deadline = time.monotonic() + wait_s
    while True:
        with _lock:
            if recording_id not in _active:
                _active.add(recording_id)
                return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)


def release(recording_id: int) -> None:
    with _lock:
        _active.discard(recording_id)


def load(session: Any, *, recording_id: int) -> ResumePoint:
    """The stored frames of a resumable live recording, which goes back to ``live``; else NotResumable."""
    rec = session.get(Recording, recording_id)
    if rec is None:
        raise NotResumable(f"no recording {recording_id}")
    if rec.kind != "live":
        raise NotResumable(f"recording {recording_id} is an upload, not a live stream")
    abrupt = (rec.settings or {}).get("ended") == "abrupt"
    if rec.status != RecordingStatus.LIVE and not abrupt:
        raise NotResumable(f"recording {recording_id} was ended by its client ({rec.status})")
    packed = repo.frames(session, recording_id=recording_id)
    frames = tuple(frame_result(packed, i) for i in range(len(packed)))
    if [f.number for f in frames] != list(range(1, len(frames) + 1)):
        raise NotResumable(f"recording {recording_id} has gaps in its stored frames")
    rec.status = RecordingStatus.LIVE
    rec.finished_at = None
    settings = {k: v for k, v in (rec.settings or {}).items() if k != "ended"}
    rec.settings = {**settings, "dropped_before_resume": int(settings.get("dropped_frames", 0))}
    return ResumePoint(recording_id, frames)
