"""Compressed glTF geometry, decoded into plain buffers before anything reads an accessor.

- EXT_meshopt_compression (gltfpack, gltf-transform's meshopt()): a buffer view's bytes are
  `count` elements of `byteStride` bytes encoded in another buffer (mode ATTRIBUTES, TRIANGLES or
  INDICES, with an optional OCTAHEDRAL / QUATERNION / EXPONENTIAL / COLOR filter); decoded by the
  `meshopt` package (meshoptimizer's decoder).
- KHR_draco_mesh_compression: a primitive's attributes and indices are one Draco bitstream in a
  buffer view, each glTF attribute naming its Draco attribute id; decoded by `DracoPy` (Google's
  Draco decoder).

Both decoders come with the optional extra `compressed` (schema.COMPRESSED_EXTRA); a file
that requires an extension whose decoder is missing is refused by gltf_schema, naming it. The
compressed data is decoded when the file lists the extension in extensionsRequired, or when there
is no uncompressed fallback (a meshopt fallback buffer without data; a Draco primitive whose
POSITION accessor has no data: some exporters list Draco as used only); otherwise the fallback
data is read (the specification allows either) and the compressed copy ignored.

Decoding rewrites the validated header in place: each decoded view or accessor points at a new
buffer appended to GltfData.buffers, holding the decoded bytes in the accessor's own component
type, so that GltfData.accessor reads them like any other. Sizes are bounded before decoding: a
meshopt view decodes to count x byteStride bytes, at most its byteLength (which gltf_schema bounded
by the limit on file bytes); Draco output must have the accessor's count and width.
"""
from __future__ import annotations

import numpy as np

from pathtracer.io.gltf import schema as gltf_schema
from pathtracer.io.gltf.data import GltfData
from pathtracer.io.gltf.schema import (
    COMPONENT,
    COMPRESSED_EXTRA,
    COMPRESSION_EXTENSIONS,
    TYPE_WIDTH,
    invalid,
)

MESHOPT, DRACO = "EXT_meshopt_compression", "KHR_draco_mesh_compression"


def decompress(header: dict, data: GltfData, path: str) -> dict | None:
    """Decode the compressed views and primitives of a validated glTF (`header`, rewritten in
    place; `data`'s buffers extended); the geometry part of the rewritten document for trimesh
    (geometry_document), or None when nothing needed decoding."""
    views, primitives = _meshopt_views(header, data, path), _draco_primitives(header)
    if not views and not primitives:
        return None
    if views:
        _decode_meshopt(header, data, path, views)
    if primitives:
        _decode_draco(header, data, path, primitives)
    return geometry_document(header)


def _needs(extension: str, path: str, at: str) -> None:
    """The decoder of `extension` is installed, or the one error saying what installs it (a file
    that requires the extension was refused by gltf_schema already: this is for a file that only
    uses it, yet has no uncompressed fallback)."""
    if not gltf_schema.decoder_installed(extension):
        raise invalid(path, f"the data is {extension} compressed, without an uncompressed fallback, and its decoder "
                            f"{COMPRESSION_EXTENSIONS[extension][1]} is not installed ({COMPRESSED_EXTRA} adds it)", at)


def _meshopt_views(header: dict, data: GltfData, path: str) -> list:
    """Indices of the EXT_meshopt_compression views to decode: every one when the file requires
    the extension, else those whose fallback buffer holds no data (other views read their
    fallback). A view without the extension may not lie in a buffer without data."""
    required = MESHOPT in header["extensionsRequired"]
    views = []
    for v, view in enumerate(header["bufferViews"]):
        no_data = data.buffers[view["buffer"]] is None
        if MESHOPT in view["extensions"] and (required or no_data):
            views.append(v)
        elif no_data:
            raise invalid(path, f"the view lies in fallback buffers[{view['buffer']}], which holds no data, and "
                                "is not compressed", f"bufferViews[{v}]")
    return views


def _draco_primitives(header: dict) -> list:
    """(mesh, primitive) of the KHR_draco_mesh_compression primitives to decode: every one when
    the file requires the extension, else those without fallback data (a POSITION accessor with
    neither a buffer view nor sparse values: some exporters list the extension as used only)."""
    required = DRACO in header["extensionsRequired"]
    accessors = header["accessors"]
    return [(m, p) for m, mesh in enumerate(header["meshes"]) for p, primitive in enumerate(mesh["primitives"])
            if DRACO in primitive["extensions"] and
            (required or not {"bufferView", "sparse"} & set(accessors[primitive["attributes"]["POSITION"]]))]


def _add_buffer(header: dict, data: GltfData, blob: bytes) -> int:
    """Index of a new buffer holding `blob` (non-empty)."""
    header["buffers"].append({"byteLength": len(blob), "extensions": {MESHOPT: {"fallback": False}}})
    data.buffers.append(memoryview(blob))
    return len(header["buffers"]) - 1


def _decode_meshopt(header: dict, data: GltfData, path: str, views: list) -> None:
    """The EXT_meshopt_compression views `views`, each decoded into a buffer of its own."""
    _needs(MESHOPT, path, f"bufferViews[{views[0]}].extensions.{MESHOPT}")
    import meshopt
    for v in views:
        view = header["bufferViews"][v]
        ext = view["extensions"].pop(MESHOPT)
        at = f"bufferViews[{v}].extensions.{MESHOPT}"
        source, size = data.buffers[ext["buffer"]], ext["count"] * ext["byteStride"]
        end = ext["byteOffset"] + ext["byteLength"]
        if source is None or end > header["buffers"][ext["buffer"]]["byteLength"]:
            where = "holds no data (a fallback buffer)" if source is None else \
                f"has {header['buffers'][ext['buffer']]['byteLength']:,} bytes, fewer than {end:,}"
            raise invalid(path, f"the compressed bytes lie in buffers[{ext['buffer']}], which {where}", at)
        if size > view["byteLength"]:
            raise invalid(path, f"count {ext['count']} x byteStride {ext['byteStride']} = {size:,} bytes is more than "
                                f"the view's byteLength {view['byteLength']:,}", at)
        filter_name = None if ext["filter"] == "NONE" else ext["filter"]
        try:
            decoded = meshopt.decode_gltf_buffer(bytes(source[ext["byteOffset"]:end]), ext["count"],
                                                 ext["byteStride"], ext["mode"], filter_name)
        except Exception as exc:  # the decoder raises ValueError for bad arguments, others for bad data
            raise invalid(path, f"cannot decode the compressed view ({type(exc).__name__}: {exc})", at) from None
        blob = np.ascontiguousarray(decoded).tobytes().ljust(view["byteLength"], b"\0")
        view.update(buffer=_add_buffer(header, data, blob), byteOffset=0)


def _decode_draco(header: dict, data: GltfData, path: str, primitives: list) -> None:
    """The KHR_draco_mesh_compression primitives `primitives`: their attributes (those the
    extension names) and indices decoded into accessors of their own; the extension is then
    removed from them."""
    _needs(DRACO, path, "meshes[{}].primitives[{}].extensions.{}".format(*primitives[0], DRACO))
    import DracoPy
    for m, p in primitives:
        primitive = header["meshes"][m]["primitives"][p]
        ext = primitive["extensions"].pop(DRACO)
        at = f"meshes[{m}].primitives[{p}].extensions.{DRACO}"
        try:
            decoded = DracoPy.decode(bytes(data.view(ext["bufferView"])[0]))
        except Exception as exc:  # DracoPy raises several kinds for data it cannot decode
            raise invalid(path, f"cannot decode the Draco data ({type(exc).__name__}: {exc})", at) from None
        by_id = {attribute["unique_id"]: attribute["data"] for attribute in decoded.attributes}
        for semantic, draco_id in ext["attributes"].items():
            if semantic not in primitive["attributes"]:
                continue  # the primitive does not use it
            if draco_id not in by_id:
                raise invalid(path, f"the Draco data has no attribute {draco_id} (its ids: {sorted(by_id)})",
                              f"{at}.attributes.{semantic}")
            _store(header, data, primitive["attributes"][semantic], by_id[draco_id], path,
                   f"{at}.attributes.{semantic}")
        faces = getattr(decoded, "faces", None)
        if "indices" in primitive and faces is not None:
            _store(header, data, primitive["indices"], np.asarray(faces).reshape(-1, 1), path, at)
        elif faces is not None and len(faces):
            raise invalid(path, "the Draco data holds triangles, but the primitive has no indices accessor", at)


def _store(header: dict, data: GltfData, index: int, values, path: str, at: str) -> None:
    """Decoded `values` (count, width) as accessor `index`'s data, in its component type."""
    accessor = header["accessors"][index]
    count, width = accessor["count"], TYPE_WIDTH[accessor["type"]]
    values = np.asarray(values)
    values = values.reshape(len(values), -1) if values.ndim else values.reshape(1, 1)
    if values.shape != (count, width):
        raise invalid(path, f"decoded {values.shape[0]} elements of {values.shape[1]} components; accessor {index} "
                            f"has {count} of {width}", at)
    blob = np.ascontiguousarray(values.astype(COMPONENT[accessor["componentType"]])).tobytes()
    header["bufferViews"].append({"buffer": _add_buffer(header, data, blob), "byteOffset": 0,
                                  "byteLength": len(blob), "extensions": {}})
    accessor.update(bufferView=len(header["bufferViews"]) - 1, byteOffset=0)
    accessor.pop("sparse", None)


def geometry_document(header: dict) -> dict:
    """The part of a (rewritten) header that trimesh reads to decode faces, as a .gltf document:
    the meshes' primitives (attributes, indices, mode), the nodes' hierarchy, accessors and views;
    buffer i is named by the URI 'buffer{i}.bin' (the loader's resolver serves it from
    GltfData.buffers). Materials, cameras, lights and images are left out: trimesh is asked for
    faces only."""
    def node(n: dict) -> dict:
        return {k: n[k] for k in ("name", "children", "mesh", "matrix", "translation", "rotation", "scale") if k in n}

    def primitive(p: dict) -> dict:
        return {k: p[k] for k in ("attributes", "indices", "mode") if k in p}
    views = [{k: v[k] for k in ("buffer", "byteOffset", "byteLength", "byteStride") if k in v}
             for v in header["bufferViews"]]
    return {"asset": {"version": "2.0"}, "scenes": [{"nodes": s["nodes"]} for s in header["scenes"]],
            **({"scene": header["scene"]} if "scene" in header else {}),
            "nodes": [node(n) for n in header["nodes"]],
            "meshes": [{**({"name": m["name"]} if "name" in m else {}),
                        "primitives": [primitive(p) for p in m["primitives"]]} for m in header["meshes"]],
            "accessors": header["accessors"], "bufferViews": views,
            "buffers": [{"uri": f"buffer{i}.bin", "byteLength": b["byteLength"]}
                        for i, b in enumerate(header["buffers"])]}
