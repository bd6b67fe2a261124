"""Sending job ids to the workers (Celery). The web layer never imports the tasks themselves."""

from __future__ import annotations

import logging
from typing import Protocol

from app.settings import Settings

logger = logging.getLogger("clothlayer.queue")


class JobQueue(Protocol):
    def send(self, job_id: str, queue: str) -> None: ...

    def ping(self) -> None: ...


class CeleryJobQueue:
    """Publishes ``clothlayer.run_job(job_id)`` on the configured broker."""

    def __init__(self, settings: Settings) -> None:
        from workers.celery_app import make_celery

        self.celery = make_celery(settings)

    def send(self, job_id: str, queue: str) -> None:
        from workers.celery_app import RUN_JOB_TASK

        self.celery.send_task(RUN_JOB_TASK, args=[job_id], queue=queue)
        logger.info("job sent", extra={"job_id": job_id, "queue": queue})

    def ping(self) -> None:
        with self.celery.connection_for_write() as conn:
            conn.ensure_connection(max_retries=1, timeout=2)

    def depth(self, queue: str) -> int | None:
        """Messages waiting in ``queue`` on the broker, when the transport can tell."""
        try:
            with self.celery.connection_for_read() as conn, conn.channel() as channel:
                return int(channel.queue_declare(queue=queue, passive=True).message_count)
        except Exception:
            return None
