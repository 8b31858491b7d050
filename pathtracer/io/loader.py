"""Scene loading by file type: READERS, the scene formats by suffix (trimesh's exchange dicts),
each read by one io module."""
from __future__ import annotations

import importlib
import os

from pathtracer.core.errors import SceneError
from pathtracer.core.limits import InputLimits
from pathtracer.io.files import SceneFiles, check_regular_input

# suffix -> (module, function) of its reader, imported on first use (glTF brings trimesh): a new
# format is one io module and one line here; `pathtracer render --help` lists these suffixes
READERS = {".obj": ("pathtracer.io.obj", "load_obj"), ".gltf": ("pathtracer.io.gltf", "load_gltf"),
           ".glb": ("pathtracer.io.gltf", "load_gltf")}


def suffixes() -> str:
    """The suffixes READERS knows, as a phrase: ".obj, .gltf or .glb"."""
    names = list(READERS)
    return ", ".join(names[:-1]) + " or " + names[-1] if len(names) > 1 else names[0]


def load_scene(path, limits: InputLimits | None = None):
    """Load an OBJ (+MTL) or glTF 2.0 (.gltf/.glb) file as a Scene.

    limits: what the loaders may read (limits.InputLimits): by default only regular files under the
    scene file's folder, at most 4 GiB each, images of at most 2^26 pixels."""
    path = os.fspath(path)
    check_regular_input(path)
    reader = READERS.get(os.path.splitext(path)[1].lower())
    if reader is None:
        raise SceneError(f"{path}: unknown scene format (expected {suffixes()})")
    files = SceneFiles(path, limits)
    try:
        module, function = reader
        return getattr(importlib.import_module(module), function)(path, files)
    except OSError as exc:
        raise SceneError(f"{path}: {exc.strerror or exc}") from None
    except MemoryError:
        raise SceneError(f"{path}: out of memory while loading the scene") from None
