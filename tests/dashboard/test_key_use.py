"""A key's "last used" (shown on the dashboard's keys page): written when the key authenticates,
at most once per :data:`app.services.auth.KEY_USE_RESOLUTION`, after the request's transaction
and outside it, on both backends."""

from __future__ import annotations

import re
from collections.abc import Iterator
from datetime import datetime, timedelta

import pytest
from browser_session import http_session
from service_env import ServiceEnv, service_env
from sqlalchemy import select, text

from app.db import unit_of_work
from app.models import ApiKey
from app.repositories import studios as studios_repo
from app.services import auth


@pytest.fixture(scope="module", params=["sqlite", "postgres"])
def kenv(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
         ) -> Iterator[ServiceEnv]:
    with service_env(request.param, tmp_path_factory.mktemp(f"keys-{request.param}")) as env:
        yield env


def last_used(env: ServiceEnv, key: str) -> datetime | None:
    """Read from the database directly (any API call would itself use a key)."""
    with env.runtime.read_session_factory() as s:
        row = s.scalars(select(ApiKey).where(ApiKey.prefix == key.split("_")[1])).one()
        return row.last_used_at


def test_written_when_the_key_authenticates_then_throttled(kenv: ServiceEnv) -> None:
    key = kenv.new_studio("studio-used")
    assert last_used(kenv, key) is None  # issued, never used
    with kenv.client(key) as c:
        assert c.get("/v1/me").status_code == 200
        first = last_used(kenv, key)
        assert first is not None
        assert c.get("/v1/jobs").status_code == 200
        assert last_used(kenv, key) == first  # the second use within a minute writes nothing
    with kenv.client("cl_nope_nope") as c:
        assert c.get("/v1/me").status_code == 401
    # the interval, with explicit clocks: within it nothing changes, after it the time moves
    for offset, moves in ((30, False), (61, True)):
        now = first + timedelta(seconds=offset)
        with unit_of_work(kenv.runtime.session_factory) as s:
            row = s.scalars(select(ApiKey).where(ApiKey.prefix == key.split("_")[1])).one()
            studios_repo.record_key_use(s, row, now, auth.KEY_USE_RESOLUTION)
        assert last_used(kenv, key) == (now if moves else first), offset


@pytest.mark.parametrize("factory", ["session_factory", "read_session_factory"])
def test_outside_the_request_transaction(kenv: ServiceEnv, factory: str) -> None:
    """While a request that authenticated is still open, the key's row is neither written nor
    locked (PostgreSQL: another transaction can lock it at once; SQLite: a read-only request
    takes no write lock, so another writer commits meanwhile); the time lands at commit."""
    key = kenv.new_studio(f"studio-open-{factory}")
    pepper = kenv.runtime.settings.secret_key
    with getattr(kenv.runtime, factory)() as s:
        principal = auth.authenticate(s, key, pepper=pepper)
        assert auth.list_keys(s, principal)  # the request's transaction goes on reading
        assert last_used(kenv, key) is None  # nothing written inside the request
        if kenv.backend == "postgres":
            with kenv.runtime.engine.connect() as other:
                other.execute(text("SELECT id FROM api_keys WHERE id = :id FOR UPDATE NOWAIT"),
                              {"id": principal.key_id})
                other.rollback()
        elif factory == "read_session_factory":
            with unit_of_work(kenv.runtime.session_factory) as w:
                studios_repo.add_studio(w, "written-meanwhile")
        s.commit()
    assert last_used(kenv, key) is not None


def test_keys_page_shows_last_used(kenv: ServiceEnv) -> None:
    key = kenv.new_studio("studio-shown")
    with kenv.runtime.read_session_factory() as s:
        key_id = s.scalars(select(ApiKey.id).where(ApiKey.prefix == key.split("_")[1])).one()
    with http_session(kenv) as (c, _):

        def cell() -> str:
            page = c.get("/dashboard/studios").text
            row = re.search(rf'<tr data-key="{key_id}">(.*?)</tr>', page, re.S)
            assert row, page
            return re.findall(r"<td>(.*?)</td>", row.group(1), re.S)[4]  # "Last used"

        assert cell() == "—"
        with kenv.client(key) as api:
            assert api.get("/v1/me").status_code == 200
        used = last_used(kenv, key)
        assert used is not None and cell() == used.strftime("%Y-%m-%d %H:%M")


def test_dashboard_login_counts_as_a_use(kenv: ServiceEnv) -> None:
    with kenv.client(kenv.admin_key) as a:
        studio = a.post("/v1/studios", json={"name": "studio-admin-login"}).json()
        issued = a.post(f"/v1/studios/{studio['id']}/keys",
                        json={"name": "ops", "role": "admin"}).json()
    assert last_used(kenv, issued["key"]) is None
    with http_session(kenv, issued["key"]):
        pass
    assert last_used(kenv, issued["key"]) is not None
