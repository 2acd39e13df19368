"""What a worker process holds: settings, the writer, the queue, the models, the stop event."""

from __future__ import annotations

import os
import socket
import threading
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from app.settings import Settings
from app.worker.queue import Queue
from app.worker.writer import Writer

WORKER_ID = f"{socket.gethostname()}:{os.getpid()}"


@dataclass
class WorkerContext:
    settings: Settings
    sessions: sessionmaker[Session]
    writer: Writer
    queue: Queue
    stop: threading.Event = field(default_factory=threading.Event)
    worker_id: str = WORKER_ID
    current_job: int | None = None
    _classifiers: dict[str, Any] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def classifier(self, model: str) -> Any:
        """Emotion models are loaded once per process and shared (inference is thread-safe);
        detectors are not thread-safe and are made per job or stream."""
        from app.pipeline.classify import make_classifier

        with self._lock:
            if model not in self._classifiers:
                self._classifiers[model] = make_classifier(model)
            return self._classifiers[model]


_current: WorkerContext | None = None


def install(ctx: WorkerContext) -> None:
    global _current
    _current = ctx


def current() -> WorkerContext:
    if _current is None:
        raise RuntimeError("no worker context: the task runs only inside `groupmood worker`")
    return _current
