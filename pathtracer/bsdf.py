"""BSDF lobes, one class per material kind, vectorised over lanes.

Every lobe works in a local frame whose +z is the shading normal turned towards the outgoing
direction wo (so wo_z >= 0), directions and colours (3, m) component-major; ``entering`` (m,) bool says whether wo is on the front (outside)
side of the surface, which dielectrics need. ``P`` is a dict of per-lane material columns ((m,) or (3, m)).

The interface is ``Lobe`` (a Protocol, below):

- ``sample(P, wo, u, entering)`` -> BsdfSample: the direction, its density in the lobe's natural
  measures (a measures.Density), and its weight where the lobe states it exactly (else f).
- ``eval(P, wo, wi, entering)`` -> f (3, m), *without* the cosine (0 for delta components).
- ``density(P, wo, wi, entering)`` -> the measures.Density of wi, what ``sample`` reports.
Lobes with ``smooth = False`` are purely delta: next-event estimation skips them.

Lobes know no pdf convention: ``sample_in`` and ``density_in`` below state a lobe's sample or
density in one, by measures.sample_in / measures.density_in (the one place measures change).
"""
from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from .albedo import SHEEN_R_MIN, charlie_d, ggx_albedo, ggx_albedo_average, sheen_albedo, sheen_visibility
from .albedo_aniso import azimuth_cos, ggx_albedo_aniso, ggx_albedo_average_aniso
from .fresnel import fresnel_dielectric, ior_to_f0, schlick
from .measures import Convention, Density, density_in as _density_in, reported as measures_reported, \
    sample_in as _sample_in
from .microfacet import ALPHA_MIN, Anisotropic, Isotropic, ggx_d, ggx_g1, gltf_ggx, reflect, sample_visible_normal, \
    visible_normal_reflection_pdf_sa
from .sampling import INV_PI, LUMINANCE, TWO_PI, dot, max3, orthonormal_basis, square_to_cosine_hemisphere, stack3
from .scene import KIND_DIELECTRIC, KIND_DIFFUSE, KIND_GLTF, KIND_GLTF_LAYERED, KIND_GLTF_TRANSMISSION, KIND_MIRROR, \
    KIND_PHONG, KIND_UNLIT

class BsdfSample(NamedTuple):
    """A sample of m lanes: wi (3, m) float32 the sampled direction in the local frame; weight
    (3, m) float32 the estimator weight f |cos| / p_sa = f / p_proj in the lobe's natural measure
    (None: to be computed from f); density a measures.Density, or for delta components (m,) float32
    the discrete probability of the component chosen; delta (m,) bool; f (3, m) the BSDF value
    (None: weight given, or computed by eval if another measure asks for it); invalid (m,) bool
    lanes whose sample failed (weight 0), or None."""

    wi: np.ndarray
    weight: np.ndarray | None
    density: Density | np.ndarray
    delta: np.ndarray
    f: np.ndarray | None = None
    invalid: np.ndarray | None = None


class Lobe(Protocol):
    """The interface every material kind's lobe implements (static methods, vectorised over lanes).

    kind : the scene.KIND_* it renders; columns : the material columns its P dict holds;
    smooth : False for purely delta lobes (next-event estimation skips them); needs_wo : whether
    it reads wo; natural : the measure its sampling is exact in (the one FLAGGED keeps);
    transmits : True if it can sample wi below the surface (then eta_squared() gives the
    (eta_t / eta_i)^2 of refracted samples, for Russian roulette's eta scale); prepare(P, wo),
    optional: adds to P what depends on wo alone (e.g. ALBEDO_WO), once per interaction, for the
    sample, eval and density calls that follow at the same lanes and wo (P sub-gathered with them)."""

    kind: int
    columns: tuple
    smooth: bool
    needs_wo: bool
    natural: Convention

    def sample(self, P: dict, wo, u, entering) -> BsdfSample: ...

    def eval(self, P: dict, wo, wi, entering) -> np.ndarray: ...  # f (3, m), without the cosine

    def density(self, P: dict, wo, wi, entering) -> Density: ...  # what sample reports for wi

    def albedo(self, P: dict) -> np.ndarray: ...  # (3, m) reflectance colour, for the albedo AOV


class Sampled(NamedTuple):
    """A BsdfSample stated in a pdf convention: wi, weight (3, m), density (m,) float32 in the
    convention's measure (p_sa, p_proj or 1/p_proj; FLAGGED: the lobe's natural), delta (m,)."""

    wi: np.ndarray
    weight: np.ndarray
    density: np.ndarray
    delta: np.ndarray


def sample_in(lobe, P: dict, wo, u, convention: Convention, entering=None) -> Sampled:
    """lobe.sample stated in the convention (measures.sample_in converts)."""
    s = lobe.sample(P, wo, u, entering)
    weight, density = _sample_in(s, lobe.natural, convention, lambda: lobe.eval(P, wo, s.wi, entering))
    return Sampled(s.wi, weight, density, s.delta)


def density_in(lobe, P: dict, wo, wi, convention: Convention, entering=None) -> np.ndarray:
    """lobe.density as (m,) float32 in the convention (FLAGGED: the lobe's natural measure)."""
    return _density_in(lobe.density(P, wo, wi, entering), wi[2], measures_reported(lobe.natural, convention))


F0_ = np.float32(0.0)
F1_ = np.float32(1.0)
_LUMINANCE32 = LUMINANCE.astype(np.float32)


def _luminance(rgb: np.ndarray) -> np.ndarray:
    """(m,) float32 luminance of (3, m) float32 colours."""
    return rgb[0] * _LUMINANCE32[0] + rgb[1] * _LUMINANCE32[1] + rgb[2] * _LUMINANCE32[2]


def _specular_f0(P):
    """The dielectric specular layer's f0 and weight s: KHR_materials_specular (weight s, colour c)
    f0 = min(((ior-1)/(ior+1))^2 c, 1) per channel (3, m) and s (m,); without a colour column (or
    where prepare_albedo dropped an all-white one) f0 (m,), the same values; without a weight s = 1."""
    f0 = ior_to_f0(P["ior"])
    if "spec_color" in P:
        f0 = np.minimum(f0 * P["spec_color"], F1_)
    return f0, P.get("spec_weight", F1_)


def dielectric_fresnel(P, cos):
    """The glTF dielectric Fresnel fr = f0 + (1 - f0)(1 - cos)^5 (f0, s: _specular_f0): the
    specular layer gets s fr (3, m), the transmission below it 1 - s max(fr) (m,)."""
    f0, weight = _specular_f0(P)
    fr = schlick(f0, cos)
    if fr.ndim == 1:
        fr = np.broadcast_to(fr, (3, len(fr)))
    return (weight * fr).astype(np.float32), (F1_ - weight * max3(fr)).astype(np.float32)


def _normalized(v):
    """v / |v| per lane (0 stays 0): half vectors."""
    return v / np.maximum(np.sqrt(dot(v, v)), np.float32(1e-30))


MIRROR_Z = np.float32([1, 1, -1])[:, None]  # w -> (w_x, w_y, -w_z): reflection through the surface


class Diffuse:
    """Lambertian reflection f = albedo / pi, sampled cosine-weighted (p_perp = 1/pi)."""

    kind, columns, smooth, needs_wo = KIND_DIFFUSE, ("albedo",), True, False
    natural = Convention.PROJECTED  # p_perp = 1/pi: the measure its sampling is exact in

    @staticmethod
    def sample(P, wo, u, entering=None):
        x, y, z = square_to_cosine_hemisphere(u[0], u[1])
        # f / p_perp = (albedo/pi) / (1/pi) = albedo exactly: no cosine, no division.
        return BsdfSample(stack3(x, y, z), P["albedo"].astype(np.float32, copy=True), Density(proj=INV_PI),
                          np.zeros(len(z), dtype=bool))

    @staticmethod
    def eval(P, wo, wi, entering=None):
        """f = albedo/pi for wi above the surface, 0 below (no cosine)."""
        return np.where((wi[2] > 0), P["albedo"] * INV_PI, F0_).astype(np.float32)

    @staticmethod
    def density(P, wo, wi, entering=None):
        return Density(proj=INV_PI, valid=wi[2] > 0)  # p_perp = 1/pi above the surface

    @staticmethod
    def albedo(P):
        return P["albedo"]


class Mirror:
    """Perfect specular reflection, weight = tint (delta; density = discrete probability 1)."""

    kind, columns, smooth, needs_wo = KIND_MIRROR, ("specular",), False, True
    natural = Convention.PROJECTED  # delta: the density is a discrete probability in every convention

    @staticmethod
    def sample(P, wo, u, entering=None):
        wi = stack3(-wo[0], -wo[1], wo[2])
        m = wo.shape[1]
        return BsdfSample(wi, P["specular"].astype(np.float32, copy=True), np.ones(m, np.float32), np.ones(m, bool))

    @staticmethod
    def eval(P, wo, wi, entering=None):
        return np.zeros((3, wo.shape[1]), np.float32)

    @staticmethod
    def density(P, wo, wi, entering=None):
        return Density(proj=F0_)  # no direction but the mirror one: 0 almost everywhere

    @staticmethod
    def albedo(P):
        return P["specular"]


class Dielectric:
    """Smooth dielectric interface: delta reflection with probability F (exact Fresnel), delta
    refraction otherwise. Refracted radiance is scaled by 1/eta^2 (eta = eta_t/eta_i seen from wo):
    radiance is not invariant across an interface, pbrt-v4's TransportMode::Radiance."""

    kind, columns, smooth, needs_wo = KIND_DIELECTRIC, ("specular", "ior"), False, True
    natural = Convention.PROJECTED  # delta: the density is a discrete probability in every convention
    transmits = True

    @staticmethod
    def sample(P, wo, u, entering):
        ior = P["ior"]
        eta = np.where(entering, ior, F1_ / ior).astype(np.float32)
        f, cos_t = fresnel_dielectric(wo[2], eta)
        refl = u[2] < f
        inv_eta = F1_ / eta
        wi = np.where(refl, stack3(-wo[0], -wo[1], wo[2]),
                      stack3(-wo[0] * inv_eta, -wo[1] * inv_eta, -cos_t)).astype(np.float32)
        # 1/eta^2 straight from the index (ior^2 or 1/ior^2), not as (1/(1/ior))^2: then going in
        # and out again multiplies to exactly 1 in float32 for common indices such as 1.5
        ior2 = ior * ior
        scale = np.where(refl, F1_, np.where(entering, F1_ / ior2, ior2))
        weight = P["specular"] * scale
        density = np.where(refl, f, F1_ - f).astype(np.float32)
        return BsdfSample(wi, weight.astype(np.float32), density, np.ones(wo.shape[1], bool))

    eval = staticmethod(Mirror.eval)
    density = staticmethod(Mirror.density)
    albedo = staticmethod(Mirror.albedo)

    @staticmethod
    def eta_squared(P, wi, entering):
        """(eta_t / eta_i)^2 of refracted samples (wi below), 1 for reflected ones: the factor the
        1/eta^2 radiance scaling took off the weight, for Russian roulette's eta scale."""
        ior2 = P["ior"] * P["ior"]
        return np.where(wi[2] < 0, np.where(entering, ior2, F1_ / ior2), F1_).astype(np.float32)


# ------------------------------------------------------------------------- glTF metallic-roughness
# The base's parts take the GGX as a parameter `ggx` (microfacet.Isotropic or Anisotropic, methods
# d, g1, g2, sample in the local frame) and never read roughness themselves: GltfPBR and
# GltfTransmission pass GltfPBR._ggx(P), GltfLayered its _ggx(P) (anisotropic only in batches
# with KHR_materials_anisotropy). Albedo tables are read through _specular_albedo (albedo.py's at
# ggx.albedo_alpha for Isotropic, albedo_aniso.py's for Anisotropic).


def _max_f0(P):
    """(max3(f0), s) (m,): the specular layer's largest f0 channel and its weight (_specular_f0)."""
    f0, weight = _specular_f0(P)
    return (max3(f0) if f0.ndim == 2 else f0), weight


ALBEDO_WO = "albedo_wo"  # P's cache (4, m): A(wo), B(wo), A_avg, B_avg of the lanes' GGX (prepare_albedo)


def _specular_albedo(ggx, w):
    """(A, B) at directions w (3, ...): the GGX layer's directional albedo E_spec = f0 A + B.
    Isotropic: albedo.py's tables at ggx.albedo_alpha (they read w_z only). Anisotropic:
    albedo_aniso.py's table at w_z and |cos| of w's azimuth from the anisotropy direction, with
    alpha_b = alpha_y, alpha_t = alpha_x (strength-0 lanes get the isotropic tables' values)."""
    if isinstance(ggx, Anisotropic):
        return ggx_albedo_aniso(w[2], azimuth_cos(w, ggx.cos, ggx.sin), ggx.alpha_y, ggx.alpha_x)
    return ggx_albedo(w[2], ggx.albedo_alpha)


def _specular_albedo_average(ggx):
    """(A_avg, B_avg) (m,): E_spec_avg = f0 A_avg + B_avg, the exact hemispherical average of
    _specular_albedo's lookup (over the azimuth too for anisotropic GGX)."""
    if isinstance(ggx, Anisotropic):
        return ggx_albedo_average_aniso(ggx.alpha_y, ggx.alpha_x)
    return ggx_albedo_average(ggx.albedo_alpha)


def prepare_albedo(P, wo, ggx) -> None:
    """Fills P[ALBEDO_WO], what every sample, eval and density at these lanes' wo looks up, and
    drops an all-white spec_color (the default: f0 is then one channel, _specular_f0)."""
    P[ALBEDO_WO] = np.stack([*_specular_albedo(ggx, wo), *_specular_albedo_average(ggx)])
    if "spec_color" in P and bool(np.all(P["spec_color"] == F1_)):
        del P["spec_color"]


def _albedo_wo(P, wo, ggx):
    """(A(wo), B(wo), A_avg, B_avg) (m,): P's cache when prepare_albedo filled it, else looked up."""
    cache = P.get(ALBEDO_WO)
    if cache is None:
        return (*_specular_albedo(ggx, wo), *_specular_albedo_average(ggx))
    return cache[0], cache[1], cache[2], cache[3]


def _diffuse_share(P, wo, wi, ggx):
    """K = (1 - E_s(wo)) (1 - E_s(wi)) / (1 - E_s_avg) (m,): what of the diffuse layer the
    specular layer above it lets through, in Kulla & Conty's reciprocal form (2017). Its
    directional albedo is exactly 1 - E_s(wo) (albedo.py: E_s_avg integrates the lookup), so a
    white dielectric reflects E_s + 1 - E_s = 1 (issue 14); the specification's 1 - F_d(v.h) gained
    energy at grazing angles (1.36 at 89 degrees, roughness 0.3). With anisotropic GGX, E_s(w)
    depends on w's azimuth too and E_s_avg integrates over it (albedo_aniso.py, _specular_albedo)."""
    f0, weight = _max_f0(P)  # E_s = s (max3(f0) A + B): E_spec grows with f0, so 1 - E_s bounds every channel
    a_o, b_o, a_avg, b_avg = _albedo_wo(P, wo, ggx)
    a_i, b_i = _specular_albedo(ggx, wi)
    rest_o = np.maximum(F1_ - weight * (f0 * a_o + b_o), F0_)
    rest_i = np.maximum(F1_ - weight * (f0 * a_i + b_i), F0_)
    rest_avg = F1_ - weight * (f0 * a_avg + b_avg)
    ok = rest_avg > np.float32(1e-6)  # a white mirror lets nothing through (0 / 0)
    return np.where(ok, rest_o * rest_i / np.where(ok, rest_avg, F1_), F0_).astype(np.float32)


def _ggx_reflection(wo, wi, h, ggx):
    """S = D G2 / (4 cos_o cos_i) (m,) for wo, wi above (h their half vector), else 0."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s = ggx.d(h) * ggx.g2(wo, wi) / (np.float32(4.0) * wo[2] * wi[2])
    return np.where((wo[2] > 0) & (wi[2] > 0) & np.isfinite(s), s, F0_)


def _base_reflection(P, wo, wi, ggx):
    """(1 - m) [(1 - t) K base/pi + F_d S] + m F_m S (3, m) for wi above, 0 below (GltfPBR;
    t the transmission, 0 without the column)."""
    base, metallic = P["albedo"], P["metallic"]
    h = _normalized(wo + wi)
    v_dot_h = np.clip(dot(wo, h), F0_, F1_)
    spec = _ggx_reflection(wo, wi, h, ggx)
    layer, _ = dielectric_fresnel(P, v_dot_h)
    share = _diffuse_share(P, wo, wi, ggx)
    if "transmission" in P:
        share = share * (F1_ - P["transmission"])
    if "diffuse_transmission" in P:  # KHR_materials_diffuse_transmission takes its share of the rest
        share = share * (F1_ - P["diffuse_transmission"])
    f = (share * INV_PI) * base + layer * spec  # the dielectric part
    if metallic.max(initial=0) > 0:  # with no metal lane (1 - 0) f + 0 = f: skipped
        f = (F1_ - metallic) * f + (metallic * spec) * schlick(base, v_dot_h)
    return np.where((wo[2] > 0) & (wi[2] > 0), f, F0_).astype(np.float32)


def _base_eval(P, wo, wi, entering, ggx):
    """f (3, m) of the metallic-roughness base: _base_reflection above, _btdf below (with a
    transmission column), plus _diffuse_btdf (with diffuse transmission columns)."""
    f = _base_reflection(P, wo, wi, ggx)
    down = np.flatnonzero(wi[2] < 0) if "transmission" in P else ()
    if len(down):
        sub = {k: v[..., down] for k, v in P.items()}
        f[:, down] = _btdf(wo[:, down], wi[:, down], sub, entering[down], ggx.lanes(down))
        if "diffuse_transmission" in P:
            f[:, down] += _diffuse_btdf(wo[:, down], wi[:, down], sub, ggx.lanes(down))
    return f


def _diffuse_btdf(wo, wi, P, ggx):
    """(1 - m)(1 - t) d K(wo, mirror(wi)) c/pi (3, k) for wi below: KHR_materials_diffuse_transmission
    (d, colour c) as a Lambertian transmission under the specular layer, through it in the same
    reciprocal share K (_diffuse_share) as the diffuse reflection, wi mirrored to its side, so it
    transmits (1 - m)(1 - t) d c (1 - E_s(wo)) of the light."""
    share = _diffuse_share(P, wo, wi * MIRROR_Z, ggx)
    w = (F1_ - P["metallic"]) * (F1_ - P["transmission"]) * P["diffuse_transmission"] * share * INV_PI
    return np.where((wo[2] > 0) & (wi[2] < 0), w * P["dt_color"], F0_).astype(np.float32)


def _base_probabilities(P, wo, ggx, entering):
    """(p_spec, p_diff, p_trans, total, p_dt) (m,): the base's components chosen by their albedos at
    wo (_specular_albedo): GGX (1 - m) s (lum(f0) A + B) + m (lum(base) A + B); diffuse (1 - m) lum(base)
    (1 - E_s) (1 - t) (1 - d); transmission (1 - m) lum(base) (1 - E_s) t, and seen from inside a
    volume times what a smooth interface transmits, 1 - F(mu_o) (0 beyond the critical angle; floored
    at 0.1, as rough microfacets transmit there too); diffuse transmission (1 - m) lum(c) (1 - E_s)
    (1 - t) d (0 without its columns); total their sum (a layer above weighs the base by it)."""
    m, lum = P["metallic"], _luminance(P["albedo"])
    a, b = _albedo_wo(P, wo, ggx)[:2]
    f0, weight = _specular_f0(P)
    f0_max, f0_lum = (max3(f0), _luminance(f0)) if f0.ndim == 2 else (f0, _luminance((f0, f0, f0)))
    w_spec = (F1_ - m) * weight * (f0_lum * a + b) + m * (lum * a + b)
    under = np.maximum(F1_ - weight * (f0_max * a + b), F0_)  # what passes the specular layer
    rest = (F1_ - m) * lum * under
    t = P["transmission"] if "transmission" in P else F0_
    w_diff, w_trans, w_dt = rest * (F1_ - t), rest * t, F0_
    if "diffuse_transmission" in P:
        d = P["diffuse_transmission"]
        w_dt = (F1_ - m) * _luminance(P["dt_color"]) * under * (F1_ - t) * d
        w_diff = w_diff * (F1_ - d)
    if "transmission" in P and entering is not None:
        inside = ~entering & (P["thin"] <= 0)
        if inside.any():
            smooth = F1_ - fresnel_dielectric(wo[2], _eta(P, entering))[0]
            w_trans = np.where(inside, w_trans * np.maximum(smooth, np.float32(0.1)), w_trans)
    total = w_spec + w_diff + w_trans + w_dt
    safe = np.where(total > 0, total, F1_)
    p_spec = np.where(total > 0, w_spec / safe, F1_).astype(np.float32)
    p_trans = (w_trans / safe).astype(np.float32)
    p_dt = (w_dt / safe).astype(np.float32) if "diffuse_transmission" in P else F0_
    return p_spec, np.maximum(F1_ - p_spec - p_trans - p_dt, F0_), p_trans, total.astype(np.float32), p_dt


def _eta(P, entering):
    """eta = eta_t / eta_i seen from wo: ior entering, 1 / ior leaving."""
    ior = P["ior"]
    return np.where(entering, ior, F1_ / ior).astype(np.float32)


def _transmitted(P, wo, entering, h, refl, lanes):
    """wi of GGX transmission through microfacets h (3, k) at lanes (k,): thin walls the reflection
    refl mirrored through the surface, volumes refracted (Walter et al. 2007), 0 under total
    internal reflection on that microfacet (no transmitted sample)."""
    thin = P["thin"][lanes] > 0
    refracted, ok = _refract(wo[:, lanes], h, _eta(P, entering)[lanes])
    return np.where(thin, refl * MIRROR_Z, np.where(ok, refracted, F0_)).astype(np.float32)


def _base_directions(P, wo, u, entering, ggx, probabilities, lanes=None):
    """(wi (3, m), choice (m,)): the component u[2] chooses (0 GGX reflection by visible normals,
    1 cosine-weighted diffuse, 2 GGX transmission, 3 cosine-weighted diffuse transmission, below) and
    its direction from (u[0], u[1]); lanes (m,) bool those that take a base sample (None: all);
    every other lane keeps the cosine direction above."""
    p_spec, p_diff, p_trans = probabilities[:3]
    x, y, z = square_to_cosine_hemisphere(u[0], u[1])
    wi = stack3(x, y, z)
    if "diffuse_transmission" in P:  # [p_spec + p_diff, + p_dt): diffuse transmission, then GGX's
        p_dt, below = probabilities[4], p_spec + p_diff
        choice = np.where(u[2] < p_spec, 0, np.where((u[2] < below) | (p_trans + p_dt <= 0), 1,
                                                     np.where((u[2] < below + p_dt) | (p_trans <= 0), 3, 2)))
        dt = (choice == 3) if lanes is None else (choice == 3) & lanes
        wi[2] = np.where(dt, -z, z)
    else:
        choice = np.where(u[2] < p_spec, 0, np.where((u[2] < p_spec + p_diff) | (p_trans <= 0), 1, 2))
    micro = np.flatnonzero((choice & 1 == 0) if lanes is None else (choice & 1 == 0) & lanes)  # GGX: 0 and 2
    if len(micro):
        wo_m = wo[:, micro]
        h = ggx.lanes(micro).sample(wo_m, u[0][micro], u[1][micro])
        refl = reflect(wo_m, h)
        wi[:, micro] = refl
        tr = np.flatnonzero(choice[micro] == 2)
        if len(tr):
            wi[:, micro[tr]] = _transmitted(P, wo, entering, h[:, tr], refl[:, tr], micro[tr])
    return wi, choice


def _base_invalid(wi, choice):
    """Samples on the side their component does not serve (weight 0: the density leaves them out);
    components 2 and 3 transmit."""
    down = choice >= 2
    return (wi[2] == 0) | (down & (wi[2] >= 0)) | (~down & (wi[2] <= 0))


def _base_density(P, wo, wi, entering, ggx, probabilities) -> Density:
    """p_spec p_sa(GGX reflection) + p_diff (1/pi per projected solid angle) above the surface,
    p_trans p_sa(GGX transmission) + p_dt (1/pi per projected solid angle) below."""
    p_spec, p_diff, p_trans = probabilities[:3]
    cos_o, cos_i = wo[2], wi[2]
    up = cos_i > 0
    h = _normalized(wo + wi)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        g1 = ggx.g1(wo)
        sa = np.where(up, p_spec * visible_normal_reflection_pdf_sa(g1, ggx.d(h), cos_o), F0_)
    down = np.flatnonzero(cos_i < 0) if "transmission" in P else ()
    if len(down):
        eta, thin = _eta(P, entering)[down], P["thin"][down] > 0
        sa[down] = p_trans[down] * _transmission_pdf_sa(wo[:, down], wi[:, down], eta, thin, ggx.lanes(down), g1[down])
    below = probabilities[4] if "diffuse_transmission" in P else F0_
    return Density(sa=sa, proj=INV_PI, q=np.where(up, p_diff, below), valid=(cos_o > 0) & (cos_i != 0))


def _base_sample(P, wo, u, entering, ggx) -> BsdfSample:
    """A sample of the metallic-roughness base (with transmission if P has the column)."""
    probabilities = _base_probabilities(P, wo, ggx, entering)
    wi, choice = _base_directions(P, wo, u, entering, ggx, probabilities)
    return BsdfSample(wi, None, _base_density(P, wo, wi, entering, ggx, probabilities),
                      np.zeros(wo.shape[1], bool), _base_eval(P, wo, wi, entering, ggx), _base_invalid(wi, choice))


class GltfPBR:
    """glTF 2.0 metallic-roughness (specification, appendix B), energy-conserving:
    f = (1 - metallic) [K baseColor/pi + F_d S] + metallic F_m S,
    S = D G2 / (4 wo_z wi_z) (GGX, alpha = roughness^2), F_d = Schlick(f0 = ((ior-1)/(ior+1))^2)
    with KHR_materials_specular (dielectric_fresnel), F_m = Schlick(f0 = baseColor), both at
    wo.h, and K = (1 - E_s(mu_o)) (1 - E_s(mu_i)) / (1 - E_s_avg) the diffuse layer's share under
    the specular layer (_diffuse_share) in place of the specification's 1 - F_d(v.h), which gains
    energy at grazing angles (KhronosGroup/glTF#1853). Sampled by choosing GGX (visible normals)
    or cosine-weighted diffuse by their albedos at wo; the density is the mixture's."""

    kind, columns, smooth, needs_wo = KIND_GLTF, ("albedo", "metallic", "roughness", "ior", "spec_weight",
                                                  "spec_color"), True, True
    natural = Convention.SOLID_ANGLE  # visible-normal sampling: p_sa = G1 D / (4 cos_o)

    @staticmethod
    def _alpha(P):
        r = P["roughness"]
        return np.maximum(r * r, ALPHA_MIN)

    @staticmethod
    def _ggx(P):
        """The isotropic GGX of alpha = roughness^2 (GltfPBR and GltfTransmission)."""
        return Isotropic(GltfPBR._alpha(P))

    @staticmethod
    def prepare(P, wo):
        prepare_albedo(P, wo, GltfPBR._ggx(P))

    @staticmethod
    def sample(P, wo, u, entering=None):
        return _base_sample(P, wo, u, entering, GltfPBR._ggx(P))

    @staticmethod
    def eval(P, wo, wi, entering=None):
        return _base_eval(P, wo, wi, entering, GltfPBR._ggx(P))

    @staticmethod
    def density(P, wo, wi, entering=None):
        ggx = GltfPBR._ggx(P)
        return _base_density(P, wo, wi, entering, ggx, _base_probabilities(P, wo, ggx, entering))

    @staticmethod
    def albedo(P):
        return P["albedo"]  # the base colour: diffuse albedo of dielectrics, F0 of metals


class Phong:
    """MTL Kd + Ks: f = Kd/pi + Ks (n + 2)/(2 pi) max(0, cos a)^n, a the angle between wi and the
    mirror direction of wo (the normalised modified Phong model, Lafortune & Willems 1994).
    The specular lobe is sampled around the mirror direction, p_sa = (n + 1)/(2 pi) cos^n a,
    chosen with probability lum(Ks) / (lum(Kd) + lum(Ks))."""

    kind, columns, smooth, needs_wo = KIND_PHONG, ("albedo", "specular", "exponent"), True, True
    natural = Convention.SOLID_ANGLE  # the lobe's p_sa = (n + 1)/(2 pi) cos^n

    @staticmethod
    def _p_spec(P):
        kd, ks = _luminance(P["albedo"]), _luminance(P["specular"])
        total = kd + ks
        return np.where(total > 0, ks / np.where(total > 0, total, F1_), F0_).astype(np.float32)

    @staticmethod
    def sample(P, wo, u, entering=None):
        n = P["exponent"]
        p_spec = Phong._p_spec(P)
        spec = u[2] < p_spec
        x, y, z = square_to_cosine_hemisphere(u[0], u[1])
        wi = stack3(x, y, z)
        s = np.flatnonzero(spec)
        if len(s):
            r = stack3(-wo[0, s], -wo[1, s], wo[2, s])
            cos_a = np.power(u[0][s], F1_ / (n[s] + F1_))
            sin_a = np.sqrt(np.maximum(F1_ - cos_a * cos_a, F0_))
            phi = TWO_PI * u[1][s]
            t, b = orthonormal_basis(r)
            wi[:, s] = ((sin_a * np.cos(phi)) * t + (sin_a * np.sin(phi)) * b
                     + cos_a * r)
        return BsdfSample(wi, None, Phong._density(P, wo, wi, p_spec), np.zeros(wo.shape[1], bool),
                          Phong.eval(P, wo, wi), wi[2] <= 0)

    @staticmethod
    def _cos_alpha(wo, wi):
        return np.maximum(-wo[0] * wi[0] - wo[1] * wi[1] + wo[2] * wi[2], F0_)

    @staticmethod
    def eval(P, wo, wi, entering=None):
        n = P["exponent"]
        lobe = (n + np.float32(2.0)) * np.float32(0.5) * INV_PI * np.power(Phong._cos_alpha(wo, wi), n)
        f = P["albedo"] * INV_PI + P["specular"] * lobe
        valid = (wo[2] > 0) & (wi[2] > 0)
        return np.where(valid, f, F0_).astype(np.float32)

    @staticmethod
    def _density(P, wo, wi, p_spec):
        """p_spec p_sa(lobe) + (1 - p_spec) p_perp(cosine, 1/pi)."""
        n = P["exponent"]
        lobe_sa = (n + F1_) * np.float32(0.5) * INV_PI * np.power(Phong._cos_alpha(wo, wi), n)
        return Density(sa=p_spec * lobe_sa, proj=INV_PI, q=F1_ - p_spec, valid=wi[2] > 0)

    @staticmethod
    def density(P, wo, wi, entering=None):
        return Phong._density(P, wo, wi, Phong._p_spec(P))

    @staticmethod
    def albedo(P):
        return np.minimum(P["albedo"] + P["specular"], F1_)  # Kd + Ks


def _refract(wo, h, eta):
    """Refract wo (above, wo.h > 0) through microfacet h, eta = eta_t / eta_i:
    wi = -wo/eta + (wo.h/eta - cos_t) h, cos_t = sqrt(1 - (1 - (wo.h)^2)/eta^2); (wi, valid)."""
    c = dot(wo, h)
    sin2_t = (F1_ - c * c) / (eta * eta)
    valid = (sin2_t < F1_) & (c > 0)
    cos_t = np.sqrt(np.maximum(F1_ - sin2_t, F0_))
    wi = -wo / eta + ((c / eta) - cos_t) * h
    return wi.astype(np.float32), valid


def _transmission_half(wo, wi, eta, thin):
    """Half vector of a transmitted pair: thin -> that of wo and mirror(wi); volume ->
    the generalised half vector normalize(wo + eta wi), turned to +z."""
    h = _normalized(np.where(thin, wo + wi * MIRROR_Z, wo + eta * wi))
    return h * np.copysign(F1_, h[2])


def _btdf(wo, wi, P, entering, ggx):
    """(1 - m) t base (1 - F) T(wo, wi) for wi below the surface."""
    m, t, base = P["metallic"], P["transmission"], P["albedo"]
    thin = P["thin"] > 0
    eta = _eta(P, entering)
    h = _transmission_half(wo, wi, eta, thin)
    cos_o, cos_i = wo[2], -wi[2]
    o_h, i_h = dot(wo, h), dot(wi, h)
    _, below = dielectric_fresnel(P, np.clip(o_h, F0_, F1_))
    mirrored = wi * MIRROR_Z
    with np.errstate(divide="ignore", invalid="ignore"):
        d, g2 = ggx.d(h), ggx.g2(wo, mirrored)
        thin_t = d * g2 / (np.float32(4.0) * cos_o * cos_i)
        denom = i_h + o_h / eta
        vol_t = (d * g2 * np.abs(i_h * o_h) / (cos_o * cos_i * denom * denom)
                 / (eta * eta))
    valid = (cos_o > 0) & (cos_i > 0) & (o_h > 0) & (thin | (i_h < 0))
    value = np.where(thin, thin_t, vol_t)
    value = np.where(valid & np.isfinite(value), value, F0_)
    return ((F1_ - m) * t * below * value) * base


def _transmission_pdf_sa(wo, wi, eta, thin, ggx, g1):
    """p_sa of GGX transmission for wi below (g1 = G1(wo)): thin walls the mirrored reflection's
    G1 D / (4 cos_o); volumes G1 (wo.h) D / cos_o |wi.h| / (wi.h + wo.h / eta)^2 at the
    generalised half vector h (Walter et al. 2007, by visible normals)."""
    ht = _transmission_half(wo, wi, eta, thin)
    o_h, i_h = dot(wo, ht), dot(wi, ht)
    d_t = ggx.d(ht)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        thin_sa = visible_normal_reflection_pdf_sa(g1, d_t, wo[2])  # the mirrored reflection
        denom = i_h + o_h / eta
        vol_sa = g1 * np.maximum(o_h, F0_) * d_t / wo[2] * np.abs(i_h) / (denom * denom)
    return np.where(thin, thin_sa, np.where(i_h < 0, vol_sa, F0_))


class GltfTransmission(GltfPBR):
    """glTF metallic-roughness with KHR_materials_transmission t (specification, extension text):
    f = (1 - m) [F_d S + (1 - t) K base/pi + t base (1 - F_d) T] + m F_m S (GltfPBR: K the
    diffuse layer's energy-conserving share), where T is GGX transmission through the same
    microfacets: thin-walled (no KHR_materials_volume) T(wo, wi) = S(wo, mirror(wi)), the
    reflection lobe mirrored through the surface, so light passes without bending; with a volume,
    the Walter et al. (2007) BTDF with eta = ior (seen from wo), radiance scaled by 1/eta^2. F_d is
    Schlick at the (generalised) half vector: the transmission keeps its (1 - F_d) microfacet
    weighting, which gains no energy. Three sampled components: GGX reflection, cosine diffuse,
    GGX transmission. KHR_materials_diffuse_transmission d (colour c; the optional columns, read
    only where a material of the scene has d > 0) takes d of the diffuse part as the Lambertian
    transmission (1 - t) d K c/pi below (_diffuse_btdf), a fourth component, cosine-weighted below."""

    kind, columns, smooth, needs_wo = KIND_GLTF_TRANSMISSION, ("albedo", "metallic", "roughness", "ior",
                                                              "spec_weight", "spec_color", "transmission",
                                                              "thin"), True, True
    optional = (("diffuse_transmission", "dt_color"),)  # column groups read where the first is > 0
    natural = Convention.SOLID_ANGLE
    transmits = True

    @staticmethod
    def eta_squared(P, wi, entering):
        """Dielectric.eta_squared for the refracting (volume) lanes; thin walls do not bend light."""
        eta = _eta(P, entering)
        return np.where((wi[2] < 0) & (P["thin"] <= 0), eta * eta, F1_).astype(np.float32)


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
    coat_wo: np.ndarray | None = None   # E_c(mu_o), E_sheen(mu_o) (m,) from P's cache (GltfLayered.prepare),
    sheen_wo: np.ndarray | None = None  # else None: looked up where needed
    coat_frame: tuple | None = None     # (t, b, n) (3, m): the coat's own frame in the local one (None: the same)


def _layers(P, entering) -> _Layers:
    """P's coat and sheen. They lie on the outside of a refracting volume: seen from inside
    (transmission > 0, not thin, not entering) a lane has neither."""
    inside = False if entering is None else (P["transmission"] > 0) & (P["thin"] <= 0) & ~entering
    coat = np.where(inside, F0_, P["clearcoat"]).astype(np.float32)
    coat, coat_alpha = (coat, _coat_alpha(P)) if coat.max(initial=0) > 0 else (None, None)
    sheen = np.where(inside, F0_, P["sheen_color"]).astype(np.float32)
    sheen_max = max3(sheen)
    cached = (P.get(COAT_WO), P.get(SHEEN_WO), _coat_frame(P) if coat is not None else None)
    if sheen_max.max(initial=0) > 0:
        return _Layers(coat, coat_alpha, sheen, sheen_max, _sheen_alpha(P), *cached)
    return _Layers(coat, coat_alpha, None, None, None, *cached)


def _coat_frame(P):
    """(t, b, n_c): an orthonormal frame about P's coat_normal n_c (3, m) in the lobe's local frame
    (shading.ShadingFrames.coat_normals), or None where the coat has the shading normal."""
    n = P.get("coat_normal")
    if n is None:
        return None
    if "coat_tangent" in P:  # made once per interaction (_prepare_layers)
        return P["coat_tangent"], P["coat_bitangent"], n
    t, b = orthonormal_basis(n)
    return t, b, n


def _in_coat(frame, w):
    """w (3, m) of the lobe's local frame in the coat's (frame from _coat_frame; None: w itself)."""
    if frame is None:
        return w
    t, b, n = frame
    return stack3(dot(w, t), dot(w, b), dot(w, n))


COAT_WO, SHEEN_WO = "coat_albedo_wo", "sheen_albedo_wo"  # P's cache of E_c(mu_o), E_sheen(mu_o)


def _coat_alpha(P):
    r = P["clearcoat_roughness"]
    return np.maximum(r * r, ALPHA_MIN)


def _sheen_alpha(P):
    r = np.clip(P["sheen_roughness"], np.float32(SHEEN_R_MIN), F1_)  # D_charlie needs alpha > 0
    return r * r


def _prepare_layers(P, wo) -> None:
    """P[COAT_WO], P[SHEEN_WO] where a lane has the layer, and the coat's frame about its own
    normal (GltfLayered.prepare)."""
    if np.max(P["clearcoat"], initial=0) > 0:
        frame = _coat_frame(P)
        if frame is not None:
            P["coat_tangent"], P["coat_bitangent"] = frame[0], frame[1]
        P[COAT_WO] = _coat_albedo(_in_coat(frame, wo)[2], _coat_alpha(P))
    if np.max(P["sheen_color"], initial=0) > 0:
        P[SHEEN_WO] = sheen_albedo(wo[2], _sheen_alpha(P))


def _coat_albedo(mu, alpha):
    """E_c = 0.04 A + B: the coat's directional albedo (albedo.py)."""
    a, b = ggx_albedo(mu, alpha)
    return COAT_F0 * a + b


def _sheen_reflection(L, wo, wi):
    """(f (3, m), scaling (m,)) of the sheen: f = sheenColor D_charlie V / max(1, E(mu_o), E(mu_i))
    above the surface, scaling = min(1 - max3(sheenColor) min(1, E(mu_o)), same at |mu_i|), E the
    sheen's albedo (albedo.py). The cap (reciprocal) keeps the layer's albedo <= 1 where the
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
    KHR_materials_anisotropy (strength P["anisotropy"], direction P["aniso_cos"], P["aniso_sin"]
    in the local frame, from the integrator): the base's GGX reflection, metal and transmission
    are anisotropic GGX (_ggx), with D, G2 and visible-normal sampling in the frame of that
    direction; the diffuse share and the choice of components read the anisotropic albedo table
    (albedo_aniso.py: E_s(wo) by polar angle and azimuth from the anisotropy direction, E_s_avg its
    exact average), so a white anisotropic dielectric's furnace is 1 to the table's error at
    0-89 degrees and every azimuth (tests/test_anisotropic.py; with the isotropic tables at alpha_b
    it reached 1.027 at 89 degrees). A batch without anisotropy runs the isotropic code."""

    kind = KIND_GLTF_LAYERED
    # "anisotropy" (KHR_materials_anisotropy strength, added by the anisotropy helper): with it in
    # columns the integrator also supplies aniso_cos, aniso_sin; test helpers that fill every column
    # need a default for it, "anisotropy": 0.0 (tests/test_bsdf.py _params)
    columns = GltfTransmission.columns + ("clearcoat", "clearcoat_roughness", "sheen_color", "sheen_roughness",
                                          "anisotropy")

    @staticmethod
    def _ggx(P):
        """The base's GGX, the one source of it for every base part: alpha = roughness^2, and
        with KHR_materials_anisotropy (a lane of the batch with strength > 0; otherwise the
        isotropic code, unchanged) alpha_t = mix(alpha, 1, strength^2) along P's unit
        (aniso_cos, aniso_sin) of the local frame, alpha_b = alpha (microfacet.gltf_ggx)."""
        return gltf_ggx(GltfPBR._alpha(P), P.get("anisotropy"), P.get("aniso_cos"), P.get("aniso_sin"))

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


class Unlit:
    """KHR_materials_unlit: the surface shows its base colour as emission (the loader sets
    emission = base colour) and reflects nothing: a delta lobe of weight 0, so a path ends there,
    and next-event estimation skips it."""

    kind, columns, smooth, needs_wo = KIND_UNLIT, ("albedo",), False, False
    natural = Convention.PROJECTED  # delta: the density is a discrete probability in every convention

    @staticmethod
    def sample(P, wo, u, entering=None):
        m = u.shape[1]
        wi = np.zeros((3, m), np.float32)
        wi[2] = 1
        return BsdfSample(wi, np.zeros((3, m), np.float32), np.ones(m, np.float32), np.ones(m, bool))

    @staticmethod
    def eval(P, wo, wi, entering=None):
        return np.zeros((3, wi.shape[1]), np.float32)

    density = staticmethod(Mirror.density)

    @staticmethod
    def albedo(P):
        return P["albedo"]


def lobe_columns(lobe, materials, kind: int) -> tuple:
    """The columns the integrator gathers for `lobe`: its columns, and each of its optional groups
    whose first column is > 0 in some material of `kind` (a feature no material has costs no gather)."""
    columns = lobe.columns
    of_kind = materials.kind == kind
    for group in getattr(lobe, "optional", ()):
        values = getattr(materials, group[0], None)
        if values is not None and np.any(values[of_kind] > 0):
            columns = columns + group
    return columns


LOBES: dict = {lobe.kind: lobe for lobe in (Diffuse, Mirror, Dielectric, GltfPBR, Phong, GltfTransmission,
                                             GltfLayered, Unlit)}  # kind -> Lobe
