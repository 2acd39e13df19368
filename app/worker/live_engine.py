"""A live stream's frames: read on one thread, answered in order on another, each in time.

The connection's thread takes each frame as it comes (:meth:`LiveFrames.put`). The *reader*
thread reads the newest frame whenever it is free (detection, far search, classifier: tens of ms
to well over a hundred on a busy 2-core machine) and leaves a snapshot of the tracks. The
*answerer* thread answers every frame, in order: with its reading if that is done within
``within_s`` of its arrival, else from the tracks of the last frame read (boxes moved on to its
time, the tracks' smoothed readings), at once when a newer frame is read instead. A reading that
comes too late for its own frame still feeds the frames after it, and the recording's two-sided
pass. The policy is pure (app/pipeline/schedule.py: ``frame_to_read``, ``live_answer``); this
module only holds the threads and their shared state.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from app.pipeline.coast import TracksSnapshot
from app.pipeline.schedule import LiveAnswer, frame_to_read, live_answer
from app.pipeline.sources import SourceError
from app.pipeline.types import FrameResult

log = logging.getLogger("groupmood.live")

#: snapshots kept: a frame is answered from the newest one taken at or before it
SNAPSHOTS = 4
#: waiting frames that keep their picture; older ones (a flood before the first reading is done)
#: let it go and are answered from the tracks
PICTURES = 8


@dataclass(eq=False)
class Arrival:
    """A frame as it came: ``number`` its place in the recording (None: refused at arrival, and
    ``error`` says why); ``arrived`` a perf_counter time."""

    seq: int | None
    number: int | None
    time_s: float
    client_ts: float | None
    jpeg: bytes
    arrived: float
    error: str | None = None
    result: FrameResult | None = None  # its reading, once done
    failed: str | None = None  # why its picture could not be read


Reader = Callable[[Arrival], tuple[FrameResult, TracksSnapshot]]
#: answers one frame (its arrival, its result, the snapshot it came from: None when read) -> answer
Answerer = Callable[[Arrival, LiveAnswer, TracksSnapshot | None], dict[str, Any]]


class LiveFrames:
    """The frames of one stream between their arrival and their answer."""

    def __init__(self, read: Reader, answer: Answerer, send: Callable[[dict[str, Any]], None], within_s: float):
        self._read, self._answer, self._send = read, answer, send
        self.within_s = within_s
        self._cond = threading.Condition()
        self._waiting: deque[Arrival] = deque()  # not answered yet, in order
        self._newest: Arrival | None = None  # the newest frame that came with a picture
        self._picked = 0  # the number of the last frame taken for reading
        self._reading: Arrival | None = None
        self._snapshots: deque[TracksSnapshot] = deque(maxlen=SNAPSHOTS)
        self._closed = False
        self._reader_done = False
        self.error: BaseException | None = None  # what stopped a thread, if anything did
        self._threads = [
            threading.Thread(target=self._guard, args=(self._reader,), name="live-read", daemon=True),
            threading.Thread(target=self._guard, args=(self._answerer,), name="live-answer", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def put(self, arrival: Arrival) -> None:
        """Take a frame; raises once a thread has stopped (nobody would answer it)."""
        with self._cond:
            if self.error is not None:
                raise RuntimeError("the live stream's reader or answerer stopped") from self.error
            self._waiting.append(arrival)
            if arrival.number is not None and arrival.jpeg:
                self._newest = arrival
            if len(self._waiting) > PICTURES:
                self._let_picture_go(self._waiting[-PICTURES - 1])
            self._cond.notify_all()

    def close(self) -> None:
        """No more frames: the ones waiting are answered (from the tracks, once the reading under
        way is done), then both threads end (:meth:`join`)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def join(self) -> None:
        for thread in self._threads:
            thread.join()

    def _guard(self, loop: Callable[[], None]) -> None:
        try:
            loop()
        except BaseException as exc:  # the connection broke, or a defect: end the stream, keep its recording
            if not isinstance(exc, OSError | EOFError):
                log.exception("live stream thread failed")
            with self._cond:
                self.error = self.error or exc
                self._closed = True
                self._reader_done = True
                self._waiting.clear()
                self._cond.notify_all()

    def _reader(self) -> None:
        while True:
            with self._cond:
                while True:
                    picked = self._picked
                    first = next((a for a in self._waiting if a.number and a.number > picked and a.jpeg), None)
                    every = self.within_s <= 0
                    pick = frame_to_read(
                        first.number if first else None,
                        self._newest.number if self._newest else None,
                        picked,
                        any_read=bool(self._snapshots),
                        every=every,
                    )
                    if pick is not None and (not self._closed or not self._snapshots or every):
                        break
                    if self._closed:
                        self._reader_done = True
                        if not self._snapshots:  # nothing was ever read: answer from no tracks
                            self._snapshots.append(TracksSnapshot(0, 0.0))
                        self._cond.notify_all()
                        return
                    self._cond.wait()
                arrival = first if first is not None and first.number == pick else self._newest
                assert arrival is not None and arrival.number == pick
                self._picked, self._reading = pick, arrival
            try:
                result, snapshot = self._read(arrival)
            except SourceError as exc:  # the picture does not decode
                result, snapshot, arrival.failed = None, None, str(exc)
            with self._cond:
                arrival.result = result
                self._reading = None
                if snapshot is not None:
                    self._snapshots.append(snapshot)
                elif not self._snapshots:
                    self._snapshots.append(TracksSnapshot(0, 0.0))
                self._cond.notify_all()

    def _answerer(self) -> None:
        while True:
            with self._cond:
                while True:
                    if not self._waiting:
                        if self._closed and self._reader_done:
                            return
                        self._cond.wait()
                        continue
                    head = self._waiting[0]
                    if head.number is None:  # refused at arrival: its error, in its place
                        mode, snapshot = None, None
                        break
                    waited = time.perf_counter() - head.arrived
                    mode = live_answer(
                        read=head.result is not None,
                        reading=self._reading is head,
                        superseded=(self._closed and self.within_s > 0)
                        or self._picked > head.number
                        or not head.jpeg
                        or bool(head.failed),
                        tracks=bool(self._snapshots),
                        waited_s=waited,
                        within_s=self.within_s,
                    )
                    if mode is not None:
                        snapshot = None if mode is LiveAnswer.READ else self._snapshot_for(head.number)
                        break
                    timeout = self.within_s - waited if self.within_s > 0 and self._snapshots else None
                    self._cond.wait(timeout)
                self._waiting.popleft()
            if mode is None:
                self._send({"type": "error", "seq": head.seq, "message": head.error})
                continue
            self._send(self._answer(head, mode, snapshot))

    def _let_picture_go(self, arrival: Arrival) -> None:
        """A waiting frame that will be answered from the tracks lets its picture go; not the one
        being read, nor the first before any was taken (it is read first: nothing to answer from)."""
        if arrival is self._reading:
            return
        if not self._picked and arrival is next((a for a in self._waiting if a.number and a.jpeg), None):
            return
        arrival.jpeg = b""

    def _snapshot_for(self, number: int) -> TracksSnapshot:
        """The newest snapshot taken at or before frame ``number`` (the oldest kept, if none was)."""
        return next((s for s in reversed(self._snapshots) if s.number <= number), self._snapshots[0])
