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

from .fresnel import fresnel_dielectric, ior_to_f0, schlick
from .measures import Convention, Density, density_in as _density_in, reported as measures_reported, \
    sample_in as _sample_in
from .microfacet import ALPHA_MIN, ggx_d, ggx_g1, ggx_g2, reflect, sample_visible_normal, \
    visible_normal_reflection_pdf_sa
from .sampling import INV_PI, LUMINANCE, TWO_PI, dot, max3, orthonormal_basis, square_to_cosine_hemisphere, stack3
from .scene import KIND_DIELECTRIC, KIND_DIFFUSE, KIND_GLTF, KIND_GLTF_TRANSMISSION, KIND_MIRROR, KIND_PHONG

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
    (eta_t / eta_i)^2 of refracted samples, for Russian roulette's eta scale)."""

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


def dielectric_fresnel(P, cos):
    """The glTF dielectric Fresnel with KHR_materials_specular (weight s, colour c; 1, 1 without):
    fr = f0 + (1 - f0)(1 - cos)^5 with f0 = min(((ior-1)/(ior+1))^2 c, 1) per channel; the
    specular layer gets s fr (3, m), the layer below it 1 - s max(fr) (m,)."""
    f0 = ior_to_f0(P["ior"])
    if "spec_color" in P:
        f0 = np.minimum(f0 * P["spec_color"], F1_)
        fr = schlick(f0, cos)
        weight = P["spec_weight"]
        return weight * fr, (F1_ - weight * max3(fr)).astype(np.float32)
    fr = schlick(f0, cos)
    return np.broadcast_to(fr, (3, len(fr))).copy(), (F1_ - fr).astype(np.float32)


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


class GltfPBR:
    """glTF 2.0 metallic-roughness (specification, appendix B):
    f = (1 - metallic) [(1 - F_d) baseColor/pi + F_d S] + metallic F_m S,
    S = D G2 / (4 wo_z wi_z) (GGX, alpha = roughness^2), F_d = Schlick(f0 = ((ior-1)/(ior+1))^2),
    F_m = Schlick(f0 = baseColor), both at wo.h. Sampled by choosing the GGX lobe (visible normals)
    with probability p_spec, else cosine-weighted diffuse; the density is the mixture's."""

    kind, columns, smooth, needs_wo = KIND_GLTF, ("albedo", "metallic", "roughness", "ior", "spec_weight",
                                                  "spec_color"), True, True
    natural = Convention.SOLID_ANGLE  # visible-normal sampling: p_sa = G1 D / (4 cos_o)

    @staticmethod
    def _alpha(P):
        r = P["roughness"]
        return np.maximum(r * r, ALPHA_MIN)

    @staticmethod
    def spec_probability(P, wo):
        """p_spec from the lobes' approximate albedos at wo (Schlick at the normal)."""
        metallic, base = P["metallic"], P["albedo"]
        layer, below = dielectric_fresnel(P, wo[2])
        w_spec = (F1_ - metallic) * _luminance(layer) + metallic * schlick(_luminance(base), wo[2])
        w_diff = (F1_ - metallic) * _luminance(base) * below
        total = w_spec + w_diff
        return np.where(total > 0, w_spec / np.where(total > 0, total, F1_), F1_).astype(np.float32)

    @staticmethod
    def sample(P, wo, u, entering=None):
        alpha = GltfPBR._alpha(P)
        p_spec = GltfPBR.spec_probability(P, wo)
        spec = u[2] < p_spec
        x, y, z = square_to_cosine_hemisphere(u[0], u[1])
        wi = stack3(x, y, z)
        s = np.flatnonzero(spec)
        if len(s):
            wo_s = wo[:, s]
            h = sample_visible_normal(wo_s, alpha[s], u[0][s], u[1][s])
            wi[:, s] = reflect(wo_s, h)
        return BsdfSample(wi, None, GltfPBR._density(P, wo, wi, alpha, p_spec), np.zeros(wo.shape[1], bool),
                          GltfPBR.eval(P, wo, wi), wi[2] <= 0)

    @staticmethod
    def eval(P, wo, wi, entering=None):
        alpha = GltfPBR._alpha(P)
        base, metallic = P["albedo"], P["metallic"]
        cos_o, cos_i = wo[2], wi[2]
        valid = (cos_o > 0) & (cos_i > 0)
        h = _normalized(wo + wi)
        v_dot_h = np.clip(dot(wo, h), 0, 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            spec = ggx_d(h[2], alpha) * ggx_g2(wo, wi, alpha) / (np.float32(4.0) * cos_o * cos_i)
        spec = np.where(valid & np.isfinite(spec), spec, F0_)
        layer, below = dielectric_fresnel(P, v_dot_h)
        f_m = schlick(base, v_dot_h)
        dielectric = (below * INV_PI) * base + layer * spec
        f = (F1_ - metallic) * dielectric + (metallic * spec) * f_m
        return np.where(valid, f, F0_).astype(np.float32)

    @staticmethod
    def _density(P, wo, wi, alpha, p_spec):
        """p_spec p_sa(GGX visible normals) + (1 - p_spec) p_perp(cosine, 1/pi)."""
        h = _normalized(wo + wi)
        with np.errstate(divide="ignore", invalid="ignore"):
            vis = visible_normal_reflection_pdf_sa(ggx_g1(wo, alpha), ggx_d(h[2], alpha), wo[2])  # p_sa of GGX
            return Density(sa=p_spec * vis, proj=INV_PI, q=F1_ - p_spec, valid=(wo[2] > 0) & (wi[2] > 0))

    @staticmethod
    def density(P, wo, wi, entering=None):
        return GltfPBR._density(P, wo, wi, GltfPBR._alpha(P), GltfPBR.spec_probability(P, wo))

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


class GltfTransmission:
    """glTF metallic-roughness with KHR_materials_transmission t (specification, extension text):
    f = (1 - m) [F_d S + (1 - F_d) ((1 - t) base/pi + t base T)] + m F_m S,
    where T is GGX transmission through the same microfacets: thin-walled (no KHR_materials_volume)
    T(wo, wi) = S(wo, mirror(wi)), the reflection lobe mirrored through the surface, so light
    passes without bending; with a volume, the Walter et al. (2007) BTDF with eta = ior (seen from
    wo), radiance scaled by 1/eta^2. F_d is Schlick at the (generalised) half vector.
    Three sampled components: GGX reflection, cosine diffuse, GGX transmission."""

    kind, columns, smooth, needs_wo = KIND_GLTF_TRANSMISSION, ("albedo", "metallic", "roughness", "ior",
                                                              "spec_weight", "spec_color", "transmission",
                                                              "thin"), True, True
    natural = Convention.SOLID_ANGLE
    transmits = True

    @staticmethod
    def _probabilities(P, wo):
        """(p_spec, p_diff, p_trans) from the components' approximate albedos at wo."""
        m, t, base = P["metallic"], P["transmission"], P["albedo"]
        lum = _luminance(base)
        layer, below = dielectric_fresnel(P, wo[2])
        w_spec = (F1_ - m) * _luminance(layer) + m * schlick(lum, wo[2])
        rest = (F1_ - m) * lum * below
        w_diff, w_trans = rest * (F1_ - t), rest * t
        total = w_spec + w_diff + w_trans
        safe = np.where(total > 0, total, F1_)
        return (np.where(total > 0, w_spec / safe, F1_).astype(np.float32),
                (w_diff / safe).astype(np.float32), (w_trans / safe).astype(np.float32))

    @staticmethod
    def _eta(P, entering):
        ior = P["ior"]
        return np.where(entering, ior, F1_ / ior).astype(np.float32)

    @staticmethod
    def sample(P, wo, u, entering):
        alpha = GltfPBR._alpha(P)
        p_spec, p_diff, p_trans = GltfTransmission._probabilities(P, wo)
        x, y, z = square_to_cosine_hemisphere(u[0], u[1])
        wi = stack3(x, y, z)
        choice = np.where(u[2] < p_spec, 0, np.where(u[2] < p_spec + p_diff, 1, 2))
        micro = np.flatnonzero(choice != 1)
        if len(micro):
            wo_m = wo[:, micro]
            h = sample_visible_normal(wo_m, alpha[micro], u[0][micro], u[1][micro])
            refl = reflect(wo_m, h)
            wi[:, micro] = refl
            tr = np.flatnonzero(choice[micro] == 2)
            if len(tr):
                lanes = micro[tr]
                thin = P["thin"][lanes] > 0
                mirrored = refl[:, tr] * MIRROR_Z
                refracted, ok = _refract(wo[:, lanes], h[:, tr], GltfTransmission._eta(P, entering)[lanes])
                wi[:, lanes] = np.where(thin, mirrored, refracted)
                bad = lanes[~thin & ~ok]
                wi[:, bad] = 0  # total internal reflection on this microfacet: no transmitted sample
        density = GltfTransmission._density(P, wo, wi, entering, alpha, (p_spec, p_diff, p_trans))
        invalid = (wi[2] == 0) | ((choice == 2) & (wi[2] >= 0)) | ((choice != 2) & (wi[2] <= 0))
        return BsdfSample(wi, None, density, np.zeros(wo.shape[1], bool), GltfTransmission.eval(P, wo, wi, entering),
                          invalid)

    @staticmethod
    def _transmission_half(wo, wi, eta, thin):
        """Half vector of a transmitted pair: thin -> that of wo and mirror(wi); volume ->
        the generalised half vector normalize(wo + eta wi), turned to +z."""
        mirrored = wi * MIRROR_Z
        h_thin = wo + mirrored
        h_vol = wo + eta * wi
        h = _normalized(np.where(thin, h_thin, h_vol))
        return h * np.copysign(F1_, h[2])

    @staticmethod
    def eval(P, wo, wi, entering):
        alpha = GltfPBR._alpha(P)
        m, t, base = P["metallic"], P["transmission"], P["albedo"]
        f = GltfPBR.eval(P, wo, wi)
        # the diffuse part keeps only (1 - t) of itself on the reflection side
        up = wi[2] > 0
        h = _normalized(wo + wi)
        _, below = dielectric_fresnel(P, np.clip(dot(wo, h), 0, 1))
        f = f - (((F1_ - m) * below * t * INV_PI) * base) * up
        down = np.flatnonzero(wi[2] < 0)
        if len(down):
            f[:, down] = GltfTransmission._btdf(wo[:, down], wi[:, down], {k: v[..., down] for k, v in P.items()},
                                             entering[down], alpha[down])
        return np.maximum(f, F0_).astype(np.float32)

    @staticmethod
    def _btdf(wo, wi, P, entering, alpha):
        """(1 - m) t base (1 - F) T(wo, wi) for wi below the surface."""
        m, t, base = P["metallic"], P["transmission"], P["albedo"]
        thin = P["thin"] > 0
        eta = GltfTransmission._eta(P, entering)
        h = GltfTransmission._transmission_half(wo, wi, eta, thin)
        cos_o, cos_i = wo[2], -wi[2]
        o_h, i_h = dot(wo, h), dot(wi, h)
        _, below = dielectric_fresnel(P, np.clip(o_h, 0, 1))
        mirrored = wi * MIRROR_Z
        with np.errstate(divide="ignore", invalid="ignore"):
            d = ggx_d(h[2], alpha)
            thin_t = d * ggx_g2(wo, mirrored, alpha) / (np.float32(4.0) * cos_o * cos_i)
            denom = i_h + o_h / eta
            vol_t = (d * ggx_g2(wo, mirrored, alpha) * np.abs(i_h * o_h) / (cos_o * cos_i * denom * denom)
                     / (eta * eta))
        valid = (cos_o > 0) & (cos_i > 0) & (o_h > 0) & (thin | (i_h < 0))
        value = np.where(thin, thin_t, vol_t)
        value = np.where(valid & np.isfinite(value), value, F0_)
        return ((F1_ - m) * t * below * value) * base

    @staticmethod
    def _density(P, wo, wi, entering, alpha, probabilities):
        """Per solid angle: p_spec p(reflection) + p_diff cos/pi above, p_trans p(transmission) below."""
        p_spec, p_diff, p_trans = probabilities
        cos_o, cos_i = wo[2], wi[2]
        up = cos_i > 0
        h = _normalized(wo + wi)
        thin = P["thin"] > 0
        eta = GltfTransmission._eta(P, entering)
        ht = GltfTransmission._transmission_half(wo, wi, eta, thin)
        with np.errstate(divide="ignore", invalid="ignore"):
            g1 = ggx_g1(wo, alpha)
            spec_sa = visible_normal_reflection_pdf_sa(g1, ggx_d(h[2], alpha), cos_o)  # reflection by VNDF
            o_h, i_h = dot(wo, ht), dot(wi, ht)
            d_t = ggx_d(ht[2], alpha)
            thin_sa = visible_normal_reflection_pdf_sa(g1, d_t, cos_o)  # the mirrored reflection
            denom = i_h + o_h / eta
            vol_sa = g1 * np.maximum(o_h, F0_) * d_t / cos_o * np.abs(i_h) / (denom * denom)
            trans_sa = np.where(thin, thin_sa, np.where(i_h < 0, vol_sa, F0_))
            sa = np.where(up, p_spec * spec_sa + p_diff * cos_i * INV_PI, p_trans * trans_sa)
        return Density(sa=sa, valid=(cos_o > 0) & (cos_i != 0))

    @staticmethod
    def eta_squared(P, wi, entering):
        """Dielectric.eta_squared for the refracting (volume) lanes; thin walls do not bend light."""
        eta = GltfTransmission._eta(P, entering)
        return np.where((wi[2] < 0) & (P["thin"] <= 0), eta * eta, F1_).astype(np.float32)

    @staticmethod
    def density(P, wo, wi, entering):
        return GltfTransmission._density(P, wo, wi, entering, GltfPBR._alpha(P),
                                         GltfTransmission._probabilities(P, wo))

    albedo = staticmethod(GltfPBR.albedo)


LOBES: dict = {lobe.kind: lobe for lobe in (Diffuse, Mirror, Dielectric, GltfPBR, Phong, GltfTransmission)}  # kind -> Lobe
