"""Containers of per-frame files: folders, zips and tars, read safely into memory.

Every container lists its regular-file members by a relative POSIX name and reads one member at
a time into ``bytes``; nothing is ever extracted to disk. Archives are untrusted input, so:

- member names that are absolute or contain ``..`` are refused (:class:`FormatError` naming the
  member), and so are symlinks, hardlinks and devices in tars and symlinks in zips;
- truncated or corrupt archives raise :class:`FormatError` naming the archive;
- zip bombs are refused twice: from the headers (total declared size, per-member compression
  ratio) before anything is decompressed, and again while streaming (bytes actually produced),
  so a header that lies cannot get past the limits. Nested archives share the outer budget.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import stat
import struct
import tarfile
import tempfile
import threading
import types
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Protocol, cast

from clothlayer.errors import FormatError, ValidationError

#: ISA-L's inflate where installed (the pinned ``isal``): the same deflate streams and CRC-32
#: as zlib's, at 2.8x its speed on the crane zip (0.09 against 0.25 s of CPU for 109 MB).
_inflate: types.ModuleType
_INFLATE_ERRORS: tuple[type[BaseException], ...]
try:
    from isal import isal_zlib

    _inflate = isal_zlib
    _INFLATE_ERRORS = (cast(type[BaseException], isal_zlib.error),)
except ImportError:  # pragma: no cover - zlib's, slower, where isal is not installed
    _inflate = zlib
    _INFLATE_ERRORS = ()

#: Default cap on the bytes decompressed from one archive, nested archives included (4 GiB):
#: an order of magnitude above a long high-resolution capture, far below a machine's memory.
DEFAULT_MAX_TOTAL_BYTES = 4 * 2**30
#: Default cap on a member's uncompressed/compressed size ratio. Deflated OBJ text is ~3x and
#: float arrays ~1.1x; zeros reach ~1000x. 100 leaves a wide margin for real data.
DEFAULT_MAX_RATIO = 100.0
#: Members smaller than this are not ratio-checked: they cannot exhaust memory whatever their
#: ratio, and tiny highly repetitive files (a 2 kB header of zeros) are legitimate.
RATIO_CHECK_MIN_BYTES = 1 << 20
#: Streaming chunk size (1 MiB): small enough to stop a bomb early, large enough to be fast.
_CHUNK = 1 << 20

PathLike = str | os.PathLike[str]

_TAR_SUFFIXES = (".tar", ".tar.gz", ".tgz", ".tar.bz2", ".tbz2", ".tar.xz", ".txz")
_DIGITS = re.compile(r"(\d+)")


def natural_key(name: str) -> tuple[tuple[int, int | str], ...]:
    """Sort key ordering ``mesh_2`` before ``mesh_10`` (digit runs compare as integers)."""
    parts = _DIGITS.split(name)
    return tuple((1, int(p)) if i % 2 else (0, p) for i, p in enumerate(parts))


def is_tar_name(name: str) -> bool:
    """Whether a file name has a tar suffix (``.tar``, ``.tar.gz``, ``.tgz``, ...)."""
    return name.lower().endswith(_TAR_SUFFIXES)


def check_member_name(name: str, archive: str) -> str:
    """Return the normalised POSIX name of an archive member, refusing unsafe names.

    Raises
    ------
    FormatError
        If the name is absolute (``/x``, ``\\\\x``, ``C:x``) or has a ``..`` component.
    """
    posix = name.replace("\\", "/")
    if posix.startswith("/") or re.match(r"^[A-Za-z]:", posix):
        raise FormatError("archive member has an absolute path", file=archive, field="member",
                          value=name)
    parts = [p for p in posix.split("/") if p not in ("", ".")]
    if ".." in parts:
        raise FormatError("archive member path escapes the archive ('..')", file=archive,
                          field="member", value=name)
    return "/".join(parts)


def _is_junk(name: str) -> bool:
    """Finder/Explorer metadata that zips made on macOS carry (``__MACOSX/``, ``._x``)."""
    parts = name.split("/")
    return parts[0] == "__MACOSX" or parts[-1].startswith("._") or parts[-1] == ".DS_Store"


class Budget:
    """Decompressed bytes still allowed for one top-level read (shared by nested archives).

    Parameters
    ----------
    max_total_bytes : int
        Total bytes that may be decompressed.
    max_ratio : float
        Largest uncompressed/compressed ratio accepted for a member above
        :data:`RATIO_CHECK_MIN_BYTES`.
    """

    def __init__(self, max_total_bytes: int = DEFAULT_MAX_TOTAL_BYTES,
                 max_ratio: float = DEFAULT_MAX_RATIO) -> None:
        if max_total_bytes <= 0 or not max_ratio > 0:
            raise ValidationError("archive limits must be positive", field="max_total_bytes",
                                  value=(max_total_bytes, max_ratio))
        self.max_total_bytes = int(max_total_bytes)
        self.max_ratio = float(max_ratio)
        self.used = 0

    def check_declared(self, total: int, archive: str) -> None:
        """Refuse an archive whose headers declare more than the remaining budget."""
        if self.used + total > self.max_total_bytes:
            raise FormatError(
                f"archive declares {total} uncompressed bytes, over the limit of "
                f"{self.max_total_bytes - self.used} (possible zip bomb; raise max_total_bytes "
                "if the data is genuine)", file=archive, field="max_total_bytes", value=total,
            )

    def check_ratio(self, size: int, compressed: int, archive: str, member: str) -> None:
        """Refuse a member whose compression ratio is implausibly high."""
        if size >= RATIO_CHECK_MIN_BYTES and size > self.max_ratio * max(compressed, 1):
            raise FormatError(
                f"member {member!r} expands {size / max(compressed, 1):.0f}x, over the limit of "
                f"{self.max_ratio:g}x (possible zip bomb)", file=archive, field="max_ratio",
                value=member,
            )

    def consume(self, n: int, archive: str, member: str) -> None:
        """Count ``n`` bytes actually produced; raise once the budget is exceeded."""
        self.used += n
        if self.used > self.max_total_bytes:
            raise FormatError(
                f"decompressed data exceeds the limit of {self.max_total_bytes} bytes while "
                f"reading member {member!r} (possible zip bomb)", file=archive,
                field="max_total_bytes", value=member,
            )


class Container(Protocol):
    """A set of named files read one at a time (folder, zip or tar)."""

    label: str

    def names(self) -> list[str]:
        """Relative POSIX names of the regular files, in natural order."""
        ...

    def read(self, name: str) -> bytes:
        """The bytes of one member."""
        ...

    def close(self) -> None:
        """Release the underlying file."""
        ...


class FolderContainer:
    """Files under a local directory (recursively), named relative to it.

    Symlinks that resolve outside the directory are refused on read.
    """

    def __init__(self, root: PathLike) -> None:
        self.root = Path(root)
        self.label = str(root)
        if not self.root.is_dir():
            raise ValidationError("not a directory", file=self.label)
        self._resolved = self.root.resolve()

    def names(self) -> list[str]:
        """Relative POSIX names of the files under the folder, in natural order."""
        out = [p.relative_to(self.root).as_posix() for p in self.root.rglob("*") if p.is_file()]
        return sorted((n for n in out if not _is_junk(n)), key=natural_key)

    def path(self, name: str) -> Path:
        """The local path of a member, refusing one that leaves the folder."""
        name = check_member_name(name, self.label)
        path = self.root / name
        try:
            path.resolve().relative_to(self._resolved)
        except ValueError:
            raise FormatError("path leaves the folder (symlink?)", file=self.label,
                              field="member", value=name) from None
        return path

    def read(self, name: str) -> bytes:
        """The bytes of one file."""
        try:
            return self.path(name).read_bytes()
        except OSError as exc:
            raise FormatError(f"cannot read file: {exc.strerror}", file=str(self.root / name)
                              ) from exc

    def close(self) -> None:
        """Nothing to release for a folder."""


def _open_source(source: PathLike | bytes) -> IO[bytes]:
    if isinstance(source, bytes):
        return io.BytesIO(source)
    try:
        return open(source, "rb")  # closed by the container
    except OSError as exc:
        raise FormatError(f"cannot open archive: {exc.strerror}", file=str(source)) from exc


def _source_size(fh: IO[bytes]) -> int:
    fh.seek(0, io.SEEK_END)
    size = fh.tell()
    fh.seek(0)
    return size


_CORRUPT = (zipfile.BadZipFile, zipfile.LargeZipFile, tarfile.TarError, EOFError, zlib.error,
            OSError, NotImplementedError, RuntimeError, UnicodeDecodeError, *_INFLATE_ERRORS)


class ZipContainer:
    """Members of a zip archive (a path or bytes), checked and read into memory.

    Parameters
    ----------
    source : path or bytes
        The archive.
    label : str, optional
        Name used in errors (defaults to the path).
    budget : Budget, optional
        Decompression budget, shared with the enclosing archive when nested.
    """

    def __init__(self, source: PathLike | bytes, *, label: str | None = None,
                 budget: Budget | None = None) -> None:
        self.label = label or (str(source) if not isinstance(source, bytes) else "<zip>")
        self.budget = budget or Budget()
        self._fh = _open_source(source)
        #: Guards the shared file handle (seek + read) and the budget: read() may be called
        #: from several read-ahead threads; inflating happens outside the lock.
        self._lock = threading.Lock()
        try:
            self._zip = zipfile.ZipFile(self._fh)
            infos = self._zip.infolist()
        except _CORRUPT as exc:
            self._fh.close()
            raise FormatError(f"not a readable zip archive ({exc})", file=self.label) from exc
        self._infos: dict[str, zipfile.ZipInfo] = {}
        try:
            self._check(infos)
        except Exception:
            self.close()
            raise

    def _check(self, infos: list[zipfile.ZipInfo]) -> None:
        declared = 0
        for info in infos:
            name = check_member_name(info.filename, self.label)
            if stat.S_ISLNK(info.external_attr >> 16):
                raise FormatError("archive member is a symlink", file=self.label,
                                  field="member", value=info.filename)
            if info.is_dir() or not name or _is_junk(name):
                continue
            if name in self._infos:
                raise FormatError("archive has two members with the same name",
                                  file=self.label, field="member", value=name)
            if info.flag_bits & 0x1:
                raise FormatError("archive member is encrypted", file=self.label,
                                  field="member", value=name)
            self.budget.check_ratio(info.file_size, info.compress_size, self.label, name)
            declared += info.file_size
            self._infos[name] = info
        self.budget.check_declared(declared, self.label)

    def names(self) -> list[str]:
        """Relative POSIX names of the file members, in natural order."""
        return sorted(self._infos, key=natural_key)

    def read(self, name: str) -> bytes:
        """Decompress one member, enforcing the budget and ratio on the bytes produced."""
        info = self._infos.get(name)
        if info is None:
            raise ValidationError("no such member in the archive", file=self.label,
                                  field="member", value=name)
        try:
            if info.compress_type in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                data = self._read_direct(info, name)
            else:
                with self._lock:  # rare compressions: one at a time through zipfile
                    data = self._read_streamed(info, name)
        except FormatError:
            raise
        except _CORRUPT as exc:
            raise FormatError(f"corrupt or truncated zip member ({exc})", file=self.label,
                              field="member", value=name) from exc
        if len(data) != info.file_size:
            raise FormatError("member is shorter than its header says (truncated)",
                              file=self.label, field="member", value=name)
        return data

    def _read_direct(self, info: zipfile.ZipInfo, name: str) -> bytes:
        """Stored/deflated members in one inflate call (zipfile's chunked reader is 2x slower;
        ISA-L's inflate, where installed, 2.8x faster than zlib's; both release the GIL).

        The output is capped at the declared size + 1 byte inside zlib, so a header that
        understates the size stops decompression at once, and the CRC is checked.
        """
        with self._lock:
            self._fh.seek(info.header_offset)
            header = self._fh.read(30)
            if len(header) != 30 or header[:4] != b"PK\x03\x04":
                raise FormatError("corrupt zip: bad local file header", file=self.label,
                                  field="member", value=name)
            name_len, extra_len = struct.unpack("<HH", header[26:30])
            self._fh.seek(info.header_offset + 30 + name_len + extra_len)
            raw = self._fh.read(info.compress_size)
        if len(raw) != info.compress_size:
            raise FormatError("member data is truncated", file=self.label, field="member",
                              value=name)
        if info.compress_type == zipfile.ZIP_STORED:
            data = raw
        else:
            inflater = _inflate.decompressobj(-zlib.MAX_WBITS)
            data = inflater.decompress(raw, info.file_size + 1)
            if len(data) > info.file_size:
                raise FormatError("member is larger than its header says (possible zip bomb)",
                                  file=self.label, field="member", value=name)
            if not inflater.eof:
                raise FormatError("member data is truncated or corrupt", file=self.label,
                                  field="member", value=name)
        with self._lock:
            self.budget.consume(len(data), self.label, name)
            self.budget.check_ratio(len(data), info.compress_size, self.label, name)
        if _inflate.crc32(data) != info.CRC:
            raise FormatError("member is corrupt (CRC mismatch)", file=self.label,
                              field="member", value=name)
        return data

    def _read_streamed(self, info: zipfile.ZipInfo, name: str) -> bytes:
        """Other compressions (bzip2, lzma) through zipfile, in bounded chunks."""
        chunks: list[bytes] = []
        produced = 0
        with self._zip.open(info) as fh:
            while chunk := fh.read(_CHUNK):
                produced += len(chunk)
                self.budget.consume(len(chunk), self.label, name)
                if produced > info.file_size:
                    raise FormatError("member is larger than its header says",
                                      file=self.label, field="member", value=name)
                self.budget.check_ratio(produced, info.compress_size, self.label, name)
                chunks.append(chunk)
        return b"".join(chunks)

    def close(self) -> None:
        """Close the archive."""
        self._zip.close()
        self._fh.close()


class TarContainer:
    """Regular-file members of a tar (optionally gzip/bzip2/xz compressed), read into memory.

    Links, devices and FIFOs are refused. The member headers are scanned one by one and the
    scan stops as soon as the declared sizes exceed the budget, so a compressed bomb is never
    fully decompressed.
    """

    def __init__(self, source: PathLike | bytes, *, label: str | None = None,
                 budget: Budget | None = None) -> None:
        self.label = label or (str(source) if not isinstance(source, bytes) else "<tar>")
        self.budget = budget or Budget()
        self._fh = _open_source(source)
        compressed = _source_size(self._fh)
        self._members: dict[str, tarfile.TarInfo] = {}
        try:
            self._tar = tarfile.open(fileobj=self._fh, mode="r:*")
        except _CORRUPT as exc:
            self._fh.close()
            raise FormatError(f"not a readable tar archive ({exc})", file=self.label) from exc
        try:
            self._scan(compressed)
        except Exception:
            self.close()
            raise

    def _scan(self, compressed: int) -> None:
        declared = 0
        try:
            while (member := self._tar.next()) is not None:
                name = check_member_name(member.name, self.label)
                if member.issym() or member.islnk():
                    raise FormatError("archive member is a link", file=self.label,
                                      field="member", value=member.name)
                if member.isdev():
                    raise FormatError("archive member is a device or FIFO", file=self.label,
                                      field="member", value=member.name)
                if not member.isfile() or not name or _is_junk(name):
                    continue
                if name in self._members:
                    raise FormatError("archive has two members with the same name",
                                      file=self.label, field="member", value=name)
                declared += member.size
                # checked before the next header is read: reading it seeks past the data
                self.budget.check_declared(declared, self.label)
                self._members[name] = member
        except FormatError:
            raise
        except _CORRUPT as exc:
            raise FormatError(f"corrupt or truncated tar archive ({exc})", file=self.label
                              ) from exc
        self.budget.check_ratio(declared, compressed, self.label, "<all members>")

    def names(self) -> list[str]:
        """Relative POSIX names of the regular-file members, in natural order."""
        return sorted(self._members, key=natural_key)

    def read(self, name: str) -> bytes:
        """Read one member, enforcing the budget on the bytes produced."""
        member = self._members.get(name)
        if member is None:
            raise ValidationError("no such member in the archive", file=self.label,
                                  field="member", value=name)
        chunks: list[bytes] = []
        produced = 0
        try:
            fh = self._tar.extractfile(member)
            if fh is None:
                raise FormatError("archive member is not a regular file", file=self.label,
                                  field="member", value=name)
            with fh:
                while chunk := fh.read(_CHUNK):
                    produced += len(chunk)
                    self.budget.consume(len(chunk), self.label, name)
                    chunks.append(chunk)
        except FormatError:
            raise
        except _CORRUPT as exc:
            raise FormatError(f"corrupt or truncated tar member ({exc})", file=self.label,
                              field="member", value=name) from exc
        if produced != member.size:
            raise FormatError("member is shorter than its header says (truncated)",
                              file=self.label, field="member", value=name)
        return b"".join(chunks)

    def close(self) -> None:
        """Close the archive."""
        self._tar.close()
        self._fh.close()


def open_container(source: PathLike | bytes, *, name: str | None = None,
                   budget: Budget | None = None) -> FolderContainer | ZipContainer | TarContainer:
    """Open a folder, zip or tar as a :class:`Container`.

    Parameters
    ----------
    source : path or bytes
        A directory, a ``.zip`` or a tar (``.tar``, ``.tar.gz``...); bytes need ``name``.
    name : str, optional
        The file name (for the kind and for errors), required for bytes.
    budget : Budget, optional
        Shared decompression budget.
    """
    label = name or str(source if not isinstance(source, bytes) else "<archive>")
    if not isinstance(source, bytes) and Path(source).is_dir():
        return FolderContainer(source)
    lower = label.lower()
    if lower.endswith(".zip"):
        return ZipContainer(source, label=label, budget=budget)
    if is_tar_name(lower):
        return TarContainer(source, label=label, budget=budget)
    raise FormatError("not a folder, .zip or tar archive", file=label)


#: The file mode a plain ``open(path, "w")`` would give when the process's umask cannot be read.
_DEFAULT_UMASK = 0o022


def process_umask() -> int:
    """The process's umask, read from ``/proc/self/status`` (Linux 4.7 and later).

    ``os.umask`` can only read it by setting it, which races with other threads creating
    files (the service is threaded); where ``/proc`` has no answer the usual 022 is assumed.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return _DEFAULT_UMASK


def publish_mode(path: PathLike) -> None:
    """Give a file made by ``tempfile.mkstemp`` (mode 0600, right for a temporary) the mode
    ``open`` would have given the final file: ``0666`` less the umask."""
    os.chmod(path, 0o666 & ~process_umask())


@contextlib.contextmanager
def atomic_path(path: PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path next to ``path`` (ending in ``suffix``, for writers that pick their
    format by it), ``os.replace``-d onto ``path`` once the block succeeds.

    Readers never see a half-written file; on error the temporary file is removed. The file
    gets the mode a plain ``open`` would give it (:func:`publish_mode`), not mkstemp's 0600.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=target.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        publish_mode(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_output(path: PathLike) -> Iterator[IO[bytes]]:
    """:func:`atomic_path` opened for writing bytes."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        yield fh
