"""``groupmood serve``: migrations, the worker process, the demo recording, then the web server."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

from app.db import repository as repo
from app.db.migrate import upgrade
from app.db.models import RecordingStatus
from app.db.session import make_engine, make_sessionmaker, session_scope
from app.pipeline.assets import DEMO_VIDEO
from app.settings import Settings
from app.worker.queue import make_queue


def _worker_env(settings: Settings) -> dict[str, str]:
    env = dict(os.environ)
    env["GROUPMOOD_DATA_DIR"] = str(settings.data_dir.resolve())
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


def load_demo(settings: Settings) -> None:
    """At first start (no recording yet) queue the bundled sample video, so the timeline fills."""
    sessions = make_sessionmaker(make_engine(settings.db_url))
    with session_scope(sessions) as session:
        if repo.list_recordings(session, limit=1)[1]:
            return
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
        job_id = job.id
    make_queue(settings).enqueue(job_id)
    print(f"groupmood: queued the demo recording ({DEMO_VIDEO.name})", flush=True)


def serve(settings: Settings, *, demo: bool = False, start_worker_process: bool = True, **_: object) -> int:
    import uvicorn

    from app.main import create_app

    settings.data_dir.mkdir(parents=True, exist_ok=True)
    new_token = settings.ensure_token()
    if new_token:
        print(f"groupmood: API token (shown once, also in {settings.data_dir / 'api_token'}): {new_token}", flush=True)
    upgrade(make_engine(settings.db_url))
    if demo:
        load_demo(settings)
    worker = start_worker(settings) if start_worker_process else None
    try:
        app = create_app(settings)
        print(f"groupmood: dashboard at http://{settings.host}:{settings.port}/  (API docs at /docs)", flush=True)
        uvicorn.run(
            app, host=settings.host, port=settings.port, ws_max_size=settings.ws_max_message_bytes, log_level="info"
        )
    finally:
        if worker is not None:
            worker.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + settings.shutdown_grace_s + 5
            while worker.poll() is None and time.monotonic() < deadline:
                time.sleep(0.1)
            if worker.poll() is None:
                worker.kill()
    return 0
