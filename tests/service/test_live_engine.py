"""The live engine's two threads: frames read newest first, every frame answered in order and in
time, from the tracks when its reading is late (a reader held by events: no timing luck)."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import cv2
import pytest

from app.db import repository as repo
from app.db.migrate import upgrade
from app.db.session import make_engine, make_sessionmaker
from app.pipeline.coast import TracksSnapshot
from app.pipeline.schedule import LiveAnswer
from app.settings import Settings
from app.worker.hello import Hello
from app.worker.live import LiveSession
from app.worker.live_engine import Arrival, LiveFrames
from app.worker.runtime import WorkerContext
from app.worker.writer import Writer
from tests.conftest import VIDEOS

WAIT_S = 10.0  # a bound on every wait: a defect fails the test, never hangs it


class Engine:
    """A reader that reads a frame only once the test lets it, and records what it was given."""

    def __init__(self, within_s: float) -> None:
        self.release: dict[int, threading.Event] = {}
        self.started: list[int] = []
        self.answers: list[dict[str, Any]] = []
        self.answered = threading.Condition()
        self.frames = LiveFrames(self.read, self.answer, self.send, within_s)

    def read(self, arrival: Arrival) -> tuple[object, TracksSnapshot]:
        assert arrival.number is not None
        self.started.append(arrival.number)
        assert self.release.setdefault(arrival.number, threading.Event()).wait(WAIT_S)
        return f"reading of {arrival.number}", TracksSnapshot(arrival.number, arrival.time_s)

    def answer(self, arrival: Arrival, mode: LiveAnswer, snapshot: TracksSnapshot | None) -> dict[str, Any]:
        late = time.perf_counter() - arrival.arrived
        return {"frame": arrival.number, "mode": str(mode), "from": snapshot and snapshot.number, "after_s": late}

    def send(self, answer: dict[str, Any]) -> None:
        with self.answered:
            self.answers.append(answer)
            self.answered.notify_all()

    def put(self, number: int) -> None:
        self.frames.put(Arrival(number, number, (number - 1) / 10, None, b"jpeg", time.perf_counter()))

    def let(self, number: int) -> None:
        self.release.setdefault(number, threading.Event()).set()

    def wait_answers(self, n: int) -> list[dict[str, Any]]:
        with self.answered:
            assert self.answered.wait_for(lambda: len(self.answers) >= n, WAIT_S), self.answers
            return list(self.answers)

    def wait_started(self, number: int) -> None:
        deadline = time.monotonic() + WAIT_S
        while number not in self.started:
            assert time.monotonic() < deadline, self.started
            time.sleep(0.005)


def test_a_late_reading_is_answered_from_the_tracks_in_time_and_feeds_the_frames_after_it() -> None:
    engine = Engine(within_s=0.05)
    for number in (1, 2, 3):
        engine.put(number)
    engine.wait_started(1)  # the first frame is read first: nothing to answer from before it
    time.sleep(0.1)
    assert engine.answers == []  # frame 1 waits for its reading, however long it takes
    engine.let(1)
    engine.wait_started(3)  # then the newest: frame 2 will never be read
    first, second, third = engine.wait_answers(3)
    assert (first["frame"], first["mode"], first["from"]) == (1, "read", None)
    assert (second["frame"], second["mode"], second["from"]) == (2, "tracks", 1)
    assert (third["frame"], third["mode"], third["from"]) == (3, "tracks", 1)  # its reading is late
    assert 0.05 <= third["after_s"] < 1.0
    engine.put(4)
    engine.let(3)  # frame 3's reading, done after its answer, is what frame 4 is answered from
    engine.wait_started(4)
    engine.let(4)
    fourth = engine.wait_answers(4)[3]
    assert fourth["frame"] == 4 and (fourth["mode"], fourth["from"]) in {("read", None), ("tracks", 3)}
    engine.frames.close()
    engine.frames.join()
    assert engine.frames.error is None and [a["frame"] for a in engine.answers] == [1, 2, 3, 4]


def test_with_no_time_limit_every_frame_is_read_in_turn() -> None:
    engine = Engine(within_s=0.0)
    for number in (1, 2, 3):
        engine.put(number)
        engine.let(number)
    engine.frames.close()  # "end" right after the frames: the ones waiting are still read
    engine.frames.join()
    assert engine.started == [1, 2, 3]
    assert [(a["frame"], a["mode"]) for a in engine.answers] == [(1, "read"), (2, "read"), (3, "read")]


def test_a_frame_refused_at_arrival_gets_its_error_in_its_place() -> None:
    engine = Engine(within_s=0.05)
    engine.put(1)
    engine.frames.put(Arrival(2, None, 0.0, None, b"", time.perf_counter(), error="not a JPEG"))
    engine.let(1)
    engine.frames.close()
    engine.frames.join()
    assert engine.answers[0]["frame"] == 1 and engine.answers[1] == {"type": "error", "seq": 2, "message": "not a JPEG"}


def test_a_reader_that_breaks_ends_the_stream_instead_of_leaving_frames_unanswered() -> None:
    def broken(arrival: Arrival) -> tuple[object, TracksSnapshot]:
        raise ZeroDivisionError("a defect in the analyzer")

    sent: list[dict[str, Any]] = []
    frames = LiveFrames(broken, lambda a, m, s: {"frame": a.number}, sent.append, 0.05)
    frames.put(Arrival(1, 1, 0.0, None, b"jpeg", time.perf_counter()))
    deadline = time.monotonic() + WAIT_S
    while frames.error is None:
        assert time.monotonic() < deadline
        time.sleep(0.005)
    with pytest.raises(RuntimeError, match="stopped") as info:  # not a frame nobody would answer
        frames.put(Arrival(2, 2, 0.1, None, b"jpeg", time.perf_counter()))
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    frames.close()
    frames.join()
    assert sent == []


def test_a_stream_answered_partly_from_tracks_still_gets_its_two_sided_pass(tmp_path: Path) -> None:
    """A real session and analyzer, 20 frames at once: most are answered from the tracks, yet every
    frame has what the recording's two-sided pass needs (a late reading, or its tracked boxes)."""
    settings = Settings(data_dir=tmp_path)
    engine = make_engine(settings.db_url)
    upgrade(engine)
    sessions = make_sessionmaker(engine)
    writer = Writer(sessions)
    ctx = WorkerContext(settings, sessions, writer, queue=None)  # type: ignore[arg-type]
    try:
        live = LiveSession(ctx, Hello(model="minixception", fps=10.0))
        sent: list[dict[str, Any]] = []
        frames = LiveFrames(live.read, live.answer, sent.append, 0.05)
        for seq, jpeg in enumerate(video_jpegs(20), 1):
            frames.put(live.arrive(jpeg, None, seq))
        frames.close()
        frames.join()
        assert [a["frame"] for a in sent] == list(range(1, 21)) and frames.error is None
        kinds = [a["answer"] for a in sent]
        assert kinds[0] == "read" and "tracks" in kinds  # frames 2-12 let their pictures go, waiting
        assert all(a["stale_frames"] >= 0 for a in sent), "no frame answered from a later frame's readings"
        raw = live._raw_frames()
        assert raw is not None and [f.number for f in raw] == list(range(1, 21))
        closed = live.finish(0)
        assert closed["frames"] == 20
        with sessions() as session:
            stored = repo.get_recording(session, recording_id=live.recording_id)
            assert stored is not None and stored.status == "done" and stored.frames == 20
    finally:
        writer.close()
        engine.dispose()


def video_jpegs(count: int) -> list[bytes]:
    cap = cv2.VideoCapture(str(VIDEOS / "single_face.mp4"))
    jpegs = []
    while len(jpegs) < count:
        ok, image = cap.read()
        assert ok
        jpegs.append(cv2.imencode(".jpg", cv2.resize(image, (320, 180)))[1].tobytes())
    cap.release()
    return jpegs
