"""Jobs: the database row is the truth; the broker only carries the job id.

Lifecycle ``queued → running → succeeded | failed | cancelled``. A worker *claims* a job with a
conditional update (queued, or running with an expired lease), which makes tasks idempotent: a
duplicate or re-delivered message for a finished or live job is a no-op. While it runs, the worker
renews a lease; a job whose lease lapses (the worker died) is put back in the queue by the
reaper, which also re-sends queued jobs whose message was lost. Cancellation is cooperative: the
flag is read by :meth:`JobContext.should_stop`, which the work calls often.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import timedelta
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from app import metrics
from app.db import on_commit, unit_of_work, utcnow
from app.errors import AppError, Conflict, InvalidRequest, NotFound
from app.models import Job, JobLogLine
from app.queue import JobQueue
from app.repositories import jobs as repo
from app.repositories.scope import Scope
from app.settings import Settings

logger = logging.getLogger("clothlayer.jobs")

#: Job kinds and the queue they go to. ``noop`` and ``sleep`` are diagnostic jobs for operators
#: (is a worker there? does cancellation work?), not test fakes.
KIND_QUEUES = {
    "noop": "default",
    "sleep": "default",
    "ingest": "default",
    "train": "default",
    "simulate": "simulation",  # minutes to hours a sequence: kept off ingest and training
    "synthesize": "synthesis",
}
DIAGNOSTIC_KINDS = ("noop", "sleep")


class JobCancelled(Exception):
    """Raised inside a job's work when cancellation was requested."""


class JobLost(Exception):
    """This worker no longer holds the job (its lease lapsed and another attempt took it)."""


# --- creating and reading ------

def create_job(
    session: Session, queue: JobQueue, *, studio_id: str, kind: str, params: dict[str, Any]
) -> Job:
    """Add a queued job; its message is sent only once the caller's transaction commits."""
    if kind not in KIND_QUEUES:
        raise InvalidRequest(f"unknown job kind {kind!r}")
    now = utcnow()
    job = repo.add_job(session, Job(
        studio_id=studio_id, kind=kind, params=params, queue=KIND_QUEUES[kind],
        created_at=now, updated_at=now, enqueued_at=now,
    ))
    job_id, queue_name = job.id, job.queue
    on_commit(session, lambda: queue.send(job_id, queue_name))
    metrics.JOBS_CREATED.labels(kind=kind).inc()
    return job


def create_diagnostic_job(
    session: Session, queue: JobQueue, scope: Scope, kind: str, params: dict[str, Any]
) -> Job:
    if kind not in DIAGNOSTIC_KINDS:
        raise InvalidRequest(
            f"kind {kind!r} cannot be created directly; use its endpoint "
            f"(diagnostic kinds: {', '.join(DIAGNOSTIC_KINDS)})"
        )
    if kind == "sleep":
        seconds = params.get("seconds", 1.0)
        if not isinstance(seconds, int | float) or not 0 <= seconds <= 3600:
            raise InvalidRequest("sleep.seconds must be a number between 0 and 3600")
        params = {"seconds": float(seconds)}
    else:
        params = {}
    return create_job(session, queue, studio_id=scope.studio_id, kind=kind, params=params)


def get_job(session: Session, scope: Scope, job_id: str) -> Job:
    job = repo.get_job(session, scope, job_id)
    if job is None:
        raise NotFound(f"no job {job_id!r}")
    return job


def list_jobs(session: Session, scope: Scope, **filters: Any) -> list[Job]:
    return repo.list_jobs(session, scope, **filters)


def job_log(session: Session, job_id: str, after_id: int = 0) -> list[JobLogLine]:
    return repo.log_lines(session, job_id, after_id)


def cancel_job(session: Session, scope: Scope, job_id: str) -> Job:
    """Queued jobs are cancelled at once; running ones stop at their next check."""
    job = get_job(session, scope, job_id)
    if job.state in repo.FINISHED:
        raise Conflict(f"job {job_id} has already {job.state}")
    now = utcnow()
    if job.state == "queued":
        repo.finish(session, job_id, worker=None, state="cancelled", now=now)
    else:
        repo.request_cancel(session, job_id, now)
    repo.add_log(session, job_id, "cancellation requested", "info", now)
    session.flush()
    session.refresh(job)
    return job


def wait_for_job(
    factory: sessionmaker[Session], job_id: str, timeout: float, poll: float = 0.02
) -> Job:
    """Poll until the job is finished or ``timeout`` passes; return its latest row."""
    deadline = time.monotonic() + timeout
    delay = poll
    while True:
        with factory() as session:
            job = repo.refresh_job(session, job_id)
            if job is None:
                raise NotFound(f"no job {job_id!r}")
            session.expunge(job)
        if job.state in repo.FINISHED or time.monotonic() >= deadline:
            return job
        time.sleep(delay)
        delay = min(delay * 1.5, 0.25)


# --- running ------

@dataclass
class JobContext:
    """What a job's work sees: its parameters, and progress / log / cancellation hooks.

    Every write goes through its own short transaction so that progress is visible while the
    job's own unit of work is still open.
    """

    job_id: str
    studio_id: str
    kind: str
    params: dict[str, Any]
    attempt: int
    worker: str
    factory: sessionmaker[Session]
    settings: Settings
    runtime: Any = None
    _last_progress: float = field(default=0.0, repr=False)
    _last_check: float = field(default=0.0, repr=False)
    _stop: bool = field(default=False, repr=False)
    lost: bool = field(default=False, repr=False)

    def progress(self, stage: str, fraction: float, *, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_progress < 0.2:
            return
        self._last_progress = now
        fraction = min(max(float(fraction), 0.0), 1.0)
        with unit_of_work(self.factory) as session:
            ok = repo.update_running(
                session, self.job_id, worker=self.worker, now=utcnow(), stage=stage,
                progress=fraction,
            )
        if not ok:
            self.lost = True

    def log(self, message: str, level: str = "info") -> None:
        with unit_of_work(self.factory) as session:
            repo.add_log(session, self.job_id, message, level, utcnow())
        logger.info(message, extra={"job_id": self.job_id})

    def should_stop(self) -> bool:
        """True once cancellation is requested or the job was taken from this worker."""
        if self._stop or self.lost:
            return True
        now = time.monotonic()
        if now - self._last_check < 0.2:
            return False
        self._last_check = now
        with self.reading() as session:
            self._stop = repo.is_cancel_requested(session, self.job_id)
        return self._stop or self.lost

    @contextlib.contextmanager
    def reading(self) -> Iterator[Session]:
        """A short read-only session for the work phase (no transaction is held while working)."""
        session = self.runtime.read_session_factory() if self.runtime else self.factory()
        try:
            yield session
        finally:
            session.rollback()
            session.close()

    def check(self) -> None:
        """Raise :class:`JobCancelled` (or :class:`JobLost`) when the work must stop."""
        if self.should_stop():
            if self.lost:
                raise JobLost(self.job_id)
            raise JobCancelled(self.job_id)


#: The work of a job kind runs with no database transaction open (training may take an hour:
#: no lock, no idle transaction, and on SQLite progress writes must not wait for it). It returns
#: a *recorder*, called in the job's one unit of work together with the final state change.
Recorder = Callable[[Session], dict[str, Any]]
Handler = Callable[[JobContext], Recorder]
_HANDLERS: dict[str, Handler] = {}


def handler(kind: str) -> Callable[[Handler], Handler]:
    """Register the work of a job kind (called by the service modules that own the kind)."""

    def register(fn: Handler) -> Handler:
        _HANDLERS[kind] = fn
        return fn

    return register


def worker_token() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class _Heartbeat(threading.Thread):
    """Renews the job's lease while its work runs, even inside long library calls."""

    def __init__(self, ctx: JobContext) -> None:
        super().__init__(name=f"heartbeat-{ctx.job_id}", daemon=True)
        self.ctx = ctx
        self.stopped = threading.Event()

    def run(self) -> None:
        s = self.ctx.settings
        while not self.stopped.wait(s.job_heartbeat_seconds):
            try:
                with unit_of_work(self.ctx.factory) as session:
                    now = utcnow()
                    ok = repo.update_running(
                        session, self.ctx.job_id, worker=self.ctx.worker, now=now,
                        lease_expires_at=now + timedelta(seconds=s.job_lease_seconds),
                    )
                if not ok:
                    self.ctx.lost = True
                    return
            except Exception:
                logger.exception("heartbeat failed", extra={"job_id": self.ctx.job_id})


def run_job(runtime: Any, job_id: str) -> str:
    """Claim and run one job; return what happened (for logs). Safe to call for any message."""
    from app.services import job_handlers  # noqa: F401  (registers the kinds)

    settings: Settings = runtime.settings
    factory: sessionmaker[Session] = runtime.session_factory
    token = worker_token()
    with unit_of_work(factory) as session:
        now = utcnow()
        claimed = repo.claim(
            session, job_id, worker=token, now=now,
            lease_until=now + timedelta(seconds=settings.job_lease_seconds),
            max_attempts=settings.job_max_attempts,
        )
        job = repo.refresh_job(session, job_id)
        if job is None:
            return "unknown job"
        if not claimed:
            return f"not claimed (state {job.state})"
        ctx = JobContext(
            job_id=job.id, studio_id=job.studio_id, kind=job.kind, params=dict(job.params),
            attempt=job.attempts, worker=token, factory=factory, settings=settings,
            runtime=runtime,
        )
        repo.add_log(session, job.id, f"attempt {job.attempts} started on {token}", "info", now)
    metrics.JOBS_STARTED.labels(kind=ctx.kind).inc()
    started = time.monotonic()
    beat = _Heartbeat(ctx)
    beat.start()
    outcome = "failed"
    try:
        work = _HANDLERS.get(ctx.kind)
        if work is None:
            raise InvalidRequest(f"no handler for job kind {ctx.kind!r}")
        try:
            record = work(ctx)
            with unit_of_work(factory) as session:
                result = record(session)
                if ctx.lost or not repo.finish(
                    session, job_id, worker=token, state="succeeded", now=utcnow(),
                    result=result,
                ):
                    raise JobLost(job_id)
                repo.add_log(session, job_id, "succeeded", "info", utcnow())
            outcome = "succeeded"
        except JobCancelled:
            _finish(factory, job_id, token, "cancelled", None, "cancelled")
            outcome = "cancelled"
        except JobLost:
            outcome = "lost"
            logger.warning("job taken over by another attempt", extra={"job_id": job_id})
        except Exception as exc:  # the job fails; the error is recorded for the caller
            error = error_detail(exc)
            _finish(factory, job_id, token, "failed", error, f"failed: {error['message']}")
            if not isinstance(exc, AppError | ValueError):
                logger.exception("job failed", extra={"job_id": job_id})
    finally:
        beat.stopped.set()
        metrics.JOBS_FINISHED.labels(kind=ctx.kind, state=outcome).inc()
        metrics.JOB_DURATION.labels(kind=ctx.kind).observe(time.monotonic() - started)
    return outcome


def _finish(
    factory: sessionmaker[Session], job_id: str, token: str, state: str,
    error: dict[str, Any] | None, line: str,
) -> None:
    with unit_of_work(factory) as session:
        if repo.finish(session, job_id, worker=token, state=state, now=utcnow(), error=error):
            repo.add_log(session, job_id, line, "error" if state == "failed" else "info", utcnow())


def error_detail(exc: BaseException) -> dict[str, Any]:
    """A JSON-ready description of why a job failed (the core's errors keep file/frame/...)."""
    to_dict = getattr(exc, "to_dict", None)
    if callable(to_dict):
        detail = dict(to_dict())
        return {"code": "invalid_data", "type": type(exc).__name__, **detail}
    if isinstance(exc, AppError):
        if isinstance(exc.detail, dict):
            return {"message": str(exc.detail.get("message", exc.code)), **exc.detail,
                    "code": exc.code, "type": type(exc).__name__}
        return {"code": exc.code, "type": type(exc).__name__, "message": str(exc.detail)}
    return {
        "code": "internal_error", "type": type(exc).__name__, "message": str(exc),
        "trace": traceback.format_exception_only(exc)[-1].strip(),
    }


def public_error(error: dict[str, Any]) -> dict[str, Any]:
    """A failed job's error as an HTTP ``detail`` (without the internal bookkeeping keys)."""
    return {k: v for k, v in error.items() if k not in ("code", "type", "trace")}


# --- the reaper ------

def reap(runtime: Any) -> dict[str, int]:
    """Re-send lost queued jobs, requeue jobs whose worker died, finish cancelled queued ones."""
    settings: Settings = runtime.settings
    factory: sessionmaker[Session] = runtime.session_factory
    counts = {"resent": 0, "requeued": 0, "failed": 0, "cancelled": 0}
    now = utcnow()
    with unit_of_work(factory) as session:
        for job in repo.cancelled_queued(session):
            repo.finish(session, job.id, worker=None, state="cancelled", now=now)
            counts["cancelled"] += 1
        for job in repo.dead_running(session, now):
            if job.cancel_requested:
                repo.finish(session, job.id, worker=None, state="cancelled", now=now)
                counts["cancelled"] += 1
            elif job.attempts >= settings.job_max_attempts:
                repo.finish(session, job.id, worker=None, state="failed", now=now, error={
                    "code": "worker_lost",
                    "message": f"the worker died {job.attempts} times running this job",
                })
                counts["failed"] += 1
            else:
                job.state, job.worker, job.lease_expires_at = "queued", None, None
                job.stage, job.enqueued_at = "requeued", now
                repo.add_log(session, job.id, "worker lost; job requeued", "warning", now)
                _send_after_commit(session, runtime.queue, job)
                counts["requeued"] += 1
        older = now - timedelta(seconds=settings.job_requeue_after_seconds)
        for job in repo.lost_queued(session, older):
            job.enqueued_at = now
            _send_after_commit(session, runtime.queue, job)
            counts["resent"] += 1
    if any(counts.values()):
        logger.info("reaper", extra={"counts": counts})
    return counts


def _send_after_commit(session: Session, queue: JobQueue, job: Job) -> None:
    job_id, queue_name = job.id, job.queue
    on_commit(session, lambda: queue.send(job_id, queue_name))


class Reaper(threading.Thread):
    """Runs :func:`reap` (and upload expiry) every ``reaper_interval_seconds``."""

    def __init__(self, runtime: Any, extra: list[Callable[[], Any]] | None = None) -> None:
        super().__init__(name="clothlayer-reaper", daemon=True)
        self.runtime = runtime
        self.extra = extra or []
        self.stopped = threading.Event()

    def run(self) -> None:
        interval = self.runtime.settings.reaper_interval_seconds
        while not self.stopped.wait(interval):
            try:
                reap(self.runtime)
                for fn in self.extra:
                    fn()
            except Exception:
                logger.exception("reaper pass failed")
