"""The API client: one :class:`Client` per server and key.

Each method is one step of docs/api.md's walk-through (upload, dataset, train, synthesize,
download); the ones that start a job wait for it by default, showing its progress on stderr,
and raise :class:`~clothlayer.client.errors.JobFailedError` with the job's error when it fails.
Every answer that is not a success raises the
:class:`~clothlayer.client.errors.ClothlayerAPIError` subclass of its code.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

import httpx

from clothlayer.client.errors import (
    ClothlayerClientError,
    ClothlayerConnectionError,
    JobCancelledError,
    JobFailedError,
    JobTimeoutError,
    api_error,
)
from clothlayer.client.upload import (
    DEFAULT_CHUNK_SIZE,
    ChunkCallback,
    UploadResult,
    UploadState,
    default_state_file,
    tus_upload,
)
from clothlayer.formats.archive import atomic_output

#: Formats ``GET /v1/results/<id>/files/<fmt>`` serves (``usd`` is served as ``usdc``).
DOWNLOAD_FORMATS = ("npz", "zip", "pc2", "glb", "usdc", "usd")
FINISHED_STATES = ("succeeded", "failed", "cancelled")

#: ``progress(job)`` after each poll of a job.
JobCallback = Callable[[dict[str, Any]], None]


class Client:
    """A client of one clothlayer server, authenticated by one API key.

    Parameters
    ----------
    url : str
        The server, e.g. ``http://127.0.0.1:8000`` (what ``clothlayer serve`` prints).
    key : str
        An API key (``cl_...``), sent as ``Authorization: Bearer``.
    timeout : float
        Seconds to wait for any one answer. A synchronous synthesis or ingest may take the
        server's ``sync_wait_seconds`` (60 s by default) before it answers.
    state_file : Path or None, optional
        Where unfinished uploads are remembered so that they resume
        (default ``$CLOTHLAYER_CACHE_DIR/uploads.json``); ``False`` disables resuming.
    progress : bool
        Whether uploads and job waits print a progress bar to stderr.
    transport : httpx.BaseTransport, optional
        For tests (``httpx.MockTransport``).

    Examples
    --------
    >>> with Client("http://127.0.0.1:8000", "cl_...") as c:          # doctest: +SKIP
    ...     clothing = c.upload("walk.zip")
    ...     body = c.upload("walk_body.npz")
    ...     ds = c.create_dataset("skirts")
    ...     c.add_sequences(ds["id"], [{"name": "walk", "clothing_upload_id": clothing,
    ...                                 "body_upload_id": body, "fps": 30}])
    ...     version = c.train("skirt", ds["id"], {"n_components": 40})
    ...     result = c.synthesize("skirt", version["number"], {"walk": {"frames": 90}})
    ...     c.download(result["id"], "glb", "walk.glb")
    """

    def __init__(self, url: str, key: str, *, timeout: float = 120.0,
                 state_file: Path | str | None | bool = None, progress: bool = True,
                 transport: httpx.BaseTransport | None = None) -> None:
        if not url or not re.match(r"^https?://", url):
            raise ClothlayerClientError(
                f"the server URL must start with http:// or https://, not {url!r}")
        if not key:
            raise ClothlayerClientError("an API key is required (--key or CLOTHLAYER_KEY)")
        self.url = url.rstrip("/")
        self.key = key
        self.progress = progress
        if state_file is False:
            self.state: UploadState | None = None
        else:
            path = default_state_file() if state_file in (None, True) else Path(str(state_file))
            self.state = UploadState(path)
        self.http = httpx.Client(base_url=self.url, timeout=timeout, transport=transport,
                                 headers={"Authorization": f"Bearer {key}"})

    # ------------------------------------------------------------------------- plumbing

    def close(self) -> None:
        """Close the connection pool."""
        self.http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        """Send one request; an answer of 400 or more raises its typed error.

        Raises
        ------
        ClothlayerAPIError
            The subclass of the API's ``error`` code, with ``status``, ``error``, ``detail``.
        ClothlayerConnectionError
            No answer (server down, connection dropped, timeout).
        """
        try:
            response = self.http.request(method, path, **kwargs)
        except httpx.HTTPError as exc:
            raise ClothlayerConnectionError(f"{method} {self.url}{path}: {exc}") from exc
        self._raise_for(response)
        return response

    def _raise_for(self, response: httpx.Response) -> None:
        if response.status_code >= 400:
            response.read()
            raise api_error(response.status_code, response.content,
                            method=response.request.method, url=str(response.request.url))

    def _json(self, method: str, path: str, **kwargs: Any) -> Any:
        return self.request(method, path, **kwargs).json()

    def me(self) -> dict[str, Any]:
        """The key's own record (``studio_id``, ``role``...): a cheap check that it works."""
        return dict(self._json("GET", "/v1/me"))

    def body_model(self, model: str | None = None) -> dict[str, Any]:
        """What synthesis requests are written against: joint order, shape parameters and
        their ranges (``GET /v1/body-model``)."""
        return dict(self._json("GET", "/v1/body-model",
                               params={"model": model} if model else None))

    # -------------------------------------------------------------------------- uploads

    def upload(self, path: Path | str, *, filename: str | None = None,
               chunk_size: int = DEFAULT_CHUNK_SIZE, resume: bool = True,
               on_chunk: ChunkCallback | None = None) -> str:
        """Upload a file or a folder (as ``<folder>.zip``) with tus; return the upload id.

        If an earlier call for the same content, server and key was interrupted, this one
        resumes from the server's offset. See :meth:`upload_file` for the parameters.
        """
        return self.upload_file(path, filename=filename, chunk_size=chunk_size, resume=resume,
                                on_chunk=on_chunk).id

    def upload_file(self, path: Path | str, *, filename: str | None = None,
                    chunk_size: int = DEFAULT_CHUNK_SIZE, resume: bool = True,
                    on_chunk: ChunkCallback | None = None) -> UploadResult:
        """Upload a file or a folder with tus and say how it went.

        Parameters
        ----------
        path : Path or str
            A file (``.zip``/``.tar.gz`` of OBJ or PLY frames, ``.npz``, ``.pc2``, ``.usdc``,
            ``.bvh``, a bundle ``.zip``) or a folder (of frames, or a bundle with
            ``dataset.json``), which is zipped.
        filename : str, optional
            The name the server gets; its suffix decides the format
            (default the file's name, ``<folder>.zip`` for a folder).
        chunk_size : int
            Bytes per PATCH (default 16 MiB).
        resume : bool
            Look for an unfinished upload of the same content in the state file.
        on_chunk : callable, optional
            ``on_chunk(offset, total)`` after each chunk; with ``progress`` a bar is shown too.

        Returns
        -------
        UploadResult
            ``id``, ``filename``, ``size`` and ``resumed_from`` (the offset it started at).
        """
        state = self.state if resume else None
        with self._upload_bar(Path(path)) as bar:
            def report(offset: int, total: int) -> None:
                bar(offset, total)
                if on_chunk is not None:
                    on_chunk(offset, total)

            return tus_upload(self.http, f"{self.url}/v1/uploads", self.key, Path(path),
                              filename=filename, chunk_size=chunk_size, state=state,
                              on_chunk=report)

    @contextlib.contextmanager
    def _upload_bar(self, path: Path) -> Iterator[ChunkCallback]:
        if not self.progress:
            yield lambda offset, total: None
            return
        from tqdm import tqdm

        bars: list[Any] = []  # made at the first report, when the size (a folder's zip's) is known

        def update(offset: int, total: int) -> None:
            if not bars:
                bars.append(tqdm(desc=f"upload {path.name}", total=total, initial=offset,
                                 unit="B", unit_scale=True, file=sys.stderr, leave=True))
            bars[0].update(offset - bars[0].n)

        try:
            yield update
        finally:
            for bar in bars:
                bar.close()

    def get_upload(self, upload_id: str) -> dict[str, Any]:
        """The upload's state as JSON (``offset``, ``length``, ``state``, ``filename``)."""
        return dict(self._json("GET", f"/v1/uploads/{upload_id}"))

    # ------------------------------------------------------------------------- datasets

    def create_dataset(self, name: str, description: str = "") -> dict[str, Any]:
        """A new, empty dataset (``POST /v1/datasets``); returns it (``id``...)."""
        return dict(self._json("POST", "/v1/datasets",
                               json={"name": name, "description": description}))

    def get_dataset(self, dataset_id: str) -> dict[str, Any]:
        """The dataset with its sequences and content hash."""
        return dict(self._json("GET", f"/v1/datasets/{dataset_id}"))

    def add_sequences(self, dataset_id: str, sequences: list[dict[str, Any]], *,
                      wait: bool = True, timeout: float | None = None,
                      **options: Any) -> dict[str, Any]:
        """Ingest sequences from finished uploads (``POST .../sequences``).

        Parameters
        ----------
        dataset_id : str
        sequences : list of dict
            Each ``{"name", "clothing_upload_id", "body_upload_id"?, "fps"?, "units"?,
            "up_axis"?, "parameters"?, "format"?}`` (docs/api.md §2).
        wait : bool
            When the server answers with a running job (large or body-estimating ingests),
            wait for it.
        timeout : float, optional
            Seconds to wait for the job (default: no limit).
        **options
            ``body_model``, ``estimation`` (for sequences without a body).

        Returns
        -------
        dict
            The server's answer: ``{"job": ..., "dataset": ...}``, the dataset as it is once
            the job finished when waiting.
        """
        body = {"sequences": sequences, **options}
        answer = self._json("POST", f"/v1/datasets/{dataset_id}/sequences", json=body)
        return self._ingested(dataset_id, answer, wait, timeout)

    def add_bundle(self, dataset_id: str, upload_id: str, *, wait: bool = True,
                   timeout: float | None = None) -> dict[str, Any]:
        """Ingest a dataset bundle (a zip with ``dataset.json``) from a finished upload; see
        :meth:`add_sequences` for ``wait``, ``timeout`` and the answer."""
        answer = self._json("POST", f"/v1/datasets/{dataset_id}/bundle",
                            json={"upload_id": upload_id})
        return self._ingested(dataset_id, answer, wait, timeout)

    def _ingested(self, dataset_id: str, answer: dict[str, Any], wait: bool,
                  timeout: float | None) -> dict[str, Any]:
        job = answer["job"]
        if wait and job["state"] not in FINISHED_STATES:
            job = self.wait_job(job["id"], timeout=timeout)
            answer = {"job": job, "dataset": self.get_dataset(dataset_id)}
        elif job["state"] == "failed":
            raise JobFailedError(job)
        return dict(answer)

    # ----------------------------------------------------------------------------- jobs

    def get_job(self, job_id: str) -> dict[str, Any]:
        """The job with its log (``GET /v1/jobs/<id>``)."""
        return dict(self._json("GET", f"/v1/jobs/{job_id}"))

    def cancel_job(self, job_id: str) -> dict[str, Any]:
        """Ask the job to stop; it ends ``cancelled`` at its next check."""
        return dict(self._json("POST", f"/v1/jobs/{job_id}/cancel"))

    def wait_job(self, job_id: str, *, timeout: float | None = None, poll: float = 1.0,
                 on_update: JobCallback | None = None) -> dict[str, Any]:
        """Poll the job until it finishes; return it when it succeeded.

        Parameters
        ----------
        job_id : str
        timeout : float, optional
            Seconds to wait at most (default: no limit).
        poll : float
            Seconds between polls.
        on_update : callable, optional
            ``on_update(job)`` after each poll.

        Raises
        ------
        JobFailedError
            The job failed: ``error`` and ``detail`` are the job's error (``field``, ``file``,
            ``message``...).
        JobCancelledError
            The job was cancelled.
        JobTimeoutError
            ``timeout`` passed first; the job goes on running.
        """
        start = time.monotonic()
        with self._job_bar() as bar:
            while True:
                job = self.get_job(job_id)
                bar(job)
                if on_update is not None:
                    on_update(job)
                if job["state"] == "succeeded":
                    return job
                if job["state"] == "failed":
                    raise JobFailedError(job)
                if job["state"] == "cancelled":
                    raise JobCancelledError(job)
                if timeout is not None and time.monotonic() - start > timeout:
                    raise JobTimeoutError(job, timeout)
                time.sleep(poll)

    @contextlib.contextmanager
    def _job_bar(self) -> Iterator[JobCallback]:
        if not self.progress:
            yield lambda job: None
            return
        from tqdm import tqdm

        bar = tqdm(total=1000, file=sys.stderr, leave=True, desc="job",
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}]")

        def update(job: dict[str, Any]) -> None:
            stage = job["state"] if job["stage"] == job["state"] else \
                f"{job['state']}, {job['stage']}"
            bar.set_description_str(f"{job['kind']} job {job['id'][:8]} ({stage})",
                                    refresh=False)
            bar.update(max(0, int(float(job["progress"] or 0) * 1000) - bar.n))
            bar.refresh()

        try:
            yield update
        finally:
            bar.close()

    # ------------------------------------------------------------------------- training

    def train(self, model: str, dataset_id: str, config: dict[str, Any] | None = None, *,
              wait: bool = True, timeout: float | None = None) -> dict[str, Any]:
        """Train a new version of ``model`` on a dataset.

        Parameters
        ----------
        model : str
            The model's name (created on its first version).
        dataset_id : str
        config : dict, optional
            Training options (``n_components``, ``max_iterations``, ``hidden_units``...: the
            core's ``TrainingConfig``); unknown ones are refused with 422 naming them.
        wait : bool
            Wait for the training job and return the new version; else return the job.
        timeout : float, optional
            Seconds to wait (default: no limit).

        Returns
        -------
        dict
            The version (``number``, ``manifest`` with its metrics) or, without ``wait``, the
            queued job.
        """
        job = self._json("POST", f"/v1/models/{model}/versions",
                         json={"dataset_id": dataset_id, "config": config or {}})
        if not wait:
            return dict(job)
        done = self.wait_job(job["id"], timeout=timeout)
        return self.get_version(model, done["result"]["version"])

    def get_version(self, model: str, ref: int | str) -> dict[str, Any]:
        """A version by number or alias, with its manifest."""
        return dict(self._json("GET", f"/v1/models/{model}/versions/{ref}"))

    def set_alias(self, model: str, alias: str, version: int) -> dict[str, Any]:
        """Point ``alias`` (``production``...) at ``version``."""
        return dict(self._json("PUT", f"/v1/models/{model}/aliases/{alias}",
                               json={"version": version}))

    # ------------------------------------------------------------------------ synthesis

    def synthesize(self, model: str, ref: int | str = "latest",
                   motion: dict[str, Any] | None = None, *,
                   shape: dict[str, float] | None = None,
                   parameters: dict[str, Any] | None = None, include_body: bool = False,
                   extrapolation: str = "bounded", resolve_collisions: bool = True,
                   wait: bool = True, timeout: float | None = None) -> dict[str, Any]:
        """Synthesize a sequence from a version (number or alias) of ``model``.

        Parameters
        ----------
        model : str
        ref : int or str
            Version number or alias (default ``latest``).
        motion : dict
            Exactly one of ``{"walk": {"frames": 90, "speed": 1.3, ...}}``,
            ``{"sequence_id": ...}``, ``{"bvh_upload_id": ...}`` or
            ``{"arrays": {"pose": (T, J, 3), "translation": (T, 3)}}``, with an optional
            ``fps`` (docs/api.md §5). Default: the API's default walk.
        shape : dict, optional
            Anny phenotypes in [0, 1] (``height``, ``weight``...).
        parameters : dict, optional
            Semantic parameters by the names the model was trained with.
        include_body, extrapolation, resolve_collisions
            As the API's fields of the same names.
        wait : bool
            A long request answers with a job: wait for it and return its result (else
            return ``{"job": ...}``).
        timeout : float, optional
            Seconds to wait for such a job.

        Returns
        -------
        dict
            The result: ``id``, ``n_frames``, ``warnings``, ``quality``, ``downloads``.
        """
        body = {"motion": motion if motion is not None else {"walk": {}},
                "shape": shape or {}, "parameters": parameters or {},
                "include_body": include_body, "extrapolation": extrapolation,
                "resolve_collisions": resolve_collisions}
        response = self.request("POST", f"/v1/models/{model}/versions/{ref}/synthesize",
                                json=body)
        answer = response.json()
        if response.status_code != 202:
            return dict(answer)
        if not wait:
            return dict(answer)
        job = self.wait_job(answer["job"]["id"], timeout=timeout)
        return dict(self._json("GET", f"/v1/jobs/{job['id']}/result"))

    def get_result(self, result_id: str) -> dict[str, Any]:
        """A synthesis result (``n_frames``, ``quality``, ``downloads``)."""
        return dict(self._json("GET", f"/v1/results/{result_id}"))

    def download(self, result_id: str, fmt: str, out: Path | str | None = None) -> Path:
        """Download a result in ``fmt`` (``npz``, ``zip``, ``pc2``, ``glb``, ``usdc``/``usd``).

        Parameters
        ----------
        result_id : str
        fmt : str
        out : Path or str, optional
            The file to write, or a folder to write the server's file name into (default the
            current folder). Written to a temporary file first, so a broken download never
            leaves a partial file under the name.

        Returns
        -------
        Path
            The file written.
        """
        if fmt not in DOWNLOAD_FORMATS:
            raise ClothlayerClientError(
                f"unknown download format {fmt!r}; expected one of {', '.join(DOWNLOAD_FORMATS)}")
        target = Path(out) if out is not None else Path.cwd()
        path = f"/v1/results/{result_id}/files/{fmt}"
        try:
            with self.http.stream("GET", path) as response:
                self._raise_for(response)
                if target.is_dir():
                    target = target / _attachment_name(response, f"{result_id}.{fmt}")
                target.parent.mkdir(parents=True, exist_ok=True)
                with atomic_output(target) as fh:
                    for block in response.iter_bytes(1 << 20):
                        fh.write(block)
        except httpx.HTTPError as exc:
            raise ClothlayerConnectionError(f"GET {self.url}{path}: {exc}") from exc
        return target


def _attachment_name(response: httpx.Response, default: str) -> str:
    """The file name of ``Content-Disposition: attachment; filename=...``, without folders."""
    match = re.search(r'filename="?([^";]+)"?', response.headers.get("content-disposition", ""))
    name = os.path.basename(match.group(1)) if match else ""
    return name if name and name not in (".", "..") else default
