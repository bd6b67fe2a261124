"""The embedded (SQLite) broker is prepared once, before the API and the workers open it."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from app.settings import Settings
from workers.celery_app import QUEUES, prepare_broker


def test_the_embedded_broker_holds_every_queue_before_anything_opens_it(tmp_path: Path) -> None:
    """kombu's SQLAlchemy transport inserts a queue's row on first use in every process; the
    API and a worker doing it at once collided (the worker died on a UNIQUE constraint), so
    the rows are made first, and making them again changes nothing."""
    settings = Settings(data_dir=tmp_path)
    assert settings.resolved_broker_url.startswith("sqla+sqlite")
    for _ in range(2):  # idempotent: serve and every admin command prepare it
        prepare_broker(settings)
        with sqlite3.connect(tmp_path / "broker.sqlite") as db:
            names = [row[0] for row in db.execute("SELECT name FROM kombu_queue")]
        assert sorted(names) == sorted(QUEUES)


def test_a_redis_broker_is_left_alone(tmp_path: Path) -> None:
    prepare_broker(Settings(data_dir=tmp_path, broker_url="redis://127.0.0.1:1/0"))
    assert not (tmp_path / "broker.sqlite").exists()
