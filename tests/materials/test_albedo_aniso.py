"""The anisotropic GGX albedo table (pathtracer/albedo_aniso.py): against an independent float64
quadrature at random points (grazing and smooth included), E_avg the exact hemispherical integral
of the lookup, strength 0 the isotropic table, the symmetry in the azimuth it relies on, and the
shipped nodes against a regeneration."""
import numpy as np
import pytest

from pathtracer.materials import albedo
from pathtracer.materials import albedo_aniso
from pathtracer.materials.albedo_aniso import azimuth_cos, ggx_albedo_aniso, ggx_albedo_average_aniso

# |E_table - E_reference|, E = f0 A + B at f0 = 0.04 and 1: at most TOLERANCE at 99% of random
# points, MAX_ERROR at all (measured at 1000: 1.5e-3 at the 99th percentile, 2.2e-3 at the worst,
# at grazing angles across the rough direction of smooth, strongly anisotropic surfaces)
TOLERANCE, MAX_ERROR = 2e-3, 3e-3


# ---------------------------------------------------------------------------------- the reference
def _composite_gauss(order, panels):
    """Nodes and weights of `panels` order-point Gauss-Legendre rules tiling [0, 1], float64."""
    x, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(0, 1, panels + 1)
    width = np.diff(edges)[:, None]
    return (edges[:-1, None] + width * (x + 1) / 2).ravel(), (width * w / 2).ravel()


def _lambda(w, ax, ay):
    return (np.sqrt(1 + ((ax * w[0]) ** 2 + (ay * w[1]) ** 2) / w[2] ** 2) - 1) / 2


def reference(mu, phi, ax, ay, panels=(48, 96)):
    """(A, B) float64 of anisotropic GGX (alpha ax along x, ay along y) seen from wo = (sin theta
    cos phi, sin theta sin phi, mu): the mean of F G2 / G1 over visible normals drawn by Heitz's
    (2018) stretched-disk warp (not the renderer's spherical cap), u = (r^2, phi_disk) by composite
    8-point Gauss-Legendre rules, written out here with no pathtracer code."""
    s = np.sqrt(1 - mu * mu)
    wo = np.array([s * np.cos(phi), s * np.sin(phi), mu])
    v = np.array([ax * wo[0], ay * wo[1], wo[2]])
    v /= np.linalg.norm(v)
    t1 = np.array([-v[1], v[0], 0.0])
    t1 = t1 / np.linalg.norm(t1) if np.linalg.norm(t1) > 1e-12 else np.array([1.0, 0.0, 0.0])
    t2 = np.cross(v, t1)
    ur, wr = _composite_gauss(8, panels[0])
    ut, wt = _composite_gauss(8, panels[1])
    r, angle = np.sqrt(ur)[:, None], 2 * np.pi * ut[None, :]
    p1, p2 = r * np.cos(angle), r * np.sin(angle)
    blend = (1 + v[2]) / 2
    p2 = (1 - blend) * np.sqrt(np.maximum(1 - p1 * p1, 0)) + blend * p2
    p3 = np.sqrt(np.maximum(1 - p1 * p1 - p2 * p2, 0))
    n = p1[None] * t1[:, None, None] + p2[None] * t2[:, None, None] + p3[None] * v[:, None, None]
    h = np.stack([ax * n[0], ay * n[1], np.maximum(n[2], 0)])
    h /= np.linalg.norm(h, axis=0)
    c = np.tensordot(wo, h, 1)
    wi = 2 * c * h - wo[:, None, None]
    with np.errstate(all="ignore"):
        g = np.where(wi[2] > 0, (1 + _lambda(wo, ax, ay)) / (1 + _lambda(wo, ax, ay) + _lambda(wi, ax, ay)), 0)
    g = np.nan_to_num(g) * np.outer(wr, wt)
    m5 = (1 - np.clip(c, 0, 1)) ** 5
    return float(((1 - m5) * g).sum()), float((m5 * g).sum())


def random_points(n, seed):
    """(mu, phi, alpha_b, alpha_t) float64 (n,): half where the albedo changes fastest (mu
    0.0175-0.1, up to 89 degrees; roughness 0.03-0.2), half anywhere; strength uniform,
    alpha_t = mix(alpha_b, 1, strength^2) as KHR_materials_anisotropy; alpha_b >= ALPHA_MIN."""
    rng = np.random.default_rng(seed)
    grazing = rng.random(n) < 0.5
    mu = np.where(grazing, rng.uniform(0.0175, 0.1, n), rng.uniform(0.0175, 1, n))
    r = np.where(grazing, rng.uniform(0.03, 0.2, n), rng.uniform(0.0, 1, n))
    alpha_b = np.maximum(r * r, float(albedo_aniso.ALPHA_MIN))
    strength = rng.random(n)
    return mu, rng.uniform(0, np.pi / 2, n), alpha_b, alpha_b + (1 - alpha_b) * strength ** 2


def table_errors(n, seed, panels=(48, 96)):
    """(n, 2) table - reference of f0 A + B at f0 = 0.04 and 1 at random_points."""
    mu, phi, alpha_b, alpha_t = random_points(n, seed)
    f32 = np.float32
    a, b = ggx_albedo_aniso(mu.astype(f32), np.abs(np.cos(phi)).astype(f32), alpha_b.astype(f32), alpha_t.astype(f32))
    ref = np.array([reference(mu[k], phi[k], alpha_t[k], alpha_b[k], panels) for k in range(n)])
    return np.stack([0.04 * (a - ref[:, 0]) + (b - ref[:, 1]), (a - ref[:, 0]) + (b - ref[:, 1])], axis=1)


# ---------------------------------------------------------------------------------- tests
def test_reference_converges():
    """The reference's own error (halving the panels) is far below the tolerance, at grazing
    incidence of a smooth, strongly anisotropic surface too."""
    cases = ((0.0175, 1.5, 1.0, 1e-3), (0.0175, 0.0, 1.0, 1e-3), (0.3, 0.7, 0.4, 0.01), (1.0, 0.0, 0.3, 0.3))
    for mu, phi, ax, ay in cases:
        fine, coarse = reference(mu, phi, ax, ay, (96, 192)), reference(mu, phi, ax, ay)
        assert abs(sum(fine) - sum(coarse)) < 2e-4, (mu, phi, ax, ay, fine, coarse)


def test_table_matches_an_independent_quadrature():
    """At 200 random points, half of them at 84-89 degrees on smooth surfaces: |error| <=
    TOLERANCE at 99% of them, <= MAX_ERROR at all; no bias (mean error < 2e-4)."""
    err = table_errors(200, seed=1, panels=(24, 48))
    assert np.percentile(np.abs(err), 99, axis=0).max() <= TOLERANCE, np.percentile(np.abs(err), 99, axis=0)
    assert np.abs(err).max() <= MAX_ERROR, (np.abs(err).max(), np.unravel_index(np.abs(err).argmax(), err.shape))
    assert np.abs(err.mean(axis=0)).max() < 2e-4, err.mean(axis=0)


def _lookup_integral(alpha_b, alpha_t, order=12):
    """(1/pi) int E cos d omega of ggx_albedo_aniso's lookup by Gauss-Legendre rules on each of its
    (mu, x) cells: 2 nodes in mu (the lookup times mu is quadratic there), `order` in phi (cos phi
    is smooth): exact but for float32 rounding."""
    g2, w2 = np.polynomial.legendre.leggauss(2)
    gp, wp = np.polynomial.legendre.leggauss(order)
    m0, m1 = albedo_aniso.MU_NODES[:-1, None], albedo_aniso.MU_NODES[1:, None]
    mu = (m0 + (m1 - m0) * (g2 + 1) / 2).ravel()
    w_mu = ((m1 - m0) * w2 / 2).ravel() * 2 * mu
    p0, p1 = np.arccos(albedo_aniso.X_NODES[1:, None]), np.arccos(albedo_aniso.X_NODES[:-1, None])
    phi = (p0 + (p1 - p0) * (gp + 1) / 2).ravel()
    w_phi = ((p1 - p0) * wp / 2).ravel() * 2 / np.pi
    mm, pp = np.meshgrid(mu, phi, indexing="ij")
    k = mm.size
    a, b = ggx_albedo_aniso(mm.ravel().astype(np.float32), np.cos(pp).ravel().astype(np.float32),
                            np.full(k, alpha_b, np.float32), np.full(k, alpha_t, np.float32))
    weight = np.outer(w_mu, w_phi).ravel()
    return a.astype(np.float64) @ weight, b.astype(np.float64) @ weight


@pytest.mark.parametrize("alpha_b, strength", [(0.001, 0.0), (0.0123, 0.37), (0.09, 0.6), (0.3, 1.0), (0.77, 0.2),
                                               (1.0, 0.5)])
def test_average_is_the_exact_integral_of_the_lookup(alpha_b, strength):
    """E_avg = (1/pi) int E cos d omega of the lookup (at node and off-node roughnesses), so the
    diffuse layer's albedo is exactly 1 - E_s(wo)."""
    alpha_t = alpha_b + (1 - alpha_b) * strength ** 2
    a_avg, b_avg = ggx_albedo_average_aniso(np.float32([alpha_b]), np.float32([alpha_t]))
    a_int, b_int = _lookup_integral(alpha_b, alpha_t)
    assert abs(a_avg[0] - a_int) < 2e-6 and abs(b_avg[0] - b_int) < 2e-6, (a_avg, a_int, b_avg, b_int)


def test_strength_zero_is_the_isotropic_table():
    """alpha_t = alpha_b: the nodes (the anisotropic functions' quadrature at v = 0, every x) equal
    materials/albedo.py's isotropic table within the two tables' errors; the lookup there returns the
    isotropic lookup itself (the residual is 0 at v = 0), at any azimuth, and its average too."""
    t = albedo_aniso.table()
    mu, _, yb = np.meshgrid(albedo_aniso.MU_NODES, albedo_aniso.X_NODES, albedo_aniso.YB_NODES, indexing="ij")
    alpha = albedo_aniso.node_alphas(yb, 0.0)[0]
    iso = albedo.ggx_albedo(mu.ravel().astype(np.float32), alpha.ravel().astype(np.float32))
    tested = mu.ravel() >= 0.0175  # up to 89 degrees, where materials/albedo.py's error is measured (<= 1.7e-3)
    for f0 in (0.04, 1.0):
        nodes = f0 * t.nodes[0, ..., 0] + t.nodes[1, ..., 0]
        diff = np.abs(nodes.ravel() - (f0 * iso[0] + iso[1]))[tested]
        assert diff.max() < 2e-3 and np.percentile(diff, 99) < 1e-3, (f0, diff.max(), np.percentile(diff, 99))
    rng = np.random.default_rng(2)
    m = 20_000
    mu, x = rng.random(m).astype(np.float32), rng.random(m).astype(np.float32)
    alpha = np.maximum(rng.random(m) ** 2, 1e-3).astype(np.float32)
    aniso = ggx_albedo_aniso(mu, x, alpha, alpha)
    assert all(np.array_equal(a, b) for a, b in zip(aniso, albedo.ggx_albedo(mu, alpha)))
    assert all(np.array_equal(a, b) for a, b in zip(ggx_albedo_average_aniso(alpha, alpha),
                                                     albedo.ggx_albedo_average(alpha)))


def test_the_albedo_depends_on_the_azimuth_only_through_its_cosine():
    """D and Lambda are even in w_x and in w_y, so the directional albedo at phi, -phi, pi - phi and
    pi + phi agree (the reference, float64), which is why the table spans |cos phi| only; and
    azimuth_cos maps those directions, in any frame, to the same x."""
    for mu, phi, ax, ay in ((0.05, 0.4, 0.6, 0.02), (0.5, 1.1, 0.2, 0.05)):
        ref = [sum(reference(mu, p, ax, ay, (24, 48))) for p in (phi, -phi, np.pi - phi, np.pi + phi)]
        assert np.ptp(ref) < 1e-9, ref
        assert abs(sum(reference(mu, np.pi / 2 - phi, ax, ay, (24, 48))) - ref[0]) > 1e-2  # not in x <-> y
    angle = np.radians(np.array([0.0, 30.0, -75.0, 200.0]))
    c, s = np.cos(angle).astype(np.float32), np.sin(angle).astype(np.float32)
    local = np.radians(37.0)
    xs = []
    for p in (local, -local, np.pi - local, np.pi + local):
        a = angle + p  # azimuth in the lobe's frame: p from the anisotropy direction
        w = np.stack([0.6 * np.cos(a), 0.6 * np.sin(a), np.full(4, 0.8)]).astype(np.float32)
        xs.append(azimuth_cos(w, c, s))
    np.testing.assert_allclose(np.array(xs), np.cos(local), atol=2e-6)
    assert azimuth_cos(np.float32([[0.0], [0.0], [1.0]]), c[:1], s[:1])[0] == 1  # the normal


def test_shipped_nodes_are_what_the_generator_computes():
    """A sample of the shipped nodes (albedo_aniso.npz, uint16) recomputed: equal, or one unit
    of the fixed point off where float32 rounding crosses a rounding boundary."""
    table = albedo_aniso.table()
    assert table is albedo_aniso.table()
    assert table.nodes.shape == (2, albedo_aniso.N_MU, albedo_aniso.N_X, albedo_aniso.N_B, albedo_aniso.N_V)
    rng = np.random.default_rng(3)
    for i, q in [(0, 0), (albedo_aniso.N_MU - 1, albedo_aniso.N_X - 1), (1, 0)] + [
            tuple(rng.integers((albedo_aniso.N_MU, albedo_aniso.N_X))) for _ in range(3)]:
        fresh = albedo_aniso.quantize(albedo_aniso.compute_nodes(i, q)).astype(np.int64)
        stored = np.round(table.nodes[:, i, q].astype(np.float64) * albedo_aniso.SCALE).astype(np.int64)
        assert np.abs(fresh - stored).max() <= 1, (i, q)


def test_albedos_are_energies():
    """0 <= B <= A + B <= 1 at the nodes (a lobe reflects at most what arrives)."""
    a, b = albedo_aniso.table().nodes.astype(np.float64)
    assert np.all(b >= 0) and np.all(a >= 0) and np.all(a + b <= 1 + 1e-4)
