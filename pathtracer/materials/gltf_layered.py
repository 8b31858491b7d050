"""KHR_materials_clearcoat and KHR_materials_sheen layers over the glTF base (GltfLayered).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pathtracer.core.measures import Density
from pathtracer.core.vector import INV_PI, dot, max3, orthonormal_basis, stack3
from pathtracer.materials.albedo import (
    SHEEN_R_MIN,
    charlie_d,
    ggx_albedo,
    sheen_albedo,
    sheen_visibility,
)
from pathtracer.materials.base import F0_, F1_, BsdfSample, _luminance, _normalized
from pathtracer.materials.fresnel import schlick
from pathtracer.materials.gltf_base import (
    GltfPBR,
    GltfTransmission,
    _base_density,
    _base_directions,
    _base_eval,
    _base_invalid,
    _base_probabilities,
    _ggx_reflection,
    prepare_albedo,
)
from pathtracer.materials.microfacet import (
    ALPHA_MIN,
    Isotropic,
    ggx_d,
    ggx_g1,
    gltf_ggx,
    reflect,
    sample_visible_normal,
    visible_normal_reflection_pdf_sa,
)
from pathtracer.materials.params import params

# ------------------------------------------------------------------- clearcoat and sheen layers
COAT_F0 = np.float32(0.04)  # KHR_materials_clearcoat: the coat's fixed ior of 1.5
ONE_BELOW = np.float32(1.0 - 2.0 ** -24)  # the largest float32 below 1


class _Layers(NamedTuple):
    """The layers over a glTF base on m lanes, each None when no lane of the batch has it (then it
    costs nothing): coat (m,) the clearcoat factor c, coat_alpha its GGX alpha; sheen (3, m) the
    sheen colour, sheen_max its max3, sheen_alpha = sheenRoughness^2."""

    coat: np.ndarray | None
    coat_alpha: np.ndarray | None
    sheen: np.ndarray | None
    sheen_max: np.ndarray | None
    sheen_alpha: np.ndarray | None
    coat_wo: np.ndarray | None = None   # E_c(mu_o), E_sheen(mu_o) (m,) from P's caches (GltfLayered.prepare),
    sheen_wo: np.ndarray | None = None  # else None: looked up where needed
    coat_frame: tuple | None = None     # (t, b, n) (3, m): the coat's own frame in the local one (None: the same)


def _layers(P, entering) -> _Layers:
    """P's coat and sheen. They lie on the outside of a refracting volume: seen from inside
    (transmission > 0, not thin, not entering) a lane has neither."""
    inside = False if entering is None else (P.transmission > 0) & (P.thin <= 0) & ~entering
    coat = np.where(inside, F0_, P.clearcoat).astype(np.float32)
    coat, coat_alpha = (coat, _coat_alpha(P)) if coat.max(initial=0) > 0 else (None, None)
    sheen = np.where(inside, F0_, P.sheen_color).astype(np.float32)
    sheen_max = max3(sheen)
    cached = (P.coat_albedo_wo, P.sheen_albedo_wo, _coat_frame(P) if coat is not None else None)
    if sheen_max.max(initial=0) > 0:
        return _Layers(coat, coat_alpha, sheen, sheen_max, _sheen_alpha(P), *cached)
    return _Layers(coat, coat_alpha, None, None, None, *cached)


def _coat_frame(P):
    """(t, b, n_c): an orthonormal frame about P's coat_normal n_c (3, m) in the lobe's local frame
    (frames.ShadingFrames.coat_normals), or None where the coat has the shading normal."""
    n = P.coat_normal
    if n is None:
        return None
    if P.coat_tangent is not None:  # made once per interaction (_prepare_layers)
        return P.coat_tangent, P.coat_bitangent, n
    t, b = orthonormal_basis(n)
    return t, b, n


def _in_coat(frame, w):
    """w (3, m) of the lobe's local frame in the coat's (frame from _coat_frame; None: w itself)."""
    if frame is None:
        return w
    t, b, n = frame
    return stack3(dot(w, t), dot(w, b), dot(w, n))




def _coat_alpha(P):
    r = P.clearcoat_roughness
    return np.maximum(r * r, ALPHA_MIN)


def _sheen_alpha(P):
    r = np.clip(P.sheen_roughness, np.float32(SHEEN_R_MIN), F1_)  # D_charlie needs alpha > 0
    return r * r


def _prepare_layers(P, wo) -> None:
    """P.coat_albedo_wo, P.sheen_albedo_wo where a lane has the layer, and the coat's frame about its own
    normal (GltfLayered.prepare)."""
    if np.max(P.clearcoat, initial=0) > 0:
        frame = _coat_frame(P)
        if frame is not None:
            P.coat_tangent, P.coat_bitangent = frame[0], frame[1]
        P.coat_albedo_wo = _coat_albedo(_in_coat(frame, wo)[2], _coat_alpha(P))
    if np.max(P.sheen_color, initial=0) > 0:
        P.sheen_albedo_wo = sheen_albedo(wo[2], _sheen_alpha(P))


def _coat_albedo(mu, alpha):
    """E_c = 0.04 A + B: the coat's directional albedo (materials/albedo.py)."""
    a, b = ggx_albedo(mu, alpha)
    return COAT_F0 * a + b


def _sheen_reflection(L, wo, wi):
    """(f (3, m), scaling (m,)) of the sheen: f = sheenColor D_charlie V / max(1, E(mu_o), E(mu_i))
    above the surface, scaling = min(1 - max3(sheenColor) min(1, E(mu_o)), same at |mu_i|), E the
    sheen's albedo (materials/albedo.py). The cap (reciprocal) keeps the layer's albedo <= 1 where the
    specification's V = 1/(4 (n.l + n.v - n.l n.v)) exceeds 1 (up to 5.7 at grazing, roughness
    0.07); where E <= 1 both are the specification's."""
    cos_o, cos_i = wo[2], wi[2]
    e_o = sheen_albedo(cos_o, L.sheen_alpha) if L.sheen_wo is None else L.sheen_wo
    e_i = sheen_albedo(np.abs(cos_i), L.sheen_alpha)
    h = _normalized(wo + wi)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lobe = charlie_d(h[2], L.sheen_alpha) * sheen_visibility(cos_o, cos_i) / np.maximum(np.maximum(e_o, e_i), F1_)
    lobe = np.where((cos_o > 0) & (cos_i > 0) & np.isfinite(lobe), lobe, F0_)
    scaling = np.minimum(F1_ - L.sheen_max * np.minimum(e_o, F1_), F1_ - L.sheen_max * np.minimum(e_i, F1_))
    return L.sheen * lobe, np.maximum(scaling, F0_)


def _coat_reflection(L, wo, wi):
    """(f (m,), scaling (m,)) of the clearcoat: f = c F(v.h; f0 = 0.04) S(alpha_c) above the
    surface, scaling = min(1 - c E_c(mu_o), 1 - c E_c(|mu_i|)) (reciprocal; the specification's
    fresnel_coat weights by F(n.v), which is not). With its own normal n_c (L.coat_frame) all of
    it is taken in the coat's frame, mu = w.n_c, and f = c F D G2 / (4 (wo.n_c) wi_z): the
    integrator's cosine is the shading normal's, wi_z, so f wi_z is the coat's own cosine-weighted
    lobe, of albedo c E_c(wo.n_c) <= c (not reciprocal where n_c differs, as shading normals are not)."""
    wo_c, wi_c = _in_coat(L.coat_frame, wo), _in_coat(L.coat_frame, wi)
    h = _normalized(wo_c + wi_c)
    s = _ggx_reflection(wo_c, wi_c, h, Isotropic(L.coat_alpha))
    if L.coat_frame is not None:  # S wi.n_c / wi_z above the shading surface, 0 below it
        up = wi[2] > 0
        s = np.where(up, s * wi_c[2] / np.where(up, wi[2], F1_), F0_)
    f = L.coat * schlick(COAT_F0, np.clip(dot(wo_c, h), F0_, F1_)) * s
    e_o = _coat_albedo(wo_c[2], L.coat_alpha) if L.coat_wo is None else L.coat_wo
    e_i = _coat_albedo(np.abs(wi_c[2]), L.coat_alpha)
    return f, np.maximum(np.minimum(F1_ - L.coat * e_o, F1_ - L.coat * e_i), F0_)


def _layered_eval(P, wo, wi, entering, ggx, L):
    """material = sheen + base * sheen scaling; coated = coat + material * coat scaling."""
    f = _base_eval(P, wo, wi, entering, ggx)
    if L.sheen is not None:
        sheen, scaling = _sheen_reflection(L, wo, wi)
        f = f * scaling + sheen
    if L.coat is not None:
        coat, scaling = _coat_reflection(L, wo, wi)
        f = f * scaling + coat
    return f.astype(np.float32)


def _layer_probabilities(P, wo, ggx, entering, L):
    """(p_coat, p_sheen, base probabilities) (m,): coat, sheen and base chosen by their approximate
    albedos at wo, c E_c; lum(sheenColor) min(1, E_sheen) (1 - c E_c); the base's total (1 - max3
    E_sheen) (1 - c E_c). The base takes the rest, 1 - p_coat - p_sheen."""
    base = _base_probabilities(P, wo, ggx, entering)
    w_base = base[3]
    w_coat, w_sheen = np.zeros_like(w_base), np.zeros_like(w_base)
    if L.sheen is not None:
        e = np.minimum(sheen_albedo(wo[2], L.sheen_alpha) if L.sheen_wo is None else L.sheen_wo, F1_)
        w_sheen, w_base = _luminance(L.sheen) * e, w_base * np.maximum(F1_ - L.sheen_max * e, F0_)
    if L.coat is not None:
        w_coat = L.coat * (_coat_albedo(_in_coat(L.coat_frame, wo)[2], L.coat_alpha) if L.coat_wo is None else L.coat_wo)
        rest = np.maximum(F1_ - w_coat, F0_)
        w_sheen, w_base = w_sheen * rest, w_base * rest
    total = w_coat + w_sheen + w_base
    safe = np.where(total > 0, total, F1_)
    return (w_coat / safe).astype(np.float32), (w_sheen / safe).astype(np.float32), base


def _layered_density(P, wo, wi, entering, ggx, L, probabilities) -> Density:
    """p_coat p_sa(coat GGX) + p_sheen (1/pi per projected solid angle) above + p_base (base)."""
    p_coat, p_sheen, base = probabilities
    d = _base_density(P, wo, wi, entering, ggx, base)
    p_base = np.maximum(F1_ - p_coat - p_sheen, F0_)
    up = wi[2] > 0
    sa, q = p_base * d.sa, p_base * d.q + np.where(up, p_sheen, F0_)
    if L.coat is not None:  # in the coat's frame (its own normal), where it samples
        wo_c, wi_c = _in_coat(L.coat_frame, wo), _in_coat(L.coat_frame, wi)
        h = _normalized(wo_c + wi_c)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            coat_sa = visible_normal_reflection_pdf_sa(ggx_g1(wo_c, L.coat_alpha), ggx_d(h[2], L.coat_alpha), wo_c[2])
        coat_up = up & (wi_c[2] > 0) & (wo_c[2] > 0) & (p_coat > 0)
        sa = sa + np.where(coat_up & np.isfinite(coat_sa), p_coat * coat_sa, F0_)
    return Density(sa=sa.astype(np.float32), proj=INV_PI, q=q.astype(np.float32), valid=d.valid)


def _sample_coat(L, wo, u, c):
    """(wi (3, k), below (k,)) at lanes c: the coat's GGX visible-normal reflection, sampled in its
    frame and stated in the local one; below: wi under the coat's horizon (or wo under it), no sample."""
    frame = None if L.coat_frame is None else tuple(v[:, c] for v in L.coat_frame)
    wo_c = _in_coat(frame, wo[:, c])
    wi_c = reflect(wo_c, sample_visible_normal(wo_c, L.coat_alpha[c], *u))
    below = (wi_c[2] <= 0) | (wo_c[2] <= 0)
    if frame is None:
        return wi_c, below
    t, b, n = frame
    return (t * wi_c[0] + b * wi_c[1] + n * wi_c[2]).astype(np.float32), below


class GltfLayered(GltfTransmission):
    """glTF metallic-roughness (+ KHR_materials_transmission, thin or volume, as GltfTransmission)
    under KHR_materials_sheen and KHR_materials_clearcoat, in the specifications' order:
        material = sheen + base * sheen_scaling,     coated = coat + material * coat_scaling,
    sheen = sheenColor D_charlie V capped (_sheen_reflection), coat = c F(v.h; 0.04) S(alpha_c =
    clearcoatRoughness^2) on the base's shading normal (_coat_reflection); the scalings are
    reciprocal albedo scalings, so the white furnace stays <= 1. Sampled by choosing coat (GGX
    visible normals), sheen (cosine-weighted) or base (its own sampling) by their albedos at wo;
    the density is the mixture's. A layer no lane of a batch has costs nothing.
    KHR_materials_anisotropy (strength P.anisotropy, direction P.aniso_cos, P.aniso_sin
    in the local frame, from the integrator): the base's GGX reflection, metal and transmission
    are anisotropic GGX (_ggx), with D, G2 and visible-normal sampling in the frame of that
    direction; the diffuse share and the choice of components read the anisotropic albedo table
    (materials/albedo_aniso.py: E_s(wo) by polar angle and azimuth from the anisotropy direction, E_s_avg its
    exact average), so a white anisotropic dielectric's furnace is 1 to the table's error at
    0-89 degrees and every azimuth (tests/materials/test_anisotropy.py; with the isotropic tables at alpha_b
    it reached 1.027 at 89 degrees). A batch without anisotropy runs the isotropic code."""

    # "anisotropy" (KHR_materials_anisotropy strength): where a lane has some, parameters() also
    # sets aniso_cos, aniso_sin; test helpers that fill every column need a default for it,
    # "anisotropy": 0.0 (tests/materials/test_lobes.py _params)
    columns = GltfTransmission.columns + ("clearcoat", "clearcoat_roughness", "sheen_color", "sheen_roughness",
                                          "anisotropy")

    @staticmethod
    def _ggx(P):
        """The base's GGX, the one source of it for every base part: alpha = roughness^2, and
        with KHR_materials_anisotropy (a lane of the batch with strength > 0; otherwise the
        isotropic code, unchanged) alpha_t = mix(alpha, 1, strength^2) along P's unit
        (aniso_cos, aniso_sin) of the local frame, alpha_b = alpha (microfacet.gltf_ggx)."""
        return gltf_ggx(GltfPBR._alpha(P), P.anisotropy, P.aniso_cos, P.aniso_sin)

    @classmethod
    def parameters(cls, scene, frames, columns, surface):
        """The base's parameters, with the anisotropy direction in the local frame (aniso_cos,
        aniso_sin) where a lane has anisotropy, and the clearcoat's own normal (coat_normal) where a
        lane has a coat and its normal differs from the shading normal (materials/frames.py)."""
        P = params(scene, columns, *surface.hit)
        frame = (surface.shade, surface.tangent, surface.bitangent)
        if np.any(P.anisotropy > 0):
            frames.anisotropy_directions(P, *surface.hit, *frame)
        if frames.coat_differs and np.any(P.clearcoat > 0):
            side = np.copysign(F1_, surface.cos_o)
            frames.coat_normals(P, surface.hit, side, surface.normal, surface.direction, frame)
        cls.prepare(P, surface.wo)
        return P

    @staticmethod
    def prepare(P, wo):
        prepare_albedo(P, wo, GltfLayered._ggx(P))
        _prepare_layers(P, wo)

    @staticmethod
    def sample(P, wo, u, entering):
        ggx, L = GltfLayered._ggx(P), _layers(P, entering)
        probabilities = _layer_probabilities(P, wo, ggx, entering, L)
        p_coat, p_sheen, base = probabilities
        p_base = np.maximum(F1_ - p_coat - p_sheen, F0_)
        layer = np.where(u[2] < p_coat, 0, np.where(u[2] < p_coat + p_sheen, 1, 2))
        u_base = np.clip((u[2] - p_coat - p_sheen) / np.where(p_base > 0, p_base, F1_), 0, ONE_BELOW)
        # sheen lanes keep the cosine-weighted directions the base puts on lanes it does not sample
        wi, choice = _base_directions(P, wo, (u[0], u[1], u_base), entering, ggx, base, layer == 2)
        c = np.flatnonzero(layer == 0)
        coat_below = np.zeros(len(layer), bool)
        if len(c):
            wi[:, c], coat_below[c] = _sample_coat(L, wo, (u[0][c], u[1][c]), c)
        invalid = np.where(layer == 2, _base_invalid(wi, choice), (wi[2] <= 0) | coat_below)
        return BsdfSample(wi, None, _layered_density(P, wo, wi, entering, ggx, L, probabilities),
                          np.zeros(wo.shape[1], bool), _layered_eval(P, wo, wi, entering, ggx, L), invalid)

    @staticmethod
    def eval(P, wo, wi, entering):
        return _layered_eval(P, wo, wi, entering, GltfLayered._ggx(P), _layers(P, entering))

    @staticmethod
    def density(P, wo, wi, entering):
        ggx, L = GltfLayered._ggx(P), _layers(P, entering)
        return _layered_density(P, wo, wi, entering, ggx, L, _layer_probabilities(P, wo, ggx, entering, L))
