"""tus 1.0 endpoints at /v1/uploads. The body of a PATCH is streamed to the file storage in
4 MiB writes made in the thread pool, one written while the next arrives (at most two blocks
held per PATCH; on S3 also at most one part, 8 MiB)."""

from __future__ import annotations

import asyncio
from email.utils import format_datetime

from fastapi import APIRouter, Request, Response
from starlette.concurrency import run_in_threadpool
from starlette.requests import ClientDisconnect

from app.api.deps import CurrentPrincipal, SessionDep, SettingsDep
from app.errors import AppError, InvalidUpload, PayloadTooLarge, PreconditionFailed
from app.schemas import UploadRead
from app.services import uploads

router = APIRouter(tags=["uploads"])
_WRITE_SIZE = 4 * 1024 * 1024


def _header(name: str, description: str, required: bool = True, **schema: object
            ) -> dict[str, object]:
    return {"name": name, "in": "header", "required": required, "description": description,
            "schema": {"type": "string", **schema}}


#: The tus request headers, documented for the contract (the endpoints read them themselves).
TUS_RESUMABLE = _header("Tus-Resumable", "the tus version", enum=[uploads.TUS_VERSION])
_LENGTH = {"type": "integer", "minimum": 0, "maximum": 2**63 - 1,
           "description": "bytes; an Upload-Length over Tus-Max-Size is refused (413)"}
_CHUNK_BODY = {"required": False, "content": {"application/offset+octet-stream": {
    "schema": {"type": "string", "format": "binary"}}}}
CREATE_EXTRA = {"parameters": [
    TUS_RESUMABLE,
    {**_header("Upload-Length", "the upload's size in bytes"), "schema": _LENGTH},
    _header("Upload-Metadata", "tus metadata: 'key base64,key2 base64' (filename...)",
            required=False),
    _header("Upload-Checksum", "creation-with-upload: 'sha256 <base64 digest>' of the body",
            required=False)],
    "requestBody": _CHUNK_BODY}
PATCH_EXTRA = {"parameters": [
    TUS_RESUMABLE,
    {**_header("Upload-Offset", "the offset this chunk starts at"), "schema": _LENGTH},
    _header("Upload-Checksum", "'sha256 <base64 digest>' of this chunk", required=False)],
    "requestBody": {**_CHUNK_BODY, "required": True}}
TUS_ONLY = {"parameters": [TUS_RESUMABLE]}


def tus_headers(settings: object | None = None) -> dict[str, str]:
    return {"Tus-Resumable": uploads.TUS_VERSION}


def _require_tus(request: Request) -> None:
    if request.headers.get("tus-resumable") != uploads.TUS_VERSION:
        raise PreconditionFailed(
            f"Tus-Resumable: {uploads.TUS_VERSION} is required",
            headers={"Tus-Version": uploads.TUS_VERSION},
        )


def _int_header(request: Request, name: str) -> int | None:
    value = request.headers.get(name)
    if value is None:
        return None
    if not value.isdigit():
        raise InvalidUpload(f"{name} must be a non-negative integer, not {value!r}")
    return int(value)


@router.options("/v1/uploads", status_code=204, response_class=Response)
@router.options("/v1/uploads/{upload_id}", status_code=204, response_class=Response,
                include_in_schema=False)
def tus_options(settings: SettingsDep, upload_id: str | None = None) -> Response:
    return Response(status_code=204, headers={
        "Tus-Resumable": uploads.TUS_VERSION,
        "Tus-Version": uploads.TUS_VERSION,
        "Tus-Extension": uploads.TUS_EXTENSIONS,
        "Tus-Checksum-Algorithm": ",".join(uploads.CHECKSUM_ALGORITHMS),
        "Tus-Max-Size": str(settings.max_upload_bytes),
    })


@router.post("/v1/uploads", status_code=201, response_class=Response,
             responses={201: {"description": "created; Location names the upload"}},
             openapi_extra=CREATE_EXTRA)
async def tus_create(request: Request, session: SessionDep, settings: SettingsDep,
                     principal: CurrentPrincipal) -> Response:
    _require_tus(request)
    length = _int_header(request, "Upload-Length")
    with_body = request.headers.get("content-type", "").startswith(
        "application/offset+octet-stream")
    sent = _int_header(request, "Content-Length")
    if with_body and length is not None and sent is not None and sent > length:
        raise PayloadTooLarge(f"the body ({sent} bytes) is longer than Upload-Length {length}")
    upload = await run_in_threadpool(
        uploads.create_upload, session, principal.own_scope, settings,
        length=length, metadata_header=request.headers.get("upload-metadata"),
    )
    headers = {
        "Location": str(request.url_for("tus_head", upload_id=upload.id)),
        "Upload-Expires": format_datetime(upload.expires_at, usegmt=True),
        "Upload-Offset": "0",
        **tus_headers(),
    }
    # creation-with-upload: a body in the POST is the first chunk.
    if with_body:
        try:
            outcome = await _receive(request, session, settings, principal, upload.id, offset=0)
        except AppError:
            # the creation fails as a whole: no upload row, no .part file (the row was
            # committed before the bytes arrived)
            await run_in_threadpool(_discard, session, principal, settings, upload.id)
            raise
        headers["Upload-Offset"] = str(outcome.offset)
    return Response(status_code=201, headers=headers)


def _discard(session: SessionDep, principal: CurrentPrincipal, settings: SettingsDep,
             upload_id: str) -> None:
    session.rollback()
    uploads.terminate(session, principal.own_scope, settings, upload_id)
    session.commit()


@router.head("/v1/uploads/{upload_id}", response_class=Response, name="tus_head",
             openapi_extra=TUS_ONLY)
def tus_head(upload_id: str, request: Request, session: SessionDep, settings: SettingsDep,
             principal: CurrentPrincipal) -> Response:
    _require_tus(request)
    upload = uploads.get_upload(session, principal.scope, upload_id)
    headers = {
        "Upload-Offset": str(uploads.stored_offset(session, settings, upload)),
        "Upload-Length": str(upload.length),
        "Cache-Control": "no-store",
        **tus_headers(),
    }
    if upload.state == "uploading":
        headers["Upload-Expires"] = format_datetime(upload.expires_at, usegmt=True)
    return Response(status_code=200, headers=headers)


async def _receive(request: Request, session: SessionDep, settings: SettingsDep,
                   principal: CurrentPrincipal, upload_id: str,
                   offset: int | None) -> uploads.ChunkOutcome:
    def open_and_commit() -> uploads.ChunkWriter:
        writer = uploads.open_chunk(
            session, principal.scope, settings, upload_id, offset=offset,
            content_type=request.headers.get("content-type"),
            checksum_header=request.headers.get("upload-checksum"),
        )
        # No transaction stays open while the bytes arrive (on SQLite it would hold the write
        # lock).
        session.commit()
        return writer

    writer = await run_in_threadpool(open_and_commit)  # one thread hop, not two
    complete, error = False, None
    pieces: list[bytes] = []
    held = 0
    # One block in flight while the next arrives: awaiting each write before reading on made
    # receiving and writing take turns (issue 21). At most two blocks are held, as the pieces
    # the server received (joining them was a copy of every byte in the event loop).
    pending: asyncio.Task[None] | None = None
    try:
        try:
            async for piece in request.stream():
                pieces.append(piece)
                held += len(piece)
                if held >= _WRITE_SIZE:
                    if pending is not None:
                        await pending
                    block, pieces, held = pieces, [], 0
                    pending = asyncio.ensure_future(run_in_threadpool(writer.write_pieces,
                                                                      block))
            if pending is not None:
                await pending
            pending = None
            if held:
                await run_in_threadpool(writer.write_pieces, pieces)
            complete = True
        except ClientDisconnect:
            complete = False
        finally:
            if pending is not None:  # the chunk is never closed while a block is written
                await asyncio.wait([pending])
        if pending is not None:
            pending.result()  # the last block's write error, after a disconnect
    except BaseException as exc:
        error = exc
        await run_in_threadpool(
            uploads.close_chunk, session, settings, writer, body_complete=False, error=exc
        )
        raise
    finally:
        if error is None:
            outcome = await run_in_threadpool(
                uploads.close_chunk, session, settings, writer, body_complete=complete
            )
    return outcome


@router.patch("/v1/uploads/{upload_id}", status_code=204, response_class=Response,
              responses={409: {"description": "Upload-Offset does not match"},
                         460: {"description": "checksum mismatch; the chunk was discarded"}},
              openapi_extra=PATCH_EXTRA)
async def tus_patch(upload_id: str, request: Request, session: SessionDep,
                    settings: SettingsDep, principal: CurrentPrincipal) -> Response:
    _require_tus(request)
    outcome = await _receive(request, session, settings, principal, upload_id,
                             offset=_int_header(request, "Upload-Offset"))
    headers = {"Upload-Offset": str(outcome.offset), **tus_headers()}
    if not outcome.complete:
        headers["Upload-Expires"] = format_datetime(outcome.expires_at, usegmt=True)
    return Response(status_code=204, headers=headers)


@router.delete("/v1/uploads/{upload_id}", status_code=204, response_class=Response,
               openapi_extra=TUS_ONLY)
def tus_delete(upload_id: str, request: Request, session: SessionDep, settings: SettingsDep,
               principal: CurrentPrincipal) -> Response:
    _require_tus(request)
    uploads.terminate(session, principal.scope, settings, upload_id)
    return Response(status_code=204, headers=tus_headers())


@router.get("/v1/uploads/{upload_id}", response_model=UploadRead)
def upload_info(upload_id: str, session: SessionDep, principal: CurrentPrincipal) -> UploadRead:
    """Not part of tus: the upload's state as JSON."""
    return UploadRead.model_validate(uploads.get_upload(session, principal.scope, upload_id))
