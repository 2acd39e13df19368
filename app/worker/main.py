"""``groupmood worker``: start-up reads as a list of start_* calls; one stop event ends them."""

from __future__ import annotations

import logging
import signal
import threading

from huey.consumer import Consumer

from app.db.migrate import upgrade
from app.db.session import make_engine, make_sessionmaker
from app.settings import Settings
from app.worker.ledger import reap, start_reaper
from app.worker.live import LiveServer
from app.worker.queue import make_queue
from app.worker.runtime import WorkerContext, install
from app.worker.writer import Writer

log = logging.getLogger("groupmood.worker")


def start_context(settings: Settings) -> WorkerContext:
    engine = make_engine(settings.db_url)
    upgrade(engine)
    sessions = make_sessionmaker(engine)
    ctx = WorkerContext(settings, sessions, Writer(sessions), make_queue(settings))
    install(ctx)
    return ctx


def start_live(ctx: WorkerContext) -> LiveServer:
    server = LiveServer(ctx)
    server.start()
    return server


def start_consumer(ctx: WorkerContext) -> Consumer:
    consumer = ctx.queue.huey.create_consumer(
        workers=1,
        worker_type="thread",
        graceful_signal="TERM",
        shutdown_timeout=ctx.settings.shutdown_grace_s,
        initial_delay=0.05,
        max_delay=0.5,
        periodic=False,
        check_worker_health=True,
    )
    return consumer


def run_worker(settings: Settings) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("huey").setLevel(logging.WARNING)
    ctx = start_context(settings)
    live = start_live(ctx)
    reap(ctx, at_start=True)
    start_reaper(ctx)
    consumer = start_consumer(ctx)
    stopping = threading.Event()

    def on_term(signum: int, frame: object) -> None:
        # ask the running job to re-queue itself now, then let Huey stop gracefully
        ctx.stop.set()
        stopping.set()
        consumer._handle_signal(signal.SIGTERM, frame)  # graceful for SIGINT too

    log.info("worker %s ready: data %s", ctx.worker_id, settings.data_dir)
    consumer._set_signal_handlers = lambda: (
        signal.signal(signal.SIGTERM, on_term),  # type: ignore[method-assign]
        signal.signal(signal.SIGINT, on_term),
    )
    try:
        consumer.run()
    finally:
        ctx.stop.set()
        live.close()
        ctx.writer.close()
        log.info("worker %s stopped", ctx.worker_id)
