"""docs/quickstart.md run as written: its ``bash`` blocks, in order, as one shell session.

The blocks run in a temporary folder (the doc says they work in any folder, the server's data
in ``./var`` of it) against the ``clothlayer serve`` they start themselves. The only value
changed is the port, through the ``PORT`` the doc reads (``PORT=${PORT:-8000}``), so that
parallel test processes do not collide. The one block not run is the setup's (``sh``): this
test runs inside a set-up environment, whose ``bin`` (``clothlayer``, ``python``) is put on
``PATH`` as ``source .venv/bin/activate`` would, with this checkout's code first
(``PYTHONPATH``). The downloaded ``walk.glb`` and ``walk.npz`` must parse as the same 30-frame
result, and the server and its worker must be gone after the doc's last block.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from service_env import ROOT, free_port, group_alive, kill_group, wait_until

QUICKSTART = ROOT / "docs" / "quickstart.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```$", re.DOTALL | re.MULTILINE)


def fenced_blocks(text: str) -> list[tuple[str, str]]:
    """The doc's fenced code blocks as ``(language, code)``, in order."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(text)]


def test_fenced_blocks_are_found_in_order() -> None:
    text = "a\n```bash\necho 1\n```\nb\n```sh\nx\n```\n```bash\necho 2\necho 3\n```\n"
    assert fenced_blocks(text) == [("bash", "echo 1\n"), ("sh", "x\n"),
                                   ("bash", "echo 2\necho 3\n")]



@pytest.mark.slow
def test_quickstart_runs_as_written(tmp_path: Path) -> None:
    blocks = fenced_blocks(QUICKSTART.read_text())
    bash = [code for lang, code in blocks if lang == "bash"]
    others = [code for lang, code in blocks if lang != "bash"]
    # a block added in another fence would go untested: only the setup may be one
    assert len(others) == 1 and "scripts/setup.sh" in others[0], others
    assert len(bash) == 8, "a block was added or removed: check the assertions below"
    script = "set -euxo pipefail\n" + "".join(bash)

    env = {k: v for k, v in os.environ.items() if not k.startswith("CLOTHLAYER_")}
    env.update({
        "PORT": str(free_port()),
        "PYTHONPATH": str(ROOT),
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}",
        # the client's upload state file (uploads.json) stays in the test's folder; Anny's
        # and warp's caches are the suite's (ANNY_CACHE_DIR, WARP_CACHE_PATH: tests/conftest)
        "CLOTHLAYER_CACHE_DIR": str(tmp_path / "cache"),
    })
    log_path = tmp_path / "quickstart.log"
    started = time.monotonic()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(["bash", "-c", script], cwd=tmp_path, env=env, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
        try:
            status = proc.wait(540)
            seconds = time.monotonic() - started

            def logs() -> str:
                serve = tmp_path / "serve.log"
                return log_path.read_text() + ("\n--- serve.log\n" + serve.read_text()
                                               if serve.is_file() else "")

            assert status == 0, logs()
            # the doc's `kill` stops serve, which stops its worker: nothing of the group is left
            wait_until(lambda: not group_alive(proc.pid), 30, 0.1,
                       message="the server and its worker to stop")
        finally:
            kill_group(proc)
    print(f"quickstart: {seconds:.1f} s")

    from clothlayer.formats import read_bundle, read_glb_sequence, read_mesh_sequence

    assert [s.name for s in read_bundle(tmp_path / "sample.zip").sequences] == [
        "walk_00", "walk_01"]
    uploaded = json.loads((tmp_path / "upload.json").read_text())
    assert uploaded["filename"] == "sample.zip"
    assert uploaded["dataset"]["name"] == "quickstart"
    assert uploaded["dataset"]["sequences"] == ["walk_00", "walk_01"]
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["frames"] == 30 and result["out"] == "walk.glb"
    assert result["warnings"] == []  # the doc: this walk stays inside the sample's range
    glb = read_glb_sequence(tmp_path / "walk.glb")
    npz = read_mesh_sequence(tmp_path / "walk.npz")
    assert glb.n_frames == npz.n_frames == 30
    assert glb.vertices.shape == npz.vertices.shape
    np.testing.assert_allclose(glb.vertices, npz.vertices, atol=1e-5)  # float32 in the .glb
    assert np.isfinite(npz.vertices).all()
    assert (tmp_path / "var" / "clothlayer.sqlite").is_file()  # ./var of the folder, as said
