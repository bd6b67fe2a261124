"""Files in and out: bytes become validated arrays, arrays become files.

Readers accept untrusted uploads: archives are checked for unsafe member names, links and zip
bombs, NPZ files are loaded without pickle, and every error names the file (and archive
member), frame, field and value. Everything read is converted to metres, Z-up.

Public functions (see ``docs/core-contract.md`` and ``docs/dataset-format.md``):

- :func:`read_mesh_sequence`, :func:`write_sequence`: clothing/mesh sequences (folder, zip,
  tar of OBJ/PLY; NPZ; PC2; GLB; USD ``.usd``/``.usdc`` (and ``.usda`` in),
  :mod:`clothlayer.formats.usd`);
- :func:`read_glb_sequence`: the GLB written by :func:`write_sequence`;
- :func:`read_body`, :func:`write_body`: body ``.npz``;
- :func:`read_sequence_npz`, :func:`write_sequence_npz`: one whole training sequence;
- :func:`read_bundle`, :func:`write_bundle`: a dataset (folder or zip with ``dataset.json``).
"""

from __future__ import annotations

from clothlayer.formats.archive import DEFAULT_MAX_RATIO, DEFAULT_MAX_TOTAL_BYTES
from clothlayer.formats.bundle import read_bundle, write_bundle
from clothlayer.formats.gltf import read_glb_sequence
from clothlayer.formats.mesh_sequence import read_mesh_sequence, write_sequence
from clothlayer.formats.npz import read_body, read_sequence_npz, write_body, write_sequence_npz

__all__ = [
    "DEFAULT_MAX_RATIO",
    "DEFAULT_MAX_TOTAL_BYTES",
    "read_body",
    "read_bundle",
    "read_glb_sequence",
    "read_mesh_sequence",
    "read_sequence_npz",
    "write_body",
    "write_bundle",
    "write_sequence",
    "write_sequence_npz",
]
