"""The scene as flat struct-of-arrays data: triangles, materials, cameras.

Loaders (``io/obj.py``, ``io/gltf/geometry.py``) produce triangle corners in float64 world
coordinates; ``build_scene`` validates them, drops what cannot be rendered and
stores geometry in float32 *recentred on the bounding-box centre*: float32 has
24 bits of mantissa, so a unit-sized model 1e5 away from the world origin would
otherwise be quantised to 2^-7 and shadow itself. Rendering is translation
invariant, so nothing downstream needs the offset except cameras, which are
translated with it.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from pathtracer.core.errors import SceneError
from pathtracer.core.limits import check_power
from pathtracer.scene.materials import COLUMNS, SIGNED_COLUMNS, Materials


@dataclass
class Scene:
    """Triangles in recentred float32 coordinates plus their materials.

    v0, e1, e2 : (n, 3) float32, corner 0 and the edges v1 - v0, v2 - v0
    vertices : (n, 3, 3) float32, the corners themselves (for the BVH: v0 + e1 is not v1 in float32,
        and a corner shared by two triangles must be the same float in both, or rays leak)
    normal : (n, 3) float32, unit geometric normal e1 x e2 / |e1 x e2| (CCW front face)
    area : (n,) float32
    material : (n,) int32 index into ``materials``
    shading_normal : (n, 9) float32 interpolated-normal corners, or None (flat shading)
    center : (3,) float64, the world point at the scene origin (world = scene + center)
    bbox_min, bbox_max : (3,) float64, world bounding box
    """

    v0: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    normal: np.ndarray
    area: np.ndarray
    material: np.ndarray
    materials: Materials
    cameras: list
    center: np.ndarray
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    source: str = ""
    dropped: dict = field(default_factory=dict)
    shading_normal: np.ndarray | None = None  # (n, 9) float32 unit vertex normals n0|n1|n2, or None
    lights: object = None  # scene.lights.PunctualLights in scene coordinates, or None
    textures: list = field(default_factory=list)  # textures.Texture, indexed by TextureSlot.index
    uv: dict = field(default_factory=dict)  # uv set -> (n, 6) float32 corner coordinates u0 v0 u1 v1 u2 v2
    tangent: np.ndarray | None = None  # (n, 12) float32 glTF TANGENT corners (xyz, w) x 3; w = 0: none
    color: np.ndarray | None = None  # (n, 12) float32 linear RGBA vertex colours (glTF COLOR_0) r g b a x 3
    dropped_emitters: int = 0  # emissive triangles dropped as degenerate
    # what the file holds that has no meaning in a path tracer, read and left out (core/errors.py
    # NoMeaningHere: an ambient colour, baked ambient occlusion); `pathtracer info` lists them
    notes: tuple = ()
    vertices: np.ndarray | None = None  # (n, 3, 3) float32 corners, or None: rebuilt from v0, e1, e2

    @property
    def n_triangles(self) -> int:
        return len(self.v0)

    @property
    def extent(self) -> float:
        """Length of the bounding-box diagonal."""
        return float(np.linalg.norm(self.bbox_max - self.bbox_min))

    def corners(self) -> np.ndarray:
        """(n, 3, 3) float32 triangle corners in scene coordinates, shared corners bit-equal."""
        if self.vertices is not None:
            return self.vertices
        return np.stack([self.v0, self.v0 + self.e1, self.v0 + self.e2], axis=1)

    def emissive_triangles(self) -> np.ndarray:
        """Indices of triangles whose material emits."""
        emits = np.any(self.materials.emission > 0, axis=1)
        return np.flatnonzero(emits[self.material])

    def kinds_present(self) -> list:
        return sorted(set(int(k) for k in np.unique(self.materials.kind[np.unique(self.material)])))


def _check_materials(materials: Materials, used: np.ndarray, source: str) -> None:
    """The numeric rule (docs/usage.md, "Bad input"), enforced where every loader's materials meet: each value a
    used material holds must be finite in float32 (1e39 overflows it) and non-negative, and
    emitted radiance within check_power's limit."""
    for key in COLUMNS:
        column = getattr(materials, key).reshape(len(materials), -1)[used]
        bad = ~np.all(np.isfinite(column) & ((column >= 0) | (key in SIGNED_COLUMNS)), axis=1)
        if bad.any():
            m = int(used[np.flatnonzero(bad)[0]])
            value = getattr(materials, key)[m]
            raise SceneError(f"{source}: material {materials.names[m]!r}: {key} {np.asarray(value).tolist()} "
                             f"is {'' if key in SIGNED_COLUMNS else 'negative or '}not finite in float32")
    for m in used[np.any(materials.emission[used] > 0, axis=1)]:
        check_power(materials.emission[m], f"{source}: material {materials.names[m]!r}: emitted radiance")


def _finite32(values: np.ndarray) -> np.ndarray:
    """float32 values, with 0 where they are NaN or do not fit in float32."""
    values = np.asarray(values, dtype=np.float64)
    return np.where(np.abs(values) <= np.finfo(np.float32).max, values, 0.0).astype(np.float32)


@dataclass
class CornerData:
    """Optional per-corner data of n triangles, float64 (NaN rows: none for that triangle):
    normals (n, 3, 3) vertex normals, uvs {uv set: (n, 3, 2)}, tangents (n, 3, 4) glTF TANGENT,
    colors (n, 3, 4) linear RGBA vertex colours (glTF COLOR_0, alpha 1 for RGB; NaN rows: white)."""

    normals: np.ndarray | None = None
    uvs: dict | None = None
    tangents: np.ndarray | None = None
    colors: np.ndarray | None = None


def build_scene(corners: np.ndarray, material: np.ndarray, materials: Materials, cameras: list = (),
                source: str = "", corner_data: CornerData | None = None, lights: dict | None = None,
                textures: list | None = None) -> Scene:
    """Validate and pack triangles.

    corners : (n, 3, 3) float64 world-space triangle corners
    material : (n,) int, index into materials
    corner_data : their vertex normals, uvs and tangents (CornerData), if any
    lights : optional punctual lights, keyword arguments of scene.lights.PunctualLights with world
        positions (float64); they are moved into scene coordinates here
    Triangles with a non-finite corner, beyond float32's range or of zero area (in float32, after
    recentring) are dropped with one warning that counts them.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 3, 3)
    if len(corners) == 0:
        raise SceneError(f"{source}: the scene has no triangles")
    finite = np.all(np.isfinite(corners), axis=(1, 2))
    if not finite.any():
        raise SceneError(f"{source}: every triangle has a non-finite vertex")
    data = corner_data or CornerData()
    material, normals, uvs, tangents = _per_triangle(finite, np.asarray(material, dtype=np.int32).reshape(-1),
                                                     data.normals, data.uvs, data.tangents)
    geometry = _Recentred(corners[finite])
    good = geometry.good
    dropped = {k: n for k, n in (("non-finite", int(np.count_nonzero(~finite))),
                                 ("beyond float32", geometry.n_overflow), ("degenerate", geometry.n_degenerate)) if n}
    if dropped:
        warnings.warn(f"{source}: dropped {', '.join(f'{n} {k}' for k, n in dropped.items())} triangle(s)",
                      stacklevel=2)
    if not np.any(good):
        raise SceneError(f"{source}: every triangle is degenerate (zero area) or beyond float32's range")
    _check_materials(materials, np.unique(material), source)
    emits = np.any(materials.emission > 0, axis=1)
    geometric = geometry.cross[good] / geometry.twice_area[good][:, None]
    return Scene(
        lights=_punctual_lights(lights, geometry.center, source),
        # NaN marks corners without data (a face without vt, a primitive without that TEXCOORD
        # set); loaders refuse non-finite file values, so infinities only come from callers: 0
        uv={k: np.ascontiguousarray(_finite32(v[good]).reshape(-1, 6)) for k, v in uvs.items()},
        # rows without file tangents: all zero (w = 0 marks them)
        tangent=None if tangents is None else np.ascontiguousarray(_finite32(tangents[good]).reshape(-1, 12)),
        color=_vertex_colors(data.colors, finite, good),
        textures=list(textures or []),
        v0=np.ascontiguousarray(geometry.v0[good]),
        vertices=np.ascontiguousarray(geometry.local[good]),
        e1=np.ascontiguousarray(geometry.e1[good]),
        e2=np.ascontiguousarray(geometry.e2[good]),
        normal=geometric.astype(np.float32),
        shading_normal=None if normals is None else _shading_normals(normals[good], geometric),
        area=(0.5 * geometry.twice_area[good]).astype(np.float32),
        material=np.ascontiguousarray(material[good]),
        materials=materials,
        cameras=list(cameras),
        center=geometry.center,
        bbox_min=geometry.bbox_min,
        bbox_max=geometry.bbox_max,
        source=source,
        dropped=dropped,
        dropped_emitters=int(np.count_nonzero(emits[material[~good]])),
    )


def _vertex_colors(colors, finite, good):
    """(n, 12) float32 RGBA corners of the triangles kept (finite, then good), white where a corner
    has none (NaN) and clamped to [0, 1]; None when there are none or all are white (no cost then)."""
    if colors is None:
        return None
    c = np.clip(np.nan_to_num(np.asarray(colors, dtype=np.float64).reshape(-1, 3, 4)[finite][good], nan=1.0), 0.0, 1.0)
    if np.all(c == 1.0):
        return None
    return np.ascontiguousarray(c.reshape(-1, 12), dtype=np.float32)


def _per_triangle(keep, material, normals, uvs, tangents) -> tuple:
    """material, normals, uvs and tangents of the triangles `keep`, as float64 (n, 3, k) arrays."""
    if normals is not None:
        normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3, 3)[keep]
    uvs = {k: np.asarray(v, dtype=np.float64).reshape(-1, 3, 2)[keep] for k, v in (uvs or {}).items()}
    if tangents is not None:
        tangents = np.asarray(tangents, dtype=np.float64).reshape(-1, 3, 4)[keep]
    return material[keep], normals, uvs, tangents


class _Recentred:
    """Triangles in float32 relative to their bounding box's centre: v0, e1, e2 (n, 3) float32,
    the float64 cross product of the float32 edges and twice the area (so that slivers are not
    mistaken for degenerate), and which triangles are kept: corners, edges and area finite in
    float32 (1e38-sized triangles are not) and the area not ~0 relative to the edges."""

    def __init__(self, corners: np.ndarray) -> None:
        flat = corners.reshape(-1, 3)
        self.bbox_min, self.bbox_max = flat.min(axis=0), flat.max(axis=0)
        self.center = 0.5 * (self.bbox_min + self.bbox_max)
        with np.errstate(over="ignore", invalid="ignore"):  # triangles beyond float32 are counted below
            self.local = local = (corners - self.center).astype(np.float32)
            self.v0 = local[:, 0]
            self.e1 = local[:, 1] - self.v0
            self.e2 = local[:, 2] - self.v0
            e1, e2 = self.e1.astype(np.float64), self.e2.astype(np.float64)
            self.cross = np.cross(e1, e2)
            self.twice_area = np.linalg.norm(self.cross, axis=1)
            scale2 = np.maximum(np.sum(e1 ** 2, axis=1), np.sum(e2 ** 2, axis=1))
        fits = np.all(np.isfinite(local), axis=(1, 2)) & np.all(np.isfinite(self.e1) & np.isfinite(self.e2), axis=1) \
            & (0.5 * self.twice_area < np.finfo(np.float32).max)
        self.good = fits & (self.twice_area > 1e-12 * scale2) & (self.twice_area > 0)
        self.n_overflow = int(np.count_nonzero(~fits))
        self.n_degenerate = int(np.count_nonzero(fits & ~self.good))


def _shading_normals(normals: np.ndarray, geometric: np.ndarray):
    """(n, 9) float32 unit vertex normals, the geometric normal where a corner has none and flipped
    to the front where one points behind its triangle (a data error), or None if all are flat."""
    length = np.linalg.norm(normals, axis=2, keepdims=True)
    usable = np.isfinite(length) & (length > 0)
    unit = np.where(usable, normals / np.where(usable, length, 1.0), geometric[:, None, :])
    unit *= np.where(np.sum(unit * geometric[:, None, :], axis=2, keepdims=True) < 0, -1.0, 1.0)
    if np.allclose(unit, geometric[:, None, :], atol=1e-6):
        return None
    return np.ascontiguousarray(unit.reshape(-1, 9), dtype=np.float32)


def _punctual_lights(lights: dict | None, center: np.ndarray, source: str):
    """scene.lights.PunctualLights in scene coordinates, or None."""
    if not lights or not len(lights["kind"]):
        return None
    from pathtracer.scene.lights import PunctualLights
    placed = dict(lights)
    placed["position"] = np.asarray(lights["position"], dtype=np.float64).reshape(-1, 3) - center
    try:
        return PunctualLights(**placed)
    except SceneError as exc:
        raise SceneError(f"{source}: {exc}") from None
