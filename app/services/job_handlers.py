"""The work behind each job kind; importing this module registers them all."""

from __future__ import annotations

import time

from app.services.jobs import JobContext, Recorder, handler


@handler("noop")
def _noop(ctx: JobContext) -> Recorder:
    """Diagnostic: proves a worker takes jobs from the queue and writes to the database."""
    ctx.progress("noop", 1.0, force=True)
    return lambda session: {"worker": ctx.worker}


@handler("sleep")
def _sleep(ctx: JobContext) -> Recorder:
    """Diagnostic: holds a worker for ``seconds``, reporting progress; stops when cancelled."""
    seconds = float(ctx.params.get("seconds", 1.0))
    start = time.monotonic()
    while (elapsed := time.monotonic() - start) < seconds:
        ctx.check()
        ctx.progress("sleeping", elapsed / seconds if seconds else 1.0)
        time.sleep(min(0.05, seconds - elapsed))
    return lambda session: {"slept": seconds, "attempt": ctx.attempt}


def _register_domain_handlers() -> None:
    # The domain modules register their own kinds (ingest, train, synthesize, simulate).
    from app.services import datasets, simulation, synthesis, training  # noqa: F401


_register_domain_handlers()
