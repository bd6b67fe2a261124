"""``clothlayer serve`` and ``clothlayer create-admin-key``: the service from the command line.

The service packages (``app``, ``workers``) import FastAPI, SQLAlchemy and Celery; they are
imported inside the commands so that the science library never depends on them.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def add_service_commands(subparsers: Any) -> None:
    """Register ``serve`` and ``create-admin-key`` on the ``clothlayer`` argparse CLI."""
    serve = subparsers.add_parser(
        "serve", help="run the whole service on this machine (API, worker, SQLite, local store)"
    )
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--data-dir", type=Path, default=None,
                       help="where the database, broker, uploads and models live "
                            "(default: $CLOTHLAYER_DATA_DIR or ./var)")
    serve.add_argument("--workers", type=int, default=1, help="Celery worker processes")
    serve.add_argument("--no-worker", action="store_true", help="run the API only")
    serve.set_defaults(func=serve_command)

    key = subparsers.add_parser("create-admin-key", help="create an admin API key (shown once)")
    key.add_argument("--studio", default="operators", help="the admins' own studio")
    key.add_argument("--data-dir", type=Path, default=None)
    key.set_defaults(func=admin_key_command)


def _prepare(data_dir: Path | None) -> Any:
    if data_dir is not None:
        os.environ["CLOTHLAYER_DATA_DIR"] = str(data_dir.resolve())
    from app.migrate import upgrade
    from app.runtime import get_runtime
    from workers.celery_app import prepare_broker

    runtime = get_runtime()
    upgrade(runtime.settings.resolved_database_url)
    prepare_broker(runtime.settings)  # before the API and the workers race to create it
    return runtime


def admin_key_command(args: argparse.Namespace) -> int:
    """Create the first (or another) admin key and print it."""
    from app.db import unit_of_work
    from app.services import auth

    runtime = _prepare(args.data_dir)
    with unit_of_work(runtime.session_factory) as session:
        issued = auth.bootstrap_admin(session, studio_name=args.studio,
                                      pepper=runtime.settings.secret_key)
    print(issued.secret)
    return 0


def serve_command(args: argparse.Namespace) -> int:
    """API (uvicorn) in this process, Celery workers as child processes; Ctrl-C stops all."""
    import uvicorn

    from app.db import unit_of_work
    from app.main import create_app
    from app.services import auth

    runtime = _prepare(args.data_dir)
    settings = runtime.settings
    with unit_of_work(runtime.session_factory) as session:
        issued = auth.bootstrap_admin(session, studio_name="operators",
                                      pepper=settings.secret_key)
    env = dict(os.environ)
    env["CLOTHLAYER_DATA_DIR"] = str(settings.data_dir.resolve())
    children: list[subprocess.Popen[bytes]] = []
    if not args.no_worker:
        for i in range(max(args.workers, 1)):
            children.append(subprocess.Popen(
                [sys.executable, "-m", "celery", "-A", "workers.celery_app", "worker",
                 "--pool=solo", "-Q", "default,synthesis,simulation", "--without-gossip",
                 "--without-mingle", "-n", f"embedded{i}@%h", "--loglevel=WARNING"],
                env=env,
            ))
    url = f"http://{args.host}:{args.port}"
    print(f"clothlayer is serving at {url}", flush=True)
    print(f"database: {settings.resolved_database_url}", flush=True)
    print(f"broker:   {settings.resolved_broker_url}", flush=True)
    print(f"admin key (shown once): {issued.secret}", flush=True)
    # uvicorn shuts down on SIGTERM and then re-raises it with the handler that was there
    # before: the default one would kill this process before the ``finally`` below stops the
    # workers, leaving them running. This one unwinds (SystemExit) so that it does.
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        uvicorn.run(create_app(runtime), host=args.host, port=args.port, log_level="warning")
    finally:
        for child in children:
            if child.poll() is None:
                child.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 15
        for child in children:
            try:
                child.wait(max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                child.kill()
    return 0


def _exit_on_sigterm(signum: int, _frame: Any) -> None:
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    """Standalone entry (``python -m clothlayer.cli_serve serve``) until the CLI hooks it in."""
    parser = argparse.ArgumentParser(prog="clothlayer")
    add_service_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
