"""glTF binary data that trimesh does not hand over: texture-coordinate and tangent accessors,
and images. Buffers come from the GLB binary chunk, data: URIs or files beside the .gltf."""
from __future__ import annotations

import base64
import os
import struct
import urllib.parse

import numpy as np

from .errors import SceneError

COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
NORMALIZE = {np.int8: 127.0, np.uint8: 255.0, np.int16: 32767.0, np.uint16: 65535.0}


class GltfData:
    def __init__(self, path: str, header: dict) -> None:
        self.path, self.header = path, header
        self._buffers: dict = {}
        self._glb_chunk = None
        with open(path, "rb") as handle:
            data = handle.read()
        if data[:4] == b"glTF":
            offset = 12
            while offset + 8 <= len(data):
                length, kind = struct.unpack_from("<I4s", data, offset)
                if kind == b"BIN\x00":
                    self._glb_chunk = data[offset + 8: offset + 8 + length]
                offset += 8 + length

    def _uri(self, uri: str, what: str) -> bytes:
        if uri.startswith("data:"):
            try:
                return base64.b64decode(uri.split(",", 1)[1])
            except (IndexError, ValueError):
                raise SceneError(f"{self.path}: {what} has a malformed data URI") from None
        file = os.path.join(os.path.dirname(os.path.abspath(self.path)), urllib.parse.unquote(uri))
        try:
            with open(file, "rb") as handle:
                return handle.read()
        except OSError as exc:
            raise SceneError(f"{self.path}: {what} {uri!r} cannot be read ({exc.strerror})") from None

    def buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            entry = self.header["buffers"][index]
            if "uri" in entry:
                self._buffers[index] = self._uri(entry["uri"], f"buffer {index}")
            elif self._glb_chunk is not None:
                self._buffers[index] = self._glb_chunk
            else:
                raise SceneError(f"{self.path}: buffer {index} has no data")
        return self._buffers[index]

    def view(self, index: int) -> tuple:
        """(bytes of the buffer view, its byteStride or None)."""
        view = self.header["bufferViews"][index]
        start = view.get("byteOffset", 0)
        return self.buffer(view["buffer"])[start:start + view["byteLength"]], view.get("byteStride")

    def accessor(self, index: int) -> np.ndarray:
        """(count, width) float64 values of an accessor, normalised integers mapped to [0, 1]/[-1, 1]."""
        acc = self.header["accessors"][index]
        dtype = np.dtype(COMPONENT[acc["componentType"]]).newbyteorder("<")
        width, count = WIDTH[acc["type"]], acc["count"]
        out = np.zeros((count, width), dtype=np.float64)
        if "bufferView" in acc:
            data, stride = self.view(acc["bufferView"])
            item = dtype.itemsize * width
            stride = stride or item
            offset = acc.get("byteOffset", 0)
            if offset + stride * (count - 1) + item > len(data):
                raise SceneError(f"{self.path}: accessor {index} runs past its buffer view")
            raw = np.ndarray((count, width), dtype=dtype, buffer=data, offset=offset, strides=(stride, dtype.itemsize))
            out = raw.astype(np.float64)
        sparse = acc.get("sparse")
        if sparse:
            idx_info, val_info = sparse["indices"], sparse["values"]
            idx_data, _ = self.view(idx_info["bufferView"])
            idx = np.frombuffer(idx_data, dtype=np.dtype(COMPONENT[idx_info["componentType"]]).newbyteorder("<"),
                                count=sparse["count"], offset=idx_info.get("byteOffset", 0))
            val_data, _ = self.view(val_info["bufferView"])
            vals = np.frombuffer(val_data, dtype=dtype, count=sparse["count"] * width,
                                 offset=val_info.get("byteOffset", 0)).reshape(-1, width)
            out[idx.astype(np.int64)] = vals
        if acc.get("normalized") and dtype.type in NORMALIZE:
            out = np.maximum(out / NORMALIZE[dtype.type], -1.0)
        return out

    def image_bytes(self, index: int) -> bytes:
        image = self.header["images"][index]
        if "uri" in image:
            return self._uri(image["uri"], f"image {index}")
        if "bufferView" in image:
            return self.view(image["bufferView"])[0]
        raise SceneError(f"{self.path}: image {index} has no data")
