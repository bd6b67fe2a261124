"""Fixtures for the dashboard's browser tests: the service with a real worker (embedded SQLite
mode), a trained model with two versions, a synthesis result with ground truth, and headless
Chromium driven by Playwright."""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "app"))

from service_env import ServiceEnv, service_env, upload_bytes, wait_job

ROOT = Path(__file__).resolve().parents[2]
SCREENSHOTS = Path(os.environ.get("CLOTHLAYER_SCREENSHOTS", ROOT / "ci-artifacts" / "screenshots"))
CHROMIUM = os.environ.get("CLOTHLAYER_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
    # WebGL without a GPU: SwiftShader, so that three.js really draws
    "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]
TOPOLOGY = "notoes_collapse10pc"
CONFIG = {"n_components": 8, "max_iterations": 60}
@pytest.fixture(scope="module")
def denv(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServiceEnv]:
    with service_env("sqlite", tmp_path_factory.mktemp("dashboard")) as env:
        env.start_worker()
        yield env


@pytest.fixture(scope="module")
def world(denv: ServiceEnv, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A studio with a dataset (and a refused ingest), model ``skirt`` v1 (production) and v2,
    and two synthesis results whose motion is a stored sequence (so they have a ground truth),
    one asked with its body, one without; ``generated`` is the dataset the sequences are."""
    from clothlayer import formats
    from clothlayer.synthetic import generate_dataset

    root = tmp_path_factory.mktemp("dashboard-data")
    key = denv.new_studio("studio-a")
    ds = generate_dataset(n_sequences=2, n_frames=40, topology=TOPOLOGY, garment="skirt", seed=0)
    with denv.client(key) as a:
        items = []
        for seq in ds.sequences:
            formats.write_sequence(root / f"{seq.name}.zip", seq.clothing)
            formats.write_body(root / f"{seq.name}_body.npz", seq.body)
            items.append({
                "name": seq.name,
                "clothing_upload_id": upload_bytes(a, f"{seq.name}.zip",
                                             (root / f"{seq.name}.zip").read_bytes()),
                "body_upload_id": upload_bytes(a, "body.npz",
                                         (root / f"{seq.name}_body.npz").read_bytes()),
                "fps": 30, "units": "m", "up_axis": "z",
            })
        dataset = a.post("/v1/datasets", json={"name": "skirts"}).json()
        r = a.post(f"/v1/datasets/{dataset['id']}/sequences", json={"sequences": items})
        assert r.status_code == 201, r.text
        sequences = r.json()["dataset"]["sequences"]
        # a refused ingest, for the datasets page's validation problems
        bad = {**items[0], "name": "broken",
               "clothing_upload_id": upload_bytes(a, "broken.zip", b"PK\x03\x04 not a zip")}
        r = a.post(f"/v1/datasets/{dataset['id']}/sequences", json={"sequences": [bad]})
        assert r.status_code in (201, 202, 422), r.text
        for _ in range(2):
            r = a.post("/v1/models/skirt/versions",
                       json={"dataset_id": dataset["id"], "config": CONFIG})
            assert r.status_code == 202, r.text
            job = wait_job(a, r.json()["id"], 300)
            assert job["state"] == "succeeded", job
        assert a.put("/v1/models/skirt/aliases/production", json={"version": 1}).status_code == 200
        r = a.post("/v1/models/skirt/versions/1/synthesize", json={
            "motion": {"sequence_id": sequences[0]["id"]}, "shape": ds.sequences[0].body.shape,
            "include_body": True,
        })
        assert r.status_code == 200, r.text
        result = r.json()
        # the same without the body: downloads leave it out, the preview still shows it
        r = a.post("/v1/models/skirt/versions/1/synthesize", json={
            "motion": {"sequence_id": sequences[0]["id"]}, "shape": ds.sequences[0].body.shape,
        })
        assert r.status_code == 200, r.text
        plain = r.json()
    member = denv.new_studio("studio-m")
    return {"key": key, "member": member, "dataset": dataset["id"], "sequences": sequences,
            "result": result["id"], "result_without_body": plain["id"],
            "generated": ds}


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if not Path(CHROMIUM).exists() and shutil.which("chromium") is None:
        if os.environ.get("CI"):  # .ci/run installs it: a missing browser there is a failure
            pytest.fail(f"no Chromium at {CHROMIUM} in CI (.ci/run should have installed it)")
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


@pytest.fixture
def shots() -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    return SCREENSHOTS
