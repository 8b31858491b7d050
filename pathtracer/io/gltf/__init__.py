"""glTF 2.0 (.gltf, .glb): load_gltf, the reader of io/loader.py's READERS.
"""
from __future__ import annotations

import json

import numpy as np

from pathtracer.io.files import SceneFiles, read_regular
from pathtracer.io.gltf.compressed import decompress
from pathtracer.io.gltf.data import GltfData
from pathtracer.io.gltf.geometry import (
    _decode_geometry,
    _DecodedResolver,
    _GltfResolver,
    _parse,
    _primitives,
)
from pathtracer.io.gltf.materials import (
    _material_rows,
    _resolve_textures,
    _used_materials,
)
from pathtracer.io.gltf.nodes import _scene_roots, _SceneWalk
from pathtracer.io.gltf.pose import _node_matrix
from pathtracer.io.gltf.schema import validate


def load_gltf(path: str, files: SceneFiles | None = None):
    """A glTF 2.0 file as a Scene with its cameras and punctual lights.

    files : how the files the scene names are read (default SceneFiles(path): regular files
        under the scene's folder, with the default size limits)."""
    files = files or SceneFiles(path)
    raw_bytes = read_regular(path, path, files.limits)
    raw, bin_chunk, glb, length = _parse(raw_bytes, path)
    if length < len(raw_bytes):
        raw_bytes = raw_bytes[:length]  # trimesh reads trailing bytes as chunks
    header = validate(raw, path, files.limits)
    del raw
    data = GltfData(path, header, files, bin_chunk, glb)
    decoded = decompress(header, data, path)  # None: nothing compressed
    if decoded is None:
        geometry = _decode_geometry(raw_bytes, glb, _GltfResolver(data), path)
    else:  # trimesh reads the decoded geometry, not the file's compressed views
        geometry = _decode_geometry(json.dumps(decoded).encode(), False, _DecodedResolver(data), path)
    del raw_bytes
    primitives = _primitives(header, geometry, data, path)
    roots = _scene_roots(header)
    rows = _material_rows(header)
    textures = _resolve_textures(header, data, rows, _used_materials(header, roots), path,
                                 files.limits.max_image_pixels)
    walk = _SceneWalk(header, data, rows, primitives, path)
    # depth-first, in file order; gltf_schema made the nodes a forest, so each is visited once
    stack = [(index, np.eye(4)) for index in reversed(roots)]
    with np.errstate(over="ignore", invalid="ignore"):  # transforms overflowing to inf: build_scene drops them
        while stack:
            index, parent = stack.pop()
            world = parent @ _node_matrix(header["nodes"][index])
            for child in reversed(header["nodes"][index]["children"]):
                stack.append((child, world))
            walk.node(index, world)
    return walk.scene(textures)
