"""The worker's side of live streams: a TCP listener for the web processes (authenticated with
the shared secret), and each connection served: its hello checked, its session opened (or an
earlier recording resumed), its frames taken as they come and answered in time
(app/worker/live_engine.py), its recording closed when it ends or breaks."""

from __future__ import annotations

import contextlib
import logging
import socket
import threading
from collections.abc import Callable
from dataclasses import replace
from multiprocessing import AuthenticationError
from multiprocessing.connection import Connection, Listener, answer_challenge, deliver_challenge
from typing import Any

from app.settings import LOOPBACK
from app.worker import live_resume
from app.worker.hello import Hello, HelloError, check_hello
from app.worker.live import LiveSession
from app.worker.live_client import ensure_key, no_delay
from app.worker.live_engine import LiveFrames
from app.worker.memory import give_back
from app.worker.runtime import WorkerContext

log = logging.getLogger("groupmood.live")

#: how long a resume waits for the broken session of its recording to finish closing
RESUME_WAIT_S = 10.0


def with_site_model(ctx: WorkerContext, hello: Hello) -> Hello:
    """A stream that names no model is read with its site's default model, if the site has one."""
    if hello.model is not None or not hello.site:
        return hello
    from app.db.adaptations import site_default_model

    with ctx.sessions() as session:
        model = site_default_model(session, site=hello.site, method=hello.method, registry=ctx.settings.registry)
    return hello if model is None else replace(hello, model=model)


def _open_session(ctx: WorkerContext, hello: Hello) -> tuple[LiveSession, dict[str, Any]]:
    """A new session, or the continuation of ``hello.resume`` when that recording allows it."""
    resume_id = hello.resume
    note: dict[str, Any] = {}
    if resume_id is not None:
        if live_resume.claim(resume_id, wait_s=RESUME_WAIT_S):
            try:
                point = ctx.writer.call(live_resume.load, recording_id=resume_id)
                session = LiveSession(ctx, hello, point)
                return session, {"resumed": True, "frames": len(point.frames)}
            except live_resume.NotResumable as exc:
                live_resume.release(resume_id)
                note = {"resumed": False, "resume_refused": str(exc)}
            except BaseException:  # never leave the recording claimed by a session that did not start
                live_resume.release(resume_id)
                raise
        else:
            note = {"resumed": False, "resume_refused": f"recording {resume_id} is still streaming"}
    session = LiveSession(ctx, hello)
    live_resume.claim(session.recording_id)
    return session, {**note, "frames": 0}


def _serve_connection(ctx: WorkerContext, conn: Connection) -> None:
    session: LiveSession | None = None
    dropped = 0
    ended = False
    try:
        hello = conn.recv()
        if hello.get("type") == "ping":
            conn.send({"type": "pong", "worker": ctx.worker_id, "job": ctx.current_job})
            return
        try:
            checked = check_hello(hello)
        except HelloError as exc:
            conn.send({"type": "error", "message": f"bad first message: {exc}"})
            return
        checked = with_site_model(ctx, checked)
        session, note = _open_session(ctx, checked)
        conn.send({"type": "ready", "recording": session.recording_id, "settings": session.config.summary(), **note})
        within_ms = checked.answer_within_ms
        within_s = (ctx.settings.live_answer_within_ms if within_ms is None else within_ms) / 1000
        frames = LiveFrames(session.read, session.answer, conn.send, within_s)
        try:
            while True:
                message = conn.recv()
                if message[0] == "frame":
                    _, jpeg, client_ts, dropped, *rest = message
                    frames.put(session.arrive(jpeg, client_ts, rest[0] if rest else None))
                elif message[0] == "end":
                    dropped = message[1]
                    ended = True
                    break
        finally:
            frames.close()
            frames.join()
        if frames.error is not None:
            raise frames.error
    except (EOFError, ConnectionError):
        pass  # the web side went away: close the recording below, resumable
    except Exception:
        log.exception("live stream failed")
    finally:
        if session is not None:
            try:
                summary = session.finish(dropped, abrupt=not ended)
                with contextlib.suppress(OSError, ValueError):
                    conn.send(summary)
            except Exception:
                log.exception("could not close live recording %s", session.recording_id)
            finally:
                live_resume.release(session.recording_id)
        conn.close()


class LiveServer:
    """The worker's TCP listener for live streams; ``address`` is what it registers."""

    def __init__(self, ctx: WorkerContext) -> None:
        self.ctx = ctx
        settings = ctx.settings
        if settings.live_host not in LOOPBACK and not settings.live_secret:
            raise SystemExit(
                f"groupmood worker: GROUPMOOD_LIVE_HOST={settings.live_host} lets other machines stream to this "
                "worker: set GROUPMOOD_LIVE_SECRET to a long random string, the same on every web and worker process"
            )
        self._key = ensure_key(settings)
        self.listener = Listener((settings.live_host, settings.live_port), family="AF_INET", backlog=32)
        port = self.listener.address[1]
        host = settings.live_advertise or settings.live_host
        if host in ("0.0.0.0", "::", ""):
            host = socket.getfqdn()
        self.address = f"{host}:{port}"
        self.streams = 0
        #: called when ``streams`` changes (the registry hears of it at once, not at the next beat)
        self.on_change: Callable[[], object] = lambda: None
        self._count = threading.Lock()
        self.thread = threading.Thread(target=self._accept, name="live", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def _accept(self) -> None:
        while not self.ctx.stop.is_set():
            try:
                conn = self.listener.accept()
            except OSError:
                if self.ctx.stop.is_set():
                    return
                log.exception("live connection refused")
                continue
            threading.Thread(target=self._serve, args=(conn,), daemon=True, name="live-stream").start()

    def _serve(self, conn: Connection) -> None:
        # the handshake runs here, not in the accept loop: a silent client blocks only its thread
        try:
            no_delay(conn)
            deliver_challenge(conn, self._key)
            answer_challenge(conn, self._key)
        except (AuthenticationError, OSError, EOFError):
            log.warning("live connection failed authentication (GROUPMOOD_LIVE_SECRET differs?)")
            conn.close()
            return
        self._add(1)
        try:
            _serve_connection(self.ctx, conn)
        finally:
            self._add(-1)
            give_back()  # the stream's frames and buffers go back to the system (app/worker/memory.py)

    def _add(self, n: int) -> None:
        with self._count:
            self.streams += n
        self.on_change()

    def close(self) -> None:
        self.listener.close()
