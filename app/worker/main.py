"""``groupmood worker``: start-up reads as a list of start_* calls; one stop event ends them."""

from __future__ import annotations

import logging
import os
import signal
import threading

from huey.consumer import Consumer

from app.db.migrate import upgrade
from app.db.session import make_engine, make_sessionmaker
from app.settings import Settings
from app.worker import registry
from app.worker.ledger import reap, start_reaper
from app.worker.live_server import LiveServer
from app.worker.memory import limit_arenas
from app.worker.queue import make_queue
from app.worker.retention import start_retention
from app.worker.runtime import WorkerContext, install
from app.worker.writer import Writer

log = logging.getLogger("groupmood.worker")


def start_context(settings: Settings) -> WorkerContext:
    settings.data_dir.mkdir(parents=True, exist_ok=True)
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


def start_registration(ctx: WorkerContext, live: LiveServer) -> None:
    """Record this worker's live address in the registry and keep it fresh (web processes pick
    a worker for each new stream from it)."""
    ctx.writer.call(registry.register, name=ctx.worker_id, address=live.address)
    live.on_change = lambda: ctx.writer.submit(
        registry.beat, name=ctx.worker_id, address=live.address, streams=live.streams, job_id=ctx.current_job
    )
    registry.start_beating(
        ctx.writer.call,
        name=ctx.worker_id,
        address=live.address,
        every_s=ctx.settings.heartbeat_s,
        state=lambda: (live.streams, ctx.current_job),
        stop=ctx.stop,
    )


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


def lower_priority(settings: Settings) -> None:
    """Analysis takes every core it gets; at a lower CPU priority it leaves the web process (and
    its readers) the time they need. ``worker_nice`` 0 keeps the priority as it is."""
    if settings.worker_nice:
        niceness = os.nice(settings.worker_nice)
        log.info("worker runs at niceness %s", niceness)


def run_worker(settings: Settings) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("huey").setLevel(logging.WARNING)
    # a stop asked for while starting (migrations, models, the live listener) is kept, not fatal:
    # it is carried out once the consumer's handlers are in place, so the worker still exits clean
    early: list[int] = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda signum, _frame: early.append(signum))
    lower_priority(settings)
    limit_arenas(settings.worker_malloc_arenas)  # before the threads: see app/worker/memory.py
    ctx = start_context(settings)
    live = start_live(ctx)
    start_registration(ctx, live)
    reap(ctx, at_start=True)
    start_reaper(ctx)
    start_retention(ctx)
    consumer = start_consumer(ctx)

    def on_signal(signum: int, frame: object) -> None:
        # Python runs this in the main thread between any two bytecodes, even inside an Event
        # method or inside itself, so it must take no lock: an Event.set() here deadlocked a
        # worker that got SIGTERM twice (its own handler waited on the lock it held). It only
        # flags Huey's loop (which polls every 0.1 s); watch_stop() sets ctx.stop from a thread.
        # A repeated SIGTERM or SIGINT asks for the same graceful stop.
        consumer._handle_signal(signal.SIGTERM, frame)
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, on_signal)

    def watch_stop() -> None:
        """Ask the running job to re-queue itself as soon as a stop signal came."""
        while consumer._signum is None:
            if ctx.stop.wait(0.1):
                return
        ctx.stop.set()

    consumer._set_signal_handlers = lambda: (
        signal.signal(signal.SIGTERM, on_signal),
        signal.signal(signal.SIGINT, on_signal),
    )
    consumer._set_signal_handlers()
    if early:
        log.info("worker %s asked to stop while starting", ctx.worker_id)
        on_signal(signal.SIGTERM, None)
    threading.Thread(target=watch_stop, name="stop-watch", daemon=True).start()
    log.info("worker %s ready: live streams on %s, media %s", ctx.worker_id, live.address, settings.media)
    try:
        consumer.run()
    finally:
        ctx.stop.set()
        live.close()
        try:
            ctx.writer.call(registry.unregister, name=ctx.worker_id)
        except Exception:
            log.exception("could not unregister worker %s", ctx.worker_id)
        ctx.writer.close()
        ctx.sessions.kw["bind"].dispose()  # the database connections closed, not left to exit
        log.info("worker %s stopped", ctx.worker_id)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a late repeat must not kill the exiting process
