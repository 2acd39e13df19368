"""The live engine: analyses robot camera streams frame by frame, inside the worker process.

The web process forwards each websocket's frames over TCP to the worker it picked from the
registry (``LIVE_HOST:LIVE_PORT``, authenticated with the shared secret ``LIVE_SECRET`` before any
message is read); this module answers each frame with its
faces, the frame emotion and the scene events of the online Algorithm 1, and stores the stream
as a recording through the worker's single writer.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from multiprocessing import AuthenticationError
from multiprocessing.connection import Connection, Listener, answer_challenge, deliver_challenge
from pathlib import Path
from typing import Any

from app.db import repository as repo
from app.db.models import RecordingStatus
from app.pipeline.analyzer import FrameAnalyzer
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.export import face_document
from app.pipeline.run import build_scenes, scene_emotion, summarise
from app.pipeline.scenes import OnlineSegmenter, SceneSpan
from app.pipeline.schedule import LiveAnswer
from app.pipeline.sources import SourceError, decode_image
from app.pipeline.types import Frame, FrameResult, Scene, SourceInfo, Valence
from app.settings import LOOPBACK
from app.worker import live_resume, persist
from app.worker.hello import Hello, HelloError, check_hello
from app.worker.live_client import ensure_key
from app.worker.live_final import forget_sources, key_frame_path, redraw_key_frames, two_sided_pass, write_key_frame
from app.worker.live_resume import ResumePoint
from app.worker.memory import give_back
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.live")

#: how long a resume waits for the broken session of its recording to finish closing
RESUME_WAIT_S = 10.0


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
        #: the number and time of the last frame read (not answered from tracks)
        self.last_read: tuple[int, float] = (0, 0.0)
        #: the running group emotion (the current scene's so far), for ``emotion_changed``
        self.emotion: Valence | None = None
        if resume is not None:
            self.recording_id = resume.recording_id
            self._replay(resume.frames)
            return
        settings = {**self.config.summary()}
        title = hello.title or f"Live {hello.robot or 'stream'}"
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
        self.last_read = (len(frames), last or 0.0)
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

    def process(
        self, jpeg: bytes, client_ts: float | None, seq: int | None = None, mode: str = "read"
    ) -> dict[str, Any]:
        """Answer one frame. ``mode`` "tracks" (the web side could not have it read in time:
        app/pipeline/schedule.py ``live_answer``): answered from the tracks, its picture not even
        decoded; the answer says so, and how stale its readings are."""
        number = len(self.frames) + 1
        read = mode != LiveAnswer.TRACKS or number == 1  # the first frame has no tracks to answer from
        if read and not jpeg:
            return {"type": "error", "seq": seq, "message": f"frame {number} came without a picture; it was skipped"}
        if read:
            try:  # the size is read from the header first: a decompression bomb is never decoded
                image = decode_image(jpeg, self.ctx.settings.max_pixels, name=f"frame {number}")
            except SourceError as exc:
                return {"type": "error", "seq": seq, "message": f"{exc}; it was skipped"}
            self.size = (image.shape[1], image.shape[0])
        time_s = (number - 1) / self.fps if self.fps else time.monotonic() - self.started
        if read:
            result = self.analyzer.process([Frame(number, image, time_s)])[0]
            self.last_read = (number, time_s)
        else:
            result = self.analyzer.from_tracks(number, time_s)
        self.frames.append(result)
        events: list[dict[str, Any]] = []
        if number == 1:
            events.append(self._scene_started(1, 1))
        if jpeg:
            self.keyframes.push(result.biggest_face_area, number, jpeg)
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
        return {
            "type": "frame",
            "seq": seq,
            "frame": number,
            "time_s": round(time_s, 3),
            "client_ts": client_ts,
            "width": self.size[0],
            "height": self.size[1],
            "answer": str(LiveAnswer.READ if read else LiveAnswer.TRACKS),
            "stale_frames": number - self.last_read[0],
            "stale_s": round(time_s - self.last_read[1], 3),
            "faces": [face_document(f) for f in result.faces],
            "emotion": None if result.emotion is None else str(result.emotion),
            "scene": self.segmenter.current_scene,
            "scene_emotion": None if emotion is None else str(emotion),
            "events": events,
        }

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

    def finish(self, dropped: int, *, abrupt: bool = False) -> dict[str, Any]:
        """Close the last scene and store the whole analysis; ``abrupt``: the stream broke without
        ``"end"``, so the recording stays resumable."""
        events = []
        for span in self.segmenter.finish():
            events += self._close(span)
        self._flush()
        info = SourceInfo(f"live:{self.recording_id}", len(self.frames), self.fps, *self.size)
        frames: Sequence[FrameResult] = self.frames
        raw = self.analyzer.raw_frames
        if self.final_pass and not abrupt and raw is not None and len(raw) == len(self.frames):
            frames = two_sided_pass(self.ctx, self.recording_id, raw, self.config, self.analyzer.fps)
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


def with_site_model(ctx: WorkerContext, hello: Hello) -> Hello:
    """A stream that names no model is read with its site's default model, if the site has one."""
    if hello.model is not None or not hello.site:
        return hello
    from app.db.adaptations import site_default_model

    with ctx.sessions() as session:
        model = site_default_model(session, site=hello.site, method=hello.method, registry=ctx.settings.registry)
    return hello if model is None else replace(hello, model=model)


def _open_session(ctx: WorkerContext, hello: Hello) -> tuple[LiveSession, dict[str, Any]]:
    """A new session, or the continuation of ``hello.resume`` when that recording allows it."""
    resume_id = hello.resume
    note: dict[str, Any] = {}
    if resume_id is not None:
        if live_resume.claim(resume_id, wait_s=RESUME_WAIT_S):
            try:
                point = ctx.writer.call(live_resume.load, recording_id=resume_id)
                session = LiveSession(ctx, hello, point)
                return session, {"resumed": True, "frames": len(point.frames)}
            except live_resume.NotResumable as exc:
                live_resume.release(resume_id)
                note = {"resumed": False, "resume_refused": str(exc)}
            except BaseException:  # never leave the recording claimed by a session that did not start
                live_resume.release(resume_id)
                raise
        else:
            note = {"resumed": False, "resume_refused": f"recording {resume_id} is still streaming"}
    session = LiveSession(ctx, hello)
    live_resume.claim(session.recording_id)
    return session, {**note, "frames": 0}


def _serve_connection(ctx: WorkerContext, conn: Connection) -> None:
    session: LiveSession | None = None
    dropped = 0
    ended = False
    try:
        hello = conn.recv()
        if hello.get("type") == "ping":
            conn.send({"type": "pong", "worker": ctx.worker_id, "job": ctx.current_job})
            return
        try:
            checked = check_hello(hello)
        except HelloError as exc:
            conn.send({"type": "error", "message": f"bad first message: {exc}"})
            return
        checked = with_site_model(ctx, checked)
        session, note = _open_session(ctx, checked)
        conn.send({"type": "ready", "recording": session.recording_id, "settings": session.config.summary(), **note})
        while True:
            message = conn.recv()
            if message[0] == "frame":
                _, jpeg, client_ts, dropped, *rest = message
                seq, mode = (rest + [None, "read"])[:2]
                conn.send(session.process(jpeg, client_ts, seq, mode))
            elif message[0] == "end":
                dropped = message[1]
                ended = True
                break
    except (EOFError, ConnectionError):
        pass  # the web side went away: close the recording below, resumable
    except Exception:
        log.exception("live stream failed")
    finally:
        if session is not None:
            try:
                summary = session.finish(dropped, abrupt=not ended)
                with contextlib.suppress(OSError, ValueError):
                    conn.send(summary)
            except Exception:
                log.exception("could not close live recording %s", session.recording_id)
            finally:
                live_resume.release(session.recording_id)
        conn.close()


class LiveServer:
    """The worker's TCP listener for live streams; ``address`` is what it registers."""

    def __init__(self, ctx: WorkerContext) -> None:
        self.ctx = ctx
        settings = ctx.settings
        if settings.live_host not in LOOPBACK and not settings.live_secret:
            raise SystemExit(
                f"groupmood worker: GROUPMOOD_LIVE_HOST={settings.live_host} lets other machines stream to this "
                "worker: set GROUPMOOD_LIVE_SECRET to a long random string, the same on every web and worker process"
            )
        self._key = ensure_key(settings)
        self.listener = Listener((settings.live_host, settings.live_port), family="AF_INET", backlog=32)
        port = self.listener.address[1]
        host = settings.live_advertise or settings.live_host
        if host in ("0.0.0.0", "::", ""):
            host = socket.getfqdn()
        self.address = f"{host}:{port}"
        self.streams = 0
        #: called when ``streams`` changes (the registry hears of it at once, not at the next beat)
        self.on_change: Callable[[], object] = lambda: None
        self._count = threading.Lock()
        self.thread = threading.Thread(target=self._accept, name="live", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def _accept(self) -> None:
        while not self.ctx.stop.is_set():
            try:
                conn = self.listener.accept()
            except OSError:
                if self.ctx.stop.is_set():
                    return
                log.exception("live connection refused")
                continue
            threading.Thread(target=self._serve, args=(conn,), daemon=True, name="live-stream").start()

    def _serve(self, conn: Connection) -> None:
        # the handshake runs here, not in the accept loop: a silent client blocks only its thread
        try:
            deliver_challenge(conn, self._key)
            answer_challenge(conn, self._key)
        except (AuthenticationError, OSError, EOFError):
            log.warning("live connection failed authentication (GROUPMOOD_LIVE_SECRET differs?)")
            conn.close()
            return
        self._add(1)
        try:
            _serve_connection(self.ctx, conn)
        finally:
            self._add(-1)
            give_back()  # the stream's frames and buffers go back to the system (app/worker/memory.py)

    def _add(self, n: int) -> None:
        with self._count:
            self.streams += n
        self.on_change()

    def close(self) -> None:
        self.listener.close()
