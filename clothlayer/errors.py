"""Errors raised by the library.

Every error is a ``ValueError`` subclass that says what was wrong and where: the file, the frame,
the field and the offending value, so that a studio can fix its data without reading our code.
The service maps them to 4xx answers with the same fields.
"""

from __future__ import annotations

from typing import Any


class ClothlayerError(ValueError):
    """Base class of the library's errors.

    Parameters
    ----------
    message : str
        What is wrong, in words a studio engineer understands.
    file : str, optional
        The file (or archive member) concerned.
    frame : int, optional
        The 0-based frame index concerned.
    field : str, optional
        The field, key or parameter name concerned.
    value : Any, optional
        The offending value (kept short in the message).
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        frame: int | None = None,
        field: str | None = None,
        value: Any = None,
    ) -> None:
        self.message = message
        self.file = file
        self.frame = frame
        self.field = field
        self.value = value
        super().__init__(self._render())

    def _render(self) -> str:
        where = []
        if self.file is not None:
            where.append(f"file {self.file!r}")
        if self.frame is not None:
            where.append(f"frame {self.frame}")
        if self.field is not None:
            where.append(f"field {self.field!r}")
        if self.value is not None:
            text = repr(self.value)
            where.append(f"value {text[:80] + '...' if len(text) > 80 else text}")
        return f"{self.message} ({', '.join(where)})" if where else self.message

    def to_dict(self) -> dict[str, Any]:
        """Return the error as a JSON-ready mapping (``message`` plus the location fields)."""
        out: dict[str, Any] = {"message": self.message}
        for key in ("file", "frame", "field"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        if self.value is not None:
            out["value"] = self.value if isinstance(self.value, int | float | str) else repr(
                self.value
            )[:200]
        return out


class ValidationError(ClothlayerError):
    """Data that parsed but is not acceptable (NaN, changing topology, implausible size...)."""


class FormatError(ClothlayerError):
    """A file that cannot be read as what it claims to be (truncated, malformed, unsafe)."""


class ModelIntegrityError(ClothlayerError):
    """A stored model whose files do not match their recorded checksums or manifest."""


class NotFittedError(ClothlayerError):
    """An estimator used before ``fit``."""
