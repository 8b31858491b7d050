"""Pdf conventions and the conversions of densities between measures: the one place where a
density changes measure (lights' densities for MIS, and every BSDF lobe's, which the lobes report
in their natural measures, see ``Density``).

A density of a direction w leaving x towards a point y on a surface can be
stated per unit area at y, per unit solid angle at x, or per unit projected
solid angle at x:

    p_sa   = p_area * d^2 / |cos theta_y|
    p_proj = p_sa / |cos theta_x| = p_area * d^2 / (|cos theta_x| |cos theta_y|)

The integrator runs in one *convention*, the measure every sampling routine
reports its density in (and the reciprocal convention reports 1 / p_proj):

    SOLID_ANGLE  weight = f |cos theta_x| / p_sa     (the textbook estimator)
    PROJECTED    weight = f / p_proj                 (no cosine on a BSDF bounce)
    RECIPROCAL   weight = f * inv_p_proj             (no division)

Whatever the convention, MIS compares two densities of the same direction in
the same measure, so the power heuristic is convention-independent up to the
reciprocal, where w_a = p_a^2/(p_a^2 + p_b^2) = q_b^2/(q_a^2 + q_b^2), q = 1/p.
"""
from __future__ import annotations

import enum
from typing import NamedTuple

import numpy as np


class Convention(enum.Enum):
    SOLID_ANGLE = "solid-angle"
    PROJECTED = "projected"
    RECIPROCAL = "reciprocal"
    # each lobe reports its density in its natural measure (Lambertian: projected, glossy lobes:
    # solid angle, delta lobes: discrete) with a flag, and MIS converts where measures differ
    FLAGGED = "flagged"

    @staticmethod
    def measures() -> list:
        """The three measures a density can be reported in (FLAGGED mixes them per lobe)."""
        return [Convention.PROJECTED, Convention.SOLID_ANGLE, Convention.RECIPROCAL]

    @staticmethod
    def parse(name) -> "Convention":
        if isinstance(name, Convention):
            return name
        return Convention(str(name).lower().replace("_", "-"))


INF32 = np.float32(np.inf)
MIS_DENSITY_MAX = np.float32(1e18)  # p^2 <= 1e36, and the sum of two, below float32's 3.4e38
MIS_RECIPROCAL_MIN = np.float32(1e-18)  # q^2 >= 1e-36, above float32's smallest normal 1.2e-38
F0, F1 = np.float32(0.0), np.float32(1.0)


def _safe_div(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den, 0 where den is 0 (a density of 0 means the sample cannot occur)."""
    # x / inf = 0 for finite x: 2x faster than np.divide(..., where=den != 0) into zeros
    return (num / np.where(den != 0, den, INF32)).astype(np.float32, copy=False)


def light_density(pdf_area: np.ndarray, dist2: np.ndarray, cos_x: np.ndarray,
                  cos_y: np.ndarray, convention: Convention) -> np.ndarray:
    """A per-area density of a point y, in the convention's measure at x.

    pdf_area, dist2, cos_x, cos_y : (n,) float32; cos_x at the shading point,
    cos_y at the sampled point (absolute values are taken here).
    """
    assert convention is not Convention.FLAGGED, "FLAGGED converts per lane: flagged_light_density"
    ax, ay = np.abs(cos_x), np.abs(cos_y)
    if convention is Convention.SOLID_ANGLE:
        return _safe_div(pdf_area * dist2, ay)           # p_sa = p_A d^2 / |cos y|
    if convention is Convention.PROJECTED:
        return _safe_div(pdf_area * dist2, ax * ay)      # p_proj = p_A d^2 / (|cos x||cos y|)
    return _safe_div(ax * ay, pdf_area * dist2)          # 1/p_proj = |cos x||cos y| / (p_A d^2)


def estimator_weight(f: np.ndarray, cos_x: np.ndarray, density: np.ndarray,
                     convention: Convention) -> np.ndarray:
    """Monte Carlo weight of a sampled direction: f |cos|/p_sa, f/p_proj or f * (1/p_proj).

    f : (3, n) float32 BSDF value (no cosine); cos_x, density : (n,) float32.
    Zero where the density is zero.
    """
    assert convention is not Convention.FLAGGED, "FLAGGED weighs per lane: flagged_estimator_weight"
    if convention is Convention.SOLID_ANGLE:
        return f * _safe_div(np.abs(cos_x), density)
    if convention is Convention.PROJECTED:
        return _safe_div_rows(f, density)
    return f * density


def _safe_div_rows(f: np.ndarray, density: np.ndarray) -> np.ndarray:
    """f / density per row, 0 where density is 0."""
    return f / np.where(density != 0, density, INF32)  # 2.5x faster than a masked divide


def flagged_light_density(pdf_area, dist2, cos_x, cos_y, solid_angle: np.ndarray) -> np.ndarray:
    """light_density in the measure each lane's BSDF reported (solid_angle (m,) bool: p_sa, else
    p_proj): the FLAGGED convention's conversion, one select per lane."""
    sa = light_density(pdf_area, dist2, cos_x, cos_y, Convention.SOLID_ANGLE)
    return np.where(solid_angle, sa, _safe_div(sa, np.abs(cos_x))).astype(np.float32)


def flagged_estimator_weight(f, cos_x, density, solid_angle: np.ndarray) -> np.ndarray:
    """f |cos| / p_sa on solid-angle lanes, f / p_proj on projected ones."""
    return f * _safe_div(np.where(solid_angle, np.abs(cos_x), np.float32(1.0)), density)


def power_heuristic(density_a: np.ndarray, density_b: np.ndarray, convention: Convention) -> np.ndarray:
    """MIS weight of strategy a against b (beta = 2), both densities in the convention. Densities
    are first bounded to [0, MIS_DENSITY_MAX] (reciprocals to [1/MIS_DENSITY_MAX, MIS_DENSITY_MAX]) so that their
    squares stay finite and normal in float32 (a near-delta GGX lobe reaches 1e30): both strategies
    apply the same bound, so the weights still sum to 1."""
    if convention is Convention.RECIPROCAL:
        q_a = np.clip(density_a, MIS_RECIPROCAL_MIN, MIS_DENSITY_MAX)  # 1/0 = inf: bounded too
        q_b = np.clip(density_b, MIS_RECIPROCAL_MIN, MIS_DENSITY_MAX)
        num, other = q_b * q_b, q_a * q_a  # q_b^2 / (q_a^2 + q_b^2)
    else:
        p_a, p_b = np.minimum(density_a, MIS_DENSITY_MAX), np.minimum(density_b, MIS_DENSITY_MAX)
        num, other = p_a * p_a, p_b * p_b
    return _safe_div(num, num + other)


def light_density_in(pdf_area, dist2, cos_x, cos_y, convention: Convention, solid_angle=None) -> np.ndarray:
    """A light's per-area density (an environment's per-solid-angle one with dist2 = cos_y = 1) in
    the measure the BSDF's densities are in, for MIS: the convention's, or under FLAGGED each
    lane's own (solid_angle (m,) bool: p_sa, else p_proj)."""
    if convention is Convention.FLAGGED:
        return flagged_light_density(pdf_area, dist2, cos_x, cos_y, solid_angle)
    return light_density(pdf_area, dist2, cos_x, cos_y, convention)


def light_estimator_weight(f, cos_x, density, convention: Convention, solid_angle=None) -> np.ndarray:
    """estimator_weight of a light sample whose density came from light_density_in."""
    if convention is Convention.FLAGGED:
        return flagged_estimator_weight(f, cos_x, density, solid_angle)
    return estimator_weight(f, cos_x, density, convention)


class Density(NamedTuple):
    """A lobe's density of directions in its natural measures (m lanes):

        p = sa + q proj      sa per unit solid angle, proj per unit projected solid angle,
                             the latter's component chosen with probability q

    sa : (m,) float32 or None (no such part); proj : (m,) or scalar float32 or None; q : (m,)
    float32 or None (= 1); valid : (m,) bool or None: lanes outside it have density 0. A part
    per solid angle may overflow when divided by a cosine: non-finite results are 0 then.
    Mixtures are stated this way (not summed first) so that each measure is one exact formula:
    p_sa = sa + (q |cos|) proj and p_proj = sa / |cos| + q proj."""

    sa: np.ndarray | None = None
    proj: np.ndarray | float | None = None
    q: np.ndarray | None = None
    valid: np.ndarray | None = None


def reported(natural: Convention, convention: Convention) -> Convention:
    """The measure a lobe's densities are stated in under a convention: FLAGGED keeps the lobe's
    natural one (PROJECTED or SOLID_ANGLE), the others impose theirs."""
    return natural if convention is Convention.FLAGGED else convention


def density_in(density: Density, cos: np.ndarray, measure: Convention) -> np.ndarray:
    """A lobe's Density as (m,) float32 in `measure` (cos: cos theta of the m directions):
    p_sa = sa + (q |cos|) proj, p_proj = sa / |cos| + q proj, reciprocal 1 / p_proj (0 where
    p_proj = 0)."""
    sa, proj, q, valid = density
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if measure is Convention.SOLID_ANGLE:
            part = None if proj is None else (np.abs(cos) if q is None else q * np.abs(cos)) * proj
            d = sa if part is None else part if sa is None else sa + part
        else:
            part = None if proj is None else proj if q is None else q * proj
            d = part if sa is None else sa / np.abs(cos) if part is None else sa / np.abs(cos) + part
    if np.ndim(d) == 0:
        d = np.full(cos.shape, d, dtype=np.float32)
    if sa is not None:
        d = np.where(np.isfinite(d) if valid is None else valid & np.isfinite(d), d, F0)
    elif valid is not None:
        d = np.where(valid, d, F0)
    d = d.astype(np.float32, copy=False)
    if measure is Convention.RECIPROCAL:
        out = np.zeros_like(d)
        np.divide(F1, d, out=out, where=d > 0)
        return out
    return d


def sample_in(sample, natural: Convention, convention: Convention, f_of_sample):
    """A lobe's BsdfSample (natural measures) stated in the convention: (weight (3, m), density (m,)).

    The lobe's own weight is kept where it is stated in the measure asked for (the Lambertian
    lobe's exact albedo in the projected measure); otherwise weight = f |cos| / p_sa, f / p_proj or
    f (1/p_proj) from the sample's f (or f_of_sample(), the lobe's eval, if it gave none), 0 on the
    sample's invalid lanes. Delta samples (density a discrete probability) pass unchanged."""
    if not isinstance(sample.density, Density):
        return sample.weight, sample.density
    measure = reported(natural, convention)
    cos = sample.wi[2]
    density = density_in(sample.density, cos, measure)
    if sample.weight is not None and measure is natural:
        return sample.weight, density
    weight = estimator_weight(sample.f if sample.f is not None else f_of_sample(), cos, density, measure)
    if sample.invalid is not None:
        weight[:, sample.invalid] = 0
    return weight, density


class Reported:
    """Which measure the BSDF densities of a path's lanes are in, for a convention and the lobes
    (kind -> lobe): one measure for all lanes, or under FLAGGED a per-lane flag (True: p_sa)."""

    def __init__(self, lobes: dict, convention: Convention) -> None:
        self.convention = convention
        self.per_lane = convention is Convention.FLAGGED
        self.solid_angle = np.zeros(max(lobes) + 1, dtype=bool)  # kind -> reports p_sa under FLAGGED
        for kind, lobe in lobes.items():
            self.solid_angle[kind] = lobe.natural is Convention.SOLID_ANGLE

    def of(self, lobe) -> Convention:
        return reported(lobe.natural, self.convention)

    def lanes(self, kind_of_lanes) -> np.ndarray | None:
        """(m,) bool "density is p_sa" for lanes of material kinds kind_of_lanes() (a callable, so
        that the kinds are looked up only when needed), or None when one measure holds for all."""
        return self.solid_angle[kind_of_lanes()] if self.per_lane else None
