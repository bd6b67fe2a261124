"""Resumable uploads (tus 1.0, with tuspy) and the state file that lets them resume.

A file is sent in chunks of ``chunk_size`` bytes, each with its ``Upload-Checksum`` (sha256).
The upload's URL is written to a small JSON state file as soon as the server has created it,
keyed by the server, the API key and the file's content; when an upload is interrupted (the
connection dropped, the process was killed), uploading the same file again to the same server
with the same key asks the server for its offset (``HEAD``) and sends only the rest. Once the
upload is complete its entry is removed.

A folder is sent as a zip of its files (paths relative to the folder, sorted, with fixed
timestamps and permissions), so the same folder zips to the same bytes every time and its
upload resumes like a file's. The server tells a file's format by the ``filename`` in the tus
metadata: a folder goes up as ``<folder name>.zip`` (a folder of OBJ/PLY frames is then a
sequence, a folder with ``dataset.json`` a bundle).
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import os
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urljoin

import httpx

from clothlayer.client.errors import (
    ClothlayerClientError,
    ClothlayerConnectionError,
    GoneError,
    NotFoundError,
    api_error,
)

TUS_VERSION = "1.0.0"
#: Chunk size by default: large enough that a PATCH's overhead is small on a fast link, small
#: enough that a dropped connection loses little.
DEFAULT_CHUNK_SIZE = 16 * 1024 * 1024
#: Name of the state file in the cache folder.
STATE_FILE_NAME = "uploads.json"

#: ``on_chunk(offset, total)``: called with the server's offset after each chunk.
ChunkCallback = Callable[[int, int], None]


def default_state_file() -> Path:
    """``$CLOTHLAYER_CACHE_DIR/uploads.json`` (default ``~/.cache/clothlayer/uploads.json``),
    next to the body model's caches (clothlayer.body.anny_model.cache_dir)."""
    root = os.environ.get("CLOTHLAYER_CACHE_DIR") or Path.home() / ".cache" / "clothlayer"
    return Path(root) / STATE_FILE_NAME


@dataclass(frozen=True)
class UploadResult:
    """A finished upload.

    Attributes
    ----------
    id : str
        The upload id, for ``clothing_upload_id``, ``body_upload_id``, ``upload_id``...
    filename : str
        The name the server knows it by (a folder's is ``<folder>.zip``).
    size : int
        Bytes uploaded in all.
    resumed_from : int
        The server's offset this call started from: 0 for a new upload, more when it resumed.
    """

    id: str
    filename: str
    size: int
    resumed_from: int


class UploadState:
    """Upload URLs of unfinished uploads in one JSON file (``{key: {"url", "filename",
    "size"}}``), rewritten by an atomic replace under a lock file (``flock``), so that
    uploads in parallel processes do not drop each other's entries. A lost or corrupt entry
    costs a restart, never a wrong resume (the key holds the file's sha256)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            import fcntl
        except ImportError:  # not POSIX: the atomic replace alone
            yield
            return
        with open(self.path.with_name(self.path.name + ".lock"), "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    def _read(self) -> dict[str, dict[str, Any]]:
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return {}
        except (OSError, ValueError):
            return {}  # a corrupt state file only means uploads restart
        return data if isinstance(data, dict) else {}

    def _write(self, data: dict[str, dict[str, Any]]) -> None:
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w") as fh:
                json.dump(data, fh, indent=1, sort_keys=True)
            os.replace(tmp, self.path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise

    def get(self, key: str) -> str | None:
        """The upload URL stored under ``key``, or None."""
        entry = self._read().get(key)
        url = entry.get("url") if isinstance(entry, dict) else None
        return url if isinstance(url, str) else None

    def set(self, key: str, url: str, **info: Any) -> None:
        """Store ``url`` (and ``info``) under ``key``."""
        with self._locked():
            data = self._read()
            data[key] = {"url": url, **info}
            self._write(data)

    def remove(self, key: str) -> None:
        """Forget ``key`` (its upload finished or the server no longer has it)."""
        with self._locked():
            data = self._read()
            if data.pop(key, None) is not None:
                self._write(data)


def state_key(server: str, api_key: str, sha256: str, size: int, filename: str) -> str:
    """What an upload is resumed by: the server, the key (hashed: the state file never holds
    it), the content and the name (the name is the file's format to the server)."""
    token = hashlib.sha256(api_key.encode()).hexdigest()[:16]
    raw = "\n".join((server.rstrip("/"), token, sha256, str(size), filename))
    return hashlib.sha256(raw.encode()).hexdigest()


def file_sha256(path: Path) -> str:
    """Hex sha256 of the file at ``path``, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def zip_folder(folder: Path, out: Path) -> int:
    """Write the files under ``folder`` to the zip ``out`` (deterministic bytes).

    Members are the files' POSIX paths relative to ``folder``, sorted, dated 1980-01-01 with
    mode 0644, deflated; symbolic links are refused (a link can point anywhere on the
    machine, and a bundle's paths must stay inside it).

    Returns
    -------
    int
        The number of files written.

    Raises
    ------
    ClothlayerClientError
        The folder holds no file, or a symbolic link (named).
    """
    files = []
    for path in sorted(folder.rglob("*")):
        if path.is_symlink():
            raise ClothlayerClientError(f"{path} is a symbolic link: a folder upload takes "
                                        "regular files only; copy the file into the folder")
        if path.is_file():
            files.append(path)
    if not files:
        raise ClothlayerClientError(f"the folder {folder} holds no files to upload")
    with zipfile.ZipFile(out, "w") as zf:
        for path in files:
            info = zipfile.ZipInfo(path.relative_to(folder).as_posix(),
                                   date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            with open(path, "rb") as src, zf.open(info, "w") as dst:
                for block in iter(lambda: src.read(1 << 20), b""):
                    dst.write(block)
    return len(files)


@contextlib.contextmanager
def upload_source(path: Path) -> Iterator[tuple[Path, str]]:
    """The file to send for ``path`` and its tus ``filename``: the file itself, or for a
    folder a deterministic zip of it in a temporary folder, removed afterwards."""
    path = Path(path)
    if path.is_dir():
        with tempfile.TemporaryDirectory(prefix="clothlayer-upload-") as tmp:
            name = f"{path.resolve().name or 'folder'}.zip"
            archive = Path(tmp) / name
            zip_folder(path, archive)
            yield archive, name
    elif path.is_file():
        yield path, path.name
    else:
        raise ClothlayerClientError(f"nothing to upload at {path}: no such file or folder")


def _uploader_class(http: httpx.Client) -> Any:
    """tuspy's uploader, sending its chunks with sha256 checksums and a timeout.

    tuspy sends every request with ``requests`` and no timeout, so a connection that stalls
    (a peer gone without a reset) would block an upload for ever; its chunk request is
    replaced by one with ``http``'s timeout, and its ``HEAD`` goes through ``http``. The PATCH
    loop, the checksums and the retries (re-asking the offset) stay tuspy's, except that a
    refusal no retry changes (a 404 for an upload deleted meanwhile) is raised at once.
    """
    import requests
    from tusclient.exceptions import TusCommunicationError, TusUploadFailed
    from tusclient.request import TusRequest
    from tusclient.uploader import Uploader

    timeout = http.timeout.read

    class TimedRequest(TusRequest):  # type: ignore[misc]
        def perform(self) -> None:
            try:
                chunk = self.file.read(self._content_length)
                self.add_checksum(chunk)
                resp = requests.patch(self._url, data=chunk, headers=self._request_headers,
                                      verify=self.verify_tls_cert, cert=self.client_cert,
                                      timeout=timeout)
                self.status_code = resp.status_code
                self.response_content = resp.content
                self.response_headers = {k.lower(): v for k, v in resp.headers.items()}
            except requests.exceptions.RequestException as error:
                raise TusUploadFailed(error) from error

    class ClientUploader(Uploader):  # type: ignore[misc]
        CHECKSUM_ALGORITHM_PAIR = ("sha256", hashlib.sha256)  # the API's own; tuspy: sha1

        def get_offset(self) -> int:
            url = str(self.url)
            try:
                response = http.head(url, headers={"Tus-Resumable": TUS_VERSION})
            except httpx.HTTPError as exc:
                raise TusCommunicationError(exc) from exc
            offset = response.headers.get("upload-offset")
            if response.status_code >= 400 or offset is None:
                raise TusCommunicationError(f"HEAD {url}", response.status_code,
                                            response.content)
            return int(offset)

        def _retry_or_cry(self, error: Any) -> None:
            status = int(getattr(error, "status_code", None) or 0)
            if 400 <= status < 500 and status not in (409, 460):
                raise error  # a refusal a retry cannot change (401, 404, 410, 413...)
            super()._retry_or_cry(error)  # dropped, offset moved (409), corrupted (460), 5xx

        def _do_request(self) -> None:
            request = TimedRequest(self)
            self.request = request  # type: ignore[assignment]
            try:
                request.perform()
                if not 200 <= int(request.status_code or 0) < 300:
                    raise TusUploadFailed("", request.status_code, request.response_content)
            except TusUploadFailed as error:
                self._retry_or_cry(error)

    return ClientUploader


def _create(http: httpx.Client, endpoint: str, size: int, name: str) -> str:
    """A new upload (tus creation); returns its absolute URL."""
    meta = f"filename {base64.b64encode(name.encode()).decode('ascii')}"
    try:
        response = http.post(endpoint, headers={"Tus-Resumable": TUS_VERSION,
                                                "Upload-Length": str(size),
                                                "Upload-Metadata": meta})
    except httpx.HTTPError as exc:
        raise ClothlayerConnectionError(f"POST {endpoint} (creating the upload of {name}): "
                                        f"{exc}") from exc
    if response.status_code >= 400:
        raise api_error(response.status_code, response.content, method="POST", url=endpoint)
    location = response.headers.get("location")
    if response.status_code != 201 or not location:
        raise ClothlayerConnectionError(
            f"POST {endpoint} answered {response.status_code} without a Location: not a tus "
            "server (is the URL the clothlayer API's?)")
    return urljoin(endpoint, location)


def tus_upload(http: httpx.Client, endpoint: str, api_key: str, path: Path, *,
               filename: str | None = None, chunk_size: int = DEFAULT_CHUNK_SIZE,
               state: UploadState | None = None, on_chunk: ChunkCallback | None = None,
               retries: int = 2) -> UploadResult:
    """Upload ``path`` (a file or a folder) to the tus ``endpoint``, resuming if ``state``
    holds an unfinished upload of the same content.

    Parameters
    ----------
    http : httpx.Client
        Authenticated client of the server, for the creation, ``HEAD`` and the timeout.
    endpoint : str
        Absolute URL of the tus creation endpoint (``<server>/v1/uploads``).
    api_key : str
        The bearer key (tuspy sends the chunks with its own requests).
    path : Path
        A file, or a folder (sent as ``<name>.zip``).
    filename : str, optional
        The name the server gets (default the file's, or ``<folder>.zip``): its suffix is the
        format (``.zip``, ``.tar.gz``, ``.npz``, ``.pc2``, ``.usdc``...).
    chunk_size : int
        Bytes per PATCH, at least 1.
    state : UploadState, optional
        Where the upload URL is kept until the upload completes; None: no resuming.
    on_chunk : callable, optional
        ``on_chunk(offset, total)`` once at the start (with the offset resumed from) and after
        each chunk; an exception it raises interrupts the upload, which stays resumable.
    retries : int
        Times tuspy retries a chunk that failed (it asks the server's offset first).

    Returns
    -------
    UploadResult
    """
    if chunk_size < 1:
        raise ClothlayerClientError(f"chunk_size must be at least 1 byte, not {chunk_size}")
    from tusclient.client import TusClient
    from tusclient.exceptions import TusCommunicationError

    server = str(http.base_url)
    with upload_source(path) as (source, default_name), open(source, "rb") as stream:
        name = filename or default_name
        size = source.stat().st_size
        key = state_key(server, api_key, file_sha256(source), size, name)
        url = state.get(key) if state is not None else None
        offset = _resumable_offset(http, url, size) if url else None
        if url and offset is None and state is not None:
            state.remove(key)  # expired, deleted or of another studio: start again
            url = None
        if url and offset == size:
            if state is not None:
                state.remove(key)
            return UploadResult(_upload_id(url), name, size, size)
        if url is None:
            url = _create(http, endpoint, size, name)
            if state is not None:
                state.set(key, url, filename=name, size=size, source=str(Path(path).resolve()))
        tus = TusClient(endpoint, headers={"Authorization": f"Bearer {api_key}"})
        try:
            # a stream, not a path: tuspy opens a path anew for every chunk and never closes it
            uploader = _uploader_class(http)(
                file_stream=stream, client=tus, url=url, chunk_size=chunk_size,
                metadata={"filename": name}, upload_checksum=True, retries=retries,
                retry_delay=1)
            start = int(uploader.offset)
            if on_chunk is not None:
                on_chunk(start, size)
            while uploader.offset < size:
                uploader.upload_chunk()
                if on_chunk is not None:
                    on_chunk(int(uploader.offset), size)
        except TusCommunicationError as exc:
            raise _tus_error(exc, url, name) from exc
        if state is not None:
            state.remove(key)
        return UploadResult(_upload_id(url), name, size, start)


def _resumable_offset(http: httpx.Client, url: str, size: int) -> int | None:
    """The server's offset of the upload at ``url`` (tus ``HEAD``), or None when it cannot be
    resumed (unknown to this key, expired, another length)."""
    try:
        response = http.head(url, headers={"Tus-Resumable": TUS_VERSION})
    except httpx.HTTPError as exc:
        raise ClothlayerConnectionError(f"HEAD {url} (resuming an upload): {exc}") from exc
    if response.status_code >= 400:
        error = api_error(response.status_code, response.content, method="HEAD", url=url)
        if isinstance(error, NotFoundError | GoneError):
            return None
        raise error
    offset, length = response.headers.get("upload-offset"), response.headers.get("upload-length")
    if offset is None or not offset.isdigit() or length != str(size):
        return None
    return int(offset)


def _upload_id(url: str) -> str:
    return url.rstrip("/").rsplit("/", 1)[1]


def _tus_error(exc: Any, url: str, name: str) -> ClothlayerClientError:
    """A tuspy error as ours: the API's answer typed, or a lost connection saying how to go
    on."""
    status = getattr(exc, "status_code", None)
    if status is not None and int(status) >= 400:
        return api_error(int(status), getattr(exc, "response_content", None),
                         method="PATCH", url=f"{url} ({name})")
    return ClothlayerConnectionError(
        f"the upload of {name} to {url} was interrupted ({exc}); upload the same file "
        "again to resume it from the server's offset")
