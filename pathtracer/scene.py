"""The scene as flat struct-of-arrays data: triangles, materials, cameras.

Loaders (``obj.py``, ``gltf.py``) produce triangle corners in float64 world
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

from .errors import SceneError

# Material kinds: the integrator dispatches on these, visiting only kinds present.
KIND_DIFFUSE = 0     # Lambertian: albedo
KIND_MIRROR = 1      # perfect specular reflection tinted by `specular` (delta)
KIND_DIELECTRIC = 2  # smooth dielectric interface of index `ior`, tinted by `specular` (delta)
KIND_GLTF = 3        # glTF 2.0 metallic-roughness: albedo = baseColor, metallic, roughness, ior
KIND_PHONG = 4       # MTL Kd + Ks with normalised modified Phong exponent Ns
KIND_GLTF_TRANSMISSION = 5  # glTF metallic-roughness + KHR_materials_transmission (thin or volume)
KIND_UNLIT = 6       # KHR_materials_unlit: emits its base colour (its `emission`), reflects nothing
KIND_GLTF_LAYERED = 7  # glTF metallic-roughness (+ transmission) with clearcoat, sheen or anisotropy
KIND_NAMES = {KIND_DIFFUSE: "diffuse", KIND_MIRROR: "mirror", KIND_DIELECTRIC: "dielectric",
              KIND_GLTF: "gltf-pbr", KIND_PHONG: "phong", KIND_GLTF_TRANSMISSION: "gltf-transmission",
              KIND_UNLIT: "unlit", KIND_GLTF_LAYERED: "gltf-layered"}

DEFAULT_ALBEDO = (0.5, 0.5, 0.5)

# Material columns: name -> (default value, components). Every kind reads the ones it needs.
COLUMNS = {
    "albedo": (DEFAULT_ALBEDO, 3),          # diffuse reflectance / glTF baseColor, in [0, 1]
    "emission": ((0.0, 0.0, 0.0), 3),       # emitted radiance, front face only
    "specular": ((1.0, 1.0, 1.0), 3),       # MTL Ks / mirror and glass tint
    "metallic": (0.0, 1),
    "roughness": (1.0, 1),                  # glTF perceptual roughness; alpha = roughness^2
    "ior": (1.5, 1),
    "exponent": (0.0, 1),                   # Phong exponent Ns
    "spec_weight": (1.0, 1),                # KHR_materials_specular specularFactor
    "spec_color": ((1.0, 1.0, 1.0), 3),     # KHR_materials_specular specularColorFactor
    "transmission": (0.0, 1),               # KHR_materials_transmission factor
    "thin": (1.0, 1),                       # 1: thin-walled (no KHR_materials_volume), 0: refracting volume
    "alpha": (1.0, 1),                      # coverage: glTF baseColorFactor alpha (times texture alpha)
    "alpha_mode": (0.0, 1),                 # ALPHA_OPAQUE / ALPHA_MASK / ALPHA_BLEND
    "alpha_cutoff": (0.5, 1),
    "clearcoat": (0.0, 1),                  # KHR_materials_clearcoat clearcoatFactor / MTL Pc
    "clearcoat_roughness": (0.0, 1),        # clearcoatRoughnessFactor / MTL Pcr (perceptual)
    "sheen_color": ((0.0, 0.0, 0.0), 3),    # KHR_materials_sheen sheenColorFactor / MTL Ps
    "sheen_roughness": (0.0, 1),            # sheenRoughnessFactor (perceptual)
    "anisotropy": (0.0, 1),                 # KHR_materials_anisotropy anisotropyStrength / MTL aniso
    "anisotropy_rotation": (0.0, 1),        # radians, counter-clockwise from the tangent / MTL anisor x 2 pi
    "sigma_a": ((0.0, 0.0, 0.0), 3),        # absorption per unit length inside a refracting volume:
                                            # -ln(attenuationColor) / attenuationDistance (Beer-Lambert)
    "bump_scale": (1.0, 1),                 # MTL bump -bm: height texel x bump_scale, in uv units
    "coat_normal_scale": (1.0, 1),          # clearcoatNormalTexture.scale (x, y of the coat's normal map)
    "diffuse_transmission": (0.0, 1),       # KHR_materials_diffuse_transmission diffuseTransmissionFactor
    "dt_color": ((1.0, 1.0, 1.0), 3),       # diffuseTransmissionColorFactor
    "specgloss": (0.0, 1),                  # 1: KHR_materials_pbrSpecularGlossiness (shading.params darkens
                                            # the diffuse colour by 1 - max3(specular), the texel's)
    "glossiness": (1.0, 1),                 # its glossinessFactor (roughness = 1 - glossiness x gloss_tex.A)
}
SIGNED_COLUMNS = ("anisotropy_rotation", "bump_scale", "coat_normal_scale")  # finite, but may be negative
ALPHA_OPAQUE, ALPHA_MASK, ALPHA_BLEND = 0, 1, 2

# The README's numeric rule for lights: radiance, intensities and powers must stay below
# sqrt(float32 max) ~ 1.8e19, so that pixel values *and their squares* (the variance estimate)
# are finite in float32.
POWER_LIMIT = float(np.sqrt(np.finfo(np.float32).max))


def check_power(values, what: str) -> None:
    """The README's rule for lights, in one place: every value (a radiance, or a power: pi area Le
    per emissive material, 4 pi I per punctual light, 4 pi L for environment radiance) must be
    finite, non-negative and below POWER_LIMIT. `what` names it, e.g. "x.obj: material 'lamp':
    power (pi area Le)"."""
    values = np.asarray(values, dtype=np.float64)
    bad = ~(np.isfinite(values) & (values >= 0) & (values < POWER_LIMIT))  # NaN is bad too
    if not bad.any():
        return
    worst = values[bad].reshape(-1)[0]
    raise SceneError(f"{what} {worst:.4g} must be finite, non-negative and below {POWER_LIMIT:.3g}, so that "
                     "pixel values and their squares fit in float32")


# Texture slots: a material row may carry slot -> (texture index, uv set, 2x3 uv transform).
#   base_tex     RGBA, multiplies albedo (glTF baseColorTexture, MTL map_Kd)
#   mr_tex       glTF metallicRoughnessTexture: G multiplies roughness, B metallic
#   emissive_tex RGB, multiplies emission
#   normal_tex   tangent-space normal map (glTF normalTexture), strength `normal_scale`
#   transmission_tex      R multiplies transmission (KHR_materials_transmission)
#   specular_tex          A multiplies spec_weight (KHR_materials_specular specularTexture)
#   specular_color_tex    RGB multiplies spec_color (specularColorTexture, sRGB)
#   clearcoat_tex         R multiplies clearcoat (clearcoatTexture)
#   clearcoat_roughness_tex  G multiplies clearcoat_roughness (clearcoatRoughnessTexture)
#   coat_normal_tex       tangent-space normal map of the coat (clearcoatNormalTexture), strength
#                         coat_normal_scale; without it the coat has the interpolated vertex normal
#   sheen_color_tex       RGB multiplies sheen_color (sheenColorTexture, sRGB)
#   sheen_roughness_tex   A multiplies sheen_roughness (sheenRoughnessTexture)
#   anisotropy_tex        RG: direction in tangent space (2 texel - 1), B multiplies anisotropy
#   alpha_tex             channel 0 multiplies coverage `alpha` (MTL map_d; a one-channel texture)
#   bump_tex              channel 0: height field, times bump_scale (MTL bump / map_bump)
#   ks_tex                RGB multiplies specular (MTL map_Ks)
#   exponent_tex          channel 0 multiplies exponent (MTL map_Ns)
#   roughness_tex         channel 0 multiplies roughness (MTL map_Pr)
#   gloss_tex             A: glossiness, roughness = 1 - glossiness x A (specularGlossinessTexture)
#   metallic_tex          channel 0 multiplies metallic (MTL map_Pm)
TEXTURE_SLOTS = ("base_tex", "mr_tex", "emissive_tex", "normal_tex", "transmission_tex", "specular_tex",
                 "specular_color_tex", "clearcoat_tex", "clearcoat_roughness_tex", "sheen_color_tex",
                 "sheen_roughness_tex", "anisotropy_tex", "alpha_tex", "bump_tex", "ks_tex", "exponent_tex",
                 "roughness_tex", "metallic_tex", "coat_normal_tex", "dt_tex", "dt_color_tex", "gloss_tex")
IDENTITY_UV = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)


@dataclass
class TextureSlot:
    """index (m,) int32 into Scene.textures (-1: none), uv_set (m,) int8, transform (m, 6) float32
    rows (a, b, c, d, e, f): uv' = (a u + b v + c, d u + e v + f)."""

    index: np.ndarray
    uv_set: np.ndarray
    transform: np.ndarray

    @property
    def identity(self) -> bool:
        """No material transforms this slot's uv (every row IDENTITY_UV), cached."""
        cached = self.__dict__.get("_identity")
        if cached is None:
            cached = self.__dict__["_identity"] = bool(np.all(self.transform == np.float32(IDENTITY_UV)))
        return cached


@dataclass
class Materials:
    """One row per material: ``names`` (list of str), ``kind`` (m,) int8, one float32 array
    per entry of COLUMNS, (m, 3) for colours and (m,) for scalars, and a TextureSlot per
    entry of TEXTURE_SLOTS."""

    names: list
    kind: np.ndarray
    albedo: np.ndarray
    emission: np.ndarray
    specular: np.ndarray
    metallic: np.ndarray
    roughness: np.ndarray
    ior: np.ndarray
    exponent: np.ndarray
    spec_weight: np.ndarray = None
    spec_color: np.ndarray = None
    transmission: np.ndarray = None
    thin: np.ndarray = None
    alpha: np.ndarray = None
    alpha_mode: np.ndarray = None
    alpha_cutoff: np.ndarray = None
    clearcoat: np.ndarray = None
    clearcoat_roughness: np.ndarray = None
    sheen_color: np.ndarray = None
    sheen_roughness: np.ndarray = None
    anisotropy: np.ndarray = None
    anisotropy_rotation: np.ndarray = None
    sigma_a: np.ndarray = None
    bump_scale: np.ndarray = None
    coat_normal_scale: np.ndarray = None
    diffuse_transmission: np.ndarray = None
    dt_color: np.ndarray = None
    specgloss: np.ndarray = None
    glossiness: np.ndarray = None
    normal_scale: np.ndarray = None
    slots: dict = field(default_factory=dict)

    @staticmethod
    def from_rows(rows: list[dict]) -> "Materials":
        """rows: dicts with 'name', optional 'kind', any COLUMNS entry and any texture slot."""
        if not rows:
            rows = [default_material_row()]
        columns = {}
        for key, (default, width) in COLUMNS.items():
            values = np.array([r.get(key, default) for r in rows], dtype=np.float32)
            columns[key] = values.reshape(-1, 3) if width == 3 else values.reshape(-1)
        slots = {}
        for slot in TEXTURE_SLOTS:
            refs = [r.get(slot) for r in rows]
            if any(ref is not None for ref in refs):
                slots[slot] = TextureSlot(
                    index=np.array([-1 if ref is None else ref[0] for ref in refs], dtype=np.int32),
                    uv_set=np.array([0 if ref is None else ref[1] for ref in refs], dtype=np.int8),
                    transform=np.array([IDENTITY_UV if ref is None else ref[2] for ref in refs], dtype=np.float32))
        return Materials(names=[r["name"] for r in rows],
                         kind=np.array([r.get("kind", KIND_DIFFUSE) for r in rows], dtype=np.int8),
                         normal_scale=np.array([r.get("normal_scale", 1.0) for r in rows], dtype=np.float32),
                         slots=slots, **columns)

    def __len__(self) -> int:
        return len(self.names)

    def gather(self, name: str, mat: np.ndarray) -> np.ndarray:
        """Column `name` for per-lane material indices: (m,) for scalars, (3, m) component-major
        for colours (from a transposed copy made on first use)."""
        cache = self.__dict__.setdefault("_component_major", {})
        table = cache.get(name)
        if table is None:
            table = cache[name] = np.ascontiguousarray(getattr(self, name).T)
        return np.take(table, mat, axis=-1)


def default_material_row(name: str = "default") -> dict:
    """The grey diffuse used where a file names no (or an unknown) material."""
    return {"name": name, "kind": KIND_DIFFUSE, "albedo": DEFAULT_ALBEDO, "emission": (0.0, 0.0, 0.0)}


@dataclass
class Camera:
    """A pinhole camera in world coordinates (float64).

    position, forward, up : (3,) float64; forward and up need not be unit or orthogonal.
    fov_y : vertical field of view in degrees (perspective).
    aspect : width / height the camera was authored for, or None (use the image's).
    ortho_height : for an orthographic camera, the half-height of the view (glTF ymag), else None.
    """

    position: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    fov_y: float
    aspect: float | None = None
    name: str = ""
    ortho_height: float | None = None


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
    lights: object = None  # lights.PunctualLights in scene coordinates, or None
    textures: list = field(default_factory=list)  # textures.Texture, indexed by TextureSlot.index
    uv: dict = field(default_factory=dict)  # uv set -> (n, 6) float32 corner coordinates u0 v0 u1 v1 u2 v2
    tangent: np.ndarray | None = None  # (n, 12) float32 glTF TANGENT corners (xyz, w) x 3; w = 0: none
    color: np.ndarray | None = None  # (n, 12) float32 linear RGBA vertex colours (glTF COLOR_0) r g b a x 3
    dropped_emitters: int = 0  # emissive triangles dropped as degenerate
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
    """The README's numeric rule, enforced where every loader's materials meet: each value a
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
    lights : optional punctual lights, keyword arguments of lights.PunctualLights with world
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
    """lights.PunctualLights in scene coordinates, or None."""
    if not lights or not len(lights["kind"]):
        return None
    from .lights import PunctualLights
    placed = dict(lights)
    placed["position"] = np.asarray(lights["position"], dtype=np.float64).reshape(-1, 3) - center
    try:
        return PunctualLights(**placed)
    except SceneError as exc:
        raise SceneError(f"{source}: {exc}") from None
