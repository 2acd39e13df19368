"""Apply the Alembic migrations (``groupmood serve`` and ``worker`` do this on start)."""

from __future__ import annotations

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine

from app.resources import alembic_ini, migrations_dir


def alembic_config() -> Config:
    """The shipped ``alembic.ini`` with ``script_location`` set to the shipped scripts, wherever they are installed."""
    cfg = Config(str(alembic_ini()))
    cfg.set_main_option("script_location", str(migrations_dir()))
    return cfg


def upgrade(engine: Engine) -> None:
    cfg = alembic_config()
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, "head")
