"""Log out in Chromium (the session row goes, the old cookie opens nothing), the origin rule for
state-changing requests, a job page without empty sections or stale notes, and the paged jobs
table. Against the app over HTTP with a real worker (embedded SQLite mode)."""

from __future__ import annotations

import re
from datetime import timedelta
from pathlib import Path
from typing import Any

import httpx
import pytest
from browser_session import admin_session, http_session, session_cookie
from service_env import ServiceEnv, wait_job, wait_until

from app.db import unit_of_work, utcnow
from app.models import Job
from app.services import dashboard as svc
from app.services.dashboard import LoginRequired, current_user

pytestmark = pytest.mark.slow


def session_alive(env: ServiceEnv, token: str) -> bool:
    """Whether the server still holds a session for this cookie value (read from the database)."""
    with unit_of_work(env.runtime.session_factory) as s:
        try:
            current_user(s, token, pepper=env.runtime.settings.secret_key)
        except LoginRequired:
            return False
        return True


def csrf_of(page: Any) -> str:
    return str(page.get_attribute('meta[name="csrf-token"]', "content"))


def test_log_out_in_chromium(browser: Any, denv: ServiceEnv, shots: Path) -> None:
    context, page, _ = admin_session(browser, denv)
    token, csrf = session_cookie(context), csrf_of(page)
    assert token and session_alive(denv, token)
    with page.expect_response(lambda r: r.url.endswith("/dashboard/logout")) as answer:
        page.click("header form.logout button")
    assert answer.value.status == 303  # not the 403 a null Origin used to get
    page.wait_for_url("**/dashboard/login")
    assert page.is_visible("#key") and page.locator("header nav").count() == 0
    assert session_cookie(context) is None
    page.screenshot(path=str(shots / "logged-out.png"))
    assert not session_alive(denv, token)  # revoked on the server, not only cleared
    page.goto(f"{denv.url}/dashboard/jobs")
    assert page.url.endswith("/dashboard/login")

    # the old cookie, put back into a browser, opens nothing
    replay = browser.new_context()
    replay.add_cookies([{"name": "cl_session", "value": token, "domain": "127.0.0.1",
                         "path": "/dashboard", "httpOnly": True, "sameSite": "Strict"}])
    other = replay.new_page()
    for path in ("/dashboard/jobs", "/dashboard/studios", "/dashboard/models"):
        other.goto(f"{denv.url}{path}")
        assert other.url.endswith("/dashboard/login"), path
    replay.close()
    # ... nor from any other client, on pages, streams, data or actions
    cookie = {"Cookie": f"cl_session={token}"}
    with httpx.Client(base_url=denv.url, headers=cookie, follow_redirects=False) as c:
        r = c.get("/dashboard/workers")
        assert r.status_code == 303 and r.headers["location"] == "/dashboard/login"
        assert c.get("/dashboard/events/jobs").status_code == 401
        r = c.post("/dashboard/api/jobs", json={"kind": "noop"}, headers={"X-CSRF-Token": csrf})
        assert r.status_code == 401, r.text
        r = c.post("/dashboard/logout", data={"csrf_token": csrf})  # nothing left to end
        assert r.status_code == 303 and r.headers["location"] == "/dashboard/login"
    context.close()


def test_cross_site_form_does_not_log_out(browser: Any, denv: ServiceEnv) -> None:
    """A page on another site posting the logout form (even with the right token) ends nothing:
    the SameSite=Strict cookie does not go with it."""
    context, page, _ = admin_session(browser, denv)
    token, csrf = session_cookie(context), csrf_of(page)
    assert token
    evil = context.new_page()
    evil.route("http://evil.test/**", lambda route: route.fulfill(
        content_type="text/html",
        body=f'<form method="post" action="{denv.url}/dashboard/logout">'
             f'<input name="csrf_token" value="{csrf}"><button id="go">go</button></form>'))
    evil.goto("http://evil.test/")
    with evil.expect_navigation():
        evil.click("#go")
    assert session_alive(denv, token)
    page.reload()
    assert page.url.endswith("/dashboard/jobs")
    context.close()


def test_origin_rule(denv: ServiceEnv) -> None:
    """Fetch Metadata decides when the browser sends it; Origin is the fallback; the CSRF token
    is needed in every case."""
    with http_session(denv) as (c, csrf):
        page = c.get("/dashboard/jobs")
        assert page.headers["referrer-policy"] == "same-origin"
        token = c.cookies["cl_session"]
        here = denv.url

        def act(**headers: str) -> httpx.Response:
            return c.post("/dashboard/api/jobs", json={"kind": "noop"},
                          headers={"X-CSRF-Token": csrf, **headers})

        for site in ("cross-site", "same-site", "none"):
            r = act(**{"Sec-Fetch-Site": site, "Origin": here})
            assert r.status_code == 403 and site in r.json()["detail"], (site, r.text)
        r = act(Origin="null")  # no Fetch Metadata: a null origin tells nothing
        assert r.status_code == 403 and "null" in r.json()["detail"]
        r = act(Origin="http://evil.example")
        assert r.status_code == 403 and "evil.example" in r.json()["detail"]
        # what Chromium sends for our own form under no-referrer, and for our own fetch()
        assert act(**{"Sec-Fetch-Site": "same-origin", "Origin": "null"}).status_code == 202
        assert act(**{"Sec-Fetch-Site": "same-origin", "Origin": here}).status_code == 202
        assert act(Origin=here).status_code == 202
        r = c.post("/dashboard/api/jobs", json={"kind": "noop"},
                   headers={"Sec-Fetch-Site": "same-origin"})
        assert r.status_code == 403 and "CSRF" in r.json()["detail"]

        # the logout form refused: a page that says why, and the session stays
        r = c.post("/dashboard/logout", data={"csrf_token": csrf},
                   headers={"Sec-Fetch-Site": "cross-site"})
        assert r.status_code == 403 and "text/html" in r.headers["content-type"]
        assert "Log out refused: cross-site request refused" in r.text
        r = c.post("/dashboard/logout", data={"csrf_token": "stale"},
                   headers={"Sec-Fetch-Site": "same-origin", "Origin": "null"})
        assert r.status_code == 403 and "CSRF token" in r.text
        assert session_alive(denv, token)
        r = c.post("/dashboard/logout", data={"csrf_token": csrf},
                   headers={"Sec-Fetch-Site": "same-origin", "Origin": "null"})
        assert r.status_code == 303 and r.headers["location"] == "/dashboard/login"
        assert not session_alive(denv, token)
        assert c.get("/dashboard/jobs").status_code == 303


def test_job_page_sections_follow_the_state(browser: Any, denv: ServiceEnv, shots: Path) -> None:
    context, page, _ = admin_session(browser, denv)
    csrf = csrf_of(page)

    def diagnostic(kind: str, **params: Any) -> str:
        return str(page.evaluate(
            """async ([csrf, body]) => (await (await fetch('/dashboard/api/jobs', {method: 'POST',
                 headers: {'Content-Type': 'application/json', 'X-CSRF-Token': csrf},
                 body: JSON.stringify(body)})).json()).id""",
            [csrf, {"kind": kind, "params": params}]))

    with denv.client(denv.admin_key) as api:
        # a succeeded job: no red "Error" section, empty or not
        done = diagnostic("noop")
        assert wait_job(api, done)["state"] == "succeeded"
        page.goto(f"{denv.url}/dashboard/jobs/{done}")
        page.wait_for_function("() => document.getElementById('job-result').textContent "
                               ".includes('worker')")  # the live stream has shown the job
        assert page.inner_text("#job-state") == "succeeded"
        assert not page.is_visible("#job-error-section") and not page.is_visible("pre.error")
        assert "Error" not in page.inner_text("main")
        page.screenshot(path=str(shots / "job-succeeded.png"), full_page=True)

        # a failed job shows its error
        studio = api.get("/v1/me").json()["studio_id"]
        with unit_of_work(denv.runtime.session_factory) as s:
            failed = Job(studio_id=studio, kind="sleep", state="failed", stage="failed",
                         params={"seconds": 1.0}, finished_at=utcnow(),
                         error={"code": "internal_error", "message": "the worker fell over"})
            s.add(failed)
            s.flush()
            failed_id = failed.id
        page.goto(f"{denv.url}/dashboard/jobs/{failed_id}")
        assert page.is_visible("#job-error-section")
        assert "the worker fell over" in page.inner_text("#job-error")

        # a running job cancelled: the note shows while the worker has not stopped, then goes
        running = diagnostic("sleep", seconds=30)
        wait_until(lambda: api.get(f"/v1/jobs/{running}").json()["state"] == "running", 30,
                   message="the sleep job to run")
        page.goto(f"{denv.url}/dashboard/jobs/{running}")
        page.wait_for_selector("#cancel:not([hidden])")
        page.evaluate("""() => {
            const note = document.getElementById('cancel-note');
            window.__noteShown = false;
            new MutationObserver(() => { if (!note.hidden) window.__noteShown = true; })
              .observe(note, {attributes: true});
        }""")
        with page.expect_response(lambda r: r.url.endswith("/cancel")) as answer:
            page.click("#cancel")
        assert answer.value.json()["state"] == "running"  # requested, not yet stopped
        page.wait_for_function("() => document.getElementById('job-state').textContent "
                               "=== 'cancelled'", timeout=20000)
        assert page.evaluate("() => window.__noteShown") is True
        assert not page.is_visible("#cancel-note")
        assert "Cancellation requested" not in page.inner_text("main")
        assert page.is_visible("#retry")
        page.screenshot(path=str(shots / "job-cancelled.png"), full_page=True)
    context.close()


def test_jobs_table_pages(browser: Any, denv: ServiceEnv, shots: Path) -> None:
    """123 jobs of one studio: three pages of 50, 50 and 23, each with its count, every job on
    exactly one page, and the live updates keep to the page."""
    with denv.client(denv.admin_key) as api:
        studio = api.post("/v1/studios", json={"name": "studio-many-jobs"}).json()["id"]
    now = utcnow()
    with unit_of_work(denv.runtime.session_factory) as s:
        made = []
        for i in range(123):
            at = now - timedelta(minutes=i)
            job = Job(studio_id=studio, kind="noop", state="succeeded", stage="done",
                      progress=1.0, params={}, created_at=at, updated_at=at, started_at=at,
                      finished_at=at)
            s.add(job)
            made.append(job)
        s.flush()
        ids = [j.id for j in made]  # newest first
    per_page = svc.JOBS_PER_PAGE
    assert per_page == 50

    context, page, _ = admin_session(browser, denv)
    page.goto(f"{denv.url}/dashboard/jobs?studio={studio}")
    seen: list[str] = []
    expected = [(1, 50, 1), (51, 100, 2), (101, 123, 3)]
    for number, (first, last, page_no) in enumerate(expected):
        # wait until the live stream has replaced the server-rendered rows
        page.evaluate("() => { document.querySelector('#job-rows tr').__server = true; }")
        page.wait_for_function(
            "() => !document.querySelector('#job-rows tr').__server", timeout=15000)
        assert page.inner_text("#job-count") == (
            f"Jobs {first}–{last} of 123 · page {page_no} of 3")
        rows = page.eval_on_selector_all("#job-rows tr", "rs => rs.map(r => r.dataset.job)")
        assert rows == ids[first - 1:last]
        seen += rows
        assert page.is_visible("#newer") == (page_no > 1)
        assert page.is_visible("#older") == (page_no < 3)
        if number == 1:
            page.screenshot(path=str(shots / "jobs-page-2.png"), full_page=True)
        if page_no < 3:
            page.click("#older")
            page.wait_for_url(re.compile(rf"page={page_no + 1}"))
            assert f"studio={studio}" in page.url  # the filter is kept
    assert sorted(seen) == sorted(ids) and len(seen) == len(set(seen))
    page.click("#newer")
    page.wait_for_url(re.compile("page=2"))
    context.close()

    with http_session(denv) as (c, _):
        for bad in ("0", "-1", "x", "99999999999999999999"):
            r = c.get("/dashboard/jobs", params={"page": bad})
            assert r.status_code == 422 and "page" in r.text, (bad, r.status_code)
        r = c.get("/dashboard/jobs", params={"studio": studio, "page": 9})  # past the end
        assert r.status_code == 200 and "Jobs 101–123 of 123 · page 3 of 3" in r.text
