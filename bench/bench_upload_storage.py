"""The cost of the file storage for a tus upload: the same random bytes sent in 8 MiB PATCHes
to the API on the local folder and on S3 (moto's server, on this machine), against the bytes
written to a file in 8 MiB writes and fsynced (once, and after every write), run in turn (disk,
local, S3, ...) so a burst of load on a shared machine hits all alike. With
``--baseline-tree`` (a checkout of another commit, e.g. ``git archive <commit> | tar -x -C
/tmp/base``) its API on the local folder joins the rotation: before against after, in one run.

Each API is its own process (``uvicorn --factory app.main:create_app``) on its own PostgreSQL
database; the figures are medians of ``--repeat`` rotations. moto keeps objects in its own
Python process's memory: the S3 figure is this code against moto on the same cores, not
against a production object store.

    python bench/bench_upload_storage.py [--mib 256] [--repeat 3] [--baseline-tree /tmp/base]
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "app"))

from bench_service import tus_upload_seconds  # noqa: E402
from service_env import ApiProcess, postgres_database, s3_settings, settings_env  # noqa: E402

from tests.s3server import moto_server  # noqa: E402

_BOOTSTRAP = ("import sys; from app.migrate import upgrade; from app.db import unit_of_work; "
              "from app.runtime import Runtime; from app.settings import Settings; "
              "from app.services import auth; s = Settings(); upgrade(s.resolved_database_url); "
              "r = Runtime(s)\nwith unit_of_work(r.session_factory) as db: "
              "print(auth.bootstrap_admin(db, studio_name='bench', pepper=s.secret_key).secret)")


def disk_write_seconds(data: bytes, path: Path, fsync_every: bool = False) -> float:
    """Seconds to write ``data`` to ``path`` in 8 MiB writes and fsync it (after every write
    with ``fsync_every``, as the tus PATCH path did before it fsynced once at completion)."""
    t = time.perf_counter()
    with open(path, "wb") as f:
        for i in range(0, len(data), 8 * 1024 * 1024):
            f.write(data[i:i + 8 * 1024 * 1024])
            if fsync_every:
                f.flush()
                os.fsync(f.fileno())
        f.flush()
        os.fsync(f.fileno())
    return time.perf_counter() - t


@contextlib.contextmanager
def api(tree: Path, tmp: Path, name: str, **settings: object) -> Iterator[str]:
    """The API of the code in ``tree`` on a fresh database; yields an admin key's URL+key."""
    with postgres_database() as url:
        values = {"environment": "test", "data_dir": tmp / name, "database_url": url,
                  "secret_key": uuid.uuid4().hex, "log_level": "WARNING", **settings}
        env = {k: v for k, v in os.environ.items() if not k.startswith("CLOTHLAYER_")}
        env.update(settings_env(values))
        env["PYTHONPATH"] = str(tree)
        secret = subprocess.run([sys.executable, "-c", _BOOTSTRAP], cwd=tree, env=env,
                                check=True, capture_output=True, text=True).stdout.strip()
        proc = ApiProcess(env, tmp / f"{name}.log", cwd=tree).start()
        try:
            yield f"{proc.url} {secret.splitlines()[-1]}"
        finally:
            proc.kill()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mib", type=int, default=256)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--baseline-tree", type=Path, default=None)
    args = parser.parse_args()
    data = os.urandom(args.mib * 1024 * 1024)
    mb = len(data) / 1e6
    with tempfile.TemporaryDirectory() as tmpdir, moto_server() as s3, \
            contextlib.ExitStack() as stack:
        tmp = Path(tmpdir)
        targets: dict[str, str] = {
            "tus, local folder": stack.enter_context(api(ROOT, tmp, "local")),
            "tus, S3 (moto)": stack.enter_context(api(ROOT, tmp, "s3",
                                                      **s3_settings(s3, "bench"))),
        }
        if args.baseline_tree is not None:
            targets[f"tus, local folder, {args.baseline_tree}"] = stack.enter_context(
                api(args.baseline_tree.resolve(), tmp, "base"))
        clients = {}
        for label, target in targets.items():
            url, key = target.split(" ")
            clients[label] = stack.enter_context(httpx.Client(
                base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=600))
        runs: dict[str, Callable[[], float]] = {
            "disk write + fsync": lambda: disk_write_seconds(data, tmp / "disk.bin"),
            "disk write + fsync every 8 MiB": lambda: disk_write_seconds(
                data, tmp / "disk.bin", fsync_every=True)}
        for label, c in clients.items():
            runs[label] = functools.partial(tus_upload_seconds, c, data)
        for c in clients.values():
            tus_upload_seconds(c, data[:8 * 1024 * 1024])  # warm the connections
        times: dict[str, list[float]] = {label: [] for label in runs}
        for _ in range(args.repeat):
            for label, fn in runs.items():
                times[label].append(fn())
    load = os.getloadavg()
    print(f"{args.mib} MiB in 8 MiB PATCHes, medians of {args.repeat} rotations; "
          f"{os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
          f"at the end ({time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())})")
    disk = statistics.median(times["disk write + fsync"])
    local = statistics.median(times["tus, local folder"])
    for label, ts in times.items():
        t = statistics.median(ts)
        print(f"  {label:<40} {mb / t:7.0f} MB/s  {t:6.2f} s  ({t / disk:.2f}x the disk's time, "
              f"{t / local:.2f}x the local upload's)  runs: {', '.join(f'{x:.2f}' for x in ts)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
