"""Scene loading by file type: READERS, the scene formats by suffix (trimesh's exchange dicts),
each read by one io module."""
from __future__ import annotations

import importlib
import os
import warnings

from pathtracer.core.errors import NoMeaningHere, SceneError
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
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", NoMeaningHere)
            scene = getattr(importlib.import_module(module), function)(path, files)
        notes = []
        for w in caught:  # fields without meaning here go to scene.notes; the rest are warnings again
            if issubclass(w.category, NoMeaningHere):
                notes.append(str(w.message))
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
        scene.notes = tuple(dict.fromkeys(notes))
        return scene
    except OSError as exc:
        raise SceneError(f"{path}: {exc.strerror or exc}") from None
    except MemoryError:
        raise SceneError(f"{path}: out of memory while loading the scene") from None
