"""Celery tasks: thin. They take a job id, and the job service does the rest (claim, run,
record). Re-delivered and duplicate messages are harmless: the claim makes ``run_job``
idempotent."""

from __future__ import annotations

import logging
import os
from typing import Any

from celery import signals

from app.logs import configure_logging, job_id_var
from app.runtime import get_runtime
from app.services import jobs
from workers.celery_app import RUN_JOB_TASK, celery_app

logger = logging.getLogger("clothlayer.worker")
_reaper: jobs.Reaper | None = None


@celery_app.task(name=RUN_JOB_TASK, acks_late=True, reject_on_worker_lost=True,
                 ignore_result=True)
def run_job(job_id: str) -> str:
    token = job_id_var.set(job_id)
    try:
        outcome = jobs.run_job(get_runtime(), job_id)
        logger.info("task done", extra={"job_id": job_id, "outcome": outcome})
        return outcome
    finally:
        job_id_var.reset(token)


def _core_environment() -> None:
    """Point the science core's caches at the configured folders before it is imported."""
    s = get_runtime().settings
    if s.anny_cache_dir is not None:
        os.environ.setdefault("ANNY_CACHE_DIR", str(s.anny_cache_dir))
    if s.warp_cache_path is not None:
        os.environ.setdefault("WARP_CACHE_PATH", str(s.warp_cache_path))


@signals.worker_process_init.connect
def _init_process(**_kwargs: Any) -> None:
    # A forked pool child must not reuse the parent's database connections.
    get_runtime().engine.dispose(close=False)


@signals.worker_ready.connect
def _start_reaper(**_kwargs: Any) -> None:
    global _reaper
    s = get_runtime().settings
    configure_logging(s.log_level, s.log_json)
    _core_environment()
    if _reaper is None and s.reaper_interval_seconds > 0:
        from app.db import unit_of_work
        from app.services import uploads

        def expire() -> None:
            with unit_of_work(get_runtime().session_factory) as session:
                uploads.expire_uploads(session, s)
            get_runtime().store.clean_staging(older_than_seconds=24 * 3600)

        _reaper = jobs.Reaper(get_runtime(), extra=[expire])
        _reaper.start()
