"""Logging in to the dashboard from a fresh Chromium context, shared by the browser tests."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import httpx
from service_env import ServiceEnv


def login(browser: Any, env: ServiceEnv, key: str) -> tuple[Any, Any, list[str]]:
    """A fresh browser context logged in with ``key``; also every URL the page requested."""
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    urls: list[str] = []
    page.on("request", lambda r: urls.append(r.url))
    page.goto(f"{env.url}/dashboard/jobs")
    assert page.url.endswith("/dashboard/login")
    page.fill("#key", key)
    page.click("#login")
    page.wait_for_load_state()
    return context, page, urls


def admin_session(browser: Any, env: ServiceEnv) -> tuple[Any, Any, list[str]]:
    context, page, urls = login(browser, env, env.admin_key)
    assert page.url.endswith("/dashboard/jobs"), page.url
    return context, page, urls


def session_cookie(context: Any) -> str | None:
    """The ``cl_session`` cookie's value in a browser context (None when there is none)."""
    return next((c["value"] for c in context.cookies() if c["name"] == "cl_session"), None)


@contextmanager
def http_session(env: ServiceEnv, key: str | None = None) -> Iterator[tuple[httpx.Client, str]]:
    """An HTTP client logged in to the dashboard (like a browser without Fetch Metadata) and the
    session's CSRF token."""
    with httpx.Client(base_url=env.url, follow_redirects=False, timeout=60) as c:
        c.get("/dashboard/login")
        r = c.post("/dashboard/login", data={"key": key or env.admin_key,
                                             "csrf_token": c.cookies["cl_login_csrf"]})
        assert r.status_code == 303, r.text
        page = c.get("/dashboard/jobs")
        assert page.status_code == 200, page.text
        yield c, page.text.split('name="csrf-token" content="', 1)[1].split('"', 1)[0]
