"""A live stream's session, inside the worker process: each frame read or answered from its
tracks, with its faces, the frame emotion and the scene events of the online Algorithm 1, and the
stream stored as a recording through the worker's single writer.

The web process forwards each websocket's frames over TCP to the worker it picked from the
registry (app/worker/live_server.py); the frames are read and answered on two threads
(app/worker/live_engine.py), which call :class:`LiveSession`'s ``read`` and ``answer``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.db import repository as repo
from app.db.models import RecordingStatus
from app.pipeline.analyzer import FrameAnalyzer
from app.pipeline.coast import TracksSnapshot, answer_from_tracks
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.export import face_document
from app.pipeline.run import build_scenes, scene_emotion, summarise
from app.pipeline.scenes import OnlineSegmenter, SceneSpan
from app.pipeline.schedule import LiveAnswer
from app.pipeline.sources import SourceError, check_pixels, decode_image, header_size
from app.pipeline.store import FrameStore
from app.pipeline.types import Frame, FrameResult, Scene, SourceInfo, Valence
from app.worker import persist
from app.worker.hello import Hello
from app.worker.live_engine import Arrival
from app.worker.live_final import forget_sources, key_frame_path, redraw_key_frames, two_sided_pass, write_key_frame
from app.worker.live_resume import ResumePoint
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.live")


@dataclass
class _Candidate:
    area: float
    number: int
    jpeg: bytes


class KeyFrames:
    """The JPEG of the biggest-face frame of each scene, kept as a stream goes by.

    A stack of suffix maxima (each entry bigger than every later one) holds the only frames that
    can still become a scene's key frame; when a scene ends at frame c, its key frame is the first
    entry at or before c, and entries up to c are dropped.
    """

    def __init__(self) -> None:
        self._stack: list[_Candidate] = []

    def push(self, area: float, number: int, jpeg: bytes) -> None:
        if area <= 0:
            return
        while self._stack and self._stack[-1].area < area:
            self._stack.pop()
        self._stack.append(_Candidate(area, number, jpeg))

    def close(self, end_frame: int) -> _Candidate | None:
        best = next((c for c in self._stack if c.number <= end_frame), None)
        self._stack = [c for c in self._stack if c.number > end_frame]
        return best


class LiveSession:
    """One robot stream: each frame analysed as it comes, answered with faces, emotions and scene
    events (``scene_started``, ``scene_ended``, ``emotion_changed``), stored as a live recording.
    ``resume`` continues a recording whose stream broke (see :mod:`app.worker.live_resume`)."""

    def __init__(self, ctx: WorkerContext, hello: Hello, resume: ResumePoint | None = None) -> None:
        self.ctx = ctx
        self.config = PipelineConfig.for_method(hello.method, **hello.engine_settings()).for_live()
        self.fps = hello.fps
        #: a stream that ends cleanly gets a recording's two-sided pass (app/worker/live_final.py);
        #: a resumed one keeps its forward readings (the readings before the break are gone)
        self.final_pass = resume is None and self.config.smoothing and self.config.smooth_two_sided
        self.analyzer = FrameAnalyzer(
            self.config,
            make_detector(self.config),
            ctx.classifier(self.config.model),
            record_raw=self.final_pass,
        )
        self.segmenter = OnlineSegmenter(self.config.beta, self.config.scene_min_drop, self.config.scene_block_stat)
        self.keyframes = KeyFrames()
        self.frames: list[FrameResult] = []
        self.scenes: list[Scene] = []
        self.pending: list[FrameResult] = []
        self.last_flush = time.monotonic()
        self.size = (0, 0)
        self.started = time.monotonic()
        #: the tracks the last frame read left (``process``)
        self._snapshot = TracksSnapshot(0, 0.0)
        #: the raw results of the frames answered from the tracks (for the two-sided pass)
        self.raw_tracks: dict[int, FrameResult] = {}
        #: the running group emotion (the current scene's so far), for ``emotion_changed``
        self.emotion: Valence | None = None
        if resume is not None:
            self.recording_id = resume.recording_id
            self._replay(resume.frames)
            self.next_number = len(self.frames) + 1
            return
        settings = {**self.config.summary()}
        title = hello.title or f"Live {hello.robot or 'stream'}"
        self.next_number = 1  # of the next frame to come (the connection's thread)
        self.recording_id: int = ctx.writer.call(
            _create_live,
            title=title,
            site=hello.site,
            robot=hello.robot,
            settings=settings,
            fps=self.fps,
            excluded=hello.test,
        )

    def _replay(self, frames: tuple[FrameResult, ...]) -> None:
        """The scene state of the stored frames: Algorithm 1 over their areas (scenes already stored)."""
        for frame in frames:
            self.frames.append(frame)
            for span in self.segmenter.push(frame.biggest_face_area):
                self.scenes += self._scenes_of([span])
        self.emotion = self._running_emotion()
        last = frames[-1].time_s if frames else None
        if last is not None and not self.fps:  # the clock goes on from the last stored frame
            self.started = time.monotonic() - last - 1e-3

    def _running_emotion(self) -> Valence | None:
        return scene_emotion(
            self.frames[self.segmenter.current_scene_start - 1 :],
            self.config.polar_weight,
            by_confidence=self.config.weigh_frames_by_confidence,
            rule=self.config.scene_rule,
        )

    def _time(self, number: int) -> float | None:
        return self.frames[number - 1].time_s if 0 < number <= len(self.frames) else None

    def _scene_started(self, scene: int, start_frame: int) -> dict[str, Any]:
        start = self._time(start_frame)
        return {"type": "scene_started", "scene": scene, "start_frame": start_frame, "start_s": start}

    def arrive(self, jpeg: bytes, client_ts: float | None, seq: int | None) -> Arrival:
        """A frame as it comes (the connection's thread): its number and time, or why it is refused
        (its header is read here; the picture is decoded only if it is read)."""
        now = time.perf_counter()
        size = header_size(jpeg) if jpeg else None
        if size is None:
            why = "came without a picture" if not jpeg else "is not a JPEG or PNG image"
            return Arrival(seq, None, 0.0, client_ts, b"", now, error=f"the frame {why}; it was skipped")
        try:
            check_pixels(f"frame {self.next_number}", *size, self.ctx.settings.max_pixels)
        except SourceError as exc:
            return Arrival(seq, None, 0.0, client_ts, b"", now, error=f"{exc}; it was skipped")
        number = self.next_number
        self.next_number += 1
        time_s = (number - 1) / self.fps if self.fps else time.monotonic() - self.started
        self.size = size
        return Arrival(seq, number, time_s, client_ts, jpeg, now)

    def process(self, jpeg: bytes, client_ts: float | None, seq: int | None = None) -> dict[str, Any]:
        """One frame taken, read and answered at once, on the caller's thread (scripts and tests;
        streams answer in time on two threads: app/worker/live_engine.py)."""
        arrival = self.arrive(jpeg, client_ts, seq)
        if arrival.number is None:
            return {"type": "error", "seq": seq, "message": arrival.error}
        try:
            arrival.result, self._snapshot = self.read(arrival)
        except SourceError as exc:
            arrival.failed = str(exc)
            return self.answer(arrival, LiveAnswer.TRACKS, self._snapshot)
        return self.answer(arrival, LiveAnswer.READ, None)

    def read(self, arrival: Arrival) -> tuple[FrameResult, TracksSnapshot]:
        """Read a frame (the reader thread): its result, and the tracks it leaves for the frames
        after it. SourceError when its picture does not decode."""
        assert arrival.number is not None
        image = decode_image(arrival.jpeg, self.ctx.settings.max_pixels, name=f"frame {arrival.number}")
        result = self.analyzer.process([Frame(arrival.number, image, arrival.time_s)])[0]
        return result, self.analyzer.snapshot(arrival.number, arrival.time_s)

    def answer(self, arrival: Arrival, mode: LiveAnswer, snapshot: TracksSnapshot | None) -> dict[str, Any]:
        """Answer a frame (the answerer thread, in order): with its reading (``snapshot`` None), or
        from the tracks of ``snapshot``; stored, and its scene events worked out."""
        number, time_s = arrival.number, arrival.time_s
        assert number is not None and number == len(self.frames) + 1
        if snapshot is None:
            assert arrival.result is not None
            result, read_from = arrival.result, (number, time_s)
        else:
            reliability = self.analyzer.reliability is not None
            result, raw = answer_from_tracks(snapshot, number, time_s, self.config, reliability=reliability)
            if self.final_pass:
                self.raw_tracks[number] = raw
            read_from = (snapshot.number, snapshot.time_s)
        self.frames.append(result)
        events: list[dict[str, Any]] = []
        if number == 1:
            events.append(self._scene_started(1, 1))
        if arrival.jpeg:
            self.keyframes.push(result.biggest_face_area, number, arrival.jpeg)
        for span in self.segmenter.push(result.biggest_face_area):
            events += self._close(span)
            events.append(self._scene_started(span.number + 1, span.end_frame + 1))
        self.pending.append(result)
        if len(self.pending) >= 15 or time.monotonic() - self.last_flush > 1.0:
            self._flush()
        emotion = self._running_emotion()
        if emotion != self.emotion:
            events.append(
                {
                    "type": "emotion_changed",
                    "scene": self.segmenter.current_scene,
                    "emotion": None if emotion is None else str(emotion),
                    "previous": None if self.emotion is None else str(self.emotion),
                    "frame": number,
                    "time_s": round(time_s, 3),
                }
            )
            self.emotion = emotion
        answer = {
            "type": "frame",
            "seq": arrival.seq,
            "frame": number,
            "time_s": round(time_s, 3),
            "client_ts": arrival.client_ts,
            "width": self.size[0],
            "height": self.size[1],
            "answer": str(mode),
            "read_frame": read_from[0],
            "stale_frames": number - read_from[0],
            "stale_s": round(time_s - read_from[1], 3),
            "faces": [face_document(f) for f in result.faces],
            "emotion": None if result.emotion is None else str(result.emotion),
            "scene": self.segmenter.current_scene,
            "scene_emotion": None if emotion is None else str(emotion),
            "events": events,
        }
        if arrival.failed:
            answer["note"] = f"{arrival.failed}: answered from the tracks"
        return answer

    def _scenes_of(self, spans: list[SceneSpan]) -> list[Scene]:
        """The scenes of ``spans`` by this stream's rule (the scene rule, weights and calibration)."""
        return build_scenes(
            self.frames,
            spans,
            self.config.polar_weight,
            by_confidence=self.config.weigh_frames_by_confidence,
            rule=self.config.scene_rule,
            calibration=self.config.span_calibration,
        )

    def _close(self, span: SceneSpan) -> list[dict[str, Any]]:
        (scene,) = self._scenes_of([span])
        self.scenes.append(scene)
        best = self.keyframes.close(span.end_frame)
        path = None
        if best is not None:
            frame = self.frames[best.number - 1]
            path = write_key_frame(self.ctx, self.recording_id, scene, frame, best.jpeg, keep_source=self.final_pass)
        self._flush()
        row = persist.scene_row(scene, self.frames, path)
        self.ctx.writer.submit(_add_scene, recording_id=self.recording_id, row=row)
        return [
            {
                "type": "scene_ended",
                "scene": scene.number,
                "start_frame": scene.start_frame,
                "end_frame": scene.end_frame,
                "start_s": row["start_s"],
                "end_s": row["end_s"],
                "emotion": None if scene.emotion is None else str(scene.emotion),
                "people": row["people"],
            }
        ]

    def _flush(self) -> None:
        if self.pending:
            self.ctx.writer.submit(
                persist.write_frames, recording_id=self.recording_id, rows=self.pending, frames=len(self.frames)
            )
        self.pending, self.last_flush = [], time.monotonic()

    def _raw_frames(self) -> FrameStore | None:
        """Every frame as the two-sided pass wants it: the raw readings of the frames read (also of
        those answered from the tracks before their reading was done), the tracked boxes unread
        of the others; None when a frame has neither (a stream that was not recorded raw)."""
        read = {f.number: f for f in self.analyzer.raw_frames or ()}
        store = FrameStore()
        for number in range(1, len(self.frames) + 1):
            frame = read.get(number) or self.raw_tracks.get(number)
            if frame is None:
                return None
            store.append(frame)
        return store

    def finish(self, dropped: int, *, abrupt: bool = False) -> dict[str, Any]:
        """Close the last scene and store the whole analysis; ``abrupt``: the stream broke without
        ``"end"``, so the recording stays resumable."""
        events = []
        for span in self.segmenter.finish():
            events += self._close(span)
        self._flush()
        info = SourceInfo(f"live:{self.recording_id}", len(self.frames), self.fps, *self.size)
        frames: Sequence[FrameResult] = self.frames
        raw = self._raw_frames() if self.final_pass and not abrupt else None
        if raw is not None:
            frames = two_sided_pass(self.ctx, self.recording_id, raw, self.config, self.analyzer.fps)
        elif self.final_pass and not abrupt:
            log.warning("live recording %s: a frame has no raw reading; forward answers kept", self.recording_id)
        analysis = summarise(info, self.config, frames)
        if frames is not self.frames:
            redraw_key_frames(self.ctx, self.recording_id, analysis)
        else:
            forget_sources(self.ctx, self.recording_id)
        keyframes = {s.number: str(key_frame_path(self.ctx, self.recording_id, s.number)) for s in analysis.scenes}
        keyframes = {n: p for n, p in keyframes.items() if Path(p).exists()}
        self.ctx.writer.call(
            _end, recording_id=self.recording_id, analysis=analysis, keyframes=keyframes, dropped=dropped, abrupt=abrupt
        )
        return {
            "type": "closed",
            "recording": self.recording_id,
            "frames": len(self.frames),
            "scenes": len(analysis.scenes),
            "emotion": None if analysis.emotion is None else str(analysis.emotion),
            "events": events,
        }


def _create_live(
    session: Any,
    *,
    title: str,
    site: str | None,
    robot: str | None,
    settings: dict[str, Any],
    fps: float | None,
    excluded: bool = False,
) -> int:
    rec = repo.create_recording(
        session, title=title, kind="live", status=RecordingStatus.LIVE, site=site, robot=robot, settings=settings
    )
    rec.fps, rec.excluded = fps, excluded
    return rec.id


def _add_scene(session: Any, *, recording_id: int, row: dict[str, Any]) -> None:
    from app.db.models import SceneRow

    session.merge(SceneRow(recording_id=recording_id, **row))


def _end(
    session: Any, *, recording_id: int, analysis: Any, keyframes: dict[int, str], dropped: int, abrupt: bool
) -> None:
    """The analysis and how the stream ended, in one transaction: a worker stopped between the two
    left a broken stream's recording ``done`` without ``ended: abrupt``, and its resume was refused."""
    persist.write_analysis(session, recording_id=recording_id, analysis=analysis, keyframes=keyframes, job_id=None)
    _note_end(session, recording_id=recording_id, dropped=dropped, abrupt=abrupt)


def _note_end(session: Any, *, recording_id: int, dropped: int, abrupt: bool) -> None:
    from app.db.models import Recording

    rec = session.get(Recording, recording_id)
    if rec is not None:
        total = dropped + int(rec.settings.get("dropped_before_resume", 0))
        rec.settings = {**rec.settings, "dropped_frames": total, "ended": "abrupt" if abrupt else "end"}
