"""Scene loading by file type."""
from __future__ import annotations

import os

from .errors import SceneError

FORMATS = {".obj": "obj", ".gltf": "gltf", ".glb": "gltf"}


def load_scene(path):
    """Load an OBJ (+MTL) or glTF 2.0 (.gltf/.glb) file as a Scene."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise SceneError(f"{path}: no such file")
    if os.path.isdir(path):
        raise SceneError(f"{path}: is a directory, not a scene file")
    if not os.access(path, os.R_OK):
        raise SceneError(f"{path}: cannot be read (permission denied)")
    kind = FORMATS.get(os.path.splitext(path)[1].lower())
    if kind is None:
        raise SceneError(f"{path}: unknown scene format (expected .obj, .gltf or .glb)")
    try:
        if kind == "obj":
            from .obj import load_obj
            return load_obj(path)
        from .gltf import load_gltf
        return load_gltf(path)
    except OSError as exc:
        raise SceneError(f"{path}: {exc.strerror or exc}") from None
