from __future__ import annotations

from fastapi import APIRouter, Response, status
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse

from app.api.deps import (
    CurrentPrincipal,
    QueueDep,
    RuntimeDep,
    SessionDep,
    SettingsDep,
    StoreDep,
)
from app.errors import InvalidData
from app.models import ClothingModelRecord, ModelVersion, SynthesisResultRecord
from app.schemas import (
    AliasRead,
    AliasSet,
    JobRead,
    ModelList,
    ModelRead,
    QualityRead,
    ResultRead,
    SynthesisAccepted,
    SynthesisCreate,
    VersionCreate,
    VersionRead,
)
from app.services import jobs, results, synthesis, training
from models_store import ModelStore

router = APIRouter(tags=["models"])


def _model(session: SessionDep, store: ModelStore, record: ClothingModelRecord) -> ModelRead:
    return ModelRead(
        name=record.name, created_at=record.created_at,
        versions=[v.number for v in training.list_versions(session, record)],
        aliases=training.aliases(store, record),
    )


def _version(store: ModelStore, record: ClothingModelRecord, v: ModelVersion) -> VersionRead:
    names = [a for a, n in training.aliases(store, record).items() if n == v.number]
    return VersionRead(number=v.number, model=record.name, job_id=v.job_id,
                       dataset_id=v.dataset_id, dataset_hash=v.dataset_hash,
                       created_at=v.created_at, aliases=names, manifest=v.manifest)


@router.get("/v1/models", response_model=ModelList)
def list_models(session: SessionDep, store: StoreDep, principal: CurrentPrincipal) -> ModelList:
    return ModelList(items=[_model(session, store, r)
                            for r in training.list_models(session, principal.scope)])


@router.get("/v1/models/{name}", response_model=ModelRead)
def get_model(name: str, session: SessionDep, store: StoreDep,
              principal: CurrentPrincipal) -> ModelRead:
    return _model(session, store, training.get_model(session, principal.scope, name))


@router.post("/v1/models/{name}/versions", response_model=JobRead,
             status_code=status.HTTP_202_ACCEPTED)
def create_version(name: str, body: VersionCreate, session: SessionDep, queue: QueueDep,
                   principal: CurrentPrincipal) -> JobRead:
    """Train a new version on a dataset; the job's result names the version number."""
    job = training.request_version(session, queue, principal.own_scope, name, body,
                                   requested_by=principal.key_id)
    return JobRead.model_validate(job)


@router.get("/v1/models/{name}/versions", response_model=list[VersionRead])
def list_versions(name: str, session: SessionDep, store: StoreDep,
                  principal: CurrentPrincipal) -> list[VersionRead]:
    record = training.get_model(session, principal.scope, name)
    return [_version(store, record, v) for v in training.list_versions(session, record)]


@router.get("/v1/models/{name}/versions/{ref}", response_model=VersionRead)
def get_version(name: str, ref: str, session: SessionDep, store: StoreDep,
                principal: CurrentPrincipal) -> VersionRead:
    record = training.get_model(session, principal.scope, name)
    return _version(store, record, training.resolve_version(session, store, record, ref))


@router.put("/v1/models/{name}/aliases/{alias}", response_model=AliasRead)
def set_alias(name: str, alias: str, body: AliasSet, session: SessionDep, store: StoreDep,
              principal: CurrentPrincipal) -> AliasRead:
    training.set_alias(session, store, principal.scope, name, alias, body.version,
                       actor=principal.key_id)
    return AliasRead(model=name, alias=alias, version=body.version)


@router.delete("/v1/models/{name}/aliases/{alias}", status_code=204, response_class=Response)
def delete_alias(name: str, alias: str, session: SessionDep, store: StoreDep,
                 principal: CurrentPrincipal) -> Response:
    training.delete_alias(session, store, principal.scope, name, alias, actor=principal.key_id)
    return Response(status_code=204)


def _result(session: SessionDep, result: SynthesisResultRecord) -> ResultRead:
    record, version = synthesis.result_version(session, result)
    return ResultRead(
        id=result.id, model=record.name, version=version.number, n_frames=result.n_frames,
        n_vertices=result.n_vertices, warnings=result.warnings,
        quality=QualityRead.model_validate(result.quality) if result.quality else None,
        created_at=result.created_at,
        downloads={fmt: f"/v1/results/{result.id}/files/{fmt}" for fmt in results.FORMATS},
    )


@router.post("/v1/models/{name}/versions/{ref}/synthesize", response_model=ResultRead,
             responses={202: {"model": SynthesisAccepted,
                              "description": "long request: poll the job"}})
def synthesize(name: str, ref: str, body: SynthesisCreate,
               session: SessionDep, queue: QueueDep, store: StoreDep, settings: SettingsDep,
               runtime: RuntimeDep, principal: CurrentPrincipal) -> ResultRead | JSONResponse:
    """Synchronous up to ``sync_max_frames`` frames (default 300); otherwise 202 with a job."""
    job, wait = synthesis.request_synthesis(session, queue, store, principal.scope, settings,
                                            name, ref, body)
    session.commit()  # send the job, then wait for it
    if wait:
        done = jobs.wait_for_job(runtime.read_session_factory, job.id, settings.sync_wait_seconds)
        if done.state == "succeeded":
            result = synthesis.result_for_job(session, done)
            if result is not None:
                return _result(session, result)
        if done.state == "failed" and done.error:
            if done.error.get("code") in ("invalid_data", "invalid_request"):
                raise InvalidData(jobs.public_error(done.error))
        job = done
    # a JSONResponse, not the model: the route's response_model is the 200 body (ResultRead)
    accepted = SynthesisAccepted(job=JobRead.model_validate(job))
    return JSONResponse(accepted.model_dump(mode="json"), status_code=status.HTTP_202_ACCEPTED)


@router.get("/v1/results/{result_id}", response_model=ResultRead)
def get_result(result_id: str, session: SessionDep, principal: CurrentPrincipal) -> ResultRead:
    return _result(session, synthesis.get_result(session, principal.scope, result_id))


@router.get("/v1/jobs/{job_id}/result", response_model=ResultRead)
def job_result(job_id: str, session: SessionDep, principal: CurrentPrincipal) -> ResultRead:
    job = jobs.get_job(session, principal.scope, job_id)
    result = synthesis.result_for_job(session, job)
    if result is None:
        from app.errors import NotFound

        raise NotFound(f"job {job_id} has no synthesis result (state {job.state})")
    return _result(session, result)


@router.get("/v1/results/{result_id}/files/{fmt}", response_class=FileResponse,
            responses={200: {"content": {"application/octet-stream": {}}}})
def download(result_id: str, fmt: str, session: SessionDep, settings: SettingsDep,
             principal: CurrentPrincipal) -> Response:
    """``npz``, ``zip`` (OBJ per frame), ``pc2``, ``glb`` or ``usdc`` (also as ``usd``)."""
    result = synthesis.get_result(session, principal.scope, result_id)
    out = results.download(settings, result, fmt)
    # From a folder the file is sent as it is; from S3 the object is streamed through the API,
    # not redirected to a presigned URL: the client (clothlayer.client, httpx) does not follow
    # redirects, and the bucket's endpoint may not be reachable from where the client runs.
    if out.path is not None:
        return FileResponse(out.path, media_type=out.media, filename=out.filename)
    assert out.blocks is not None
    return StreamingResponse(out.blocks, media_type=out.media, headers={
        "Content-Length": str(out.size),
        "Content-Disposition": f'attachment; filename="{out.filename}"'})
