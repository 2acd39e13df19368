"""A stream that breaks leaves its recording resumable at every moment of its close: a worker stopped
between two of the close's transactions (a server restart) once left it ``done`` without the
``ended: abrupt`` mark, and the client's resume was refused ("ended by its client (done)")."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2

from app.db.migrate import upgrade
from app.db.session import make_engine, make_sessionmaker
from app.settings import Settings
from app.worker import live_resume
from app.worker.hello import Hello
from app.worker.live import LiveSession
from app.worker.runtime import WorkerContext
from app.worker.writer import Writer
from tests.conftest import VIDEOS


class CommitWatcher:
    """The worker's writer, noting after each transaction whether the recording could be resumed."""

    def __init__(self, writer: Writer, sessions: Any) -> None:
        self.writer, self.sessions = writer, sessions
        self.recording_id: int | None = None
        self.after: list[tuple[str, str | None]] = []

    def call(self, fn: Any, /, **kwargs: Any) -> Any:
        result = self.writer.call(fn, **kwargs)
        if self.recording_id is not None:
            with self.sessions() as session:  # load() changes the row; rolled back here
                try:
                    live_resume.load(session, recording_id=self.recording_id)
                    self.after.append((fn.__name__, None))
                except live_resume.NotResumable as exc:
                    self.after.append((fn.__name__, str(exc)))
                session.rollback()
        return result

    def submit(self, fn: Any, /, **kwargs: Any) -> Any:
        return self.writer.submit(fn, **kwargs)


def _frames(count: int) -> list[bytes]:
    cap = cv2.VideoCapture(str(VIDEOS / "single_face.mp4"))
    jpegs = []
    while len(jpegs) < count:
        ok, image = cap.read()
        assert ok
        jpegs.append(cv2.imencode(".jpg", cv2.resize(image, (320, 180)))[1].tobytes())
    cap.release()
    return jpegs


def test_a_broken_stream_s_recording_is_resumable_after_every_transaction_of_its_close(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path)
    engine = make_engine(settings.db_url)
    upgrade(engine)
    sessions = make_sessionmaker(engine)
    writer = Writer(sessions)
    watcher = CommitWatcher(writer, sessions)
    ctx = WorkerContext(settings, sessions, watcher, queue=None)  # type: ignore[arg-type]
    try:
        live = LiveSession(ctx, Hello(model="minixception", fps=10.0))
        watcher.recording_id = live.recording_id
        for seq, jpeg in enumerate(_frames(12), 1):
            assert live.process(jpeg, None, seq)["type"] == "frame"
        live.finish(0, abrupt=True)
        assert watcher.after, "the close wrote nothing"
        refused = [(step, why) for step, why in watcher.after if why is not None]
        assert refused == [], f"a stop after these transactions would lose the recording: {refused}"
        with sessions() as session:
            assert len(live_resume.load(session, recording_id=live.recording_id).frames) == 12
    finally:
        writer.close()
        engine.dispose()
