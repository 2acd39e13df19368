"""``groupmood token``: print the API token of a data folder again (token mode: a server bound to a
host other than 127.0.0.1 asks every browser and client for it)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.cli.common import EXIT_USAGE, service_settings


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    t = sub.add_parser(
        "token",
        help="print the API token a server outside 127.0.0.1 asks for",
        description="Print the API token of the server that keeps its data in --data. A server bound to "
        "a host other than 127.0.0.1 (serve --host 0.0.0.0) turns on login: it creates the token at "
        "first start, prints it once and keeps it in DATA/api_token (readable by its owner only). "
        "GROUPMOOD_API_TOKEN, when set, is the token instead. Browsers log in with it at /login; "
        "clients send 'Authorization: Bearer TOKEN'.",
    )
    t.add_argument("--data", type=Path, default=None, help="data folder (default ./groupmood-data)")
    t.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from app.api.auth import token_file

    settings = service_settings(args)
    if settings.api_token:  # GROUPMOOD_API_TOKEN
        print(settings.api_token)
        return 0
    path = Path(token_file(settings))
    if not path.is_file():
        print(
            f"groupmood: error: no token in {path}: a server makes one at its first start with "
            f"--host other than 127.0.0.1 (e.g. groupmood serve --host 0.0.0.0 --data {settings.data_dir})",
            file=sys.stderr,
        )
        return EXIT_USAGE
    print(path.read_text().strip())
    return 0
