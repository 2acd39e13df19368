"""``groupmood serve``: migrations, the worker process, the demo recording, then the web server."""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator

import uvicorn
from sqlalchemy.orm import Session, sessionmaker

from app.connections import server_options
from app.db import repository as repo
from app.db.migrate import upgrade
from app.db.models import RecordingStatus
from app.db.session import make_engine, make_sessionmaker, session_scope
from app.pipeline.assets import DEMO_VIDEO
from app.resources import docs_site_dir
from app.settings import Settings
from app.worker.ledger import reap_without_worker
from app.worker.queue import make_queue

log = logging.getLogger("groupmood.serve")


def _worker_env(settings: Settings) -> dict[str, str]:
    env = dict(os.environ)
    env["GROUPMOOD_DATA_DIR"] = str(settings.data_dir.resolve())
    env["GROUPMOOD_MODELS_DIR"] = str(settings.registry.resolve())
    if settings.media_dir is not None:
        env["GROUPMOOD_MEDIA_DIR"] = str(settings.media_dir.resolve())
    for name in ("database_url", "queue_url"):
        value = getattr(settings, name)
        if value:
            env[f"GROUPMOOD_{name.upper()}"] = value
    return env


def _stop_with_parent() -> None:
    """In the worker child: get SIGTERM when `serve` dies, however it dies (Linux prctl)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:  # not Linux: the finally block of serve() still stops the worker
        pass


def start_worker(settings: Settings) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "app.cli", "worker"], env=_worker_env(settings), preexec_fn=_stop_with_parent
    )  # noqa: PLW1509


def stop_process(proc: subprocess.Popen[bytes], grace_s: float) -> int | None:
    """SIGTERM, wait up to ``grace_s`` for a clean exit, then SIGKILL. Returns the exit status."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            log.warning("worker %s did not stop within %.0f s; killed", proc.pid, grace_s)
            proc.kill()
            proc.wait(10)
    return proc.returncode


class WorkerSupervisor:
    """Keeps one worker process alive: a worker that dies is restarted after an exponential
    back-off (``worker_restart_min_s`` doubling to ``worker_restart_max_s``, reset once a worker
    stayed up ``worker_stable_s``), and the jobs it held are re-queued at once by the reaper,
    which also runs here every ``reaper_every_s`` (it needs no worker to act)."""

    def __init__(self, settings: Settings, *, start: Callable[[Settings], subprocess.Popen[bytes]] = start_worker):
        self.settings = settings
        self._start = start
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._watch, name="worker-supervisor", daemon=True)
        self._engine = make_engine(settings.db_url)
        self._sessions = make_sessionmaker(self._engine)
        self._queue = make_queue(settings)
        self.proc: subprocess.Popen[bytes] | None = None
        self.restarts = 0

    def start(self) -> WorkerSupervisor:
        self.proc = self._start(self.settings)
        self._started_at = time.monotonic()
        self._thread.start()
        return self

    def _watch(self) -> None:
        delay = self.settings.worker_restart_min_s
        next_reap = time.monotonic() + self.settings.reaper_every_s
        while not self._stop.wait(0.2):
            if time.monotonic() >= next_reap:
                self._reap()
                next_reap = time.monotonic() + self.settings.reaper_every_s
            assert self.proc is not None
            code = self.proc.poll()  # also reaps the zombie, so its pid is seen as gone
            if code is None:
                if time.monotonic() - self._started_at >= self.settings.worker_stable_s:
                    delay = self.settings.worker_restart_min_s
                continue
            log.warning("worker %s exited with status %s; restarting it in %.1f s", self.proc.pid, code, delay)
            self._reap()
            if self._stop.wait(delay):
                return
            with self._lock:
                if self._stop.is_set():
                    return
                self.proc, self._started_at = self._start(self.settings), time.monotonic()
                self.restarts += 1
            log.warning("worker restarted (pid %s, restart %s)", self.proc.pid, self.restarts)
            delay = min(delay * 2, self.settings.worker_restart_max_s)

    def _reap(self) -> None:
        try:
            reap_without_worker(self._sessions, self._queue, stale_after_s=self.settings.stale_after_s)
        except Exception:
            log.exception("reaper failed")

    def stop(self) -> int | None:
        """No more restarts; the worker gets SIGTERM and its grace period to re-queue its job."""
        with self._lock:
            self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5)
        self._engine.dispose()
        if self.proc is None:
            return None
        return stop_process(self.proc, self.settings.shutdown_grace_s + 5)


class _Server(uvicorn.Server):
    """uvicorn re-raises SIGTERM/SIGINT once it has shut down, which would kill ``serve`` before it
    stops its worker (exit status -15). Here a signal only asks uvicorn to stop; serve then stops
    the worker and returns 0."""

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        original = {sig: signal.signal(sig, self.handle_exit) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for sig, handler in original.items():
                signal.signal(sig, handler)


def load_demo(settings: Settings) -> None:
    """At first start (no recording yet) queue the bundled sample video, so the timeline fills."""
    engine = make_engine(settings.db_url)
    try:
        job_id = _queue_demo(make_sessionmaker(engine), settings)
    finally:
        engine.dispose()
    if job_id is None:
        return
    make_queue(settings).enqueue(job_id)
    print(f"groupmood: queued the demo recording ({DEMO_VIDEO.name})", flush=True)


def _queue_demo(sessions: sessionmaker[Session], settings: Settings) -> int | None:
    """The demo recording and its job, unless there is a recording already (then None)."""
    with session_scope(sessions) as session:
        if repo.list_recordings(session, limit=1)[1]:
            return None
        settings.uploads_dir.mkdir(parents=True, exist_ok=True)
        target = settings.uploads_dir / f"demo-{DEMO_VIDEO.name}"
        shutil.copyfile(DEMO_VIDEO, target)
        rec = repo.create_recording(
            session,
            title="Demo: a robot meets three groups",
            kind="upload",
            status=RecordingStatus.QUEUED,
            site="Demo site",
            robot="demo",
            original_name=DEMO_VIDEO.name,
            source_path=str(target),
            settings={"method": "default"},
        )
        job = repo.create_job(session, recording=rec, settings={"method": "default"})
        return int(job.id)


def serve(settings: Settings, *, demo: bool = False, start_worker_process: bool = True, **_: object) -> int:
    from app.api.auth import token_banner
    from app.main import create_app

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    new_token = settings.ensure_token()
    engine = make_engine(settings.db_url)
    upgrade(engine)
    engine.dispose()
    if demo:
        load_demo(settings)
    supervisor = WorkerSupervisor(settings).start() if start_worker_process else None
    try:
        app = create_app(settings)
        docs = ", the user guide at /docs-site/" if docs_site_dir() else ""
        print(f"groupmood: dashboard at http://{settings.host}:{settings.port}/  (API docs at /docs{docs})", flush=True)
        if settings.token_mode:  # after the migration and worker log lines, framed: it must not be missed
            print(token_banner(settings, new=new_token is not None), flush=True)
        config = uvicorn.Config(
            app,
            host=settings.host,
            port=settings.port,
            log_level="info",
            timeout_graceful_shutdown=5,
            **server_options(settings),  # time-outs, per-client cap, trusted proxies
        )
        _Server(config).run()
    finally:
        # signals that come while stopping must not cut the worker's grace period short
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if supervisor is not None:
            code = supervisor.stop()
            log.info("worker stopped (status %s)", code)
    return 0
