"""Which database and queue the service tests run on: SQLite files by default; a real PostgreSQL
and Redis when GROUPMOOD_TEST_DATABASE_URL / GROUPMOOD_TEST_QUEUE_URL are set (`scripts/services`
starts both). Each test gets its own fresh database and queue name, through the GROUPMOOD_*
environment that the app, `groupmood worker` and `groupmood serve` processes all read."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from sqlalchemy import make_url, text

from app.db.session import make_engine

TEST_DATABASE_URL = os.environ.get("GROUPMOOD_TEST_DATABASE_URL", "")
TEST_QUEUE_URL = os.environ.get("GROUPMOOD_TEST_QUEUE_URL", "")
NAME = "PostgreSQL+Redis" if TEST_DATABASE_URL else "SQLite"


@contextmanager
def fresh_backend() -> Iterator[dict[str, str]]:
    """GROUPMOOD_* variables for one test: a new database and queue name, dropped afterwards."""
    tag = uuid.uuid4().hex[:12]
    env: dict[str, str] = {}
    admin = None
    if TEST_DATABASE_URL:
        admin = make_engine(TEST_DATABASE_URL).execution_options(isolation_level="AUTOCOMMIT")
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "gm_test_{tag}"'))
        env["GROUPMOOD_DATABASE_URL"] = (
            make_url(TEST_DATABASE_URL).set(database=f"gm_test_{tag}").render_as_string(hide_password=False)
        )
    if TEST_QUEUE_URL:
        env["GROUPMOOD_QUEUE_URL"] = TEST_QUEUE_URL
        env["GROUPMOOD_QUEUE_NAME"] = f"gm-test-{tag}"
    try:
        yield env
    finally:
        if admin is not None:
            with admin.connect() as conn:
                conn.execute(text(f'DROP DATABASE IF EXISTS "gm_test_{tag}" WITH (FORCE)'))
            admin.dispose()
        if TEST_QUEUE_URL:
            import redis

            client = redis.Redis.from_url(TEST_QUEUE_URL)
            keys = list(client.scan_iter(match=f"*gm-test-{tag}*"))
            if keys:
                client.delete(*keys)
            client.close()


@pytest.fixture(autouse=True)
def backend(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, str]]:
    """This test's own database and queue (the environment reaches every process it starts)."""
    with fresh_backend() as env:
        for name, value in env.items():
            monkeypatch.setenv(name, value)
        yield env
