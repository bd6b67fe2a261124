"""The service's files on S3-compatible object storage (see ``models_store/files.py``).

Objects, under the deployment's ``prefix`` (the model store shares it, under studio ids)::

    uploads/<studio>/<upload>                   a finished upload (a completed multipart upload)
    uploads/<studio>/<upload>.tail-<token>      an upload's last bytes short of a part (staged)
    sequences/<studio>/<dataset>/<seq>.npz      canonical arrays (and <seq>.body.npz)
    results/<studio>/<result>/<file>            a synthesis result and its converted formats

**tus uploads as multipart uploads.** The upload's multipart upload is created with it; its
parts have one size ``part_size`` fixed at creation (8 MiB, more when the upload would need
over 10,000 parts), so part ``k`` always holds bytes ``[(k-1)·part_size, k·part_size)`` and a
chunk that is refused (checksum, disconnect, error) is simply written again under the same
numbers. S3 refuses parts under 5 MiB but the last, and tus chunks have any size, so the bytes
of a chunk past its last whole part are staged as one small object (the *tail*, named by a
token unique to that chunk) and read back by the next chunk, which puts them at the head of
its first part. The state recorded with the offset in the database (the multipart upload's
id, the part size, every recorded part's ETag, the current tail's token) is all any API
process needs to resume the upload; a completed upload lists exactly the recorded parts, so
parts of a refused chunk left in the multipart upload are dropped. Terminating or expiring an
upload aborts its multipart upload and deletes its tails. A tail costs at most ``part_size``
read and written per chunk: chunks of at least ``part_size`` (the client's are 16 MiB) stage
nothing, small chunks pay that copy.

Two chunks of one upload are not locked against each other as ``flock`` does in a folder:
the database's compare-and-set on the offset records one of them, and if the other (a
client's retry racing its own first attempt) wrote different bytes under a part number
since, the part's recorded ETag no longer matches and completing the upload fails with
:class:`UploadCorrupted` instead of assembling a mix.

Readers of whole objects get local copies in ``cache_dir`` (fetched once; objects are written
once and never changed; the least recently used deleted beyond ``cache_max_bytes``, see
``models_store.cache``) or a stream of the object's body.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from botocore.exceptions import ClientError

from models_store.cache import DEFAULT_MAX_BYTES, DEFAULT_MIN_IDLE_SECONDS, LocalCache
from models_store.files import STREAM_BLOCK, Appender, Files, UploadCorrupted
from models_store.s3 import _MISSING, _code, make_client

#: Part size of an upload's multipart upload: S3 takes 5 MiB to 5 GiB per part (but the last)
#: and 10,000 parts; 8 MiB keeps a chunk's buffer small and covers uploads up to 78 GiB.
PART_SIZE = 8 * 1024 * 1024
MAX_PARTS = 10_000


def part_size_for(length: int) -> int:
    """The part size of an upload of ``length`` bytes (whole MiB, at most 10,000 parts)."""
    mib = 1024 * 1024
    need = -(-length // MAX_PARTS)
    return max(PART_SIZE, -(-need // mib) * mib)


class S3Files(Files):
    """The service's files in ``bucket`` under ``prefix``; local copies in ``cache_dir``."""

    def __init__(self, client: Any, bucket: str, *, prefix: str = "",
                 cache_dir: Path | str, cache_max_bytes: int = DEFAULT_MAX_BYTES,
                 cache_min_idle_seconds: float = DEFAULT_MIN_IDLE_SECONDS) -> None:
        self.client = client
        self.bucket = bucket
        self.prefix = prefix.strip("/")
        self.cache_dir = Path(cache_dir)
        self.tmp_root = self.cache_dir / ".tmp"
        #: bounds the local copies (models_store.cache: least recently used evicted first)
        self.cache = LocalCache(self.cache_dir, max_bytes=cache_max_bytes,
                                min_idle_seconds=cache_min_idle_seconds)

    @classmethod
    def connect(cls, bucket: str, *, cache_dir: Path | str, prefix: str = "",
                endpoint_url: str | None = None, region: str | None = None,
                access_key_id: str | None = None,
                secret_access_key: str | None = None,
                cache_max_bytes: int = DEFAULT_MAX_BYTES,
                cache_min_idle_seconds: float = DEFAULT_MIN_IDLE_SECONDS) -> S3Files:
        return cls(make_client(endpoint_url=endpoint_url, region=region,
                               access_key_id=access_key_id,
                               secret_access_key=secret_access_key),
                   bucket, prefix=prefix, cache_dir=cache_dir, cache_max_bytes=cache_max_bytes,
                   cache_min_idle_seconds=cache_min_idle_seconds)

    def _key(self, key: str) -> str:
        return f"{self.prefix}/{key}" if self.prefix else key

    def _missing(self, exc: ClientError, key: str) -> None:
        if _code(exc) in _MISSING:
            raise FileNotFoundError(key) from None

    # --- whole objects -----------------------------------------------------------------------
    def put(self, key: str, src: Path) -> None:
        # upload_file sends large files as a multipart upload: visible only once complete
        self.client.upload_file(str(src), self.bucket, self._key(key))
        cached = self.cache_dir / key
        cached.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.replace(src, cached)  # the writer's copy is the object's cached copy
        except OSError:
            src.unlink()
        else:
            self.cache.added(cached)

    def size(self, key: str) -> int:
        try:
            return int(self.client.head_object(Bucket=self.bucket,
                                               Key=self._key(key))["ContentLength"])
        except ClientError as exc:
            self._missing(exc, key)
            raise

    def read_bytes(self, key: str) -> bytes:
        try:
            data: bytes = self.client.get_object(Bucket=self.bucket,
                                                 Key=self._key(key))["Body"].read()
        except ClientError as exc:
            self._missing(exc, key)
            raise
        return data

    def local(self, key: str) -> Path:
        cached = self.cache_dir / key
        if self.cache.use(cached):
            return cached
        cached.parent.mkdir(parents=True, exist_ok=True)
        self.tmp_root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.tmp_root)
        os.close(fd)
        try:
            try:
                self.client.download_file(self.bucket, self._key(key), tmp)
            except ClientError as exc:
                self._missing(exc, key)
                raise
            os.replace(tmp, cached)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        self.cache.added(cached)
        return cached

    def materialize(self, key: str, dest: Path) -> None:
        try:
            self.client.download_file(self.bucket, self._key(key), str(dest))
        except ClientError as exc:
            self._missing(exc, key)
            raise

    def local_path(self, key: str) -> Path:
        return self.cache_dir / key

    def local_file(self, key: str) -> Path | None:
        return None

    def stream(self, key: str) -> tuple[Iterator[bytes], int]:
        try:
            obj = self.client.get_object(Bucket=self.bucket, Key=self._key(key))
        except ClientError as exc:
            self._missing(exc, key)
            raise
        body = obj["Body"]

        def blocks() -> Iterator[bytes]:
            try:
                yield from body.iter_chunks(STREAM_BLOCK)
            finally:
                body.close()

        return blocks(), int(obj["ContentLength"])

    def delete(self, key: str) -> None:
        self.client.delete_object(Bucket=self.bucket, Key=self._key(key))
        with contextlib.suppress(FileNotFoundError):
            (self.cache_dir / key).unlink()

    # --- resumable uploads -------------------------------------------------------------------
    def begin(self, key: str, length: int) -> dict[str, Any]:
        if length == 0:
            return {}
        mp = self.client.create_multipart_upload(Bucket=self.bucket, Key=self._key(key))
        return {"multipart": mp["UploadId"], "part_size": part_size_for(length), "etags": [],
                "tail": None}

    def _tail_key(self, key: str, token: str) -> str:
        return self._key(f"{key}.tail-{token}")

    def append(self, key: str, state: dict[str, Any], start: int, length: int) -> Appender:
        head = b""
        if state.get("tail"):
            head = self.client.get_object(Bucket=self.bucket, Key=self._tail_key(
                key, state["tail"]))["Body"].read()
        return _S3Appender(self, key, state, start, length, head)

    def recorded_offset(self, key: str, state: dict[str, Any], offset: int) -> int:
        return offset  # S3 acknowledges a part or an object once it is stored durably

    def _drop_tails(self, key: str, keep: str | None = None) -> None:
        pages = self.client.get_paginator("list_objects_v2").paginate(
            Bucket=self.bucket, Prefix=self._key(f"{key}.tail-"))
        for page in pages:
            for obj in page.get("Contents", []):
                if keep is None or obj["Key"] != self._tail_key(key, keep):
                    self.client.delete_object(Bucket=self.bucket, Key=obj["Key"])

    def seal(self, key: str, state: dict[str, Any]) -> None:
        """The parts S3 holds are the recorded ones (a racing chunk may have overwritten one)."""
        if not state.get("multipart"):
            return
        stored: dict[int, str] = {}
        pages = self.client.get_paginator("list_parts").paginate(
            Bucket=self.bucket, Key=self._key(key), UploadId=state["multipart"])
        for page in pages:
            for part in page.get("Parts", []):
                stored[int(part["PartNumber"])] = part["ETag"]
        for number, etag in enumerate(state["etags"], start=1):
            if stored.get(number) != etag:
                raise UploadCorrupted(f"part {number} of upload {key} was overwritten by a "
                                      "concurrent chunk")

    def finish(self, key: str, state: dict[str, Any]) -> None:
        if not state.get("multipart"):  # an empty upload
            self.client.put_object(Bucket=self.bucket, Key=self._key(key), Body=b"")
            return
        parts = [{"PartNumber": i + 1, "ETag": etag} for i, etag in enumerate(state["etags"])]
        try:
            self.client.complete_multipart_upload(
                Bucket=self.bucket, Key=self._key(key), UploadId=state["multipart"],
                MultipartUpload={"Parts": parts})
        except ClientError as exc:
            code = _code(exc)
            if code in ("NoSuchUpload", "404") and self.exists(key):
                pass  # finished already (by another reader, or before a crash)
            elif code in ("InvalidPart", "InvalidPartOrder", "NoSuchUpload", "404"):
                raise UploadCorrupted(f"upload {key} cannot be completed ({code})") from None
            else:
                raise
        self._drop_tails(key)

    def abort(self, key: str, state: dict[str, Any]) -> None:
        if state.get("multipart"):
            try:
                self.client.abort_multipart_upload(Bucket=self.bucket, Key=self._key(key),
                                                   UploadId=state["multipart"])
            except ClientError as exc:
                if _code(exc) not in ("NoSuchUpload", "404"):
                    raise
        self._drop_tails(key)
        self.delete(key)


class _S3Appender(Appender):
    """Buffers a chunk into whole parts (uploaded as they fill) and a staged tail."""

    def __init__(self, files: S3Files, key: str, state: dict[str, Any], start: int,
                 length: int, head: bytes) -> None:
        self.files, self.key, self.state = files, key, state
        self.start, self.length = start, length
        self.part_size = int(state["part_size"])
        if len(head) != start % self.part_size:
            raise UploadCorrupted(f"upload {key}: the staged tail holds {len(head)} bytes, "
                                  f"the offset {start} needs {start % self.part_size}")
        self.buffer = bytearray(head)
        self.etags: list[str] = list(state["etags"])
        if len(self.etags) != start // self.part_size:
            raise UploadCorrupted(f"upload {key}: {len(self.etags)} parts recorded at offset "
                                  f"{start}")
        self.written = 0
        self.new_tail: str | None = None
        self.recorded = False

    def _upload_part(self, data: bytes | bytearray) -> None:
        out = self.files.client.upload_part(
            Bucket=self.files.bucket, Key=self.files._key(self.key),
            UploadId=self.state["multipart"], PartNumber=len(self.etags) + 1, Body=bytes(data))
        self.etags.append(out["ETag"])

    def write(self, data: bytes) -> None:
        self.buffer += data
        self.written += len(data)
        while len(self.buffer) >= self.part_size:
            self._upload_part(self.buffer[:self.part_size])
            del self.buffer[:self.part_size]

    def commit(self, keep: bool) -> dict[str, Any]:
        if not keep or not self.written:
            return self.state
        tail = None
        if self.buffer:
            if self.start + self.written == self.length:
                self._upload_part(self.buffer)  # the last part may be short
            else:
                tail = self.new_tail = uuid.uuid4().hex
                self.files.client.put_object(Bucket=self.files.bucket,
                                             Key=self.files._tail_key(self.key, tail),
                                             Body=bytes(self.buffer))
        self.recorded = True
        return {**self.state, "etags": self.etags, "tail": tail}

    def rollback(self) -> None:
        self.recorded = False
        if self.new_tail is not None:
            self.files.client.delete_object(
                Bucket=self.files.bucket, Key=self.files._tail_key(self.key, self.new_tail))

    def close(self) -> None:
        old = self.state.get("tail")
        if self.recorded and old and old != self.new_tail:
            # the recorded state names the new tail now: the one this chunk read is garbage
            with contextlib.suppress(ClientError):
                self.files.client.delete_object(Bucket=self.files.bucket,
                                                Key=self.files._tail_key(self.key, old))
        self.buffer = bytearray()
