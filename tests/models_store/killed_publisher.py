"""A publisher the SIGKILL test kills: it stops for good right before writing the manifest.

Run as ``python killed_publisher.py '<json>'`` with the backend's settings; it writes the file
named ``ready`` once every artifact is stored (staged locally, uploaded on S3) and then waits,
so that the test kills it at the worst moment: files written, version not yet created.
"""

from __future__ import annotations

import json
import sys
import threading
from pathlib import Path
from typing import Any

from models_store import LocalStorage, ModelStore, Storage


def _blocking(base: type[Storage], ready: Path) -> type[Storage]:
    class Blocking(base):  # type: ignore[misc,valid-type]
        def create_version(self, version_key: str, staged: Path, manifest: bytes) -> bool:
            ready.write_text(version_key)
            threading.Event().wait()  # until SIGKILL
            raise AssertionError("not killed")

    return Blocking


def main(options: dict[str, Any]) -> None:
    ready = Path(options["ready"])
    storage: Storage
    if options["backend"] == "local":
        storage = _blocking(LocalStorage, ready)(options["root"])
    else:
        import boto3

        from models_store.s3 import S3Storage

        client = boto3.session.Session().client("s3", endpoint_url=options["endpoint_url"],
                                                **options["credentials"])
        storage = _blocking(S3Storage, ready)(client, options["bucket"],
                                              prefix=options["prefix"],
                                              cache_dir=options["root"])
    store = ModelStore(storage)
    with store.staging(options["key"]) as staged:
        (staged / "arrays.npz").write_bytes(b"weights" * 1000)
        (staged / "sub").mkdir()
        (staged / "sub" / "x.json").write_text("{}")
        store.publish("studio", "skirt", staged, key=options["key"], record={})


if __name__ == "__main__":
    main(json.loads(sys.argv[1]))
