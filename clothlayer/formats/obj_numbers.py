"""The numbers of a run of OBJ ``v`` lines, parsed by a compiled warp kernel that releases the GIL.

numpy's C readers (``np.loadtxt``, ``np.fromstring``) hold the GIL while they parse, so the
threads that read the frames of a sequence ahead could inflate in parallel but never parse in
parallel: on the crane zip (175 frames of 10k vertices) parsing was half of the ingest and ran
on one core. The kernel here is compiled once (warp's cache) and called through ctypes, which
releases the GIL, so every read-ahead thread parses its own member while the others inflate.

Bit-for-bit equal to numpy's (and trimesh's) correctly rounded parse, or no answer: a number
is accepted only when Clinger's fast path is exact, that is when its decimal significand
``M`` (all its digits, as an integer) is at most 2^53 and its decimal exponent ``E`` at most 22
in magnitude. Then ``M`` and ``10^|E|`` are exact doubles and the one IEEE multiplication or
division ``M · 10^E`` is the correctly rounded value of the decimal, which is what ``strtod``
returns. Files written with ``%g``, ``%.6f`` or ``repr`` are of that kind up to 15-16 digits.
Anything else (more digits, ``inf``/``nan``, a fourth value on a line, a line that is not a
``v`` line, a blank line, more lines than expected) makes :func:`parse_v_run` return None and
the caller parses with numpy as before.
"""

# warp makes a variable that a loop changes only from a typed value: ``x = int(0)``, not ``x = 0``
# ruff: noqa: UP018

from __future__ import annotations

import functools
import threading
from typing import Any

import numpy as np

from clothlayer.typed import FloatArray

_LOCK = threading.Lock()
#: 10^0 .. 10^22, each exact in float64 (5^22 < 2^53), from Python's exact integers.
_POW10 = np.array([float(10**k) for k in range(23)])


@functools.lru_cache(maxsize=1)
def _kernel() -> Any:
    from clothlayer.body.anny_model import configure_warp

    configure_warp()

    import warp as wp

    @wp.kernel
    def v_run(  # type: ignore[no-untyped-def]
        text: wp.array(dtype=wp.uint8),  # type: ignore[valid-type]
        pow10: wp.array(dtype=wp.float64),  # type: ignore[valid-type]
        out: wp.array2d(dtype=wp.float64),  # type: ignore[valid-type]
        status: wp.array(dtype=wp.int64),  # type: ignore[valid-type]
    ):
        # One thread scans the whole run (the threads that call it are the parallelism).
        # text ends with a sentinel '\n' past the run, so each byte is loaded once and read
        # ahead without a bounds test. status[0] = rows parsed, or -1 - the offset refused.
        n = text.shape[0] - 1
        rows = out.shape[0]
        pos = int(0)
        row = int(0)
        bad = int(0)
        while pos < n and bad == 0:
            c = int(text[pos])
            # the keyword: 'v' then a space or a tab
            if c != 118 or row >= rows:
                bad = 1
            else:
                pos += 1
                c = int(text[pos])
                if c != 32 and c != 9:
                    bad = 1
            col = int(0)
            while bad == 0 and col < 3:
                while c == 32 or c == 9:
                    pos += 1
                    c = int(text[pos])
                sign = wp.float64(1.0)
                if c == 45:  # '-'
                    sign = wp.float64(-1.0)
                    pos += 1
                    c = int(text[pos])
                elif c == 43:  # '+'
                    pos += 1
                    c = int(text[pos])
                m = wp.int64(0)
                digits = int(0)
                frac = int(0)
                big = int(0)
                while c >= 48 and c <= 57:
                    if m < wp.int64(100000000000000000):
                        m = m * wp.int64(10) + wp.int64(c - 48)
                    else:
                        big = 1
                    digits += 1
                    pos += 1
                    c = int(text[pos])
                if c == 46:  # '.'
                    pos += 1
                    c = int(text[pos])
                    while c >= 48 and c <= 57:
                        if m < wp.int64(100000000000000000):
                            m = m * wp.int64(10) + wp.int64(c - 48)
                        else:
                            big = 1
                        digits += 1
                        frac += 1
                        pos += 1
                        c = int(text[pos])
                e = int(0)
                if digits == 0 or big == 1:
                    bad = 1
                elif c == 101 or c == 69:  # 'e', 'E'
                    pos += 1
                    c = int(text[pos])
                    esign = int(1)
                    if c == 45:
                        esign = -1
                        pos += 1
                        c = int(text[pos])
                    elif c == 43:
                        pos += 1
                        c = int(text[pos])
                    edigits = int(0)
                    while c >= 48 and c <= 57:
                        if e < 100000:
                            e = e * 10 + (c - 48)
                        edigits += 1
                        pos += 1
                        c = int(text[pos])
                    if edigits == 0:
                        bad = 1
                    e = esign * e
                # the number must end here: a blank or a line end (the sentinel is one)
                if bad == 0 and c != 32 and c != 9 and c != 10 and c != 13:
                    bad = 1
                if bad == 0:
                    exponent = e - frac
                    value = wp.float64(0.0)
                    if m == wp.int64(0):
                        value = sign * wp.float64(0.0)
                    elif m > wp.int64(9007199254740992) or exponent > 22 or exponent < -22:
                        bad = 1  # outside the exact fast path: numpy decides
                    elif exponent >= 0:
                        value = sign * (wp.float64(m) * pow10[exponent])  # type: ignore[arg-type]
                    else:
                        value = sign * (wp.float64(m) / pow10[-exponent])  # type: ignore[arg-type]
                    out[row, col] = value
                col += 1
            if bad == 0:
                # only blanks (and a CR) may follow the third number, then the line's end
                while c == 32 or c == 9 or c == 13:
                    pos += 1
                    c = int(text[pos])
                if pos < n and c != 10:
                    bad = 1
                else:
                    pos += 1
                    row += 1
        if bad == 0:
            status[0] = wp.int64(row)
        else:
            status[0] = wp.int64(-1 - pos)

    return v_run


def _warm() -> Any:
    """The kernel, compiled (or loaded from warp's cache) once per process, thread-safely."""
    with _LOCK:
        kernel = _kernel()
        if not getattr(_warm, "done", False):
            _launch(kernel, np.frombuffer(b"v 0 0 0\n\n", np.uint8), np.empty((1, 3)))
            _warm.done = True  # type: ignore[attr-defined]
    return kernel


def _launch(kernel: Any, text: np.ndarray, out: FloatArray) -> int:
    import warp as wp

    status = np.zeros(1, np.int64)
    wp.launch(kernel, dim=1, device="cpu", inputs=[
        wp.array(text, dtype=wp.uint8, device="cpu", copy=False),
        wp.array(_POW10, dtype=wp.float64, device="cpu", copy=False),
        wp.array(out, dtype=wp.float64, device="cpu", copy=False),
        wp.array(status, dtype=wp.int64, device="cpu", copy=False),
    ])
    return int(status[0])


def parse_v_run(data: bytes, start: int, end: int, n_vertices: int) -> FloatArray | None:
    """Positions of the ``v`` lines in ``data[start:end]``, or None where numpy must decide.

    Parameters
    ----------
    data : bytes
        An OBJ file's content.
    start, end : int
        The run: ``data[start]`` begins a ``v`` line, ``data[end - 1]`` ends one.
    n_vertices : int
        The lines expected (the first frame's vertex count).

    Returns
    -------
    (n_vertices, 3) float64 or None
        Bitwise the values ``np.loadtxt`` gives; None when the run is not exactly
        ``n_vertices`` lines ``v x y z`` of fast-path numbers (module docstring).
    """
    if n_vertices <= 0 or end <= start:
        return None
    kernel = _warm()
    text = np.empty(end - start + 1, np.uint8)  # the run and a sentinel line end
    text[:-1] = np.frombuffer(data, np.uint8, count=end - start, offset=start)
    text[-1] = 10
    out = np.empty((n_vertices, 3))
    rows = _launch(kernel, text, out)
    return out if rows == n_vertices else None
