"""The Celery application, configured from :class:`app.settings.Settings`.

Messages carry job ids only, as JSON. Tasks are acknowledged late and rejected (so re-delivered)
when the worker process dies; the job row, not a result backend, is the truth, so results are
ignored. Three queues: ``synthesis`` (short, latency-sensitive), ``default`` (ingest, training)
and ``simulation`` (cloth simulation jobs, which hold a worker for minutes to hours).
"""

from __future__ import annotations

from typing import Any

from celery import Celery

from app.settings import Settings, get_settings

RUN_JOB_TASK = "clothlayer.run_job"
QUEUES = ("default", "synthesis", "simulation")


def make_celery(settings: Settings) -> Celery:
    app = Celery("clothlayer", broker=settings.resolved_broker_url, include=["workers.tasks"])
    transport_options: dict[str, Any] = {}
    if settings.resolved_broker_url.startswith("redis"):
        transport_options["visibility_timeout"] = settings.broker_visibility_timeout
        if settings.broker_key_prefix:
            transport_options["global_keyprefix"] = settings.broker_key_prefix
    app.conf.update(
        task_serializer="json",
        accept_content=["json"],
        result_serializer="json",
        task_ignore_result=True,
        result_backend=None,
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        broker_connection_retry_on_startup=True,
        broker_transport_options=transport_options,
        task_default_queue="default",
        task_create_missing_queues=True,
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        broker_pool_limit=10,
        # A message published while the broker is briefly away is retried, not lost.
        task_publish_retry=True,
        task_publish_retry_policy={"max_retries": 3, "interval_start": 0.2, "interval_step": 0.5},
    )
    return app


def prepare_broker(settings: Settings) -> None:
    """Create the embedded broker's tables and :data:`QUEUES` once, before the API and the
    workers first open it (``sqla+`` brokers only; Redis needs nothing).

    kombu's SQLAlchemy transport creates its tables and a queue's row on first use, in every
    process; the API publishing and a worker consuming at the same moment both inserted the
    row, and the worker died at startup (``IntegrityError: UNIQUE constraint failed:
    kombu_queue.name``, seen in the S3 store's test on the SQLite broker). Once the rows
    exist, every process finds them.
    """
    if not settings.resolved_broker_url.startswith("sqla+"):
        return
    with make_celery(settings).connection_for_write() as conn, conn.channel() as channel:
        for queue in QUEUES:
            channel.queue_declare(queue=queue)


celery_app = make_celery(get_settings())
