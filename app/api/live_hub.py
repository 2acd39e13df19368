"""Fan-out of live streams to dashboard viewers, inside the web process (no polling)."""

from __future__ import annotations

import asyncio
from collections import defaultdict
from typing import Any

Message = tuple[dict[str, Any], bytes]


class LiveHub:
    def __init__(self, viewer_queue: int = 4) -> None:
        self._viewers: dict[int, set[asyncio.Queue[Message | None]]] = defaultdict(set)
        self._streams: dict[int, dict[str, Any]] = {}
        self.viewer_queue = viewer_queue
        #: robots' live streams being served now (checked against Settings.max_live_streams)
        self.active = 0

    def open(self, recording_id: int, info: dict[str, Any]) -> None:
        self._streams[recording_id] = info

    def close(self, recording_id: int) -> None:
        self._streams.pop(recording_id, None)
        for q in self._viewers.pop(recording_id, set()):
            self._offer(q, None)

    def streams(self) -> dict[int, dict[str, Any]]:
        return dict(self._streams)

    def subscribe(self, recording_id: int) -> asyncio.Queue[Message | None]:
        q: asyncio.Queue[Message | None] = asyncio.Queue(self.viewer_queue)
        self._viewers[recording_id].add(q)
        return q

    def unsubscribe(self, recording_id: int, q: asyncio.Queue[Message | None]) -> None:
        self._viewers.get(recording_id, set()).discard(q)

    def publish(self, recording_id: int, answer: dict[str, Any], jpeg: bytes) -> None:
        for q in list(self._viewers.get(recording_id, ())):
            self._offer(q, (answer, jpeg))

    @staticmethod
    def _offer(q: asyncio.Queue[Message | None], item: Message | None) -> None:
        """A slow viewer loses its oldest message, never slows the robot's stream."""
        if q.full():
            q.get_nowait()
        q.put_nowait(item)
