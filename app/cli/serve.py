"""``groupmood serve`` and ``groupmood worker``: the service's processes."""

from __future__ import annotations

import argparse
from pathlib import Path

from app.cli.common import service_settings


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    s = sub.add_parser(
        "serve",
        help="start the web dashboard, REST API, live websocket and worker",
        description="Start groupmood on this machine: web server, analysis worker and SQLite database "
        "under --data. Open http://HOST:PORT/ in a browser; the API is at /docs.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument(
        "--host",
        default=None,
        help="address to bind (default 127.0.0.1; any other turns on login with an API token, printed at "
        "first start; `groupmood token` prints it again)",
    )
    s.add_argument("--port", type=int, default=None, help="port (default 8000)")
    s.add_argument("--data", type=Path, default=None, help="data folder (default ./groupmood-data)")
    s.add_argument("--demo", action="store_true", help="load a sample video at first start")
    s.add_argument("--no-worker", action="store_true", help="do not start a worker (run `groupmood worker` yourself)")
    s.set_defaults(run=run_serve)

    w = sub.add_parser("worker", help="run the analysis worker alone (serve starts one for you)")
    w.add_argument("--data", type=Path, default=None, help="data folder (default ./groupmood-data)")
    w.set_defaults(run=run_worker)


def run_serve(args: argparse.Namespace) -> int:
    from app.service import serve

    return serve(service_settings(args), demo=args.demo, start_worker_process=not args.no_worker)


def run_worker(args: argparse.Namespace) -> int:
    from app.worker.main import run_worker as start

    start(service_settings(args))
    return 0
