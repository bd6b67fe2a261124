"""Files the library writes get the mode a plain ``open`` gives (0666 less the umask), not the
0600 of the temporary file they are written through."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from clothlayer.formats.archive import atomic_output, process_umask
from clothlayer.formats.usd import write_usd
from clothlayer.sequence import MeshSequence


@pytest.fixture(params=[0o022, 0o077, 0o002])
def umask(request: pytest.FixtureRequest) -> Iterator[int]:
    old = os.umask(request.param)
    try:
        yield int(request.param)
    finally:
        os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_umask_is_read_without_changing_it(umask: int) -> None:
    assert process_umask() == umask
    assert process_umask() == umask  # reading it twice: it was not reset to 0


def test_atomic_output_gets_the_open_mode(tmp_path: Path, umask: int) -> None:
    target = tmp_path / "out.bin"
    with atomic_output(target) as fh:
        fh.write(b"x")
    plain = tmp_path / "plain.bin"
    plain.write_bytes(b"x")
    assert _mode(target) == _mode(plain) == 0o666 & ~umask


def test_usd_file_gets_the_open_mode(tmp_path: Path, umask: int) -> None:
    v = np.zeros((2, 3, 3))
    v[:, 1, 0] = v[:, 2, 1] = 1.0
    seq = MeshSequence(v, np.array([[0, 1, 2]]), fps=30.0)
    write_usd(tmp_path / "s.usdc", seq)
    assert _mode(tmp_path / "s.usdc") == 0o666 & ~umask
