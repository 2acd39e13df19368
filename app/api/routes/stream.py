"""WS /api/v1/stream: a robot's live camera, answered frame by frame.

The first message is JSON: {"site", "robot", "fps", "beta", "method", "title", "detector", "fusion",
"model", "smooth_tau_s", "resume", "test", "answer_within_ms"} (all optional; checked field by field in
``app/worker/hello.py``; ``resume``: the recording id of an earlier ``ready``, to continue that
recording after the stream broke; ``test``: true for a try-out, stored excluded from history). Then frames: binary
messages of JPEG bytes, or text {"jpeg": base64, "ts": client timestamp}. Each processed frame is
answered with JSON (``seq``: the number of the message it answers, counting the messages after the
hello from 1; faces, frame emotion, scene, scene emotion so far, scene_started / scene_ended /
emotion_changed events, dropped frames). Every frame is answered, in order, and in time: the
worker reads the newest frame whenever it is free, and a frame whose reading is not done within
``GROUPMOOD_LIVE_ANSWER_WITHIN_MS`` of its arrival (or that a newer frame is read instead of) is
answered from the tracks of the last frame read (``"answer": "tracks"``: boxes moved on to its
time, the tracks' smoothed readings; ``read_frame``, ``stale_frames`` and ``stale_s`` say whose
readings and how old; app/worker/live_engine.py, app/pipeline/schedule.py). When most answers
carry readings older than half a second for a while, an answer carries ``slow_down``
(``{"fps": ...}``): the client should send fewer frames.
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import contextlib
import json
import logging
import threading
import time
from collections import deque
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect, status

from app.api.auth import is_authenticated
from app.api.frames import blurred_jpeg
from app.api.live_hub import LiveHub
from app.api.routing import ThreadedRoute
from app.pipeline.schedule import BackPressure, suggested_fps
from app.settings import Settings
from app.worker.hello import HelloError, finite_number, parse_hello
from app.worker.live_client import NoWorker, open_stream

router = APIRouter(tags=["live"], route_class=ThreadedRoute)
#: RFC 6455 close code 1013: the server is overloaded; the client may retry later
WS_1013_TRY_AGAIN_LATER = 1013
log = logging.getLogger("groupmood.stream")


def _origin_ok(ws: WebSocket, settings: Settings) -> bool:
    """Same origin is scheme and host: a page on http:// may not open the stream of an https://
    site (nor the reverse) unless that origin is listed in GROUPMOOD_ALLOWED_ORIGINS."""
    origin = ws.headers.get("origin")
    if origin is None:  # robots and scripts send none
        return True
    scheme = "https" if ws.url.scheme in ("wss", "https") else "http"
    same = origin.lower() == f"{scheme}://{ws.headers.get('host', '')}".lower()
    return same or origin in settings.allowed_origins


class InboxFull(Exception):
    """More frames wait for an answer than ``ws_waiting_max``."""


class _InFlight:
    """The frames sent to the worker and not answered yet: when each came, and the picture of the
    newest ``pictures`` (what a dashboard viewer is shown with its answer)."""

    def __init__(self, limit: int, pictures: int = 2) -> None:
        self.limit, self.pictures = limit, pictures
        self.frames: dict[int, tuple[float, bytes]] = {}  # seq -> (when it came, its JPEG or b"")
        self.seq = 0  # messages received after the hello
        self.dropped = 0  # always 0 now: kept in the answers for older clients

    def add(self, jpeg: bytes) -> int:
        if len(self.frames) >= self.limit:
            raise InboxFull(f"{len(self.frames)} frames wait for an answer")
        self.frames[self.seq] = (time.perf_counter(), jpeg)
        old = self.seq - self.pictures
        if old in self.frames:
            self.frames[old] = (self.frames[old][0], b"")
        return self.seq

    def answered(self, seq: Any) -> tuple[float, bytes] | None:
        return self.frames.pop(seq, None) if isinstance(seq, int) else None


class _Pressure:
    """Back-pressure: how stale the last answers' readings were, when their frames came and which
    frames were read; the rate to ask the client for when the engine reads too few of the frames
    it is sent to follow the faces (app/pipeline/schedule.py ``suggested_fps``)."""

    def __init__(self, policy: BackPressure | None = None) -> None:
        self.policy = policy or BackPressure()
        self.stale: deque[float] = deque(maxlen=self.policy.window)
        self.read: deque[int] = deque(maxlen=self.policy.window)
        self.arrivals: deque[float] = deque(maxlen=self.policy.window)

    def note(self, answer: dict[str, Any], arrived: float) -> dict[str, Any] | None:
        self.stale.append(float(answer.get("stale_s") or 0.0))
        self.read.append(int(answer.get("read_frame") or 0))
        self.arrivals.append(arrived)
        span = self.arrivals[-1] - self.arrivals[0]
        sending = (len(self.arrivals) - 1) / span if span > 0 else float(len(self.arrivals))
        reads = len(set(self.read))
        read_fps = reads / span if span > 0 else float(reads)
        fps = suggested_fps(list(self.stale), sending, read_fps, self.policy)
        if fps is None:
            return None
        for history in (self.stale, self.read, self.arrivals):  # ask again only after another window
            history.clear()
        message = (
            f"the server read {reads} of the last {self.policy.window} frames (sent at {sending:.1f} frames/s, "
            f"read at {read_fps:.1f}); most answers were more than {self.policy.max_stale_s:g} s behind; "
            f"send at most {fps:g} frames/s"
        )
        return {"fps": fps, "message": message}


@router.websocket("/stream")
async def stream(ws: WebSocket) -> None:
    """A robot's live stream: a JSON hello, then frames (binary JPEG, or text ``{"jpeg": base64, "ts": t}``),
    then ``"end"``; each analysed frame is answered with its faces, emotion, scene and events."""
    settings: Settings = ws.app.state.settings
    if not is_authenticated(ws):  # AuthMiddleware: ?token=, Authorization: Bearer, or the login cookie
        await ws.close(code=status.WS_1008_POLICY_VIOLATION, reason="a valid API token is required (?token=...)")
        return
    if not _origin_ok(ws, settings):
        await ws.close(code=status.WS_1008_POLICY_VIOLATION, reason="origin not allowed")
        return
    await ws.accept()
    try:
        try:
            message = await asyncio.wait_for(ws.receive(), settings.ws_hello_timeout_s)
        except TimeoutError:
            reason = f"no first message within {settings.ws_hello_timeout_s:g} s; send the hello as soon as you connect"
            await ws.send_json({"type": "error", "message": reason})
            await ws.close(code=status.WS_1008_POLICY_VIOLATION, reason="no hello in time")
            return
        if message["type"] == "websocket.disconnect":
            return
        if message.get("text") is None:
            raise HelloError("the first message must be JSON text, not binary")
        hello = parse_hello(message["text"], settings.registry).to_dict()
    except HelloError as exc:
        await ws.send_json({"type": "error", "message": f"bad first message: {exc}"})
        await ws.close(code=status.WS_1003_UNSUPPORTED_DATA, reason="bad first message")
        return
    except WebSocketDisconnect:
        return
    hub: LiveHub = ws.app.state.hub
    if hub.active >= settings.max_live_streams:  # no await since the check: no other stream slips in
        reason = f"the server is at its limit of {settings.max_live_streams} live streams (GROUPMOOD_MAX_LIVE_STREAMS)"
        await ws.send_json({"type": "error", "message": f"{reason}; try again later", "retry_after_s": 10})
        await ws.close(code=WS_1013_TRY_AGAIN_LATER, reason="too many live streams")
        return
    hub.active += 1
    try:
        await _live(ws, settings, hello, hub)
    finally:
        hub.active -= 1


async def _live(ws: WebSocket, settings: Settings, hello: dict[str, Any], hub: LiveHub) -> None:
    try:
        conn = await asyncio.to_thread(open_stream, settings, ws.app.state.sessions)
    except NoWorker as exc:
        # no live worker (yet): serve restarts a dead one, so clients retry after a while
        await ws.send_json({"type": "error", "message": str(exc), "retry_after_s": 2})
        await ws.close(code=status.WS_1011_INTERNAL_ERROR)
        return
    flight = _InFlight(settings.ws_waiting_max)
    recording_id: int | None = None
    stop = threading.Event()
    try:
        await asyncio.to_thread(conn.send, hello)
        inbox = _WorkerMessages(conn, stop)
        ready = await inbox.get()
        if ready is None:
            raise EOFError("the worker closed the stream before it was ready")
        await ws.send_json(ready)
        if ready.get("type") != "ready":
            await ws.close(code=status.WS_1003_UNSUPPORTED_DATA, reason="bad first message")
            return
        recording_id = ready["recording"]
        hub.open(recording_id, {"site": hello.get("site"), "robot": hello.get("robot"), "title": hello.get("title")})
        answers = asyncio.create_task(_answer(ws, inbox, flight, hub, recording_id))
        try:
            ended = await _receive(ws, conn, flight, settings.ws_max_message_bytes, settings.ws_idle_timeout_s)
        except BaseException:
            stop.set()
            raise
        finally:
            if not stop.is_set():
                await asyncio.to_thread(conn.send, ("end", flight.dropped))
            summary = await answers
        if ended and summary is not None and ws.client_state.name == "CONNECTED":
            await ws.send_json({**summary, "dropped": flight.dropped})
            await ws.close()
    except (EOFError, OSError):
        log.warning("the worker went away during a live stream")
    except WebSocketDisconnect:
        pass
    finally:
        stop.set()
        conn.close()
        if recording_id is not None:
            ws.app.state.hub.close(recording_id)


async def _receive(ws: WebSocket, conn: Any, flight: _InFlight, limit: int, idle_s: float) -> bool:
    """Frames from the client to the worker as they come, until "end" (True) or the stream is
    closed here (False: too big, too many waiting); the client going away raises."""
    while True:
        try:
            message = await asyncio.wait_for(ws.receive(), idle_s)
        except TimeoutError:  # the stream ends as if the client had said "end": its recording is kept
            reason = f"no frame for {idle_s:g} s (GROUPMOOD_WS_IDLE_TIMEOUT_S): the stream is ended"
            await ws.send_json({"type": "error", "message": reason})
            return True
        if message["type"] == "websocket.disconnect":
            raise WebSocketDisconnect(message.get("code", 1000))
        data, text = message.get("bytes"), message.get("text")
        if data is not None:
            if len(data) > limit:
                await ws.close(code=status.WS_1009_MESSAGE_TOO_BIG, reason=f"frames are limited to {limit} bytes")
                return False
            flight.seq += 1
            if not await _forward(ws, conn, flight, data, None):
                return False
        elif text is not None:
            if len(text) > limit * 4 // 3 + 1024:
                await ws.close(code=status.WS_1009_MESSAGE_TOO_BIG, reason=f"frames are limited to {limit} bytes")
                return False
            if text.strip() == '"end"' or text.strip() == "end":
                return True
            flight.seq += 1
            try:
                body = json.loads(text)
                jpeg, ts = base64.b64decode(body["jpeg"], validate=True), finite_number(body.get("ts"))
            except (ValueError, KeyError, TypeError, RecursionError, binascii.Error):
                why = 'text frames are {"jpeg": base64, "ts": number}'
                await ws.send_json({"type": "error", "seq": flight.seq, "message": why})
                continue
            if not await _forward(ws, conn, flight, jpeg, ts):
                return False


async def _forward(ws: WebSocket, conn: Any, flight: _InFlight, jpeg: bytes, ts: float | None) -> bool:
    """Send a frame to the worker; False (the stream closed) when too many already wait for an answer."""
    try:
        seq = flight.add(jpeg)
    except InboxFull as exc:
        reason = f"{exc}: send fewer frames (follow slow_down)"
        await ws.close(code=status.WS_1008_POLICY_VIOLATION, reason=reason[:120])
        return False
    await asyncio.to_thread(conn.send, ("frame", jpeg, ts, flight.dropped, seq))
    return True


class _WorkerMessages:
    """The worker's messages of one stream, read by a thread of their own (not one of the event
    loop's few executor threads: a stream holds it as long as it lasts, and a few streams holding
    them all would leave no thread to send their frames) and handed to the loop; None once the
    connection ends or ``stop`` is set."""

    def __init__(self, conn: Any, stop: threading.Event) -> None:
        self._loop = asyncio.get_running_loop()
        self._queue: asyncio.Queue[Any] = asyncio.Queue()
        self._conn, self._stop = conn, stop
        threading.Thread(target=self._pump, name="live-answers", daemon=True).start()

    async def get(self) -> Any:
        return await self._queue.get()

    def _pump(self) -> None:
        try:
            while not self._stop.is_set():
                if self._conn.poll(0.2):  # polled: a blocked recv would outlive the stream
                    message = self._conn.recv()
                    self._hand(message)
                    if isinstance(message, dict) and message.get("type") == "closed":
                        return
        except (EOFError, OSError):
            pass
        finally:
            self._hand(None)

    def _hand(self, message: Any) -> None:
        with contextlib.suppress(RuntimeError):  # the loop is gone: nobody is waiting any more
            self._loop.call_soon_threadsafe(self._queue.put_nowait, message)


async def _answer(
    ws: WebSocket, inbox: _WorkerMessages, flight: _InFlight, hub: LiveHub, recording_id: int
) -> dict[str, Any] | None:
    """Each answer of the worker to the client as it comes (every frame, in order, each within
    ``live_answer_within_ms`` of its arrival: app/worker/live_engine.py); returns the closing
    summary (None: the stream was cut)."""
    pressure = _Pressure()
    client_gone = False
    while True:
        answer = await inbox.get()
        if answer is None:
            return None
        if answer.get("type") == "closed":
            summary: dict[str, Any] = answer
            return summary
        came = flight.answered(answer.get("seq"))
        answer["dropped"] = flight.dropped
        if came is not None:
            answer["latency_ms"] = round((time.perf_counter() - came[0]) * 1000, 1)
        if answer.get("type") == "frame" and came is not None:
            slow = pressure.note(answer, came[0])
            if slow is not None:
                answer["slow_down"] = slow
            jpeg = came[1]
            if jpeg and ws.app.state.settings.blur_faces:  # privacy: viewers never see a face
                jpeg = await asyncio.to_thread(blurred_jpeg, jpeg, answer.get("faces", []))
            if jpeg:
                hub.publish(recording_id, answer, jpeg)
        if client_gone:
            continue
        try:
            await ws.send_json(answer)
        except (WebSocketDisconnect, RuntimeError):
            client_gone = True  # the worker's answers are still read to the end, so it is never blocked


@router.websocket("/recordings/{recording_id}/live")
async def watch(ws: WebSocket, recording_id: int) -> None:
    """A dashboard viewer of a live stream: each answer as JSON, followed by its frame as JPEG bytes."""
    settings: Settings = ws.app.state.settings
    if not is_authenticated(ws) or not _origin_ok(ws, settings):
        await ws.close(code=status.WS_1008_POLICY_VIOLATION)
        return
    hub: LiveHub = ws.app.state.hub
    await ws.accept()
    if recording_id not in hub.streams():
        await ws.send_json({"type": "ended", "message": f"recording {recording_id} is not streaming now"})
        await ws.close()
        return
    queue = hub.subscribe(recording_id)
    try:
        while True:
            item = await queue.get()
            if item is None:
                await ws.send_json({"type": "ended", "recording": recording_id})
                await ws.close()
                return
            answer, jpeg = item
            await ws.send_json(answer)
            await ws.send_bytes(jpeg)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        hub.unsubscribe(recording_id, queue)
