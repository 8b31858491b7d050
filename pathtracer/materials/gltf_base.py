"""The glTF 2.0 metallic-roughness base (GltfPBR) and its KHR_materials_transmission form
(GltfTransmission): GGX reflection, the diffuse layer's energy-conserving share, GGX transmission.
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.measures import Convention, Density
from pathtracer.core.vector import INV_PI, dot, max3, stack3
from pathtracer.core.warps import square_to_cosine_hemisphere
from pathtracer.materials.albedo import ggx_albedo, ggx_albedo_average
from pathtracer.materials.albedo_aniso import (
    azimuth_cos,
    ggx_albedo_aniso,
    ggx_albedo_average_aniso,
)
from pathtracer.materials.base import (
    F0_,
    F1_,
    MIRROR_Z,
    BsdfSample,
    Lobe,
    _luminance,
    _normalized,
)
from pathtracer.materials.fresnel import fresnel_dielectric, ior_to_f0, schlick
from pathtracer.materials.microfacet import (
    ALPHA_MIN,
    Anisotropic,
    Isotropic,
    reflect,
    visible_normal_reflection_pdf_sa,
)


def _specular_f0(P):
    """The dielectric specular layer's f0 and weight s: KHR_materials_specular (weight s, colour c)
    f0 = min(((ior-1)/(ior+1))^2 c, 1) per channel (3, m) and s (m,); without a colour column (or
    where prepare_albedo dropped an all-white one) f0 (m,), the same values; without a weight s = 1."""
    f0 = ior_to_f0(P.ior)
    if P.spec_color is not None:
        f0 = np.minimum(f0 * P.spec_color, F1_)
    return f0, (F1_ if P.spec_weight is None else P.spec_weight)


def dielectric_fresnel(P, cos):
    """The glTF dielectric Fresnel fr = f0 + (1 - f0)(1 - cos)^5 (f0, s: _specular_f0): the
    specular layer gets s fr (3, m), the transmission below it 1 - s max(fr) (m,)."""
    f0, weight = _specular_f0(P)
    fr = schlick(f0, cos)
    if fr.ndim == 1:
        fr = np.broadcast_to(fr, (3, len(fr)))
    return (weight * fr).astype(np.float32), (F1_ - weight * max3(fr)).astype(np.float32)


def _max_f0(P):
    """(max3(f0), s) (m,): the specular layer's largest f0 channel and its weight (_specular_f0)."""
    f0, weight = _specular_f0(P)
    return (max3(f0) if f0.ndim == 2 else f0), weight




def _specular_albedo(ggx, w):
    """(A, B) at directions w (3, ...): the GGX layer's directional albedo E_spec = f0 A + B.
    Isotropic: materials/albedo.py's tables at ggx.albedo_alpha (they read w_z only). Anisotropic:
    materials/albedo_aniso.py's table at w_z and |cos| of w's azimuth from the anisotropy direction, with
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
    """Fills P.albedo_wo, what every sample, eval and density at these lanes' wo looks up, and
    drops an all-white spec_color (the default: f0 is then one channel, _specular_f0)."""
    P.albedo_wo = np.stack([*_specular_albedo(ggx, wo), *_specular_albedo_average(ggx)])
    if P.spec_color is not None and bool(np.all(P.spec_color == F1_)):
        P.spec_color = None


def _albedo_wo(P, wo, ggx):
    """(A(wo), B(wo), A_avg, B_avg) (m,): P.albedo_wo when prepare_albedo filled it, else looked up."""
    cache = P.albedo_wo
    if cache is None:
        return (*_specular_albedo(ggx, wo), *_specular_albedo_average(ggx))
    return cache[0], cache[1], cache[2], cache[3]


def _diffuse_share(P, wo, wi, ggx):
    """K = (1 - E_s(wo)) (1 - E_s(wi)) / (1 - E_s_avg) (m,): what of the diffuse layer the
    specular layer above it lets through, in Kulla & Conty's reciprocal form (2017). Its
    directional albedo is exactly 1 - E_s(wo) (materials/albedo.py: E_s_avg integrates the lookup), so a
    white dielectric reflects E_s + 1 - E_s = 1 (issue 14); the specification's 1 - F_d(v.h) gained
    energy at grazing angles (1.36 at 89 degrees, roughness 0.3). With anisotropic GGX, E_s(w)
    depends on w's azimuth too and E_s_avg integrates over it (materials/albedo_aniso.py, _specular_albedo)."""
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
    base, metallic = P.albedo, P.metallic
    h = _normalized(wo + wi)
    v_dot_h = np.clip(dot(wo, h), F0_, F1_)
    spec = _ggx_reflection(wo, wi, h, ggx)
    layer, _ = dielectric_fresnel(P, v_dot_h)
    share = _diffuse_share(P, wo, wi, ggx)
    if P.transmission is not None:
        share = share * (F1_ - P.transmission)
    if P.diffuse_transmission is not None:  # KHR_materials_diffuse_transmission takes its share of the rest
        share = share * (F1_ - P.diffuse_transmission)
    f = (share * INV_PI) * base + layer * spec  # the dielectric part
    if metallic.max(initial=0) > 0:  # with no metal lane (1 - 0) f + 0 = f: skipped
        f = (F1_ - metallic) * f + (metallic * spec) * schlick(base, v_dot_h)
    return np.where((wo[2] > 0) & (wi[2] > 0), f, F0_).astype(np.float32)


def _base_eval(P, wo, wi, entering, ggx):
    """f (3, m) of the metallic-roughness base: _base_reflection above, _btdf below (with a
    transmission column), plus _diffuse_btdf (with diffuse transmission columns)."""
    f = _base_reflection(P, wo, wi, ggx)
    down = np.flatnonzero(wi[2] < 0) if P.transmission is not None else ()
    if len(down):
        sub = P.take(down)
        f[:, down] = _btdf(wo[:, down], wi[:, down], sub, entering[down], ggx.lanes(down))
        if P.diffuse_transmission is not None:
            f[:, down] += _diffuse_btdf(wo[:, down], wi[:, down], sub, ggx.lanes(down))
    return f


def _diffuse_btdf(wo, wi, P, ggx):
    """(1 - m)(1 - t) d K(wo, mirror(wi)) c/pi (3, k) for wi below: KHR_materials_diffuse_transmission
    (d, colour c) as a Lambertian transmission under the specular layer, through it in the same
    reciprocal share K (_diffuse_share) as the diffuse reflection, wi mirrored to its side, so it
    transmits (1 - m)(1 - t) d c (1 - E_s(wo)) of the light."""
    share = _diffuse_share(P, wo, wi * MIRROR_Z, ggx)
    w = (F1_ - P.metallic) * (F1_ - P.transmission) * P.diffuse_transmission * share * INV_PI
    return np.where((wo[2] > 0) & (wi[2] < 0), w * P.dt_color, F0_).astype(np.float32)


def _base_probabilities(P, wo, ggx, entering):
    """(p_spec, p_diff, p_trans, total, p_dt) (m,): the base's components chosen by their albedos at
    wo (_specular_albedo): GGX (1 - m) s (lum(f0) A + B) + m (lum(base) A + B); diffuse (1 - m) lum(base)
    (1 - E_s) (1 - t) (1 - d); transmission (1 - m) lum(base) (1 - E_s) t, and seen from inside a
    volume times what a smooth interface transmits, 1 - F(mu_o) (0 beyond the critical angle; floored
    at 0.1, as rough microfacets transmit there too); diffuse transmission (1 - m) lum(c) (1 - E_s)
    (1 - t) d (0 without its columns); total their sum (a layer above weighs the base by it)."""
    m, lum = P.metallic, _luminance(P.albedo)
    a, b = _albedo_wo(P, wo, ggx)[:2]
    f0, weight = _specular_f0(P)
    f0_max, f0_lum = (max3(f0), _luminance(f0)) if f0.ndim == 2 else (f0, _luminance((f0, f0, f0)))
    w_spec = (F1_ - m) * weight * (f0_lum * a + b) + m * (lum * a + b)
    under = np.maximum(F1_ - weight * (f0_max * a + b), F0_)  # what passes the specular layer
    rest = (F1_ - m) * lum * under
    t = P.transmission if P.transmission is not None else F0_
    w_diff, w_trans, w_dt = rest * (F1_ - t), rest * t, F0_
    if P.diffuse_transmission is not None:
        d = P.diffuse_transmission
        w_dt = (F1_ - m) * _luminance(P.dt_color) * under * (F1_ - t) * d
        w_diff = w_diff * (F1_ - d)
    if P.transmission is not None and entering is not None:
        inside = ~entering & (P.thin <= 0)
        if inside.any():
            smooth = F1_ - fresnel_dielectric(wo[2], _eta(P, entering))[0]
            w_trans = np.where(inside, w_trans * np.maximum(smooth, np.float32(0.1)), w_trans)
    total = w_spec + w_diff + w_trans + w_dt
    safe = np.where(total > 0, total, F1_)
    p_spec = np.where(total > 0, w_spec / safe, F1_).astype(np.float32)
    p_trans = (w_trans / safe).astype(np.float32)
    p_dt = (w_dt / safe).astype(np.float32) if P.diffuse_transmission is not None else F0_
    return p_spec, np.maximum(F1_ - p_spec - p_trans - p_dt, F0_), p_trans, total.astype(np.float32), p_dt


def _eta(P, entering):
    """eta = eta_t / eta_i seen from wo: ior entering, 1 / ior leaving."""
    ior = P.ior
    return np.where(entering, ior, F1_ / ior).astype(np.float32)


def _transmitted(P, wo, entering, h, refl, lanes):
    """wi of GGX transmission through microfacets h (3, k) at lanes (k,): thin walls the reflection
    refl mirrored through the surface, volumes refracted (Walter et al. 2007), 0 under total
    internal reflection on that microfacet (no transmitted sample)."""
    thin = P.thin[lanes] > 0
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
    if P.diffuse_transmission is not None:  # [p_spec + p_diff, + p_dt): diffuse transmission, then GGX's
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
    down = np.flatnonzero(cos_i < 0) if P.transmission is not None else ()
    if len(down):
        eta, thin = _eta(P, entering)[down], P.thin[down] > 0
        sa[down] = p_trans[down] * _transmission_pdf_sa(wo[:, down], wi[:, down], eta, thin, ggx.lanes(down), g1[down])
    below = probabilities[4] if P.diffuse_transmission is not None else F0_
    return Density(sa=sa, proj=INV_PI, q=np.where(up, p_diff, below), valid=(cos_o > 0) & (cos_i != 0))


def _base_sample(P, wo, u, entering, ggx) -> BsdfSample:
    """A sample of the metallic-roughness base (with transmission if P has the column)."""
    probabilities = _base_probabilities(P, wo, ggx, entering)
    wi, choice = _base_directions(P, wo, u, entering, ggx, probabilities)
    return BsdfSample(wi, None, _base_density(P, wo, wi, entering, ggx, probabilities),
                      np.zeros(wo.shape[1], bool), _base_eval(P, wo, wi, entering, ggx), _base_invalid(wi, choice))


class GltfPBR(Lobe):
    """glTF 2.0 metallic-roughness (specification, appendix B), energy-conserving:
    f = (1 - metallic) [K baseColor/pi + F_d S] + metallic F_m S,
    S = D G2 / (4 wo_z wi_z) (GGX, alpha = roughness^2), F_d = Schlick(f0 = ((ior-1)/(ior+1))^2)
    with KHR_materials_specular (dielectric_fresnel), F_m = Schlick(f0 = baseColor), both at
    wo.h, and K = (1 - E_s(mu_o)) (1 - E_s(mu_i)) / (1 - E_s_avg) the diffuse layer's share under
    the specular layer (_diffuse_share) in place of the specification's 1 - F_d(v.h), which gains
    energy at grazing angles (KhronosGroup/glTF#1853). Sampled by choosing GGX (visible normals)
    or cosine-weighted diffuse by their albedos at wo; the density is the mixture's."""

    columns, smooth, needs_wo = ("albedo", "metallic", "roughness", "ior", "spec_weight",
                                                  "spec_color"), True, True
    natural = Convention.SOLID_ANGLE  # visible-normal sampling: p_sa = G1 D / (4 cos_o)

    @staticmethod
    def _alpha(P):
        r = P.roughness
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
        return P.albedo  # the base colour: diffuse albedo of dielectrics, F0 of metals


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
    m, t, base = P.metallic, P.transmission, P.albedo
    thin = P.thin > 0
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

    columns, smooth, needs_wo = ("albedo", "metallic", "roughness", "ior",
                                                              "spec_weight", "spec_color", "transmission",
                                                              "thin"), True, True
    optional = (("diffuse_transmission", "dt_color"),)  # column groups read where the first is > 0
    natural = Convention.SOLID_ANGLE
    transmits = True

    @classmethod
    def lights_below(cls, materials) -> np.ndarray:
        """Where its transmission factor (with KHR_materials_diffuse_transmission's) is > 0."""
        factor = materials.transmission if materials.transmission is not None else np.ones(len(materials))
        if materials.diffuse_transmission is not None:
            factor = factor + materials.diffuse_transmission
        return factor > 0

    @classmethod
    def refracts_into_volume(cls, materials) -> np.ndarray:
        """Where the material has a volume (KHR_materials_volume): not thin-walled."""
        thin = materials.thin if materials.thin is not None else np.zeros(len(materials))
        return ~(thin > 0)

    @staticmethod
    def eta_squared(P, wi, entering):
        """Dielectric.eta_squared for the refracting (volume) lanes; thin walls do not bend light."""
        eta = _eta(P, entering)
        return np.where((wi[2] < 0) & (P.thin <= 0), eta * eta, F1_).astype(np.float32)
