"""The rules behind the admin dashboard: browser sessions, job tables, workers, datasets, models
and the 3D preview's arrays. Routers in ``app/dashboard`` only parse and render.

A session is opened by presenting an **admin** key once (member keys are refused); the cookie
carries a random token whose HMAC alone is stored, and each session has its own CSRF token.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy.orm import Session

from app.db import utcnow
from app.errors import AppError, Conflict, Forbidden, NotFound
from app.models import (
    AliasChange,
    ApiKey,
    ClothingModelRecord,
    DashboardSession,
    Dataset,
    DatasetSequence,
    Job,
    ModelVersion,
    SynthesisResultRecord,
)
from app.queue import JobQueue
from app.repositories import dashboard as repo
from app.repositories import datasets as datasets_repo
from app.repositories import jobs as jobs_repo
from app.repositories import models as models_repo
from app.repositories.scope import Scope
from app.services import auth, jobs, synthesis, training
from app.services.auth import Principal
from app.settings import Settings
from models_store import ModelStore

SESSION_LIFETIME = timedelta(hours=8)
#: Rows per page of the jobs table.
JOBS_PER_PAGE = 50
#: Worker tokens are ``host:pid:attempt``; the process is ``host:pid``.
_RECENT_WORKERS = timedelta(minutes=15)


class LoginRequired(AppError):
    """No valid dashboard session: pages redirect to the login page, actions answer 401."""

    status_code = 401
    code = "unauthorized"


@dataclass(frozen=True)
class DashboardUser:
    principal: Principal
    session_id: str
    csrf_token: str
    key_name: str
    key_prefix: str = ""


# --- sessions ------

def _token_hash(token: str, pepper: str) -> str:
    return hmac.new(pepper.encode(), f"dashboard-session:{token}".encode(),
                    hashlib.sha256).hexdigest()


def login(session: Session, key: str, *, pepper: str) -> tuple[str, DashboardUser]:
    """Exchange an admin key for a session; return the cookie token (never stored) and the user.

    :class:`Unauthorized` for an unknown/revoked key, :class:`Forbidden` for a member key.
    """
    principal = auth.authenticate(session, key.strip(), pepper=pepper)
    if not principal.is_admin:
        raise Forbidden("the dashboard is for admin keys only; this is a member key")
    now = utcnow()
    repo.delete_expired_sessions(session, now)
    token = secrets.token_urlsafe(32)
    row = repo.add_session(session, DashboardSession(
        token_hash=_token_hash(token, pepper), key_id=principal.key_id,
        csrf_token=secrets.token_urlsafe(32), created_at=now, expires_at=now + SESSION_LIFETIME,
    ))
    return token, DashboardUser(principal, row.id, row.csrf_token, "")


def current_user(session: Session, token: str | None, *, pepper: str) -> DashboardUser:
    """The session's admin, re-checked on every request (a revoked key ends its sessions)."""
    if not token:
        raise LoginRequired("log in with an admin key")
    found = repo.session_by_token_hash(session, _token_hash(token, pepper))
    if found is None:
        raise LoginRequired("your session has ended; log in again")
    row, key = found
    if row.expires_at < utcnow() or key.revoked_at is not None or key.role != "admin":
        repo.delete_session(session, row.id)
        raise LoginRequired("your session has ended; log in again")
    principal = Principal(key_id=key.id, studio_id=key.studio_id, role=key.role)
    return DashboardUser(principal, row.id, row.csrf_token, key.name, key.prefix)


def check_csrf(user: DashboardUser, presented: str | None) -> None:
    if not presented or not hmac.compare_digest(presented, user.csrf_token):
        raise Forbidden("missing or wrong CSRF token: reload the page and try again")


def logout(session: Session, user: DashboardUser) -> None:
    repo.delete_session(session, user.session_id)


# --- jobs ------

def job_row(job: Job, studios: dict[str, str], now: datetime | None = None) -> dict[str, Any]:
    """A job as the dashboard's tables show it (JSON-ready)."""
    now = now or utcnow()
    end = job.finished_at or now
    duration = (end - job.started_at).total_seconds() if job.started_at else None
    error = job.error or {}
    return {
        "id": job.id, "state": job.state, "stage": job.stage, "progress": job.progress,
        "kind": job.kind, "studio_id": job.studio_id,
        "studio": studios.get(job.studio_id, job.studio_id),
        "age_seconds": (now - job.created_at).total_seconds(), "duration_seconds": duration,
        "attempts": job.attempts, "cancel_requested": job.cancel_requested,
        "error": error.get("message") or error.get("code"),
        "created_at": job.created_at.isoformat(),
    }


def job_table(session: Session, scope: Scope, *, state: str | None = None,
              kind: str | None = None, studio_id: str | None = None,
              page: int = 1) -> dict[str, Any]:
    """One page of the jobs table (newest first) with the number of matching jobs and pages;
    a page past the last shows the last."""
    filters = {"state": state or None, "kind": kind or None, "studio_id": studio_id or None}
    total = repo.count_jobs(session, scope, **filters)
    pages = max(1, -(-total // JOBS_PER_PAGE))
    page = min(max(page, 1), pages)
    offset = (page - 1) * JOBS_PER_PAGE
    rows = repo.filter_jobs(session, scope, **filters, limit=JOBS_PER_PAGE, offset=offset)
    studios = repo.studio_names(session)
    now = utcnow()
    return {"items": [job_row(j, studios, now) for j in rows], "total": total, "page": page,
            "pages": pages, "first": offset + 1 if rows else 0, "last": offset + len(rows)}


def job_page(session: Session, scope: Scope, job_id: str) -> dict[str, Any]:
    job = jobs.get_job(session, scope, job_id)
    studios = repo.studio_names(session)
    result_id = None
    if job.kind == "synthesize" and job.state == "succeeded":
        result = models_repo.result_for_job(session, job.id)
        result_id = result.id if result else None
    return {"job": job, "row": job_row(job, studios), "params": job.params,
            "result": job.result, "error": job.error, "result_id": result_id,
            "log": jobs.job_log(session, job.id)}


def job_snapshot(session: Session, job_id: str, after: int) -> tuple[dict[str, Any], list[Any]]:
    job = jobs.get_job(session, Scope("", all_studios=True), job_id)
    row = job_row(job, repo.studio_names(session))
    row["error_detail"] = job.error
    row["result"] = job.result
    return row, jobs.job_log(session, job_id, after)


def retry_job(session: Session, queue: JobQueue, scope: Scope, job_id: str) -> Job:
    """A new job with the same kind, studio and inputs as a failed or cancelled one."""
    old = jobs.get_job(session, scope, job_id)
    if old.state not in ("failed", "cancelled"):
        raise Conflict(f"only failed or cancelled jobs can be retried (this one is {old.state})")
    new = jobs.create_job(session, queue, studio_id=old.studio_id, kind=old.kind,
                          params={**old.params, "retry_of": old.id})
    now = utcnow()
    jobs_repo.add_log(session, new.id, f"retry of job {old.id}", "info", now)
    jobs_repo.add_log(session, old.id, f"retried as job {new.id}", "info", now)
    return new


# --- workers and queues ------

def _process(token: str) -> str:
    return ":".join(token.split(":")[:2])


def workers_overview(session: Session, queue: JobQueue) -> dict[str, Any]:
    now = utcnow()
    recent = repo.jobs_with_worker_since(session, now - _RECENT_WORKERS)
    studios = repo.studio_names(session)
    workers: dict[str, dict[str, Any]] = {}
    for job in recent:
        name = _process(job.worker or "")
        w = workers.setdefault(name, {"name": name, "alive": False, "current": [],
                                      "last_seen": job.updated_at, "done": 0})
        w["last_seen"] = max(w["last_seen"], job.updated_at)
        live = job.state == "running" and job.lease_expires_at and job.lease_expires_at > now
        if live:
            w["alive"] = True
            w["current"].append(job_row(job, studios, now))
        elif job.state in jobs_repo.FINISHED:
            w["done"] += 1
    queued = repo.queued_by_queue(session)
    depth = getattr(queue, "depth", None)
    queues = []
    for name in sorted({*jobs.KIND_QUEUES.values(), *queued}):
        broker = depth(name) if callable(depth) else None
        queues.append({"name": name, "queued_jobs": queued.get(name, 0), "broker": broker})
    failures = [job_row(j, studios, now) for j in repo.failed_jobs(session, limit=20)]
    return {"workers": sorted(workers.values(), key=lambda w: (not w["alive"], w["name"])),
            "queues": queues, "failures": failures}


# --- datasets ------

@dataclass
class DatasetView:
    dataset: Dataset
    studio: str
    sequences: list[DatasetSequence]
    problems: list[dict[str, Any]] = field(default_factory=list)


def datasets_overview(session: Session, scope: Scope) -> list[DatasetView]:
    studios = repo.studio_names(session)
    failed = repo.failed_jobs(session, kind="ingest", limit=200)
    views = []
    for ds in datasets_repo.list_datasets(session, scope):
        view = DatasetView(ds, studios.get(ds.studio_id, ds.studio_id),
                           datasets_repo.sequences(session, ds.id))
        for job in failed:
            if job.params.get("dataset_id") != ds.id:
                continue
            error = job.error or {}
            for p in error.get("problems") or [error]:
                view.problems.append({"job_id": job.id, "at": job.finished_at, **p})
        views.append(view)
    return views


# --- models ------

@dataclass
class VersionView:
    version: ModelVersion
    aliases: list[str]
    metrics: dict[str, Any]
    lineage: dict[str, Any]
    ranges: dict[str, list[float]]  # semantic parameters (material, fit...)
    input_ranges: dict[str, list[float]]  # the motion features the regressor saw
    curve: dict[str, list[float]] | None


@dataclass
class ModelView:
    record: ClothingModelRecord
    studio: str
    aliases: dict[str, int]
    versions: list[VersionView]
    changes: list[AliasChange]
    results: list[SynthesisResultRecord]
    #: the keys named by the audit trail and the lineage, shown as the keys page shows them
    keys: dict[str, ApiKey] = field(default_factory=dict)


def _version_view(session: Session, v: ModelVersion, aliases: dict[str, int]) -> VersionView:
    m = v.manifest or {}
    metrics = dict(m.get("metrics") or {})
    curve = metrics.pop("pca_offset_error_curve", None)
    dataset = datasets_repo.get_dataset(session, Scope(v.studio_id), v.dataset_id)
    lineage = {
        "dataset": dataset.name if dataset else v.dataset_id, "dataset_id": v.dataset_id,
        "dataset_hash": v.dataset_hash, "config": m.get("config") or {},
        "code_version": m.get("code_version"), "created_by": m.get("created_by"),
        "job_id": v.job_id,
    }
    names = tuple(m.get("parameter_names") or ())
    ranges = dict(m.get("parameter_ranges") or {})
    semantic = {k: r for k, r in ranges.items() if k in names or k.startswith(
        tuple(f"{n}." for n in names) + tuple(f"{n}[" for n in names))}
    motion = {k: r for k, r in ranges.items() if k not in semantic}
    return VersionView(v, [a for a, n in aliases.items() if n == v.number], metrics, lineage,
                       semantic, motion, curve)


def model_overview(session: Session, store: ModelStore, record: ClothingModelRecord
                   ) -> ModelView:
    studios = repo.studio_names(session)
    aliases = training.aliases(store, record)
    versions = [_version_view(session, v, aliases) for v in training.list_versions(session, record)]
    changes = models_repo.alias_changes(session, record.id)
    keys = repo.keys_by_id(session, [c.key_id or "" for c in changes]
                           + [v.lineage.get("created_by") or "" for v in versions])
    return ModelView(record, studios.get(record.studio_id, record.studio_id), aliases,
                     versions, changes, models_repo.results_for_model(session, record.id), keys)


def models_overview(session: Session, store: ModelStore, scope: Scope) -> list[ModelView]:
    return [model_overview(session, store, r) for r in training.list_models(session, scope)]


def get_model(session: Session, scope: Scope, model_id: str) -> ClothingModelRecord:
    record = models_repo.get_model_by_id(session, model_id)
    if record is None or not (scope.all_studios or record.studio_id == scope.studio_id):
        raise NotFound(f"no model {model_id!r}")
    return record


def promote(session: Session, store: ModelStore, user: DashboardUser, model_id: str,
            alias: str, version: int, expected_current: int | None) -> AliasChange:
    """Move an alias after the admin confirmed "from ``expected_current`` to ``version``";
    refused (409) when someone else moved it in between."""
    record = get_model(session, user.principal.scope, model_id)
    current = training.aliases(store, record).get(alias)
    if current != expected_current:
        raise Conflict(
            f"{alias!r} now points at version {current}, not {expected_current}: reload the page"
        )
    return training.set_alias(session, store, Scope(record.studio_id), record.name, alias,
                              version, actor=user.principal.key_id, via="dashboard")


# --- the preview's arrays ------

@dataclass
class PreviewData:
    title: str
    fps: float
    clothing_vertices: Any  # (T, V, 3) float32
    clothing_faces: Any  # (F, 3) uint32
    body_vertices: Any = None  # (T, B, 3) float32 or None
    body_faces: Any = None  # (G, 3) uint32 or None (points only)
    error_mm: Any = None  # (T, V) float32 or None
    ground_truth: str | None = None
    notes: list[str] = field(default_factory=list)


def _f32(a: Any) -> Any:
    import numpy as np

    return np.ascontiguousarray(a, dtype=np.float32)


def _u32(a: Any) -> Any:
    import numpy as np

    return np.ascontiguousarray(a, dtype=np.uint32)


def result_quality(session: Session, scope: Scope, result_id: str) -> dict[str, Any] | None:
    """The quality report of a synthesized result (None for results made before it existed)."""
    return synthesis.get_result(session, scope, result_id).quality


def result_preview(session: Session, settings: Settings, scope: Scope, result_id: str
                   ) -> PreviewData:
    """A synthesized sequence, its body when it was requested, and the per-vertex error against
    the ground truth when the motion came from a stored sequence of the same garment."""
    import numpy as np

    from app.services import datasets
    from clothlayer import formats

    result = synthesis.get_result(session, scope, result_id)
    record, version = synthesis.result_version(session, result)
    directory = synthesis.result_dir(settings, result)
    if not (directory / synthesis.CLOTHING_FILE).is_file():
        raise NotFound(f"result {result.id} has no files")
    clothing = formats.read_mesh_sequence(directory / synthesis.CLOTHING_FILE)
    data = PreviewData(title=f"{record.name} v{version.number} — result {result.id[:8]}",
                       fps=float(clothing.fps), clothing_vertices=_f32(clothing.vertices),
                       clothing_faces=_u32(clothing.faces))
    # the body the request asked for, else the one the worker kept for this preview (results
    # made before it kept one have neither)
    for name in (synthesis.BODY_FILE, synthesis.PREVIEW_BODY_FILE):
        if (directory / name).is_file():
            body = formats.read_mesh_sequence(directory / name)
            data.body_vertices, data.body_faces = _f32(body.vertices), _u32(body.faces)
            break
    else:
        data.notes.append("this result has no body mesh (made before results kept one)")
    job = jobs_repo.get_job(session, Scope("", all_studios=True), result.job_id)
    motion = ((job.params.get("request") or {}).get("motion") or {}) if job else {}
    seq_id = motion.get("sequence_id")
    if seq_id:
        row = datasets_repo.get_sequence(session, Scope(result.studio_id), seq_id)
        if row is not None and row.state == "valid":
            truth = formats.read_sequence_npz(datasets.canonical_path(settings, row)).clothing
            if truth.vertices.shape == clothing.vertices.shape:
                diff = clothing.vertices - truth.vertices
                data.error_mm = _f32(np.linalg.norm(diff, axis=-1) * 1000.0)
                data.ground_truth = f"sequence {row.name}"
            else:
                data.notes.append(f"ground truth {row.name} has another shape "
                                  f"{truth.vertices.shape}; no error colouring")
    return data


def sequence_preview(session: Session, settings: Settings, scope: Scope, sequence_id: str
                     ) -> PreviewData:
    """An uploaded (ingested) sequence: its clothing, and its body vertices when stored."""
    from app.services import datasets
    from clothlayer import formats

    row = datasets.get_sequence(session, scope, sequence_id)
    seq = formats.read_sequence_npz(datasets.canonical_path(settings, row))
    data = PreviewData(title=f"sequence {row.name}", fps=float(seq.clothing.fps),
                       clothing_vertices=_f32(seq.clothing.vertices),
                       clothing_faces=_u32(seq.clothing.faces))
    body_file = datasets.body_mesh_file(datasets.canonical_path(settings, row))
    if body_file.is_file():  # posed from the sequence's pose (or its vertices) at ingest
        body = formats.read_mesh_sequence(body_file)
        data.body_vertices, data.body_faces = _f32(body.vertices), _u32(body.faces)
    elif seq.body.vertices is not None:
        data.body_vertices = _f32(seq.body.vertices)
    else:
        data.notes.append("this sequence was stored before ingest posed its body for the "
                          "preview: its body is pose parameters only (no mesh)")
    return data


def sequence_thumbnail(session: Session, settings: Settings, scope: Scope, sequence_id: str,
                       size: int = 160) -> str:
    """An SVG of the sequence's first frame seen from the front (Z-up, facing -Y)."""
    from app.services import datasets
    from clothlayer import formats

    row = datasets.get_sequence(session, scope, sequence_id)
    seq = formats.read_sequence_npz(datasets.canonical_path(settings, row))
    return mesh_svg(seq.clothing.vertices[0], seq.clothing.faces, size)


def mesh_svg(vertices: Any, faces: Any, size: int = 160, max_faces: int = 4000) -> str:
    """Flat-shaded triangles drawn back to front (painter's algorithm): no GPU, no browser.

    vertices : (n, 3) float, faces : (m, 3) int.
    """
    import numpy as np

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) > max_faces:
        f = f[np.linspace(0, len(f) - 1, max_faces).astype(np.int64)]
    tri = v[f]  # (m, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    shade = 0.35 + 0.65 * np.abs(normal[:, 1])
    order = np.argsort(-tri[:, :, 1].mean(axis=1))  # far (+Y) first
    lo, hi = v[:, [0, 2]].min(axis=0), v[:, [0, 2]].max(axis=0)
    scale = (size - 8) / max(float((hi - lo).max()), 1e-9)
    cx = (size - (hi[0] - lo[0]) * scale) / 2
    cy = (size - (hi[1] - lo[1]) * scale) / 2
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}" '
             f'viewBox="0 0 {size} {size}"><rect width="100%" height="100%" fill="#f4f5f7"/>']
    for i in order:
        pts = " ".join(f"{cx + (x - lo[0]) * scale:.1f},{size - cy - (z - lo[1]) * scale:.1f}"
                       for x, _, z in tri[i])
        g = int(70 + 150 * shade[i])
        parts.append(f'<polygon points="{pts}" fill="rgb({g // 3},{g // 2},{g})"/>')
    parts.append("</svg>")
    return "".join(parts)
