"""MTL texture maps as the renderer's textures: which image channel a map statement reads, in which
colour space, with which wrap mode, and how OBJ texture coordinates address it.

Each image is decoded once (images.decode_image: (H, W, 4) uint8 codes, or float32 for 16-bit
images) and made a Texture once per way it is read:

    srgb   RGB colour, sRGB-decoded; the alpha channel is dropped (MTL coverage is map_d, not map_Kd)
    rgb    RGB data, linear (a tangent-space normal map)
    grey   one channel, linear: -imfchan's channel, else luminance (the grey value of a grey image)
    alpha  one channel, linear: -imfchan's channel, else the alpha channel when the image has one
           below 1, else luminance (cut-out masks come as both)
    grey3  `grey` in three channels (map_Ps multiplies the sheen colour, an RGB column)

Data channels (everything but `srgb`) are the codes / 255 without sRGB decoding: they are numbers.
"""
from __future__ import annotations

import os
import warnings

import numpy as np

from pathtracer.io.images import decode_image
from pathtracer.scene.textures import CLAMP, REPEAT, Texture

# map statement (its canonical name, mtl.MAP_KEYWORDS) -> (texture slot, how its image is read)
MAPS = {"map_Kd": ("base_tex", "srgb"), "map_Ks": ("ks_tex", "srgb"), "map_Ke": ("emissive_tex", "srgb"),
        "norm": ("normal_tex", "rgb"), "map_d": ("alpha_tex", "alpha"), "bump": ("bump_tex", "grey"),
        "map_Ns": ("exponent_tex", "grey"), "map_Pr": ("roughness_tex", "grey"),
        "map_Pm": ("metallic_tex", "grey"), "map_Ps": ("sheen_color_tex", "grey3")}
IMFCHAN = {"r": 0, "g": 1, "b": 2, "m": 3}  # -imfchan channel letters; "l" is luminance; m(atte) is alpha
LUMINANCE = (0.2126, 0.7152, 0.0722)        # Rec. 709 weights, applied to the codes (data, not colour)
SAMPLE_PIXELS = 65536                       # pixels looked at to tell a normal map from a height field


def load_maps(rows: list, path: str, files) -> list:
    """Decode the maps that rows carry (row["maps"]: map name -> mtl._map_file options, popped) into
    textures; the rows get texture slots. OBJ texture coordinates have v up from the bottom-left:
    every slot's transform flips them to image rows, with the map's -s scale and -o offset:
    (u, v) -> (s_u u + o_u, 1 - (s_v v + o_v)). `bump` statements that hold a tangent-space normal
    map (Blender writes its normal maps as map_Bump) fill normal_tex instead of bump_tex; the -bm
    multiplier is bump_scale, or normal_scale for normal maps."""
    loader = _Loader(path, files)
    for row in rows:
        maps = row.pop("maps", {})
        for key in sorted(maps, key=lambda k: k != "norm"):  # an explicit `norm` before a bump normal map
            spec = maps[key]
            slot, mode = MAPS[key]
            rgba = loader.image(spec, row["name"])
            if key == "bump" and spec["imfchan"] is None and is_normal_map(rgba):
                if "normal_tex" in row:
                    continue
                slot, mode = "normal_tex", "rgb"
            row[slot] = (loader.texture(spec, mode, rgba), 0, _uv_transform(spec))
            if key in ("bump", "norm"):
                row["normal_scale" if slot == "normal_tex" else "bump_scale"] = spec["bm"]
    return loader.textures


def _uv_transform(spec: dict) -> tuple:
    """The slot's 2x3 uv transform: (u, v) -> (s_u u + o_u, 1 - (s_v v + o_v))."""
    (su, sv), (ou, ov) = spec["scale"], spec["offset"]
    return su, 0.0, ou, 0.0, -sv, 1.0 - ov


class _Loader:
    """Images decoded once per file, textures made once per (file, reading, channel, wrap)."""

    def __init__(self, path: str, files) -> None:
        self.path, self.files = path, files
        self.textures: list = []
        self.decoded: dict = {}
        self.made: dict = {}

    def image(self, spec: dict, material: str) -> np.ndarray:
        file = os.path.join(spec["base"], spec["file"])
        if file not in self.decoded:
            data = self.files.read(spec["file"], f"texture of {material}", base=spec["base"])
            self.decoded[file] = decode_image(data, file, self.files.limits.max_image_pixels)
        return self.decoded[file]

    def texture(self, spec: dict, mode: str, rgba: np.ndarray) -> int:
        wrap = CLAMP if spec["clamp"] else REPEAT
        key = (os.path.join(spec["base"], spec["file"]), mode, spec["imfchan"], wrap)
        if key not in self.made:
            self.made[key] = len(self.textures)
            self.textures.append(Texture(channels(rgba, mode, spec["imfchan"]), wrap, wrap,
                                         name=os.path.basename(spec["file"]), srgb=mode == "srgb"))
        return self.made[key]


def channels(rgba: np.ndarray, mode: str, imfchan: str | None = None) -> np.ndarray:
    """The texels a Texture is made of, for one way of reading (the module docstring): (H, W, 4)
    for srgb (alpha made opaque) and rgb, (H, W, 1) for grey and alpha, (H, W, 3) for grey3."""
    opaque = 255 if rgba.dtype == np.uint8 else 1.0
    if mode == "srgb":
        if np.all(rgba[..., 3] == opaque):
            return rgba
        out = rgba.copy()
        out[..., 3] = opaque
        return out
    if mode == "rgb":
        return rgba
    if imfchan in IMFCHAN:
        one = rgba[..., IMFCHAN[imfchan]:IMFCHAN[imfchan] + 1]
    elif mode == "alpha" and imfchan is None and np.any(rgba[..., 3] < opaque):
        one = rgba[..., 3:4]
    else:
        one = _luminance(rgba)
    one = np.ascontiguousarray(one)
    return np.repeat(one, 3, axis=2) if mode == "grey3" else one


def _luminance(rgba: np.ndarray) -> np.ndarray:
    """(H, W, 1) Rec. 709 luminance of the RGB values as stored (the grey value itself when R = G = B),
    rounded to the nearest code for 8-bit images (within 1/510 of the exact value)."""
    rgb = rgba[..., :3]
    if np.all(rgb[..., 0:1] == rgb[..., 1:3]):
        return rgb[..., 0:1]
    grey = np.tensordot(rgb.astype(np.float32), np.float32(LUMINANCE), axes=([2], [0]))[..., None]
    return np.rint(grey).astype(np.uint8) if rgba.dtype == np.uint8 else grey.astype(np.float32)


def is_normal_map(rgba: np.ndarray) -> bool:
    """Whether an image given as a bump map is a tangent-space normal map rather than a height
    field: mostly coloured (a height field is grey), its texels decode to unit vectors
    n = 2 texel - 1 (median | |n| - 1 | < 0.1) that face out of the surface (median n_z > 0.3).
    A grey image decodes to (2h - 1)(1, 1, 1), of unit length only at h ~ 0.21 or 0.79: the
    colour test keeps those heights. Judged on at most SAMPLE_PIXELS pixels, evenly strided."""
    rgb = rgba[..., :3].reshape(-1, 3)
    rgb = rgb[::max(1, len(rgb) // SAMPLE_PIXELS)].astype(np.float64)
    values = rgb / 255.0 if rgba.dtype == np.uint8 else rgb
    grey = np.ptp(values, axis=1) < 8.0 / 255.0
    n = 2.0 * values - 1.0
    length = np.sqrt(np.sum(n * n, axis=1))
    return bool(np.mean(grey) < 0.5 and np.median(np.abs(length - 1.0)) < 0.1 and np.median(n[:, 2]) > 0.3)


def missing_map(file: str, material: str, key: str, path: str) -> None:
    """The warning for a map whose file does not exist: the material is read as without it."""
    what = {"bump": "shading normals", "norm": "shading normals"}.get(key, key.replace("map_", ""))
    warnings.warn(f"{path}: texture {file} not found; {material} uses its {what}", stacklevel=4)
