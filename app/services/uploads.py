"""Resumable uploads, the tus 1.0 protocol's rules (creation, offsets, checksum, termination,
expiration). HTTP framing is in ``app/api/uploads.py``; this module holds the rules and the files.

Bytes go straight into ``<id>.part`` at the upload's offset under an exclusive ``flock`` (so two
PATCHes to one upload cannot interleave, even from two API processes). The database offset is the
truth: a crash mid-write leaves extra bytes past it, cut off by the next PATCH. A chunk whose
``Upload-Checksum`` does not match is cut off the same way, keeping everything before it. When the
last byte arrives, ``.part`` is renamed to its final name in one step: nothing half-written is
ever visible as a finished upload.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import fcntl
import hashlib
import os
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any, BinaryIO

from sqlalchemy.orm import Session

from app import metrics
from app.db import utcnow
from app.errors import (
    ChecksumMismatch,
    Conflict,
    Gone,
    InvalidUpload,
    NotFound,
    PayloadTooLarge,
    UnsupportedMediaType,
)
from app.models import Upload
from app.repositories import uploads as repo
from app.repositories.scope import Scope
from app.settings import Settings

TUS_VERSION = "1.0.0"
TUS_EXTENSIONS = "creation,creation-with-upload,termination,checksum,expiration"
#: sha256 is the one we recommend; tus requires servers to accept sha1 too (tuspy defaults to it).
CHECKSUM_ALGORITHMS = ("sha256", "sha1")


def parse_metadata(header: str | None) -> dict[str, str]:
    """``Upload-Metadata: key base64,key2 base64`` → dict (a key may come without a value)."""
    out: dict[str, str] = {}
    if not header:
        return out
    for pair in header.split(","):
        pair = pair.strip()
        if not pair:
            continue
        key, _, value = pair.partition(" ")
        if not key or key in out:
            raise InvalidUpload(f"Upload-Metadata: bad or repeated key {key!r}")
        try:
            out[key] = base64.b64decode(value.strip(), validate=True).decode("utf-8")
        except (binascii.Error, UnicodeDecodeError):
            raise InvalidUpload(f"Upload-Metadata: value of {key!r} is not base64 UTF-8") from None
        if "\x00" in out[key] or "\x00" in key:
            raise InvalidUpload(f"Upload-Metadata: value of {key!r} holds a NUL character")
    return out


def parse_checksum(header: str | None) -> tuple[str, bytes] | None:
    if header is None:
        return None
    algo, _, value = header.strip().partition(" ")
    if algo.lower() not in CHECKSUM_ALGORITHMS:
        raise InvalidUpload(f"Upload-Checksum: unsupported algorithm {algo!r}; use sha256",
                            headers={"Tus-Checksum-Algorithm": ",".join(CHECKSUM_ALGORITHMS)})
    try:
        return algo.lower(), base64.b64decode(value.strip(), validate=True)
    except binascii.Error:
        raise InvalidUpload("Upload-Checksum: the digest is not base64") from None


def studio_dir(settings: Settings, studio_id: str) -> Path:
    return settings.uploads_dir / studio_id


def part_path(settings: Settings, upload: Upload) -> Path:
    return studio_dir(settings, upload.studio_id) / f"{upload.id}.part"


def final_path(settings: Settings, upload: Upload) -> Path:
    return studio_dir(settings, upload.studio_id) / upload.id


def create_upload(
    session: Session, scope: Scope, settings: Settings, *, length: int | None,
    metadata_header: str | None,
) -> Upload:
    if length is None:
        raise InvalidUpload("Upload-Length is required (deferred length is not supported)")
    if length < 0:
        raise InvalidUpload("Upload-Length must be a non-negative integer")
    if length > settings.max_upload_bytes:
        raise PayloadTooLarge(
            f"Upload-Length {length} exceeds the limit of {settings.max_upload_bytes} bytes"
        )
    metadata = parse_metadata(metadata_header)
    now = utcnow()
    upload = Upload(
        studio_id=scope.studio_id, length=length, offset=0, upload_metadata=metadata,
        filename=os.path.basename(metadata.get("filename", ""))[:500],
        created_at=now, updated_at=now,
        expires_at=now + timedelta(seconds=settings.upload_expiry_seconds),
    )
    repo.add_upload(session, upload)
    directory = studio_dir(settings, scope.studio_id)
    directory.mkdir(parents=True, exist_ok=True)
    part_path(settings, upload).touch()
    if length == 0:
        os.replace(part_path(settings, upload), final_path(settings, upload))
        upload.state, upload.completed_at = "complete", now
    return upload


def get_upload(session: Session, scope: Scope, upload_id: str) -> Upload:
    upload = repo.get_upload(session, scope, upload_id)
    if upload is None:
        raise NotFound(f"no upload {upload_id!r}")
    if upload.state == "uploading" and upload.expires_at < utcnow():
        raise Gone(f"upload {upload_id} expired at {upload.expires_at.isoformat()}")
    return upload


def completed_upload(session: Session, scope: Scope, settings: Settings, upload_id: str) -> Path:
    """The file of a finished upload (for datasets and motion input)."""
    upload = get_upload(session, scope, upload_id)
    if upload.state != "complete":
        raise Conflict(f"upload {upload_id} is not complete ({upload.offset}/{upload.length})")
    return final_path(settings, upload)


@dataclass
class ChunkWriter:
    """Appends one PATCH body to an upload's ``.part`` file (holds its lock until closed)."""

    upload_id: str
    start: int
    length: int
    path: Path
    checksum: tuple[str, bytes] | None
    file: BinaryIO
    written: int = 0
    hasher: Any = None

    def __post_init__(self) -> None:
        algo = self.checksum[0] if self.checksum else "sha256"
        self.hasher = hashlib.new(algo)

    def write(self, data: bytes) -> None:
        if self.start + self.written + len(data) > self.length:
            raise PayloadTooLarge(
                f"the chunk goes past Upload-Length {self.length} (offset {self.start})"
            )
        self.file.write(data)
        self.hasher.update(data)
        self.written += len(data)


def open_chunk(
    session: Session, scope: Scope, settings: Settings, upload_id: str, *,
    offset: int | None, content_type: str | None, checksum_header: str | None,
) -> ChunkWriter:
    if (content_type or "").split(";")[0].strip() != "application/offset+octet-stream":
        raise UnsupportedMediaType("PATCH needs Content-Type: application/offset+octet-stream")
    if offset is None or offset < 0:
        raise InvalidUpload("Upload-Offset is required and must be a non-negative integer")
    checksum = parse_checksum(checksum_header)
    upload = get_upload(session, scope, upload_id)
    if upload.state != "uploading":
        raise Conflict(f"upload {upload_id} is already complete", headers=_offset(upload.offset))
    if offset != upload.offset:
        raise Conflict(
            f"Upload-Offset {offset} does not match the upload's offset {upload.offset}",
            headers=_offset(upload.offset),
        )
    path = part_path(settings, upload)
    f = open(path, "r+b")
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise Conflict("another PATCH to this upload is in progress",
                       headers=_offset(upload.offset)) from None
    # The database offset is the truth: bytes past it are leftovers of a crashed or refused chunk.
    f.truncate(offset)
    f.seek(offset)
    return ChunkWriter(upload_id=upload.id, start=offset, length=upload.length, path=path,
                       checksum=checksum, file=f)


def _offset(offset: int) -> dict[str, str]:
    return {"Upload-Offset": str(offset)}


@dataclass(frozen=True)
class ChunkOutcome:
    offset: int
    expires_at: datetime
    complete: bool


def close_chunk(
    session: Session, settings: Settings, writer: ChunkWriter, *, body_complete: bool,
    error: BaseException | None = None,
) -> ChunkOutcome:
    """Verify and keep (or cut off) the chunk, advance the offset, finish the upload if full."""
    f = writer.file
    keep = writer.written
    try:
        if error is not None:
            keep = 0
        elif writer.checksum is not None:
            if not body_complete:
                keep = 0  # a partial chunk cannot be verified against its checksum
            elif writer.hasher.digest() != writer.checksum[1]:
                f.truncate(writer.start)
                raise ChecksumMismatch(
                    "the chunk's sha256 does not match Upload-Checksum; it was discarded and "
                    f"the upload stays at offset {writer.start}",
                    headers=_offset(writer.start),
                )
        f.truncate(writer.start + keep)
        f.flush()
        os.fsync(f.fileno())
        new_offset = writer.start + keep
        now = utcnow()
        expires = now + timedelta(seconds=settings.upload_expiry_seconds)
        if keep and not repo.advance_offset(
            session, writer.upload_id, old=writer.start, new=new_offset, now=now,
            expires_at=expires,
        ):
            f.truncate(writer.start)
            raise Conflict("the upload's offset moved during this PATCH")
        metrics.UPLOAD_BYTES.inc(keep)
        complete = new_offset == writer.length
        if complete:
            final = writer.path.with_suffix("")
            os.replace(writer.path, final)
            repo.mark_complete(session, writer.upload_id, now)
        return ChunkOutcome(offset=new_offset, expires_at=expires, complete=complete)
    finally:
        with contextlib.suppress(OSError):
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
        f.close()


def terminate(session: Session, scope: Scope, settings: Settings, upload_id: str) -> None:
    upload = repo.get_upload(session, scope, upload_id)
    if upload is None:
        raise NotFound(f"no upload {upload_id!r}")
    for path in (part_path(settings, upload), final_path(settings, upload)):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    repo.delete_upload(session, upload)


def expire_uploads(session: Session, settings: Settings) -> int:
    """Delete abandoned uploads (rows and bytes) whose expiry has passed."""
    expired = repo.expired_uploads(session, utcnow())
    for upload in expired:
        with contextlib.suppress(FileNotFoundError):
            part_path(settings, upload).unlink()
        repo.delete_upload(session, upload)
    return len(expired)


#: A BVH clip is read into memory (by the API to check it, then by the job): larger uploads
#: are refused. 64 MiB is about 15 minutes of 120 fps CMU mocap.
MAX_BVH_BYTES = 64 * 1024**2


def bvh_upload(session: Session, scope: Scope, settings: Settings, upload_id: str,
               field: str = "motion.bvh_upload_id") -> tuple[bytes, str]:
    """The bytes and filename of a finished BVH upload used as motion input.

    A missing (or another studio's), expired or unfinished upload, or one over
    :data:`MAX_BVH_BYTES`, raises naming ``field``. Readers get the bytes, never the server
    path, so their errors cannot leak it (see :func:`named_after_upload`).
    """
    from clothlayer.errors import ValidationError

    try:
        path = completed_upload(session, scope, settings, upload_id)
        filename = get_upload(session, scope, upload_id).filename or upload_id
    except (NotFound, Gone, Conflict) as exc:
        raise type(exc)({"message": str(exc.detail), "field": field,
                         "value": upload_id}) from None
    size = path.stat().st_size
    if size > MAX_BVH_BYTES:
        raise ValidationError(f"the BVH upload {filename!r} holds {size} bytes; at most "
                              f"{MAX_BVH_BYTES} are read", field=field, value=upload_id)
    return path.read_bytes(), filename


def named_after_upload(exc: Exception, filename: str) -> Exception:
    """A core error about ``<bytes>`` renamed after the upload's filename."""
    from clothlayer.errors import ClothlayerError

    if isinstance(exc, ClothlayerError) and exc.file in (None, "<bytes>"):
        return type(exc)(exc.message, file=filename, frame=exc.frame, field=exc.field,
                         value=exc.value)
    return exc
