"""The task queue: Huey, embedded (SQLite file) by default, Redis by setting. It carries job ids
only; the job ledger in the app database is the source of truth."""

from __future__ import annotations

from dataclasses import dataclass

from huey import Huey, RedisHuey, SqliteHuey
from huey.api import TaskWrapper

from app.settings import Settings


@dataclass(frozen=True)
class Queue:
    huey: Huey
    analyze_job: TaskWrapper
    adapt_site: TaskWrapper

    def enqueue(self, job_id: int) -> None:
        """An analysis job (``job`` table)."""
        self.analyze_job(job_id)

    def enqueue_adaptation(self, adaptation_id: int) -> None:
        """A site adaptation (``adaptation`` table)."""
        self.adapt_site(adaptation_id)


def make_queue(settings: Settings) -> Queue:
    if settings.queue_url.startswith(("redis://", "rediss://")):
        huey: Huey = RedisHuey(settings.queue_name, url=settings.queue_url)
    else:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        huey = SqliteHuey(settings.queue_name, filename=str(settings.data_dir / "queue.db"), results=False)

    @huey.task(name="analyze_job")
    def analyze_job(job_id: int) -> None:
        from app.worker.jobs import run_job
        from app.worker.runtime import current

        run_job(current(), job_id)

    @huey.task(name="adapt_site")
    def adapt_site(adaptation_id: int) -> None:
        from app.worker.adapt_job import run_adaptation
        from app.worker.runtime import current

        run_adaptation(current(), adaptation_id)

    return Queue(huey, analyze_job, adapt_site)
