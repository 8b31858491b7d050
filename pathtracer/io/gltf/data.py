"""glTF binary data: the GLB container, the buffers, the accessors trimesh does not hand over
(texture coordinates, tangents, vertex colours, sparse accessors) and image bytes.

The JSON has been validated by gltf_schema (every accessor lies inside its buffer view, every view
inside its buffer's byteLength); what is checked here is what only the bytes can tell: the GLB
chunk structure, that each buffer holds its byteLength, and that sparse indices name elements of
their accessor. Every file is read through the scene's files.SceneFiles (a regular file under the
scene's folder, size-capped), each file once however the URIs spell it ('big.bin', './big.bin',
'a/../big.bin' and a symlink to it are one file).
"""
from __future__ import annotations

import base64
import binascii
import struct
import urllib.parse
import warnings

import numpy as np

from pathtracer.core.errors import SceneError
from pathtracer.io.files import SceneFiles
from pathtracer.io.gltf.schema import COMPONENT, TYPE_WIDTH, invalid

GLB_MAGIC, JSON_CHUNK, BIN_CHUNK = b"glTF", b"JSON", b"BIN\x00"
GLB_HEADER = 12  # magic, version, total length: three uint32
CHUNK_HEADER = 8  # chunk length, chunk type


def split_glb(data: bytes, path: str) -> tuple[bytes, memoryview | None, int]:
    """(JSON chunk, BIN chunk or None, length) of a .glb file: a 12-byte header (magic 'glTF',
    version 2, total length), then chunks of (uint32 length, 4-byte type, data): JSON first, the
    BIN chunk (optional) second; chunks of other types are ignored. Bytes after the declared
    length (some tools pad or append) are ignored with a warning; a file shorter than it is an error."""
    if len(data) < GLB_HEADER + CHUNK_HEADER:
        raise SceneError(f"{path}: truncated GLB file ({len(data)} bytes; its headers alone take 20)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise SceneError(f"{path}: GLB container version {version} is not supported (2 only)")
    if length > len(data):
        raise SceneError(f"{path}: truncated GLB file: its header gives a length of {length:,} bytes, the file has "
                         f"{len(data):,}")
    if length < GLB_HEADER + CHUNK_HEADER:
        raise SceneError(f"{path}: GLB header gives a length of {length:,} bytes; its headers alone take 20")
    if length < len(data):
        warnings.warn(f"{path}: {len(data) - length:,} bytes after the GLB file's declared length of {length:,} "
                      "are ignored", stacklevel=3)
    chunks, offset = [], GLB_HEADER  # (type, start, size)
    while offset < length:
        if offset + CHUNK_HEADER > length:
            raise SceneError(f"{path}: truncated GLB file: the header of chunk {len(chunks)} runs past the end")
        size, kind = struct.unpack_from("<I4s", data, offset)
        if offset + CHUNK_HEADER + size > length:
            raise SceneError(f"{path}: truncated GLB file: chunk {len(chunks)} ({_name(kind)}) of {size:,} bytes runs "
                             f"past the end of the file")
        chunks.append((kind, offset + CHUNK_HEADER, size))
        offset += CHUNK_HEADER + size
    if chunks[0][0] != JSON_CHUNK:
        raise SceneError(f"{path}: GLB file without a JSON chunk (its first chunk is {_name(chunks[0][0])})")
    binary = [k for k, chunk in enumerate(chunks) if chunk[0] == BIN_CHUNK]
    if binary not in ([], [1]):
        raise SceneError(f"{path}: GLB chunk {binary[-1]} is a BIN chunk: there may be one only, the second")
    whole = memoryview(data)
    _, start, size = chunks[0]
    bin_chunk = whole[chunks[1][1]:chunks[1][1] + chunks[1][2]] if binary else None
    return bytes(whole[start:start + size]), bin_chunk, length


def _name(kind: bytes) -> str:
    return repr(kind.rstrip(b"\0").decode("latin-1"))


def decode_data_uri(uri: str, path: str, at: str) -> bytes:
    """The bytes of a data: URI, data:[<media type>][;base64],<data> (RFC 2397)."""
    head, comma, payload = uri.partition(",")
    if not comma:
        raise invalid(path, "malformed data: URI (no comma)", at)
    if head.endswith(";base64"):
        try:
            return base64.b64decode(payload)
        except (binascii.Error, ValueError) as exc:
            raise invalid(path, f"malformed base64 data: URI ({exc})", at) from None
    return urllib.parse.unquote_to_bytes(payload)


class GltfData:
    """The buffers of a validated glTF, read and checked on construction; accessors and image
    bytes on request.

    header : the validated JSON (schema.validate)
    files : how the scene's files are read (files.SceneFiles)
    bin_chunk : a .glb's BIN chunk, or None; glb: whether the scene is a .glb
    """

    def __init__(self, path: str, header: dict, files: SceneFiles, bin_chunk=None, glb: bool = False) -> None:
        self.path, self.header, self.files = path, header, files
        self.by_uri: dict = {}   # URI -> bytes (trimesh's resolver reads from here too)
        self.by_file: dict = {}  # real path -> bytes: every file read once, however its URIs spell it
        self.buffers = [self._buffer(i, entry, bin_chunk, glb) for i, entry in enumerate(header["buffers"])]

    def uri(self, uri: str, what: str, at: str) -> bytes:
        """The bytes a URI names: a data: URI decoded, else a file beside the scene (SceneFiles:
        percent-decoded, under the scene's folder, regular, size-capped), read once per real path.
        `what` ('buffer', 'image') and the JSON path `at` name it in errors."""
        if uri not in self.by_uri:
            if uri.startswith("data:"):
                self.by_uri[uri] = decode_data_uri(uri, self.path, at)
            else:
                try:
                    real = self.files.resolve(uri, what, uri=True)
                    if real not in self.by_file:
                        self.by_file[real] = self.files.read(uri, what, uri=True)
                except SceneError as exc:
                    raise SceneError(f"{exc} (at {at})") from None
                self.by_uri[uri] = self.by_file[real]
        return self.by_uri[uri]

    def _buffer(self, index: int, entry: dict, bin_chunk, glb: bool) -> memoryview | None:
        at = f"buffers[{index}]"
        if "uri" in entry:
            data, source = self.uri(entry["uri"], "buffer", f"{at}.uri"), f"{entry['uri'][:40]!r}"
        elif entry["extensions"]["EXT_meshopt_compression"]["fallback"]:
            return None  # no bytes: each of its views is decoded from another buffer (gltf_compressed)
        elif glb and index == 0:
            if bin_chunk is None:
                raise invalid(self.path, "the buffer has no uri and the GLB file no BIN chunk", at)
            data, source = bin_chunk, "the BIN chunk"
        else:
            only = " (only buffers[0] of a .glb may leave it out, for the BIN chunk)" if glb else ""
            raise invalid(self.path, f"the buffer has no uri{only}", at)
        if len(data) < entry["byteLength"]:
            raise invalid(self.path, f"byteLength is {entry['byteLength']:,} but {source} holds {len(data):,} bytes", at)
        return memoryview(data)

    def view(self, index: int) -> tuple:
        """(bytes of buffer view `index` as a memoryview, its byteStride or None)."""
        view = self.header["bufferViews"][index]
        start = view["byteOffset"]
        return self.buffers[view["buffer"]][start:start + view["byteLength"]], view.get("byteStride")

    def accessor(self, index: int) -> np.ndarray:
        """(count, width) float64 values of accessor `index`: its buffer view's elements (zeros
        without one), sparse substitutions applied, normalised integers mapped to [0, 1] (unsigned)
        or [-1, 1] (signed: max(c / (2^(bits-1) - 1), -1))."""
        acc = self.header["accessors"][index]
        dtype = COMPONENT[acc["componentType"]]
        width, count = TYPE_WIDTH[acc["type"]], acc["count"]
        out = np.zeros((count, width), dtype=np.float64)
        with np.errstate(invalid="ignore"):  # a signalling NaN in the data casts (to a NaN) with a warning
            if "bufferView" in acc:
                data, stride = self.view(acc["bufferView"])
                raw = np.ndarray((count, width), dtype=dtype, buffer=data, offset=acc["byteOffset"],
                                 strides=(stride or dtype.itemsize * width, dtype.itemsize))
                out = raw.astype(np.float64)
            if "sparse" in acc:
                sparse = acc["sparse"]
                where, values = sparse["indices"], sparse["values"]
                idx = np.frombuffer(self.view(where["bufferView"])[0], count=sparse["count"],
                                    offset=where["byteOffset"], dtype=COMPONENT[where["componentType"]]).astype(np.int64)
                if idx.max() >= count:
                    raise invalid(self.path, f"sparse index {idx.max()} is out of range for an accessor of {count} "
                                             "elements", f"accessors[{index}].sparse.indices")
                out[idx] = np.frombuffer(self.view(values["bufferView"])[0], dtype=dtype,
                                         count=sparse["count"] * width, offset=values["byteOffset"]).reshape(-1, width)
        if acc["normalized"] and dtype.kind in "iu":  # 2^(bits - signed) - 1 maps to 1
            out = np.maximum(out / float(np.iinfo(dtype).max), -1.0)
        return out

    def image_bytes(self, index: int) -> bytes:
        """The encoded bytes of image `index` (its uri, or its buffer view: gltf_schema requires one)."""
        image = self.header["images"][index]
        if "uri" in image:
            return self.uri(image["uri"], "image", f"images[{index}].uri")
        return bytes(self.view(image["bufferView"])[0])


def _listed(items: list) -> str:
    return ", ".join(items[:4]) + (f" and {len(items) - 4} more" if len(items) > 4 else "")
