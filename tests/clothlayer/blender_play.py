"""Import a file into Blender and write the evaluated vertex positions Blender shows at frames.

Runs in ``.venv-blender``'s interpreter (PyPI ``bpy``, GPL: a test tool, never imported by the
project's packages), started by ``tests/clothlayer/test_blender_playback.py``::

    BLENDER_PLAY_FPS=30 .venv-blender/bin/python blender_play.py FILE OUT.npz FRAME [FRAME ...]

``FILE`` is a ``.glb`` (``bpy.ops.import_scene.gltf``) or a ``.usdc`` / ``.usd``
(``bpy.ops.wm.usd_import``), imported into an empty scene with the importers' defaults, the
scene's frame rate set to ``BLENDER_PLAY_FPS`` (an integer) first when it is given. For every
imported mesh object and every ``FRAME`` (``scene.frame_set``), the positions of the mesh as
evaluated by the depsgraph (shape keys, modifiers, cache readers applied), times the object's
world matrix (the importers' Y-up to Z-up rotation, when it sits on an object or a parent), in
Blender's world frame: ``OUT.npz`` holds ``<name>/<frame>`` (n, 3) float64 and ``meta``, a JSON
string with the objects' names, the scene's frame range and rate, the shape-key counts and
modifiers (what the importers made) and Blender's version.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import bpy  # type: ignore[import-not-found]
import numpy as np

FPS_ENV = "BLENDER_PLAY_FPS"


def _positions(mesh: object) -> np.ndarray:
    n = len(mesh.vertices)  # type: ignore[attr-defined]
    flat = np.empty(3 * n, dtype=np.float64)
    mesh.vertices.foreach_get("co", flat)  # type: ignore[attr-defined]
    return flat.reshape(n, 3)


def _world(points: np.ndarray, matrix: object) -> np.ndarray:
    m = np.array(matrix, dtype=np.float64)  # mathutils.Matrix rows
    return points @ m[:3, :3].T + m[:3, 3]


def main(argv: list[str]) -> None:
    source, out, frames = Path(argv[0]), Path(argv[1]), [int(f) for f in argv[2:]]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if FPS_ENV in os.environ:
        bpy.context.scene.render.fps = int(os.environ[FPS_ENV])
        bpy.context.scene.render.fps_base = 1.0
    if source.suffix.lower() == ".glb":
        result = bpy.ops.import_scene.gltf(filepath=str(source))
    else:
        result = bpy.ops.wm.usd_import(filepath=str(source))
    if "FINISHED" not in result:
        raise SystemExit(f"import of {source} did not finish: {result}")
    scene = bpy.context.scene
    objects = [o for o in scene.objects if o.type == "MESH"]
    arrays: dict[str, np.ndarray] = {}
    for frame in frames:
        scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for obj in objects:
            evaluated = obj.evaluated_get(depsgraph)
            mesh = evaluated.to_mesh()
            try:
                arrays[f"{obj.name}/{frame}"] = _world(_positions(mesh),
                                                       evaluated.matrix_world)
            finally:
                evaluated.to_mesh_clear()
    meta = {"objects": [o.name for o in objects], "frame_start": scene.frame_start,
            "frame_end": scene.frame_end, "fps": scene.render.fps / scene.render.fps_base,
            "shape_keys": {o.name: len(o.data.shape_keys.key_blocks) if o.data.shape_keys
                           else 0 for o in objects},
            "modifiers": {o.name: [m.type for m in o.modifiers] for o in objects},
            "blender": bpy.app.version_string}
    np.savez(out, meta=np.array(json.dumps(meta)), **arrays)


if __name__ == "__main__":
    main(sys.argv[1:])
