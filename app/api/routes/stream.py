"""WS /api/v1/stream: a robot's live camera, answered frame by frame.

The first message is JSON: {"site", "robot", "fps", "beta", "method", "title"} (all optional).
Then frames: binary messages of JPEG bytes, or text {"jpeg": base64, "ts": client timestamp}.
Each processed frame is answered with JSON (faces, frame emotion, scene, scene emotion so far,
scene_started / scene_ended events, dropped frames). When analysis falls behind, the oldest
waiting frames are dropped: the queue holds ``ws_queue_frames`` frames.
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

from app.api.deps import token_ok
from app.api.live_hub import LiveHub
from app.settings import Settings
from app.worker.live_client import NoWorker, open_stream

router = APIRouter(tags=["live"])
log = logging.getLogger("groupmood.stream")

HELLO_KEYS = {"site", "robot", "fps", "beta", "method", "title"}


def _origin_ok(ws: WebSocket, settings: Settings) -> bool:
    origin = ws.headers.get("origin")
    if origin is None:  # robots and scripts send none
        return True
    host = ws.headers.get("host", "")
    same = origin.split("://", 1)[-1] == host
    return same or origin in settings.allowed_origins


def _hello(text: str) -> dict[str, Any]:
    hello = json.loads(text)
    if not isinstance(hello, dict):
        raise ValueError("the first message must be a JSON object")
    unknown = set(hello) - HELLO_KEYS
    if unknown:
        raise ValueError(f"unknown fields {sorted(unknown)}; allowed: {sorted(HELLO_KEYS)}")
    if hello.get("beta") is not None and (not isinstance(hello["beta"], int) or hello["beta"] < 1):
        raise ValueError("beta must be a whole number of frames, at least 1")
    if hello.get("fps") is not None and (not isinstance(hello["fps"], int | float) or hello["fps"] <= 0):
        raise ValueError("fps must be a positive number")
    if hello.get("method") not in (None, "default", "paper"):
        raise ValueError("method must be default or paper")
    return hello


class _Inbox:
    """The frames waiting for analysis: at most ``size``; a new frame pushes out the oldest."""

    def __init__(self, size: int) -> None:
        self.frames: deque[tuple[bytes, float | None, float]] = deque(maxlen=size)
        self.dropped = 0
        self.closed = False
        self.ready = asyncio.Event()

    def put(self, jpeg: bytes, ts: float | None) -> None:
        if len(self.frames) == self.frames.maxlen:
            self.dropped += 1
        self.frames.append((jpeg, ts, time.perf_counter()))
        self.ready.set()

    async def get(self) -> tuple[bytes, float | None, float] | None:
        while not self.frames:
            if self.closed:
                return None
            self.ready.clear()
            await self.ready.wait()
        return self.frames.popleft()


@router.websocket("/stream")
async def stream(ws: WebSocket) -> None:
    settings: Settings = ws.app.state.settings
    if not token_ok(settings, ws.query_params.get("token") or ws.headers.get("x-api-token")):
        await ws.close(code=status.WS_1008_POLICY_VIOLATION, reason="a valid API token is required (?token=...)")
        return
    if not _origin_ok(ws, settings):
        await ws.close(code=status.WS_1008_POLICY_VIOLATION, reason="origin not allowed")
        return
    await ws.accept()
    try:
        hello = _hello(await ws.receive_text())
    except (ValueError, KeyError) as exc:
        await ws.send_json({"type": "error", "message": f"bad first message: {exc}"})
        await ws.close(code=status.WS_1003_UNSUPPORTED_DATA)
        return
    except WebSocketDisconnect:
        return
    try:
        conn = await asyncio.to_thread(open_stream, settings, ws.app.state.sessions)
    except NoWorker as exc:
        await ws.send_json({"type": "error", "message": str(exc)})
        await ws.close(code=status.WS_1011_INTERNAL_ERROR)
        return
    inbox = _Inbox(settings.ws_queue_frames)
    recording_id: int | None = None
    try:
        await asyncio.to_thread(conn.send, hello)
        ready = await asyncio.to_thread(conn.recv)
        await ws.send_json(ready)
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
            inbox.put(data, None)
        elif text is not None:
            if len(text) > limit * 4 // 3 + 1024:
                await ws.close(code=status.WS_1009_MESSAGE_TOO_BIG, reason=f"frames are limited to {limit} bytes")
                return
            if text.strip() == '"end"' or text.strip() == "end":
                return
            try:
                body = json.loads(text)
                inbox.put(base64.b64decode(body["jpeg"], validate=True), body.get("ts"))
            except (ValueError, KeyError, TypeError, binascii.Error):
                await ws.send_json({"type": "error", "message": 'text frames are {"jpeg": base64, "ts": number}'})


async def _answer(ws: WebSocket, conn: Any, inbox: _Inbox, hub: LiveHub, recording_id: int) -> None:
    while True:
        item = await inbox.get()
        if item is None:
            return
        jpeg, ts, received = item

        def roundtrip(jpeg: bytes = jpeg, ts: float | None = ts) -> dict[str, Any]:
            conn.send(("frame", jpeg, ts, inbox.dropped))
            answer: dict[str, Any] = conn.recv()
            return answer

        answer = await asyncio.to_thread(roundtrip)
        answer["dropped"] = inbox.dropped
        answer["latency_ms"] = round((time.perf_counter() - received) * 1000, 1)
        if answer.get("type") == "frame":
            hub.publish(recording_id, answer, jpeg)
        try:
            await ws.send_json(answer)
        except (WebSocketDisconnect, RuntimeError):
            return


@router.websocket("/recordings/{recording_id}/live")
async def watch(ws: WebSocket, recording_id: int) -> None:
    """A dashboard viewer of a live stream: each answer as JSON, followed by its frame as JPEG bytes."""
    settings: Settings = ws.app.state.settings
    if not token_ok(settings, ws.query_params.get("token")) or not _origin_ok(ws, settings):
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
