"""Image textures as data (the texels io/images.py decodes): sRGB to linear, wrap modes, bilinear
and nearest lookups, and the texture-slot lookups at hits (slot_uv, slot_values, vertex_color).

Texture coordinates follow glTF: (0, 0) is the top-left of the image, u to the right, v down.
Texel centres sit at ((i + 0.5) / W, (j + 0.5) / H); a lookup at (u, v) blends the four nearest
texels (bilinear), each index wrapped by the sampler's mode: REPEAT (10497), CLAMP_TO_EDGE
(33071) or MIRRORED_REPEAT (33648).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.vector import take

REPEAT, CLAMP, MIRROR = 10497, 33071, 33648
TEXEL_BOUND = 2.0 ** 52


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 decoding of values in [0, 1]."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _wrap(i: np.ndarray, n: int, mode: int) -> np.ndarray:
    """Texel indices i (int64) wrapped into [0, n) by the sampler mode. For a power-of-two n the
    modulo is i & (n - 1) (two's complement: right for negative i too), 14x faster than np.mod."""
    if mode == CLAMP:
        return np.clip(i, 0, n - 1)
    pow2 = n & (n - 1) == 0
    if mode == MIRROR:
        period = i & (2 * n - 1) if pow2 else np.mod(i, 2 * n)
        return np.where(period < n, period, 2 * n - 1 - period)
    return i & (n - 1) if pow2 else np.mod(i, n)


class Texture:
    """texels : (H, W, C) float32 linear values, or uint8 codes decoded at lookup through a
    per-channel table (sRGB for the colour channels when srgb, code / 255 otherwise);
    wrap_s, wrap_t : sampler modes. Bilinear blending happens on the decoded, linear values."""

    def __init__(self, texels: np.ndarray, wrap_s: int = REPEAT, wrap_t: int = REPEAT, name: str = "",
                 srgb: bool = False, nearest: bool = False):
        texels = np.asarray(texels)
        if texels.dtype == np.uint8:
            self.texels = np.ascontiguousarray(texels)
            codes = np.arange(256) / 255.0
            channels = self.texels.shape[2]
            self.lut = np.stack([srgb_to_linear(codes) if srgb and c < 3 else codes for c in range(channels)]).astype(np.float32)
        else:
            texels = np.ascontiguousarray(texels, dtype=np.float32)
            if srgb:
                texels = texels.copy()
                texels[..., :3] = srgb_to_linear(texels[..., :3])
            self.texels, self.lut = texels, None
        self.height, self.width = self.texels.shape[:2]
        self.wrap_s, self.wrap_t = wrap_s, wrap_t
        self.name = name
        self.nearest = nearest  # glTF magFilter NEAREST: the texel the point falls in, no blending

    def lookup(self, uv: np.ndarray) -> np.ndarray:
        """Bilinear lookup: uv (m, 2) float32 -> (m, C) float32."""
        return self.lookup_cm(uv).T

    def lookup_cm(self, uv: np.ndarray, channels=None) -> np.ndarray:
        """Bilinear lookup, component-major: uv (m, 2) float32 -> (C, m) float32, or only the
        rows of `channels` (a sequence of channel indices). The four texels of every lane are
        gathered at once (RGBA codes as single 4-byte items) and decoded per channel, 2x faster
        than four (m, C) gathers."""
        # texel coordinates, bounded to +-2^52 (exact in int64; beyond it float32 uv carry no texel;
        # fmax/fmin also send NaN, from an overflowing uv transform, to the bound)
        x = np.fmin(np.fmax(uv[:, 0].astype(np.float64) * self.width - 0.5, -TEXEL_BOUND), TEXEL_BOUND)
        y = np.fmin(np.fmax(uv[:, 1].astype(np.float64) * self.height - 0.5, -TEXEL_BOUND), TEXEL_BOUND)
        if self.nearest:
            return self._nearest(x, y, channels)
        # float32 uv cannot hit a texel centre exactly: within 1e-4 texel, snap to it so that
        # centres return their texel's value, not a 1e-7 blend with the neighbour
        for a in (x, y):
            r = np.round(a)
            np.copyto(a, r, where=np.abs(a - r) < 1e-4)
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0).astype(np.float32), (y - y0).astype(np.float32)
        x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
        xa, xb = _wrap(x0, self.width, self.wrap_s), _wrap(x0 + 1, self.width, self.wrap_s)
        ya = _wrap(y0, self.height, self.wrap_t) * self.width
        yb = _wrap(y0 + 1, self.height, self.wrap_t) * self.width
        m = len(x)
        index = np.concatenate([ya + xa, ya + xb, yb + xa, yb + xb])
        n_channels = self.texels.shape[2]
        if self.lut is not None and n_channels == 4:
            codes = np.take(self.texels.reshape(-1).view(np.uint32), index).view(np.uint8).reshape(-1, 4)
        else:
            codes = np.take(self.texels.reshape(-1, n_channels), index, axis=0)
        wanted = range(n_channels) if channels is None else channels
        t = self._decode(codes, wanted).reshape(len(wanted), 4, m)
        gx = 1 - fx
        top = t[:, 0] * gx + t[:, 1] * fx
        bottom = t[:, 2] * gx + t[:, 3] * fx
        return top * (1 - fy) + bottom * fy

    def _nearest(self, x: np.ndarray, y: np.ndarray, channels) -> np.ndarray:
        """(C, m) the decoded texel containing each point: texel floor(x + 1/2), x = u W - 1/2 (its
        centre at x + 1/2 = i + 1/2), wrapped by the sampler's modes."""
        i = _wrap(np.floor(x + 0.5).astype(np.int64), self.width, self.wrap_s)
        j = _wrap(np.floor(y + 0.5).astype(np.int64), self.height, self.wrap_t)
        codes = np.take(self.texels.reshape(-1, self.texels.shape[2]), j * self.width + i, axis=0)
        return self._decode(codes, range(self.texels.shape[2]) if channels is None else channels)

    def _decode(self, codes: np.ndarray, wanted) -> np.ndarray:
        """(len(wanted), k) float32 linear values of channels `wanted` of texel codes (k, C): uint8
        codes through the per-channel table, float texels as they are."""
        out = np.empty((len(wanted), len(codes)), dtype=np.float32)
        for row, c in enumerate(wanted):
            out[row] = codes[:, c] if self.lut is None else np.take(self.lut[c], codes[:, c])
        return out


F32_1 = np.float32(1.0)


def _uv(scene, uv_set: int, prim, bu, bv) -> np.ndarray:
    """(m, 2) float32 texture coordinates of uv set `uv_set` at the hits (0 where the meshes have
    no such set): (1 - bu - bv) uv0 + bu uv1 + bv uv2."""
    corners = scene.uv.get(int(uv_set))
    if corners is None:  # the file names a uv set its meshes do not have
        return np.zeros((len(prim), 2), dtype=np.float32)
    c = np.take(corners, prim, axis=0)
    a, b = bu[:, None], bv[:, None]
    return (F32_1 - a - b) * c[:, 0:2] + a * c[:, 2:4] + b * c[:, 4:6]


def slot_uv(scene, slot, has, mat, prim, bu, bv, uv_cache: dict | None = None) -> np.ndarray:
    """(k, 2) float32 texture coordinates of the lanes `has` in a slot's uv set, its uv transform
    applied; uv_cache (uv set -> coordinates of all lanes) shares the interpolation between slots."""
    sets = slot.uv_set[mat[has]]
    if uv_cache is not None and len(has) == len(mat) and sets.min() == sets.max():  # one set, every lane
        uv_set = int(sets[0])
        if uv_set not in uv_cache:
            uv_cache[uv_set] = _uv(scene, uv_set, prim, bu, bv)
        uv = uv_cache[uv_set]
    else:
        uv = np.empty((len(has), 2), dtype=np.float32)
        for uv_set in np.unique(sets):
            rows = np.flatnonzero(sets == uv_set)
            lanes = has[rows]
            if uv_cache is None:
                uv[rows] = _uv(scene, uv_set, prim[lanes], bu[lanes], bv[lanes])
            else:
                if int(uv_set) not in uv_cache:
                    uv_cache[int(uv_set)] = _uv(scene, uv_set, prim, bu, bv)
                uv[rows] = uv_cache[int(uv_set)][lanes]
    if slot.identity:  # no material of the slot transforms its uv: 1 u + 0 v + 0 is u (uv are finite)
        return uv
    xf = np.take(slot.transform, mat[has], axis=0)
    return np.stack([xf[:, 0] * uv[:, 0] + xf[:, 1] * uv[:, 1] + xf[:, 2],
                     xf[:, 3] * uv[:, 0] + xf[:, 4] * uv[:, 1] + xf[:, 5]], axis=1)


def slot_values(scene, name: str, mat, prim, bu, bv, uv_cache: dict | None = None, channels=(0, 1, 2, 3)):
    """Texture values of slot `name` at the hits: ((4, m) float32 with 1 where a material has no
    such texture, or None when no lane has one). Only the rows of `channels` are looked up (the
    others stay 1). uv_cache (uv set -> coordinates of all m lanes) lets several slots of one
    batch of hits share the interpolation."""
    slot = scene.materials.slots.get(name)
    if slot is None:
        return None
    tex = slot.index[mat]
    has = np.flatnonzero(tex >= 0)
    if not len(has):
        return None
    out = np.ones((4, len(mat)), dtype=np.float32)
    uv = slot_uv(scene, slot, has, mat, prim, bu, bv, uv_cache)
    ids = tex[has]
    if len(has) == len(mat) and ids.min() == ids.max():  # one texture on every lane: rows, no scatter
        texture = scene.textures[int(ids[0])]
        wanted = [c for c in channels if c < texture.texels.shape[2]]
        for row, values in zip(wanted, texture.lookup_cm(uv, wanted)):
            out[row] = values
        return out
    for t in np.unique(ids):
        rows = np.flatnonzero(ids == t)
        texture = scene.textures[int(t)]
        wanted = [c for c in channels if c < texture.texels.shape[2]]
        out[np.ix_(wanted, has[rows])] = texture.lookup_cm(uv[rows], wanted)
    return out


def vertex_color(scene, prim, bu, bv, rows=slice(0, 3)) -> np.ndarray:
    """(k, m) float32 rows `rows` of the interpolated RGBA vertex colour (glTF COLOR_0):
    (1 - bu - bv) c0 + bu c1 + bv c2, linear."""
    table = scene.__dict__.get("_color_cm")
    if table is None:
        table = scene.__dict__["_color_cm"] = np.ascontiguousarray(scene.color.T)
    corners = take(table, prim)
    r = range(4)[rows]
    c0, c1, c2 = corners[r.start:r.stop], corners[4 + r.start:4 + r.stop], corners[8 + r.start:8 + r.stop]
    return (F32_1 - bu - bv) * c0 + bu * c1 + bv * c2
