"""Pdf conventions and the conversions of densities between measures (the lights' densities are
converted here; the BSDF lobes still compute each measure themselves, see the README).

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
    """MIS weight of strategy a against b (beta = 2), both densities in the convention."""
    if convention is Convention.RECIPROCAL:
        num, other = density_b * density_b, density_a * density_a  # q_b^2 / (q_a^2 + q_b^2)
    else:
        num, other = density_a * density_a, density_b * density_b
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
