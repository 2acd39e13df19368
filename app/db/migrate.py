"""Apply the Alembic migrations (``groupmood serve`` and ``worker`` do this on start)."""

from __future__ import annotations

import fcntl
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, text

from app.db.session import foreign_keys_off
from app.resources import alembic_ini, migrations_dir


def alembic_config() -> Config:
    """The shipped ``alembic.ini`` with ``script_location`` set to the shipped scripts, wherever they are installed."""
    cfg = Config(str(alembic_ini()))
    cfg.set_main_option("script_location", str(migrations_dir()))
    return cfg


#: PostgreSQL advisory lock key: web and worker processes starting together migrate one at a time
MIGRATION_LOCK = 0x67726F75


@contextmanager
def _sqlite_file_lock(engine: Engine) -> Iterator[None]:
    """SQLite runs DDL outside the transaction: processes starting together take turns by a lock file."""
    database = engine.url.database if engine.dialect.name == "sqlite" else None
    if not database or database == ":memory:":
        yield
        return
    with open(f"{database}.migrate-lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def upgrade(engine: Engine, revision: str = "head") -> None:
    _migrate(engine, lambda cfg: command.upgrade(cfg, revision))


def downgrade(engine: Engine, revision: str) -> None:
    """Back to ``revision`` (for an operator undoing an upgrade; every row a user had is kept)."""
    _migrate(engine, lambda cfg: command.downgrade(cfg, revision))


def _migrate(engine: Engine, run: Callable[[Config], None]) -> None:
    cfg = alembic_config()
    with _sqlite_file_lock(engine), engine.connect() as conn, foreign_keys_off(conn), conn.begin():
        if conn.dialect.name == "postgresql":  # held until this transaction (the whole migration) ends
            conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": MIGRATION_LOCK})
        cfg.attributes["connection"] = conn
        run(cfg)
