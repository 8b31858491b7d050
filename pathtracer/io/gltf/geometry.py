"""glTF geometry: the only module that imports trimesh. The JSON is parsed here, and trimesh,
given the file's bytes and a resolver that reads through GltfData, decodes triangle lists and
strips into faces (its log silenced); fans, which trimesh skips, are triangulated here, decoded
index buffers are range-checked against their vertices, and vertex attributes are read exactly
through GltfData.accessor.
"""
from __future__ import annotations

import io
import json
import logging
import posixpath
import warnings

import numpy as np
from trimesh.resolvers import Resolver

from pathtracer.core.errors import SceneError
from pathtracer.io.gltf.data import GLB_MAGIC, GltfData, _listed, split_glb
from pathtracer.io.gltf.schema import (
    FLOAT,
    LINES,
    POINTS,
    TRIANGLE_FAN,
    TRIANGLE_STRIP,
    TRIANGLES,
    invalid,
)

# Primitive modes for which trimesh creates a geometry entry (points, lines, triangles, strips).
_TRIMESH_MODES = (POINTS, LINES, TRIANGLES, TRIANGLE_STRIP)
_TRIANGLE_MODES = (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN)


def _parse(data: bytes, path: str) -> tuple:
    """(JSON as written, BIN chunk or None, is a GLB, bytes of the file that are glTF) of a .gltf
    or .glb file's bytes (a .glb may have bytes after its declared length: ignored)."""
    glb = data[:4] == GLB_MAGIC
    text, bin_chunk, length = split_glb(data, path) if glb else (data, None, len(data))
    try:
        return json.loads(text.decode("utf-8-sig")), bin_chunk, glb, length
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # ValueError: json's errors and its digit limit
        raise SceneError(f"{path}: not a valid glTF file ({exc})") from None


class _GltfResolver(Resolver):
    """trimesh's access to the files a glTF names: through GltfData.uri, hence SceneFiles (no
    FIFO, nothing outside the scene's folder, percent-decoded, each URI read once)."""

    def __init__(self, data: GltfData, namespace: str = "") -> None:
        self.data, self.namespace = data, namespace

    def get(self, name: str) -> bytes:
        return self.data.uri(posixpath.join(self.namespace, name), "buffer", "buffers")

    def namespaced(self, namespace: str) -> "_GltfResolver":
        return _GltfResolver(self.data, posixpath.join(self.namespace, namespace))

    def keys(self):
        return iter(self.data.by_uri)

    def write(self, name: str, data) -> None:
        raise NotImplementedError("a glTF is only read")


class _DecodedResolver(Resolver):
    """trimesh's access to the buffers of a decompressed file (compressed.geometry_document
    names buffer i 'buffer{i}.bin'): GltfData's buffers, decoded ones included."""

    def __init__(self, data: GltfData) -> None:
        self.data = data

    def get(self, name: str) -> bytes:
        buffer = self.data.buffers[int(name[len("buffer"):-len(".bin")])]
        return b"" if buffer is None else bytes(buffer)  # None: a fallback buffer, read by no view

    def namespaced(self, namespace: str) -> "_DecodedResolver":
        return self

    def keys(self):
        return iter(f"buffer{i}.bin" for i in range(len(self.data.buffers)))

    def write(self, name: str, data) -> None:
        raise NotImplementedError("a glTF is only read")


def _decode_geometry(data: bytes, glb: bool, resolver: _GltfResolver, path: str) -> dict:
    """trimesh's decoded geometry: {name: {'vertices', 'faces', ...}} in file order. trimesh's log
    is silenced meanwhile (it reports, without our 'warning:' prefix, extensions it could not
    decode: the fallback data is read, or the file was refused for requiring them), and so are
    numpy's floating-point warnings."""
    from trimesh.exchange.gltf import load_glb, load_gltf
    loader = load_glb if glb else load_gltf
    if not glb and data[:3] == b"\xef\xbb\xbf":  # a byte-order mark (allowed to readers): trimesh trips on it
        data = data[3:]
    log = logging.getLogger("trimesh")
    level = log.level
    log.setLevel(logging.CRITICAL + 1)
    try:
        # numpy's warnings too: trimesh also converts what this module reads itself (cameras from
        # an aspectRatio of 3e38 overflow its float32 casts), and those are not the file's errors
        with np.errstate(all="ignore"):
            kwargs = loader(io.BytesIO(data), resolver=resolver, skip_materials=True)
    except (SceneError, MemoryError):  # SceneError: from the resolver, already one line
        raise
    except Exception as exc:  # trimesh raises many kinds for files it cannot decode
        detail = " ".join(str(exc).split())[:200]
        raise SceneError(f"{path}: cannot decode glTF geometry ({type(exc).__name__}: {detail})") from None
    finally:
        log.setLevel(level)
    return kwargs.get("geometry", {})


def _finite_attribute(data: GltfData, index: int, path: str, at: str) -> np.ndarray:
    """GltfData.accessor(index), whose values must be finite: NaN or infinity in a NORMAL, TANGENT
    or TEXCOORD accessor is data the file got wrong (and would give a wrong image silently)."""
    values = data.accessor(index)
    if data.header["accessors"][index]["componentType"] == FLOAT:  # integers are always finite
        bad = ~np.isfinite(values).all(axis=1)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise invalid(path, f"accessor {index} holds non-finite values (element {row} is {values[row].tolist()}; "
                                f"{int(bad.sum())} elements in all)", at)
    return values


def _holds_data(accessor: dict) -> bool:
    """Whether an accessor has values other than zeros: a buffer view or sparse substitutions."""
    return "bufferView" in accessor or "sparse" in accessor


def _fan_faces(primitive: dict, data: GltfData, count: int) -> np.ndarray:
    """(f, 3) int64 triangles of a triangle fan: (v0, v(i+1), v(i+2)), the specification's
    (v(i+1), v(i+2), v0) with the same winding."""
    order = data.accessor(primitive["indices"])[:, 0].astype(np.int64) if "indices" in primitive \
        else np.arange(count, dtype=np.int64)
    return np.stack([np.full(len(order) - 2, order[0]), order[1:-1], order[2:]], axis=1)


def _checked_primitive(geom: dict | None, primitive: dict, header: dict, data: GltfData, path: str,
                       at: str) -> tuple:
    """(vertices (v, 3) float64, faces (f, 3) int64, vertex normals (v, 3) or None) of a triangle
    primitive: attributes read through GltfData.accessor (normalized and sparse applied), faces
    decoded by trimesh (lists, strips; `geom`, None for a fan) or here (fans), every index below
    the POSITION accessor's count."""
    attributes = primitive["attributes"]
    accessors = header["accessors"]
    count = accessors[attributes["POSITION"]]["count"]
    if geom is not None and len(geom["vertices"]) != count:
        raise invalid(path, f"decoded {len(geom['vertices'])} vertices, but the accessor has {count}",
                      f"{at}.attributes.POSITION")
    vertices = data.accessor(attributes["POSITION"])
    if geom is None:
        faces = _fan_faces(primitive, data, count)
    else:
        faces = np.asarray(geom["faces"], dtype=np.int64)
        if faces.size % 3:
            raise invalid(path, f"decoded {faces.size} indices, not whole triangles", f"{at}.indices")
        faces = faces.reshape(-1, 3)
    if len(faces) and (faces.min() < 0 or faces.max() >= count):
        bad = faces.max() if faces.max() >= count else faces.min()
        raise invalid(path, f"vertex index {bad} is out of range for {count} vertices", f"{at}.indices")
    normals = None
    if "NORMAL" in attributes:
        normals = _finite_attribute(data, attributes["NORMAL"], path, f"{at}.attributes.NORMAL")
    return vertices, faces, normals


def _primitives(header: dict, geometry: dict, data: GltfData, path: str) -> dict:
    """mesh index -> [(vertices, faces, normals, primitive, its JSON path)] of its triangle primitives.

    trimesh creates one geometry per primitive, meshes and primitives in file order, skipping
    modes it does not read: they are paired with the JSON here. A primitive whose POSITION or
    indices accessor holds no data (every vertex at the origin, or every index 0) has only
    degenerate triangles: it is skipped with a warning, before any per-vertex work."""
    names = iter(geometry.keys())
    primitives: dict = {}
    empty: list = []
    accessors = header["accessors"]
    for mesh_index, mesh in enumerate(header["meshes"]):
        for p, primitive in enumerate(mesh["primitives"]):
            mode = primitive["mode"]
            name = next(names, None) if mode in _TRIMESH_MODES else ""
            if name is None:
                raise SceneError(f"{path}: glTF primitives and decoded geometry do not match")
            if mode not in _TRIANGLE_MODES:
                continue
            at = f"meshes[{mesh_index}].primitives[{p}]"
            read = [primitive["attributes"]["POSITION"]] + ([primitive["indices"]] if "indices" in primitive else [])
            if not all(_holds_data(accessors[a]) for a in read):
                empty.append(at)
                continue
            geom = geometry[name] if mode in _TRIMESH_MODES else None
            primitives.setdefault(mesh_index, []).append(
                (*_checked_primitive(geom, primitive, header, data, path, at), primitive, at))
    if empty:
        warnings.warn(f"{path}: primitives whose POSITION or indices accessor holds no data (no bufferView or "
                      f"sparse values: only degenerate triangles) are skipped: {_listed(empty)}", stacklevel=3)
    return primitives
