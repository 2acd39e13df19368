"""WS /api/v1/stream: a robot's live camera, answered frame by frame.

The first message is JSON: {"site", "robot", "fps", "beta", "method", "title", "detector", "fusion",
"model", "smooth_tau_s", "resume", "test"} (all optional; checked field by field in
``app/worker/hello.py``; ``resume``: the recording id of an earlier ``ready``, to continue that
recording after the stream broke; ``test``: true for a try-out, stored excluded from history). Then frames: binary
messages of JPEG bytes, or text {"jpeg": base64, "ts": client timestamp}. Each processed frame is
answered with JSON (``seq``: the number of the message it answers, counting the messages after the
hello from 1; faces, frame emotion, scene, scene emotion so far, scene_started / scene_ended /
emotion_changed events, dropped frames). When analysis falls behind, the oldest waiting frames are
dropped: the queue holds ``ws_queue_frames`` frames.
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
from app.settings import Settings
from app.worker.hello import HelloError, finite_number, parse_hello
from app.worker.live_client import NoWorker, open_stream

router = APIRouter(tags=["live"])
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


#: a frame waiting for analysis: JPEG bytes, client time stamp, when it arrived, its seq
Waiting = tuple[bytes, float | None, float, int]


class _Inbox:
    """The frames waiting for analysis: at most ``size``; a new frame pushes out the oldest."""

    def __init__(self, size: int) -> None:
        self.frames: deque[Waiting] = deque(maxlen=size)
        self.dropped = 0
        self.seq = 0  # messages received after the hello
        self.closed = False
        self.ready = asyncio.Event()

    def put(self, jpeg: bytes, ts: float | None, seq: int) -> None:
        if len(self.frames) == self.frames.maxlen:
            self.dropped += 1
        self.frames.append((jpeg, ts, time.perf_counter(), seq))
        self.ready.set()

    async def get(self) -> Waiting | None:
        while not self.frames:
            if self.closed:
                return None
            self.ready.clear()
            await self.ready.wait()
        return self.frames.popleft()


@router.websocket("/stream")
async def stream(ws: WebSocket) -> None:
    settings: Settings = ws.app.state.settings
    if not is_authenticated(ws):  # AuthMiddleware: ?token=, Authorization: Bearer, or the login cookie
        await ws.close(code=status.WS_1008_POLICY_VIOLATION, reason="a valid API token is required (?token=...)")
        return
    if not _origin_ok(ws, settings):
        await ws.close(code=status.WS_1008_POLICY_VIOLATION, reason="origin not allowed")
        return
    await ws.accept()
    try:
        message = await ws.receive()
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
    try:
        conn = await asyncio.to_thread(open_stream, settings, ws.app.state.sessions)
    except NoWorker as exc:
        # no live worker (yet): serve restarts a dead one, so clients retry after a while
        await ws.send_json({"type": "error", "message": str(exc), "retry_after_s": 2})
        await ws.close(code=status.WS_1011_INTERNAL_ERROR)
        return
    inbox = _Inbox(settings.ws_queue_frames)
    recording_id: int | None = None
    try:
        await asyncio.to_thread(conn.send, hello)
        ready = await asyncio.to_thread(conn.recv)
        await ws.send_json(ready)
        if ready.get("type") != "ready":
            await ws.close(code=status.WS_1003_UNSUPPORTED_DATA, reason="bad first message")
            return
        hub: LiveHub = ws.app.state.hub
        recording_id = ready["recording"]
        hub.open(recording_id, {"site": hello.get("site"), "robot": hello.get("robot"), "title": hello.get("title")})
        analyse = asyncio.create_task(_answer(ws, conn, inbox, hub, recording_id))
        try:
            await _receive(ws, inbox, settings.ws_max_message_bytes)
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


async def _receive(ws: WebSocket, inbox: _Inbox, limit: int) -> None:
    while True:
        message = await ws.receive()
        if message["type"] == "websocket.disconnect":
            raise WebSocketDisconnect(message.get("code", 1000))
        data, text = message.get("bytes"), message.get("text")
        if data is not None:
            if len(data) > limit:
                await ws.close(code=status.WS_1009_MESSAGE_TOO_BIG, reason=f"frames are limited to {limit} bytes")
                return
            inbox.seq += 1
            inbox.put(data, None, inbox.seq)
        elif text is not None:
            if len(text) > limit * 4 // 3 + 1024:
                await ws.close(code=status.WS_1009_MESSAGE_TOO_BIG, reason=f"frames are limited to {limit} bytes")
                return
            if text.strip() == '"end"' or text.strip() == "end":
                return
            inbox.seq += 1
            try:
                body = json.loads(text)
                inbox.put(base64.b64decode(body["jpeg"], validate=True), finite_number(body.get("ts")), inbox.seq)
            except (ValueError, KeyError, TypeError, RecursionError, binascii.Error):
                message = 'text frames are {"jpeg": base64, "ts": number}'
                await ws.send_json({"type": "error", "seq": inbox.seq, "message": message})


async def _answer(ws: WebSocket, conn: Any, inbox: _Inbox, hub: LiveHub, recording_id: int) -> None:
    while True:
        item = await inbox.get()
        if item is None:
            return
        jpeg, ts, received, seq = item

        def roundtrip(jpeg: bytes = jpeg, ts: float | None = ts, seq: int = seq) -> dict[str, Any]:
            conn.send(("frame", jpeg, ts, inbox.dropped, seq))
            answer: dict[str, Any] = conn.recv()
            return answer

        answer = await asyncio.to_thread(roundtrip)
        answer["dropped"] = inbox.dropped
        answer["latency_ms"] = round((time.perf_counter() - received) * 1000, 1)
        if answer.get("type") == "frame":
            if ws.app.state.settings.blur_faces:  # privacy: viewers never see a face
                jpeg = await asyncio.to_thread(blurred_jpeg, jpeg, answer.get("faces", []))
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
