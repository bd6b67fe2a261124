"""The admin dashboard in headless Chromium against the running app and a real worker: log in,
watch a job's progress bar move without a reload, cancel it, retry it, promote a version,
play a preview and check its canvas really draws, studios and keys, and a member key refused.
One screenshot per page goes to ci-artifacts/screenshots/."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx
import pytest
from browser_session import admin_session, login
from service_env import ServiceEnv, wait_until

pytestmark = pytest.mark.slow

BACKGROUND = (0x20, 0x24, 0x2C)  # the viewer's clear colour (viewer.js)
COUNT_DRAWN = """() => {
  const c = document.getElementById('canvas');
  const off = document.createElement('canvas');
  off.width = c.width; off.height = c.height;
  const g = off.getContext('2d');
  g.drawImage(c, 0, 0);
  const d = g.getImageData(0, 0, c.width, c.height).data;
  let drawn = 0, red = 0, blue = 0;
  for (let i = 0; i < d.length; i += 4) {
    const diff = Math.abs(d[i] - BG_R) + Math.abs(d[i + 1] - BG_G) + Math.abs(d[i + 2] - BG_B);
    if (diff > 40) drawn++;
    if (d[i] > 150 && d[i + 2] < 90) red++;
    if (d[i + 2] > 150 && d[i] < 90) blue++;
  }
  return {drawn, red, blue, total: d.length / 4};
}""".replace("BG_R", str(BACKGROUND[0])).replace(
    "BG_G", str(BACKGROUND[1])).replace("BG_B", str(BACKGROUND[2]))


def test_member_key_is_refused(browser: Any, denv: ServiceEnv, world: dict[str, Any],
                               shots: Path) -> None:
    context, page, _ = login(browser, denv, world["member"])
    assert page.url.endswith("/dashboard/login")
    assert "Admin keys only" in page.inner_text("#login-message")
    assert page.locator("nav").count() == 0 and page.locator("#job-rows").count() == 0
    assert not [c for c in context.cookies() if c["name"] == "cl_session"]
    page.screenshot(path=str(shots / "login-member-refused.png"))
    page.goto(f"{denv.url}/dashboard/models")
    assert page.url.endswith("/dashboard/login")
    context.close()
    with httpx.Client(base_url=denv.url, follow_redirects=False) as c:
        # the API's bearer keys open no dashboard page, member or admin
        r = c.get("/dashboard/jobs", headers={"Authorization": f"Bearer {world['member']}"})
        assert r.status_code == 303 and r.headers["location"] == "/dashboard/login"
        r = c.post("/dashboard/api/jobs", json={"kind": "noop"},
                   headers={"Authorization": f"Bearer {denv.admin_key}"})
        assert r.status_code == 401
        r = c.get("/dashboard/login")
        r = c.post("/dashboard/login", data={"key": world["member"],
                                             "csrf_token": r.cookies["cl_login_csrf"]})
        assert r.status_code == 403 and not r.cookies.get("cl_session")


def test_session_cookie_and_csrf(denv: ServiceEnv) -> None:
    with httpx.Client(base_url=denv.url, follow_redirects=False) as c:
        c.get("/dashboard/login")
        r = c.post("/dashboard/login", data={"key": denv.admin_key, "csrf_token": "wrong"})
        assert r.status_code == 403
        token = c.cookies["cl_login_csrf"]  # a refused form comes with a fresh token
        r = c.post("/dashboard/login", data={"key": denv.admin_key, "csrf_token": token})
        assert r.status_code == 303, r.text
        cookie = r.headers["set-cookie"].lower()
        assert "httponly" in cookie and "samesite=strict" in cookie and "path=/dashboard" in cookie
        assert denv.admin_key not in r.headers["location"]
        page = c.get("/dashboard/jobs")
        assert page.status_code == 200
        assert "script-src 'self'" in page.headers["content-security-policy"]
        csrf = page.text.split('name="csrf-token" content="', 1)[1].split('"', 1)[0]
        assert c.post("/dashboard/api/jobs", json={"kind": "noop"}).status_code == 403
        r = c.post("/dashboard/api/jobs", json={"kind": "noop"},
                   headers={"X-CSRF-Token": csrf, "Origin": "http://evil.example"})
        assert r.status_code == 403
        r = c.post("/dashboard/api/jobs", json={"kind": "noop"}, headers={"X-CSRF-Token": csrf})
        assert r.status_code == 202, r.text
        c.post("/dashboard/logout", data={"csrf_token": csrf})
        assert c.get("/dashboard/jobs").status_code == 303


def test_progress_moves_then_cancel_and_retry(browser: Any, denv: ServiceEnv,
                                              world: dict[str, Any], shots: Path) -> None:
    context, page, urls = admin_session(browser, denv)
    page.evaluate("() => { window.__noReload = true; }")
    page.click("details.diagnostic summary")
    page.select_option("#diagnostic select[name=kind]", "sleep")
    page.fill("#diagnostic input[name=seconds]", "12")
    page.click("#run-diagnostic")
    with denv.client(denv.admin_key) as api:
        job_id = wait_until(lambda: next((j["id"] for j in api.get(
            "/v1/jobs", params={"kind": "sleep"}).json()["items"]
            if j["state"] in ("queued", "running")), None), 30, message="the sleep job")
        bar = page.locator(f'tr[data-job="{job_id}"] progress')
        values: list[float] = []

        def moved_twice() -> bool:
            v = float(bar.evaluate("b => b.value")) if bar.count() else 0.0
            if not values or v > values[-1]:
                values.append(v)
            return len(values) >= 3 and values[0] < values[1] < values[2]

        wait_until(moved_twice, 30, 0.2, message="the progress bar to move twice")
        assert page.evaluate("() => window.__noReload") is True  # same document: no reload
        page.screenshot(path=str(shots / "jobs.png"))

        page.goto(f"{denv.url}/dashboard/jobs/{job_id}")
        page.wait_for_selector("#job-log li")
        page.click("#cancel")
        page.wait_for_function(
            "() => document.getElementById('job-state').textContent === 'cancelled'",
            timeout=20000)
        assert api.get(f"/v1/jobs/{job_id}").json()["state"] == "cancelled"
        page.wait_for_selector("#retry:not([hidden])")
        page.wait_for_function("() => [...document.querySelectorAll('#job-log li')]"
                               ".some(li => li.textContent.includes('cancel'))")
        page.screenshot(path=str(shots / "job.png"))
        page.click("#retry")
        page.wait_for_url(lambda url: "/dashboard/jobs/" in url and job_id not in url)
        new_id = page.url.rsplit("/", 1)[1]
        retried = api.get(f"/v1/jobs/{new_id}").json()
        assert retried["kind"] == "sleep"
        api.post(f"/v1/jobs/{new_id}/cancel")  # free the worker for the next tests
    assert not [u for u in urls if denv.admin_key in u]
    context.close()


def test_promote_a_version(browser: Any, denv: ServiceEnv, world: dict[str, Any],
                           shots: Path) -> None:
    context, page, _ = admin_session(browser, denv)
    page.goto(f"{denv.url}/dashboard/models")
    page.screenshot(path=str(shots / "models.png"))
    page.click("#models a:text('skirt')")
    page.wait_for_selector("section.version")
    assert page.locator(".curve polyline").count() == 2  # Fig. 3 for both versions
    page.click('button.promote[data-version="2"]')
    assert "from version 1 to version 2" in page.inner_text("#confirm-text")
    page.click("#confirm-yes")
    page.wait_for_selector('span[data-alias="production"]:text("v2")')
    audit = page.inner_text("#audit")
    assert "dashboard" in audit and "api" in audit
    page.screenshot(path=str(shots / "model.png"), full_page=True)
    with denv.client(world["key"]) as a:
        assert a.get("/v1/models/skirt").json()["aliases"] == {"production": 2}
    context.close()


def label(key: str) -> str:
    """How the dashboard names a key: ``cl_<prefix>_…`` (the prefix is the key's second part)."""
    return f"cl_{key.split('_')[1]}_…"


def test_audit_trail_names_keys_as_the_keys_page(browser: Any, denv: ServiceEnv,
                                                 world: dict[str, Any]) -> None:
    """The audit trail and the lineage name each key by what the keys page shows for it."""
    context, page, _ = admin_session(browser, denv)
    assert label(denv.admin_key) in page.inner_text("header")
    page.goto(f"{denv.url}/dashboard/models")
    page.click("#models a:text('skirt')")
    page.wait_for_selector("#audit")
    rows = page.eval_on_selector_all("#audit tbody tr", """rs => rs.map(r => ({
        via: r.cells[5].textContent.trim(), key: r.querySelector('td.key code').textContent}))""")
    assert {"via": "api", "key": label(world["key"])} in rows  # the API's alias change
    lineage = page.inner_text("section.version table.lineage")
    assert label(world["key"]) in lineage  # the key that trained the versions
    page.goto(f"{denv.url}/dashboard/studios")
    shown = page.eval_on_selector_all("table.keys tbody tr td:nth-child(3) code",
                                      "cs => cs.map(c => c.textContent)")
    assert rows and all(r["key"] in shown for r in rows), (rows, shown)
    context.close()


def test_preview_draws_the_mesh(browser: Any, denv: ServiceEnv, world: dict[str, Any],
                                shots: Path) -> None:
    context, page, _ = admin_session(browser, denv)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{denv.url}/dashboard/preview/results/{world['result']}")
    page.wait_for_function("() => window.__viewer && (window.__viewer.rendered > 10 || "
                           "window.__viewer.error)", timeout=30000)
    assert page.evaluate("() => window.__viewer.error") is None, errors
    assert page.evaluate("() => window.__viewer.frames") == 40
    assert page.is_enabled("#show-error") and page.is_visible("#legend")
    # the result's quality report, beside the viewer
    verdict = page.text_content("#quality .verdict")
    assert verdict in ("ok", "warning", "poor"), verdict
    assert "penetration" in (page.text_content("#quality table") or "")
    page.click("#play")  # pause, then scrub
    page.eval_on_selector(
        "#scrub", "s => { s.value = '20'; s.dispatchEvent(new Event('input')); }")
    page.wait_for_function("() => window.__viewer.frame === 20")
    page.wait_for_timeout(200)
    counts = page.evaluate(COUNT_DRAWN)
    assert counts["drawn"] > 0.02 * counts["total"], counts  # not a blank canvas
    assert counts["blue"] > 0, counts  # error colours (blue = small error)
    page.screenshot(path=str(shots / "preview-result.png"))
    page.uncheck("#show-error")
    page.wait_for_timeout(200)
    plain = page.evaluate(COUNT_DRAWN)
    assert plain["drawn"] > 0.02 * plain["total"] and plain["blue"] < counts["blue"]

    page.goto(f"{denv.url}/dashboard/datasets")
    page.wait_for_selector("img[alt^='first frame']")
    assert page.evaluate(
        "() => [...document.images].every(i => i.complete && i.naturalWidth > 0)")
    assert "Validation problems" in page.inner_text("main")
    page.screenshot(path=str(shots / "datasets.png"), full_page=True)
    page.goto(f"{denv.url}/dashboard/preview/sequences/{world['sequences'][0]['id']}")
    page.wait_for_function("() => window.__viewer && window.__viewer.rendered > 5",
                           timeout=30000)
    counts = page.evaluate(COUNT_DRAWN)
    assert counts["drawn"] > 0.01 * counts["total"], counts
    page.screenshot(path=str(shots / "preview-sequence.png"))
    assert not errors, errors
    context.close()


def test_workers_studios_and_keys(browser: Any, denv: ServiceEnv, world: dict[str, Any],
                                  shots: Path) -> None:
    context, page, _ = admin_session(browser, denv)
    page.goto(f"{denv.url}/dashboard/workers")
    assert page.locator("#workers tbody tr").count() >= 1
    assert "default" in page.inner_text("#queues")
    page.screenshot(path=str(shots / "workers.png"), full_page=True)

    page.goto(f"{denv.url}/dashboard/studios")
    page.fill("#studio-name", "studio-new")
    page.click("#new-studio button")
    page.wait_for_selector("section.studio h2:text('studio-new')")
    form = page.locator("section.studio", has_text="studio-new").locator("form.issue")
    form.locator("input[name=name]").fill("render-farm")
    form.locator("button").click()
    page.wait_for_selector("#new-key:not([hidden])")
    key = page.inner_text("#new-key-value")
    assert key.startswith("cl_")
    page.screenshot(path=str(shots / "studios.png"), full_page=True)
    with denv.client(key) as c:
        assert c.get("/v1/me").json()["role"] == "member"
    page.reload()
    assert key not in page.content()  # shown once
    row = page.locator("section.studio", has_text="studio-new").locator("tbody tr").first
    assert label(key) in row.inner_text()
    assert row.locator("td").nth(4).inner_text() != "—"  # "last used": the /v1/me above
    page.on("dialog", lambda d: d.accept())
    page.locator("section.studio", has_text="studio-new").locator("button.revoke").click()
    page.wait_for_selector("section.studio:has-text('studio-new') .badge.failed")
    with denv.client(key) as c:
        assert c.get("/v1/me").status_code == 401
    context.close()


MESHES = """() => {
  const out = [];
  window.__viewer.scene.traverse((o) => {
    if (!o.isMesh && !o.isPoints) return;
    out.push({name: o.name, points: Boolean(o.isPoints), visible: o.visible,
              count: o.geometry.attributes.position.count,
              triangles: o.geometry.index ? o.geometry.index.count / 3 : 0,
              transparent: o.material.transparent,
              positions: o.name === 'body' ? Array.from(o.geometry.attributes.position.array)
                                           : null});
  });
  return out;
}"""


def _place_result_without_body(denv: ServiceEnv, like: str) -> str:
    """A result row and its clothing only, as results made before results kept their body."""
    import shutil

    from app.db import unit_of_work
    from app.files import files_for
    from app.models import SynthesisResultRecord, new_id
    from app.services.synthesis import CLOTHING_FILE, result_key

    with unit_of_work(denv.runtime.session_factory) as s:
        model = s.get(SynthesisResultRecord, like)
        assert model is not None
        result = SynthesisResultRecord(studio_id=model.studio_id,
                                       model_version_id=model.model_version_id,
                                       job_id=new_id(), n_frames=model.n_frames,
                                       n_vertices=model.n_vertices, warnings=[])
        s.add(result)
        s.flush()
        source, target, result_id = (result_key(model, CLOTHING_FILE),
                                     result_key(result, CLOTHING_FILE), result.id)
    files = files_for(denv.runtime.settings)  # the folder's or the bucket's
    with files.tmp_dir() as tmp:
        shutil.copy(files.local(source), tmp / CLOTHING_FILE)
        files.put(target, tmp / CLOTHING_FILE)
    return result_id


def _show(page: Any, url: str, frame: int) -> list[dict[str, Any]]:
    """Open a preview, pause it at ``frame`` and return the scene's meshes."""
    page.goto(url)
    page.wait_for_function("() => window.__viewer && (window.__viewer.rendered > 5 || "
                           "window.__viewer.error)", timeout=30000)
    assert page.evaluate("() => window.__viewer.error") is None
    page.click("#play")  # pause, then scrub
    page.eval_on_selector(
        "#scrub", f"s => {{ s.value = '{frame}'; s.dispatchEvent(new Event('input')); }}")
    page.wait_for_function(f"() => window.__viewer.frame === {frame}")
    meshes: list[dict[str, Any]] = page.evaluate(MESHES)
    return meshes


def test_preview_draws_the_body_when_the_sequence_has_a_pose(
        browser: Any, denv: ServiceEnv, world: dict[str, Any], shots: Path) -> None:
    """A stored sequence (its body uploaded as pose parameters) and a result synthesized
    without asking for the body both show the posed body: a second, semi-transparent mesh with
    the body model's vertices and triangles at the sequence's positions; a result without a
    body mesh shows the clothing alone."""
    import numpy as np

    from clothlayer.body import load_body_model

    truth = world["generated"].sequences[0].body
    assert truth.vertices is None and truth.pose is not None  # the upload is a pose only
    model = load_body_model(truth.model)
    frame = 17
    posed = model.posed_vertices(truth.shape, truth.pose[frame:frame + 1],
                                 truth.translation[frame:frame + 1])[0]
    context, page, _ = admin_session(browser, denv)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    for kind, item in (("sequences", world["sequences"][0]["id"]),
                       ("results", world["result_without_body"])):
        meshes = _show(page, f"{denv.url}/dashboard/preview/{kind}/{item}", frame)
        assert sorted(m["name"] for m in meshes) == ["body", "clothing"], (kind, meshes)
        body = next(m for m in meshes if m["name"] == "body")
        assert not body["points"] and body["visible"] and body["transparent"], (kind, body)
        assert body["count"] == model.n_vertices, (kind, body["count"])
        assert body["triangles"] == len(model.faces), (kind, body["triangles"])
        drawn = np.asarray(body["positions"]).reshape(-1, 3)
        np.testing.assert_allclose(drawn, posed, atol=1e-5)  # float32 on the wire
        assert page.is_enabled("#show-body") and page.is_checked("#show-body")
        page.wait_for_timeout(200)
        with_body = page.evaluate(COUNT_DRAWN)
        page.screenshot(path=str(shots / f"preview-{kind}-body.png"))
        page.uncheck("#show-body")
        page.wait_for_function("() => { let v = null; window.__viewer.scene.traverse("
                               "(o) => { if (o.name === 'body') v = o.visible; }); "
                               "return v === false; }")
        page.wait_for_timeout(200)
        without = page.evaluate(COUNT_DRAWN)
        # the body's head, arms and legs stand out of the skirt: more of the canvas is drawn
        assert with_body["drawn"] > without["drawn"], (kind, with_body, without)

    bare = _place_result_without_body(denv, world["result"])
    meshes = _show(page, f"{denv.url}/dashboard/preview/results/{bare}", frame)
    assert [m["name"] for m in meshes] == ["clothing"], meshes
    assert not page.is_enabled("#show-body")
    assert "no body mesh" in (page.text_content("#viewer-notes") or "")
    assert not errors, errors
    context.close()
