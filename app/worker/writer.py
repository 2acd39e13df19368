"""The single writer: one thread owns every database write of pipeline results in the worker."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, TypeVar

from sqlalchemy.orm import Session, sessionmaker

from app.db.session import session_scope

T = TypeVar("T")


class Writer:
    def __init__(self, sessions: sessionmaker[Session]) -> None:
        self._sessions = sessions
        self._queue: queue.Queue[tuple[Callable[..., Any], dict[str, Any], Future[Any]] | None] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="db-writer", daemon=True)
        self._thread.start()

    def submit(self, fn: Callable[..., T], /, **kwargs: Any) -> Future[T]:
        """Run ``fn(session, **kwargs)`` in one transaction on the writer thread."""
        future: Future[T] = Future()
        self._queue.put((fn, kwargs, future))
        return future

    def call(self, fn: Callable[..., T], /, **kwargs: Any) -> T:
        return self.submit(fn, **kwargs).result()

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(10)

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            fn, kwargs, future = item
            if not future.set_running_or_notify_cancel():
                continue
            try:
                with session_scope(self._sessions) as session:
                    result = fn(session, **kwargs)
                future.set_result(result)
            except BaseException as exc:
                future.set_exception(exc)
