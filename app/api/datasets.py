from __future__ import annotations

from fastapi import APIRouter, Response, status

from app.api.deps import CurrentPrincipal, QueueDep, RuntimeDep, SessionDep, SettingsDep
from app.errors import InvalidData
from app.models import Dataset, Job
from app.schemas import (
    BundleAdd,
    DatasetCreate,
    DatasetList,
    DatasetRead,
    IngestAccepted,
    JobRead,
    SequenceRead,
    SequencesAdd,
    SimulatedDatasetCreate,
    SimulationAccepted,
)
from app.services import datasets, jobs, simulation

router = APIRouter(tags=["datasets"])

#: Ingest requests reading at most this many bytes wait for the job and answer with its outcome.
SYNC_INGEST_MAX_BYTES = 256 * 1024 * 1024


def _read(session: SessionDep, dataset: Dataset) -> DatasetRead:
    seqs = datasets.dataset_sequences(session, dataset)
    return DatasetRead(
        **{k: getattr(dataset, k) for k in ("id", "name", "description", "created_at")},
        sequences=[SequenceRead.model_validate(s) for s in seqs],
        content_hash=datasets.content_hash(seqs),
    )


@router.post("/v1/datasets", response_model=DatasetRead, status_code=status.HTTP_201_CREATED)
def create_dataset(body: DatasetCreate, session: SessionDep,
                   principal: CurrentPrincipal) -> DatasetRead:
    return _read(session, datasets.create_dataset(session, principal.own_scope, body))


@router.post("/v1/datasets/simulated", response_model=SimulationAccepted,
             status_code=status.HTTP_202_ACCEPTED)
def create_simulated_dataset(body: SimulatedDatasetCreate, session: SessionDep, queue: QueueDep,
                             settings: SettingsDep, principal: CurrentPrincipal
                             ) -> SimulationAccepted:
    """A new dataset filled by a ``simulate`` job (every material x size, walk or BVH clip)."""
    dataset, job = simulation.create_simulated_dataset(session, queue, principal.own_scope,
                                                       settings, body)
    return SimulationAccepted(job=JobRead.model_validate(job), dataset=_read(session, dataset))


@router.get("/v1/datasets", response_model=DatasetList)
def list_datasets(session: SessionDep, principal: CurrentPrincipal) -> DatasetList:
    return DatasetList(items=[_read(session, d)
                              for d in datasets.list_datasets(session, principal.scope)])


@router.get("/v1/datasets/{dataset_id}", response_model=DatasetRead)
def get_dataset(dataset_id: str, session: SessionDep, principal: CurrentPrincipal) -> DatasetRead:
    return _read(session, datasets.get_dataset(session, principal.scope, dataset_id))


def _answer(session: SessionDep, runtime: RuntimeDep, principal: CurrentPrincipal,
            dataset_id: str, job: Job, size: int | None, response: Response) -> IngestAccepted:
    """Small ingests are answered with their outcome; large ones (or ones that estimate a
    body: ``size`` None) with the job (202)."""
    session.commit()  # the job's message is sent on commit; then we may wait for it
    if size is not None and size <= SYNC_INGEST_MAX_BYTES:
        done = jobs.wait_for_job(runtime.read_session_factory, job.id,
                                 runtime.settings.sync_wait_seconds)
        if done.state == "failed" and done.error and done.error.get("code") == "invalid_data":
            raise InvalidData(jobs.public_error(done.error))
        job = done
        if done.state == "succeeded":
            response.status_code = status.HTTP_201_CREATED
    dataset = datasets.get_dataset(session, principal.scope, dataset_id)
    return IngestAccepted(job=JobRead.model_validate(job), dataset=_read(session, dataset))


@router.post("/v1/datasets/{dataset_id}/sequences", response_model=IngestAccepted,
             status_code=status.HTTP_202_ACCEPTED,
             responses={201: {"model": IngestAccepted, "description": "ingested"}})
def add_sequences(dataset_id: str, body: SequencesAdd, response: Response, session: SessionDep,
                  queue: QueueDep, settings: SettingsDep, runtime: RuntimeDep,
                  principal: CurrentPrincipal) -> IngestAccepted:
    job, size = datasets.add_sequences(session, queue, principal.scope, settings, dataset_id,
                                       body)
    return _answer(session, runtime, principal, dataset_id, job, size, response)


@router.post("/v1/datasets/{dataset_id}/bundle", response_model=IngestAccepted,
             status_code=status.HTTP_202_ACCEPTED,
             responses={201: {"model": IngestAccepted, "description": "ingested"}})
def add_bundle(dataset_id: str, body: BundleAdd, response: Response, session: SessionDep,
               queue: QueueDep, settings: SettingsDep, runtime: RuntimeDep,
               principal: CurrentPrincipal) -> IngestAccepted:
    job, size = datasets.add_bundle(session, queue, principal.scope, settings, dataset_id,
                                    body.upload_id)
    return _answer(session, runtime, principal, dataset_id, job, size, response)
