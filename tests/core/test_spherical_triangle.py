"""Sampling a triangle by the solid angle it subtends (core/warps.py: Arvo's warp, its inverse, the
bilinear warp towards a receiver's cosine): chi-square of the sampled directions against the density
over many receivers (above, close, grazing, near an edge, far), binned by where they hit the
triangle's plane (so that the bins do not depend on the warp under test); the inverse undoes the
warp; the solid angle agrees with Girard's theorem and adds up over a split."""
from __future__ import annotations

import numpy as np
import pytest

from pathtracer.core.warps import (
    _corner_angle,
    bilinear_pdf,
    spherical_triangle_area,
    spherical_triangle_pdf_sa,
    spherical_triangle_to_square,
    square_to_bilinear,
    square_to_spherical_triangle,
)

from tests.conftest import chi2_test

TRIANGLE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.2, 0.9, 0.0]])  # in the plane z = 0, normal +z
RECEIVERS = {  # position, receiver normal
    "above": ((0.4, 0.3, 1.0), (0.0, 0.0, -1.0)),
    "close-over-an-edge": ((0.5, -0.02, 0.05), (0.0, 0.3, -1.0)),
    "grazing": ((1.6, 0.4, 0.01), (-1.0, 0.0, 0.0)),
    "near-a-corner": ((1.02, 0.01, 0.03), (-0.3, 0.2, -1.0)),
    "far": ((3.0, -4.0, 12.0), (-0.2, 0.3, -1.0)),
    "tilted": ((-0.7, 1.4, 0.6), (0.5, -0.6, -0.4)),
}
N, BINS, Q = 200_000, 10, 40


def _corners(p):
    """Unit directions (3, 1) from p to the triangle's corners."""
    d = TRIANGLE - np.asarray(p, float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return [d[i][:, None] for i in range(3)]


def _weights(p, n, m):
    """The bilinear warp's corner weights for a receiver of normal n: |n.w| at the directions that
    the unit square's corners (0,0), (1,0), (0,1), (1,1) map to: b, b, a, c (floored at 0.01)."""
    a, b, c = _corners(p)
    n = np.asarray(n, float) / np.linalg.norm(n)
    cos = [max(abs(float(n @ x[:, 0])), 0.01) for x in (b, b, a, c)]
    return np.repeat(np.array(cos)[:, None], m, axis=1)


def _sample(p, n, bilinear, rng):
    a, b, c = (np.repeat(x, N, axis=1) for x in _corners(p))
    u1, u2 = rng.random(N), rng.random(N)
    if bilinear:
        u1, u2 = square_to_bilinear(_weights(p, n, N), u1, u2)
    w, area = square_to_spherical_triangle(a, b, c, u1, u2)
    return w, area


def _density_sa(p, n, bilinear, w):
    """What the sampler reports for directions w (3, k): 1/Omega, times the bilinear pdf at the
    inverse of w for the warped sampler."""
    k = w.shape[1]
    a, b, c = (np.repeat(x, k, axis=1) for x in _corners(p))
    pdf = spherical_triangle_pdf_sa(spherical_triangle_area(a, b, c))
    if bilinear:
        x, y = spherical_triangle_to_square(a, b, c, w)
        pdf = pdf * bilinear_pdf(_weights(p, n, k), x, y)
    return pdf


def _bin_of_hits(p, w):
    """The (s, t) bin of each direction's hit on the triangle's plane, (s, t) the uniform-triangle
    parameters: b1 = 1 - sqrt(s), b2 = t sqrt(s), so the bins partition the triangle exactly."""
    p = np.asarray(p, float)[:, None]
    t_hit = -p[2] / w[2]  # the plane z = 0
    y = p + t_hit * w
    e1, e2 = TRIANGLE[1] - TRIANGLE[0], TRIANGLE[2] - TRIANGLE[0]
    m = np.array([e1[:2], e2[:2]]).T
    b1, b2 = np.linalg.solve(m, (y[:2] - TRIANGLE[0][:2, None]))
    s = (1 - b1) ** 2
    t = np.where(1 - b1 > 0, b2 / np.maximum(1 - b1, 1e-300), 0.0)
    i = np.clip((s * BINS).astype(int), 0, BINS - 1)
    j = np.clip((t * BINS).astype(int), 0, BINS - 1)
    return i * BINS + j, (b1, b2)


def _expected(p, n, bilinear):
    """N x the integral of the density over each bin. A bin is a planar quadrilateral of the
    triangle (its s and t edges are straight lines), cut into Q x Q sub-quadrilaterals whose solid
    angles are exact (two spherical triangles each), times the density at their centres: exact for
    the uniform sampler, the bilinear factor's variation over a sub-cell aside for the other."""
    e1, e2 = TRIANGLE[1] - TRIANGLE[0], TRIANGLE[2] - TRIANGLE[0]
    origin = np.asarray(p, float)[:, None]

    def direction(s, t):
        b1, b2 = 1 - np.sqrt(s), t * np.sqrt(s)
        y = TRIANGLE[0][:, None] + b1 * e1[:, None] + b2 * e2[:, None] - origin
        return y / np.linalg.norm(y, axis=0)

    # sub-cell edges uniform in t, and in sqrt(s) within each bin (finer towards the corner b1 = 1, s = 0)
    g = np.arange(BINS * Q + 1) / (BINS * Q)
    lo, hi = np.repeat(np.arange(BINS) / BINS, Q), np.repeat(np.arange(1, BINS + 1) / BINS, Q)
    k = np.tile(np.arange(Q), BINS)
    root = lambda j: (np.sqrt(lo) + j / Q * (np.sqrt(hi) - np.sqrt(lo))) ** 2  # noqa: E731
    s0, t0 = np.meshgrid(root(k), g[:-1], indexing="ij")
    s1, t1 = np.meshgrid(root(k + 1), g[1:], indexing="ij")
    s0, t0, s1, t1 = (x.ravel() for x in (s0, t0, s1, t1))
    w00, w10, w01, w11 = direction(s0, t0), direction(s1, t0), direction(s0, t1), direction(s1, t1)
    omega = spherical_triangle_area(w00, w10, w11) + spherical_triangle_area(w00, w11, w01)
    centre = direction(0.5 * (s0 + s1), 0.5 * (t0 + t1))
    value = _density_sa(p, n, bilinear, centre) * omega
    return N * value.reshape(BINS, Q, BINS, Q).sum(axis=(1, 3)).ravel()


@pytest.mark.parametrize("bilinear", [False, True], ids=["uniform", "bilinear"])
@pytest.mark.parametrize("receiver", list(RECEIVERS))
def test_chi2_directions_against_the_density(receiver, bilinear):
    p, n = RECEIVERS[receiver]
    rng = np.random.default_rng(hash((receiver, bilinear)) % 2**32)
    w, _ = _sample(p, n, bilinear, rng)
    assert np.all(np.isfinite(w)) and np.allclose(np.sum(w * w, axis=0), 1.0, atol=1e-12)
    cells, (b1, b2) = _bin_of_hits(p, w)
    inside = (b1 >= -1e-9) & (b2 >= -1e-9) & (b1 + b2 <= 1 + 1e-9)
    assert inside.all(), f"{np.count_nonzero(~inside)} directions miss the triangle"
    observed = np.bincount(cells, minlength=BINS * BINS)
    expected = _expected(p, n, bilinear)
    assert expected.sum() == pytest.approx(N, rel=2e-3)  # the density integrates to 1 over the triangle
    p_value, dof = chi2_test(observed, expected)
    assert p_value > 1e-4, (p_value, dof)


@pytest.mark.parametrize("receiver", list(RECEIVERS))
def test_the_inverse_undoes_the_warp(receiver):
    p, _ = RECEIVERS[receiver]
    rng = np.random.default_rng(4)
    m = 10_000
    a, b, c = (np.repeat(x, m, axis=1) for x in _corners(p))
    u1, u2 = rng.uniform(0.001, 0.999, (2, m))
    w, _ = square_to_spherical_triangle(a, b, c, u1, u2)
    r1, r2 = spherical_triangle_to_square(a, b, c, w)
    np.testing.assert_allclose(r1, u1, atol=2e-6)
    np.testing.assert_allclose(r2, u2, atol=2e-6)


def test_corners_of_the_square_map_to_the_corners_the_bilinear_weights_name():
    a, b, c = _corners(RECEIVERS["above"][0])
    for (u1, u2), corner in (((0.0, 0.0), b), ((1.0, 0.0), b), ((0.0, 1.0), a), ((1.0, 1.0), c)):
        w, _ = square_to_spherical_triangle(a, b, c, np.array([u1]), np.array([u2]))
        np.testing.assert_allclose(w, corner, atol=1e-7)


def test_the_solid_angle_is_girards_and_adds_up_over_a_split():
    rng = np.random.default_rng(2)
    m = 2000
    a, b, c = (v / np.linalg.norm(v, axis=0) for v in rng.normal(size=(3, 3, m)))
    girard = _corner_angle(a, b, c) + _corner_angle(b, c, a) + _corner_angle(c, a, b) - np.pi
    np.testing.assert_allclose(spherical_triangle_area(a, b, c), girard, rtol=1e-9, atol=1e-12)
    mid = (b + c) / np.linalg.norm(b + c, axis=0)  # the arc b-c split at its midpoint
    np.testing.assert_allclose(spherical_triangle_area(a, b, mid) + spherical_triangle_area(a, mid, c),
                               spherical_triangle_area(a, b, c), rtol=1e-9, atol=1e-12)
    # a tiny triangle keeps its digits: 1e-4 x 1e-4 seen from distance 1 subtends ~5e-9 sr
    p = np.array([0.0, 0.0, 1.0])
    corners = [(x - p) / np.linalg.norm(x - p) for x in np.array([[0, 0, 0], [1e-4, 0, 0], [0, 1e-4, 0]])]
    tiny = spherical_triangle_area(*(x[:, None] for x in corners))[0]
    assert tiny == pytest.approx(0.5e-8, rel=1e-6)


def test_chi2_bilinear_warp_against_its_density():
    rng = np.random.default_rng(8)
    weights = np.repeat(np.array([[0.05], [1.0], [0.4], [2.0]]), N, axis=1)
    x, y = square_to_bilinear(weights, rng.random(N), rng.random(N))
    observed = np.bincount(np.minimum((x * BINS).astype(int), BINS - 1) * BINS + np.minimum((y * BINS).astype(int), BINS - 1),
                           minlength=BINS * BINS)
    g = (np.arange(BINS) + 0.5) / BINS  # the density is bilinear: the midpoint rule integrates a cell exactly
    gx, gy = np.meshgrid(g, g, indexing="ij")
    expected = N * bilinear_pdf(weights[:, :1], gx.ravel(), gy.ravel()) / BINS ** 2
    assert expected.sum() == pytest.approx(N, rel=1e-12)
    p_value, _ = chi2_test(observed, expected)
    assert p_value > 1e-4
