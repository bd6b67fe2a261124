"""Resumable uploads, the tus 1.0 protocol's rules (creation, offsets, checksum, termination,
expiration). HTTP framing is in ``app/api/uploads.py``; this module holds the rules, and the
bytes go through the file storage (``app.files``: a folder, or S3's multipart uploads).

The database offset is the truth, recorded (with the storage's state for it) only after the
storage holds the chunk's bytes: a crash mid-write leaves bytes past it, dropped by the next
PATCH. A chunk whose ``Upload-Checksum`` does not match is dropped the same way, keeping
everything before it. When the last byte arrives the finished file is made to exist in one
step (a folder: fsync, then rename; S3: the multipart upload completed): nothing half-written
is ever visible as a finished upload. How each backend keeps chunks is in
``models_store/files.py`` and ``models_store/s3files.py``.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import logging
import os
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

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
from app.files import files_for
from app.models import Upload
from app.repositories import uploads as repo
from app.repositories.scope import Scope
from app.settings import Settings
from models_store.files import Appender, UploadBusy, UploadCorrupted

logger = logging.getLogger("clothlayer.uploads")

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


def upload_key(upload: Upload) -> str:
    """The upload's key in the file storage (``uploads/<studio>/<id>``, its finished file)."""
    return f"uploads/{upload.studio_id}/{upload.id}"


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
    files = files_for(settings)
    upload.storage = files.begin(upload_key(upload), length)
    if length == 0:
        files.seal(upload_key(upload), upload.storage)
        files.finish(upload_key(upload), upload.storage)
        upload.state, upload.completed_at = "complete", now
    return upload


def get_upload(session: Session, scope: Scope, upload_id: str) -> Upload:
    upload = repo.get_upload(session, scope, upload_id)
    if upload is None:
        raise NotFound(f"no upload {upload_id!r}")
    if upload.state == "uploading" and upload.expires_at < utcnow():
        raise Gone(f"upload {upload_id} expired at {upload.expires_at.isoformat()}")
    return upload


def stored_offset(session: Session, settings: Settings, upload: Upload) -> int:
    """The upload's offset, moved back (and recorded) if the stored bytes hold fewer: a folder
    whose unsynced pages a crash of the machine lost (``LocalFiles``)."""
    if upload.state != "uploading":
        return upload.offset
    actual = files_for(settings).recorded_offset(upload_key(upload), upload.storage or {},
                                                 upload.offset)
    if actual < upload.offset:
        repo.lower_offset(session, upload.id, old=upload.offset, new=actual)
        session.commit()
        session.refresh(upload)
    return upload.offset


def completed_upload(session: Session, scope: Scope, settings: Settings, upload_id: str) -> str:
    """The storage key of a finished upload's file (for datasets and motion input)."""
    upload = get_upload(session, scope, upload_id)
    if upload.state != "complete":
        raise Conflict(f"upload {upload_id} is not complete ({upload.offset}/{upload.length})")
    return finished_key(settings, upload)


def finished_key(settings: Settings, upload: Upload) -> str:
    """The storage key of a complete upload, whose object is made to exist if the process
    that recorded it complete died before finishing it (see :func:`close_chunk`)."""
    key = upload_key(upload)
    files = files_for(settings)
    if not files.exists(key):
        try:
            files.finish(key, upload.storage or {})
        except UploadCorrupted as exc:
            raise _corrupted(upload.id, exc) from None
    return key


@dataclass
class ChunkWriter:
    """Appends one PATCH body to an upload (holds the upload until closed)."""

    upload_id: str
    key: str
    start: int
    length: int
    checksum: tuple[str, bytes] | None
    appender: Appender
    written: int = 0
    #: The digest of the bytes so far, only when the client sent Upload-Checksum: hashing
    #: every chunk anyway cost a third of a PATCH's time (sha256 at ~800 MB/s, issue 21).
    hasher: Any = None

    def __post_init__(self) -> None:
        if self.checksum is not None:
            self.hasher = hashlib.new(self.checksum[0])

    def write(self, data: bytes) -> None:
        if self.start + self.written + len(data) > self.length:
            raise PayloadTooLarge(
                f"the chunk goes past Upload-Length {self.length} (offset {self.start})"
            )
        self.appender.write(data)
        if self.hasher is not None:
            self.hasher.update(data)
        self.written += len(data)

    def write_pieces(self, pieces: list[bytes]) -> None:
        """:meth:`write` each of the pieces the server received, in order: no joined copy."""
        for piece in pieces:
            self.write(piece)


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
    current = stored_offset(session, settings, upload)
    if offset != current:
        raise Conflict(
            f"Upload-Offset {offset} does not match the upload's offset {current}",
            headers=_offset(current),
        )
    key = upload_key(upload)
    try:
        appender = files_for(settings).append(key, upload.storage or {}, offset, upload.length)
    except UploadBusy:
        raise Conflict("another PATCH to this upload is in progress",
                       headers=_offset(upload.offset)) from None
    except UploadCorrupted as exc:
        raise _corrupted(upload_id, exc) from None
    return ChunkWriter(upload_id=upload.id, key=key, start=offset, length=upload.length,
                       checksum=checksum, appender=appender)


def _corrupted(upload_id: str, exc: Exception) -> Conflict:
    return Conflict(f"upload {upload_id} cannot be resumed ({exc}): delete it and upload the "
                    "file again")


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
    """Verify and keep (or drop) the chunk, record the offset, finish the upload if full.

    The offset (and the storage's state for it) is recorded and committed only after the
    storage holds the chunk's bytes. The last chunk seals the bytes (durable and checked),
    records the upload complete, then makes the finished file exist in one step; a process
    dying in between leaves that to the first reader (:func:`finished_key`).
    """
    appender = writer.appender
    keep = writer.written
    try:
        if error is not None:
            keep = 0
        elif writer.checksum is not None:
            if not body_complete:
                keep = 0  # a partial chunk cannot be verified against its checksum
            elif writer.hasher.digest() != writer.checksum[1]:
                appender.commit(False)
                raise ChecksumMismatch(
                    "the chunk's sha256 does not match Upload-Checksum; it was discarded and "
                    f"the upload stays at offset {writer.start}",
                    headers=_offset(writer.start),
                )
        state = appender.commit(bool(keep))
        new_offset = writer.start + keep
        now = utcnow()
        expires = now + timedelta(seconds=settings.upload_expiry_seconds)
        if keep and not repo.advance_offset(
            session, writer.upload_id, old=writer.start, new=new_offset, now=now,
            expires_at=expires, storage=state,
        ):
            appender.rollback()
            raise Conflict("the upload's offset moved during this PATCH")
        metrics.UPLOAD_BYTES.inc(keep)
        complete = new_offset == writer.length
        files = files_for(settings)
        if complete:
            try:
                files.seal(writer.key, state)
            except UploadCorrupted as exc:
                raise _corrupted(writer.upload_id, exc) from None
            repo.mark_complete(session, writer.upload_id, now)
        session.commit()
        if complete:
            try:
                files.finish(writer.key, state)
            except Exception:  # recorded complete: the first reader finishes it
                logger.exception("upload %s: finishing its file failed; its first reader "
                                 "will", writer.upload_id)
        return ChunkOutcome(offset=new_offset, expires_at=expires, complete=complete)
    finally:
        appender.close()


def terminate(session: Session, scope: Scope, settings: Settings, upload_id: str) -> None:
    upload = repo.get_upload(session, scope, upload_id)
    if upload is None:
        raise NotFound(f"no upload {upload_id!r}")
    files_for(settings).abort(upload_key(upload), upload.storage or {})
    repo.delete_upload(session, upload)


def expire_uploads(session: Session, settings: Settings) -> int:
    """Delete abandoned uploads (rows and bytes; on S3 their multipart uploads are aborted)
    whose expiry has passed."""
    expired = repo.expired_uploads(session, utcnow())
    files = files_for(settings)
    for upload in expired:
        files.abort(upload_key(upload), upload.storage or {})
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
        key = completed_upload(session, scope, settings, upload_id)
        filename = get_upload(session, scope, upload_id).filename or upload_id
    except (NotFound, Gone, Conflict) as exc:
        raise type(exc)({"message": str(exc.detail), "field": field,
                         "value": upload_id}) from None
    files = files_for(settings)
    size = files.size(key)
    if size > MAX_BVH_BYTES:
        raise ValidationError(f"the BVH upload {filename!r} holds {size} bytes; at most "
                              f"{MAX_BVH_BYTES} are read", field=field, value=upload_id)
    return files.read_bytes(key), filename


def named_after_upload(exc: Exception, filename: str) -> Exception:
    """A core error about ``<bytes>`` renamed after the upload's filename."""
    from clothlayer.errors import ClothlayerError

    if isinstance(exc, ClothlayerError) and exc.file in (None, "<bytes>"):
        return type(exc)(exc.message, file=filename, frame=exc.frame, field=exc.field,
                         value=exc.value)
    return exc
