"""WS /api/v1/stream: a robot's live camera, answered frame by frame.

The first message is JSON: {"site", "robot", "fps", "beta", "method", "title", "detector", "fusion",
"model", "smooth_tau_s", "resume", "test"} (all optional; checked field by field in
``app/worker/hello.py``; ``resume``: the recording id of an earlier ``ready``, to continue that
recording after the stream broke; ``test``: true for a try-out, stored excluded from history). Then frames: binary
messages of JPEG bytes, or text {"jpeg": base64, "ts": client timestamp}. Each processed frame is
answered with JSON (``seq``: the number of the message it answers, counting the messages after the
hello from 1; faces, frame emotion, scene, scene emotion so far, scene_started / scene_ended /
emotion_changed events, dropped frames). Every frame is answered, in order. When analysis falls
behind, the newest waiting frame is read and the ones before it are answered from their tracks
(``"answer": "tracks"``: predicted boxes, last readings; ``stale_s`` / ``stale_frames`` say how
old the readings are; app/pipeline/schedule.py); only the newest ``ws_queue_frames`` waiting
frames keep their picture. When most frames have been answered from tracks for a while, an answer
carries ``slow_down`` (``{"fps": ...}``): the client should send fewer frames.
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import json
import logging
import time
from collections import deque
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect, status

from app.api.auth import is_authenticated
from app.api.frames import blurred_jpeg
from app.api.live_hub import LiveHub
from app.pipeline.schedule import BackPressure, LiveAnswer, live_answer, suggested_fps
from app.settings import Settings
from app.worker.hello import HelloError, finite_number, parse_hello
from app.worker.live_client import NoWorker, open_stream

router = APIRouter(tags=["live"])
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


#: a frame waiting for analysis: JPEG bytes (b"" once only its tracks can answer it), client time
#: stamp, when it arrived, its seq
Waiting = tuple[bytes, float | None, float, int]


class InboxFull(Exception):
    """More frames wait for an answer than ``ws_waiting_max``."""


class _Inbox:
    """The frames waiting for an answer, in order; the newest ``pictures`` keep their JPEG."""

    def __init__(self, pictures: int, limit: int) -> None:
        self.frames: deque[Waiting] = deque()
        self.pictures = max(1, pictures)
        self.limit = limit
        self.dropped = 0  # always 0 now: kept in the answers for older clients
        self.seq = 0  # messages received after the hello
        self.closed = False
        self.ready = asyncio.Event()

    def put(self, jpeg: bytes, ts: float | None, seq: int) -> None:
        if len(self.frames) >= self.limit:
            raise InboxFull(f"{len(self.frames)} frames wait for an answer")
        self.frames.append((jpeg, ts, time.perf_counter(), seq))
        if len(self.frames) > self.pictures:  # only its tracks will answer it: let the picture go
            i = len(self.frames) - self.pictures - 1
            old = self.frames[i]
            self.frames[i] = (b"", *old[1:])
        self.ready.set()

    async def get(self) -> Waiting | None:
        while not self.frames:
            if self.closed:
                return None
            self.ready.clear()
            await self.ready.wait()
        return self.frames.popleft()


class _Pressure:
    """Back-pressure: how the last frames were answered, when they came and when they were read;
    the rate to ask the client for when it sends more than the engine reads (schedule.py)."""

    def __init__(self, policy: BackPressure | None = None) -> None:
        self.policy = policy or BackPressure()
        self.answers: deque[LiveAnswer] = deque(maxlen=self.policy.window)
        self.arrivals: deque[float] = deque(maxlen=self.policy.window)
        self.done: deque[float] = deque(maxlen=self.policy.window)

    def note(self, answer: LiveAnswer, arrived: float, now: float) -> dict[str, Any] | None:
        self.answers.append(answer)
        self.arrivals.append(arrived)
        self.done.append(now)
        span = self.arrivals[-1] - self.arrivals[0]
        sending = (len(self.arrivals) - 1) / span if span > 0 else float(len(self.arrivals))
        busy = self.done[-1] - self.done[0]
        reads = sum(a is LiveAnswer.READ for a in self.answers)
        read_fps = reads / busy if busy > 0 else float(reads)
        fps = suggested_fps(list(self.answers), sending, read_fps, self.policy)
        if fps is None:
            return None
        for history in (self.answers, self.arrivals, self.done):  # ask again only after another window
            history.clear()
        message = (
            f"the server read {reads} of the last {self.policy.window} frames (sent at {sending:.1f} frames/s, "
            f"read at {read_fps:.1f}); send at most {fps:g} frames/s"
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
    inbox = _Inbox(settings.ws_queue_frames, settings.ws_waiting_max)
    recording_id: int | None = None
    try:
        await asyncio.to_thread(conn.send, hello)
        ready = await asyncio.to_thread(conn.recv)
        await ws.send_json(ready)
        if ready.get("type") != "ready":
            await ws.close(code=status.WS_1003_UNSUPPORTED_DATA, reason="bad first message")
            return
        recording_id = ready["recording"]
        hub.open(recording_id, {"site": hello.get("site"), "robot": hello.get("robot"), "title": hello.get("title")})
        analyse = asyncio.create_task(_answer(ws, conn, inbox, hub, recording_id))
        try:
            await _receive(ws, inbox, settings.ws_max_message_bytes, settings.ws_idle_timeout_s)
        finally:
            inbox.closed = True
            inbox.ready.set()
            await analyse
        await asyncio.to_thread(conn.send, ("end", inbox.dropped))
        summary = await asyncio.to_thread(conn.recv)
        if inbox.closed and ws.client_state.name == "CONNECTED":
            await ws.send_json({**summary, "dropped": inbox.dropped})
            await ws.close()
    except (EOFError, OSError):
        log.warning("the worker went away during a live stream")
    except WebSocketDisconnect:
        pass
    finally:
        conn.close()
        if recording_id is not None:
            ws.app.state.hub.close(recording_id)


async def _receive(ws: WebSocket, inbox: _Inbox, limit: int, idle_s: float) -> None:
    while True:
        try:
            message = await asyncio.wait_for(ws.receive(), idle_s)
        except TimeoutError:  # the stream ends as if the client had said "end": its recording is kept
            reason = f"no frame for {idle_s:g} s (GROUPMOOD_WS_IDLE_TIMEOUT_S): the stream is ended"
            await ws.send_json({"type": "error", "message": reason})
            return
        if message["type"] == "websocket.disconnect":
            raise WebSocketDisconnect(message.get("code", 1000))
        data, text = message.get("bytes"), message.get("text")
        if data is not None:
            if len(data) > limit:
                await ws.close(code=status.WS_1009_MESSAGE_TOO_BIG, reason=f"frames are limited to {limit} bytes")
                return
            inbox.seq += 1
            if not await _put(ws, inbox, data, None):
                return
        elif text is not None:
            if len(text) > limit * 4 // 3 + 1024:
                await ws.close(code=status.WS_1009_MESSAGE_TOO_BIG, reason=f"frames are limited to {limit} bytes")
                return
            if text.strip() == '"end"' or text.strip() == "end":
                return
            inbox.seq += 1
            try:
                body = json.loads(text)
                jpeg, ts = base64.b64decode(body["jpeg"], validate=True), finite_number(body.get("ts"))
            except (ValueError, KeyError, TypeError, RecursionError, binascii.Error):
                message = 'text frames are {"jpeg": base64, "ts": number}'
                await ws.send_json({"type": "error", "seq": inbox.seq, "message": message})
                continue
            if not await _put(ws, inbox, jpeg, ts):
                return


async def _put(ws: WebSocket, inbox: _Inbox, jpeg: bytes, ts: float | None) -> bool:
    """Queue a frame; False (the stream closed) when too many already wait for an answer."""
    try:
        inbox.put(jpeg, ts, inbox.seq)
        return True
    except InboxFull as exc:
        reason = f"{exc}: send fewer frames (follow slow_down)"
        await ws.close(code=status.WS_1008_POLICY_VIOLATION, reason=reason[:120])
        return False


async def _answer(ws: WebSocket, conn: Any, inbox: _Inbox, hub: LiveHub, recording_id: int) -> None:
    """Answer every frame, in order: the newest waiting one is read, those before it (and any that
    lost its picture) are answered from their tracks, which takes the worker a millisecond."""
    pressure = _Pressure()
    while True:
        item = await inbox.get()
        if item is None:
            return
        jpeg, ts, received, seq = item
        mode = live_answer(len(inbox.frames), time.perf_counter() - received, 0.0)
        if not jpeg:
            mode = LiveAnswer.TRACKS

        def roundtrip(jpeg: bytes = jpeg, ts: float | None = ts, seq: int = seq, mode: str = mode) -> dict[str, Any]:
            conn.send(("frame", jpeg, ts, inbox.dropped, seq, str(mode)))
            answer: dict[str, Any] = conn.recv()
            return answer

        answer = await asyncio.to_thread(roundtrip)
        answer["dropped"] = inbox.dropped
        answer["latency_ms"] = round((time.perf_counter() - received) * 1000, 1)
        if answer.get("type") == "frame":
            slow = pressure.note(LiveAnswer(answer.get("answer", "read")), received, time.perf_counter())
            if slow is not None:
                answer["slow_down"] = slow
            if jpeg and ws.app.state.settings.blur_faces:  # privacy: viewers never see a face
                jpeg = await asyncio.to_thread(blurred_jpeg, jpeg, answer.get("faces", []))
            if jpeg:
                hub.publish(recording_id, answer, jpeg)
        try:
            await ws.send_json(answer)
        except (WebSocketDisconnect, RuntimeError):
            return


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
