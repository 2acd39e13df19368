"""The robot side of ``WS /api/v1/stream``: send frames, read answers and scene events, reconnect.

One :class:`StreamClient` streams one :class:`~app.client.sources.FrameFeed`. It waits for the
server's ``ready``, sends each frame as a binary JPEG message and matches every answer to its frame
by ``seq`` (the server counts the messages of a connection from 1). When the connection breaks it
reconnects with exponential back-off and asks to ``resume`` the same recording; the server says in
``ready`` whether it did. :meth:`StreamClient.stop` ends cleanly: ``"end"``, the server's summary.
"""

from __future__ import annotations

import asyncio
import json
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlencode, urlsplit, urlunsplit

from app.client.sources import FrameFeed, TimedFrame

STREAM_PATH = "/api/v1/stream"
#: frames sent and not yet answered, at most, with ``fast`` (as fast as the server answers)
FAST_WINDOW = 2
SCENE_EVENTS = ("scene_started", "scene_ended", "emotion_changed")

Event = dict[str, Any]


class ServerBusy(ConnectionError):
    """The server answered but cannot take the stream yet (e.g. its worker is restarting): retried
    like a lost connection."""


class StreamError(Exception):
    """The stream cannot go on: the server refused it, or it stayed unreachable. Names the fix."""


class CallbackError(Exception):
    """A callback of the caller's failed (``original``): the stream stops, it is not a network error."""

    def __init__(self, original: BaseException) -> None:
        super().__init__(str(original))
        self.original = original


def stream_url(server: str, token: str | None = None) -> str:
    """The websocket URL of a server's base URL: http -> ws, https -> wss, ``/api/v1/stream`` added."""
    parts = urlsplit(server if "://" in server else f"http://{server}")
    scheme = {"http": "ws", "https": "wss", "ws": "ws", "wss": "wss"}.get(parts.scheme.lower())
    if scheme is None or not parts.netloc:
        raise ValueError(f"--server {server!r}: give the service's URL, e.g. http://robot-server:8000 or wss://host")
    path = parts.path.rstrip("/")
    if not path.endswith(STREAM_PATH):
        path += STREAM_PATH
    query = parts.query
    if token:
        query = "&".join(q for q in (query, urlencode({"token": token})) if q)
    return urlunsplit((scheme, parts.netloc, path, query, ""))


def describe(event: Event) -> str:
    """One line for a scene event, as ``groupmood stream`` prints it."""
    kind = event.get("type")
    if kind == "scene_started":
        at = event.get("start_s")
        return f"scene {event['scene']} started" + (f" at {at:.1f} s" if at is not None else "")
    if kind == "scene_ended":
        people = event.get("people", 0)
        span = ""
        if event.get("start_s") is not None and event.get("end_s") is not None:
            span = f" ({event['start_s']:.1f}-{event['end_s']:.1f} s)"
        noun = "person" if people == 1 else "people"
        return f"scene {event['scene']} ended: {event.get('emotion') or 'no face'}, {people} {noun}{span}"
    if kind == "emotion_changed":
        return f"scene {event['scene']}: group emotion now {event.get('emotion') or 'unknown (no face)'}"
    return json.dumps(event)


@dataclass
class StreamSummary:
    sent: int = 0
    answered: int = 0
    #: answers the server gave from its tracks (it could not read those frames in time)
    from_tracks: int = 0
    errors: int = 0
    reconnects: int = 0
    recordings: list[int] = field(default_factory=list)
    latencies_ms: list[float] = field(default_factory=list)
    closed: Event | None = None

    @property
    def dropped(self) -> int:
        """Frames sent that no answer came back for (dropped by the server or lost with a connection)."""
        return max(0, self.sent - self.answered - self.errors)

    def latency(self, q: float) -> float | None:
        if not self.latencies_ms:
            return None
        if len(self.latencies_ms) == 1:
            return self.latencies_ms[0]
        return statistics.quantiles(self.latencies_ms, n=100, method="inclusive")[round(q * 100) - 1]

    def line(self) -> str:
        p50, p95 = self.latency(0.5), self.latency(0.95)
        lat = f"latency p50 {p50:.0f} ms, p95 {p95:.0f} ms" if p50 is not None and p95 is not None else "no latency"
        recs = ", ".join(str(r) for r in dict.fromkeys(self.recordings)) or "none"
        again = f", {self.reconnects} reconnects" if self.reconnects else ""
        tracks = f" ({self.from_tracks} from tracks)" if self.from_tracks else ""
        return (
            f"{self.sent} frames sent, {self.answered} answered{tracks}, {self.dropped} dropped; {lat}; "
            f"recording {recs}{again}"
        )


@dataclass
class _Connection:
    """What one websocket connection has in flight: seq -> (send time, frame index)."""

    in_flight: dict[int, float] = field(default_factory=dict)
    seq: int = 0
    answered: asyncio.Event = field(default_factory=asyncio.Event)


class StreamClient:
    """Streams a feed to a server. ``on_event`` gets every scene event (scene_started,
    scene_ended, emotion_changed); ``on_answer`` every answer (frames, errors, the closing summary).
    """

    def __init__(
        self,
        server: str,
        *,
        token: str | None = None,
        hello: dict[str, Any] | None = None,
        fast: bool = False,
        on_event: Callable[[Event], None] | None = None,
        on_answer: Callable[[Event], None] | None = None,
        on_status: Callable[[str], None] | None = None,
        max_retries: int = 8,
        backoff_s: float = 0.5,
        max_backoff_s: float = 8.0,
        resume: bool = True,
    ) -> None:
        self.url = stream_url(server, token)
        self.hello = {k: v for k, v in (hello or {}).items() if v is not None}
        self.fast = fast
        self.on_event = on_event
        self.on_answer = on_answer
        self.on_status = on_status or (lambda text: print(text, file=sys.stderr))
        self.max_retries, self.backoff_s, self.max_backoff_s = max_retries, backoff_s, max_backoff_s
        self.resume = resume
        self.summary = StreamSummary()
        self.recording_id: int | None = None
        self._stop: asyncio.Event | None = None
        self._pending: TimedFrame | None = None  # taken from the feed, not sent yet (a connection broke)
        self._source_done = False
        #: at most this many frames a second are sent (None: the feed's own rate): lowered when the
        #: server asks (``slow_down``: it could not read most frames in time for a while)
        self.max_fps: float | None = None

    def stop(self) -> None:
        """End the stream cleanly (thread-safe from signal handlers on the loop): "end", then the summary."""
        if self._stop is not None:
            self._stop.set()

    def run(self, feed: FrameFeed) -> StreamSummary:
        return asyncio.run(self.stream(feed))

    async def stream(self, feed: FrameFeed) -> StreamSummary:
        import websockets

        self._stop = asyncio.Event()
        if "fps" not in self.hello and feed.fps and not feed.live:  # a camera's own figure is a guess
            self.hello["fps"] = round(feed.fps, 3)
        if self.fast:  # paced by the answers: each frame can wait for its reading, so every one is read
            self.hello.setdefault("answer_within_ms", 0)
        frames = iter(feed)
        failures = 0
        while True:
            answered = self.summary.answered
            try:
                async with websockets.connect(self.url, max_size=None, open_timeout=10) as ws:
                    ready = await self._handshake(ws)
                    if await self._session(ws, frames, feed.live, ready):
                        return self.summary
            except CallbackError as exc:
                raise exc.original from None
            except (OSError, TimeoutError, EOFError, websockets.exceptions.WebSocketException) as exc:
                _refused(exc, self.url)
                if self._source_done or self._stop.is_set():  # the server closes the recording itself
                    self.on_status(f"connection lost at the end of the stream ({_why(exc)})")
                    return self.summary
                if self.summary.answered > answered:  # the connection worked for a while: a new outage
                    failures = 0
                failures += 1
                if failures > self.max_retries:
                    raise StreamError(
                        f"{self.url}: the server stayed unreachable after {self.max_retries} retries ({_why(exc)}); "
                        "is `groupmood serve` running there?"
                    ) from None
                delay = min(self.max_backoff_s, self.backoff_s * 2 ** (failures - 1))
                self.on_status(f"connection lost ({_why(exc)}); reconnecting in {delay:.1f} s")
                self.summary.reconnects += 1
                try:
                    await asyncio.wait_for(self._stop.wait(), delay)
                    if self.recording_id is None:
                        return self.summary
                except TimeoutError:
                    pass

    async def _handshake(self, ws: Any) -> Event:
        hello = dict(self.hello)
        if self.resume and self.recording_id is not None:
            hello["resume"] = self.recording_id
        await ws.send(json.dumps(hello))
        ready: Event = json.loads(await asyncio.wait_for(ws.recv(), 60))
        if ready.get("type") != "ready" and ready.get("retry_after_s") is not None:
            raise ServerBusy(f"the server is not ready: {ready.get('message', ready)}")
        if ready.get("type") != "ready":
            raise StreamError(f"{self.url}: the server refused the stream: {ready.get('message', ready)}")
        previous, self.recording_id = self.recording_id, int(ready["recording"])
        self.summary.recordings.append(self.recording_id)
        if previous is None:
            self.on_status(f"streaming to recording {self.recording_id} ({self.url})")
        elif ready.get("resumed"):
            self.on_status(f"resumed recording {self.recording_id} at frame {ready.get('frames', 0) + 1}")
        else:
            why = ready.get("resume_refused", "the server does not resume streams")
            self.on_status(f"could not resume recording {previous} ({why}); now recording {self.recording_id}")
        return ready

    async def _session(self, ws: Any, frames: Iterator[TimedFrame], live: bool, ready: Event) -> bool:
        """One connection: send and receive until the source ends (True) or the connection breaks."""
        conn = _Connection()
        receiver = asyncio.create_task(self._receive(ws, conn))
        sender = asyncio.create_task(self._send(ws, frames, live, conn))
        done, _ = await asyncio.wait({receiver, sender}, return_when=asyncio.FIRST_EXCEPTION)
        if receiver in done and receiver.exception() is None:  # the server closed: "closed" came
            sender.cancel()
            return True
        for task in (sender, receiver):
            if task in done and task.exception() is not None:
                other = receiver if task is sender else sender
                other.cancel()
                raise task.exception()  # type: ignore[misc]
        # the sender finished: "end" is sent; wait for the summary
        await receiver
        return True

    async def _send(self, ws: Any, frames: Iterator[TimedFrame], live: bool, conn: _Connection) -> None:
        assert self._stop is not None
        clock: tuple[float, float] | None = None  # (loop time, source time) of the first frame sent
        min_gap = 1 / float(self.hello["fps"]) if live and self.hello.get("fps") else 0.0
        last_sent = 0.0
        while not self._stop.is_set():
            frame = self._pending or await asyncio.to_thread(next, frames, None)
            self._pending = None
            if frame is None:
                self._source_done = True
                break
            now = time.monotonic()
            gap = max(min_gap, 1 / self.max_fps) if self.max_fps else min_gap
            if (live or self.max_fps) and now - last_sent < gap:
                continue  # a frame left out here is not sent: the server asked for fewer
            if self.fast:
                while len(conn.in_flight) >= FAST_WINDOW:
                    conn.answered.clear()
                    await conn.answered.wait()
            elif frame.time_s is not None and not live:
                if clock is None:
                    clock = (now, frame.time_s)
                wait = clock[0] + (frame.time_s - clock[1]) - now
                if wait > 0 and await _wait(self._stop, wait):
                    self._pending = frame
                    break
            if not live:
                self._pending = frame  # until it is out: a broken connection sends it again
            await ws.send(frame.jpeg)
            self._pending = None
            last_sent = time.monotonic()
            conn.seq += 1
            conn.in_flight[conn.seq] = last_sent
            self.summary.sent += 1
        self._source_done = self._source_done or self._stop.is_set()
        await ws.send('"end"')

    async def _receive(self, ws: Any, conn: _Connection) -> None:
        async for message in ws:
            if isinstance(message, bytes):
                continue
            answer: Event = json.loads(message)
            kind = answer.get("type")
            seq = answer.get("seq")
            sent = conn.in_flight.pop(seq, None) if isinstance(seq, int) else None
            if kind == "frame":
                self.summary.answered += 1
                self.summary.from_tracks += answer.get("answer") == "tracks"
                if answer.get("slow_down"):
                    self._slow_down(answer["slow_down"])
                if sent is not None:
                    self.summary.latencies_ms.append((time.monotonic() - sent) * 1000)
                # frames sent before this one and still unanswered were dropped by the server
                for earlier in [s for s in conn.in_flight if isinstance(seq, int) and s < seq]:
                    conn.in_flight.pop(earlier)
            elif kind == "error":
                self.summary.errors += 1 if sent is not None else 0
                self.on_status(f"server: {answer.get('message')}")
            conn.answered.set()
            if self.on_answer is not None:
                _call(self.on_answer, answer)
            for event in answer.get("events") or ():
                if event.get("type") in SCENE_EVENTS and self.on_event is not None:
                    _call(self.on_event, event)
            if kind == "closed":
                self.summary.closed = answer
                return
        raise ConnectionError(f"the server closed the stream ({ws.close_code or 'no close code'})")

    def _slow_down(self, ask: Event) -> None:
        """The server could not read most frames in time for a while: send no more than it asks."""
        fps = ask.get("fps")
        if not isinstance(fps, int | float) or not fps > 0:
            return
        before = self.max_fps or (float(self.hello["fps"]) if self.hello.get("fps") else None)
        if before is not None and fps >= before:
            return
        self.max_fps = float(fps)
        was = f" (was {before:g})" if before else ""
        self.on_status(f"the server cannot keep up: sending at most {fps:g} frames/s{was}; {ask.get('message', '')}")


def _refused(exc: BaseException, url: str) -> None:
    """Raise StreamError when the server answered the handshake with a refusal retrying cannot fix."""
    from websockets.exceptions import InvalidStatus

    if not isinstance(exc, InvalidStatus):
        return
    code = exc.response.status_code
    if code in (401, 403):
        raise StreamError(
            f"{url}: the server refused the connection (HTTP {code}): check --token and that --server is the "
            "service's base URL"
        ) from None
    if code == 404:
        raise StreamError(f"{url}: no groupmood stream there (HTTP 404): check --server") from None


def _call(callback: Callable[[Event], None], arg: Event) -> None:
    try:
        callback(arg)
    except Exception as exc:
        raise CallbackError(exc) from exc


async def _wait(stop: asyncio.Event, seconds: float) -> bool:
    """Sleep ``seconds``; True if ``stop`` was set meanwhile."""
    try:
        await asyncio.wait_for(stop.wait(), seconds)
        return True
    except TimeoutError:
        return False


def _why(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return " ".join(text.split())[:160]
