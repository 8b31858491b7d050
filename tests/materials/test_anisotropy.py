"""Anisotropic GGX (pathtracer.microfacet's *_aniso functions, KHR_materials_anisotropy): the
isotropic functions as its special case, normalisation of D and the visible-normal identity of G1
by quadrature, chi-square of the visible-normal reflection sampling against its density at
incidence angles 0-89 degrees and several azimuths, and the white furnace. Directions (3, m)
component-major float32; quadratures and statistics in float64."""
import dataclasses
import numpy as np
import pytest

from pathtracer.materials.microfacet import Anisotropic, Isotropic, gltf_ggx, ggx_d, ggx_d_aniso, ggx_g1, ggx_g1_aniso, ggx_g2, ggx_g2_aniso, ggx_lambda, ggx_lambda_aniso, from_aniso_frame, reflect, sample_visible_normal, sample_visible_normal_aniso, to_aniso_frame, visible_normal_pdf_aniso, visible_normal_reflection_pdf_sa, visible_normal_reflection_pdf_sa_aniso

from tests.conftest import chi2_test

N = 400_000
ALPHAS = [(0.05, 0.5), (0.3, 1.0), (0.6, 0.15)]
# (incidence angle from the normal, azimuth from the anisotropy direction), degrees
INCIDENCE = [(0.0, 0.0), (30.0, 45.0), (60.0, 0.0), (60.0, 90.0), (80.0, 135.0), (89.0, 0.0), (89.0, 90.0),
             (89.0, 60.0)]
SIGNIFICANCE = 1 - 0.99 ** (1 / (len(ALPHAS) * len(INCIDENCE)))  # Sidak: 1% that any fails by chance


def _unit(rng, m, upper=True):
    w = rng.normal(size=(3, m))
    if upper:
        w[2] = np.abs(w[2])
    return (w / np.linalg.norm(w, axis=0)).astype(np.float32)


def _direction(theta_deg, phi_deg, m=1):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    w = np.array([[np.sin(t) * np.cos(p)], [np.sin(t) * np.sin(p)], [np.cos(t)]], np.float32)
    return np.repeat(w, m, axis=1)


def _full(value, m):
    return np.full(m, value, np.float32)


def _gauss_rule(t0, t1, p0, p1, order):
    """Nodes (3, k * order^2) and weights of an order x order Gauss-Legendre rule on each of k
    (theta, phi) rectangles, d omega = sin theta d theta d phi."""
    x, w = np.polynomial.legendre.leggauss(order)
    x, w = (x + 1) / 2, w / 2
    th = t0[:, None] + (t1 - t0)[:, None] * x                      # (k, order)
    ph = p0[:, None] + (p1 - p0)[:, None] * x
    wt = (t1 - t0)[:, None] * w * np.sin(th)
    wp = (p1 - p0)[:, None] * w
    tt, pp = np.broadcast_arrays(th[:, :, None], ph[:, None, :])   # (k, order, order)
    dirs = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)]).reshape(3, -1)
    return dirs.astype(np.float32), (wt[:, :, None] * wp[:, None, :]).reshape(len(t0), -1)


def integrate_bins(fn, n_theta, n_phi, theta_max=np.pi / 2, tol=2e-8, levels=12):
    """Integrals of fn(directions (3, k) float32) -> (k,) over the (theta, phi) bins of the cap
    theta <= theta_max (theta bins uniform in angle, so small near the pole): (n_theta, n_phi).
    Adaptive: a rectangle whose 8 x 8 and 4 x 4 Gauss-Legendre rules differ by more than tol is
    split in four, down to 2^-levels of a bin (lobes at grazing incidence are ~1e-3 rad wide)."""
    i, j = np.meshgrid(np.arange(n_theta), np.arange(n_phi), indexing="ij")
    owner = (i * n_phi + j).ravel()
    dt, dp = theta_max / n_theta, 2 * np.pi / n_phi
    t0, p0 = i.ravel() * dt, j.ravel() * dp
    t1, p1 = t0 + dt, p0 + dp
    out = np.zeros(n_theta * n_phi)
    for level in range(levels + 1):
        est = []
        for order in (8, 4):
            dirs, w = _gauss_rule(t0, t1, p0, p1, order)
            est.append((fn(dirs).astype(np.float64).reshape(w.shape) * w).sum(axis=1))
        done = (np.abs(est[0] - est[1]) <= tol) | (level == levels)
        np.add.at(out, owner[done], est[0][done])
        tm, pm = (t0 + t1) / 2, (p0 + p1) / 2
        keep = ~done
        t0, t1, p0, p1 = (np.concatenate([a[keep], b[keep], c[keep], d[keep]]) for a, b, c, d in
                          ((t0, t0, tm, tm), (tm, tm, t1, t1), (p0, pm, p0, pm), (pm, p1, pm, p1)))
        owner = np.tile(owner[keep], 4)
        if not len(owner):
            break
    return out.reshape(n_theta, n_phi)


def bin_directions(wi, n_theta, n_phi, theta_max=np.pi / 2):
    """Counts of directions (3, k) in integrate_bins' bins (directions beyond theta_max dropped)."""
    theta = np.arccos(np.clip(wi[2].astype(np.float64), -1, 1))
    phi = np.mod(np.arctan2(wi[1], wi[0]).astype(np.float64), 2 * np.pi)
    keep = theta < theta_max
    i = np.minimum((theta[keep] / theta_max * n_theta).astype(int), n_theta - 1)
    j = np.minimum((phi[keep] / (2 * np.pi) * n_phi).astype(int), n_phi - 1)
    return np.bincount(i * n_phi + j, minlength=n_theta * n_phi).reshape(n_theta, n_phi)


def chi2_of_sampler(wi, pdf_sa, n_theta=40, n_phi=80, theta_max=np.pi / 2):
    """(p-value, mass the sampler put inside the cap, mass the density puts there) of directions
    wi (3, N) against pdf_sa (a callable as integrate_bins takes); wi with z = 0 count as failed."""
    n = wi.shape[1]
    observed = bin_directions(wi[:, wi[2] != 0], n_theta, n_phi, theta_max)
    expected = integrate_bins(pdf_sa, n_theta, n_phi, theta_max)
    p, dof = chi2_test(observed, expected * observed.sum() / max(expected.sum(), 1e-300))
    assert dof > 100, dof
    return p, observed.sum() / n, expected.sum()


# ---- alpha_x = alpha_y: the isotropic functions -----------------------------------------------------

def test_isotropic_alphas_give_the_isotropic_functions():
    rng = np.random.default_rng(1)
    m = 200_000
    alpha = np.maximum(rng.random(m, dtype=np.float32), np.float32(1e-3))
    wo, wi, h = _unit(rng, m), _unit(rng, m), _unit(rng, m)
    d, d_iso = ggx_d_aniso(h, alpha, alpha), ggx_d(h[2], alpha)
    h64, a64 = h.astype(np.float64), alpha.astype(np.float64)
    t = (h64[0] ** 2 + h64[1] ** 2) / a64 ** 2 + h64[2] ** 2
    exact = 1 / (np.pi * a64 ** 2 * t * t)
    np.testing.assert_allclose(d, exact, rtol=2e-6)
    # the isotropic form h_z^2 (alpha^2 - 1) + 1 cancels to ~alpha^2: float32 rounding / alpha^2
    rounding = 4e-6 + 2.4e-7 / a64 ** 2
    assert np.all(np.abs(d - d_iso) <= rounding * exact)
    np.testing.assert_allclose(ggx_lambda_aniso(wo, alpha, alpha), ggx_lambda(wo, alpha), rtol=2e-5, atol=1e-7)
    np.testing.assert_allclose(ggx_g1_aniso(wo, alpha, alpha), ggx_g1(wo, alpha), rtol=2e-6)
    np.testing.assert_allclose(ggx_g2_aniso(wo, wi, alpha, alpha), ggx_g2(wo, wi, alpha), rtol=2e-6)
    u = rng.random((2, m), dtype=np.float32)
    assert np.array_equal(sample_visible_normal_aniso(wo, alpha, alpha, u[0], u[1]),
                          sample_visible_normal(wo, alpha, u[0], u[1]))
    hm = (wo + wi) / np.linalg.norm(wo + wi, axis=0)
    iso = visible_normal_reflection_pdf_sa(ggx_g1(wo, alpha), ggx_d(hm[2], alpha), wo[2])
    assert np.all(np.abs(visible_normal_reflection_pdf_sa_aniso(wo, wi, alpha, alpha) - iso) <= 2 * rounding * iso)
    for f in (ggx_d_aniso(h, alpha, alpha), ggx_g2_aniso(wo, wi, alpha, alpha),
              visible_normal_pdf_aniso(wo, h, alpha, alpha)):
        assert f.dtype == np.float32


def test_anisotropic_functions_along_the_axes_and_under_rotation():
    """Along x (y) Lambda is the isotropic one of alpha_x (alpha_y); swapping the axes and the
    alphas leaves D, G2 and the densities unchanged; to_aniso_frame/from_aniso_frame are inverse
    rotations keeping z; D of an isotropic pair does not depend on the frame."""
    rng = np.random.default_rng(2)
    m = 50_000
    ax, ay = _full(0.08, m), _full(0.7, m)
    t = np.radians(rng.uniform(0, 89.9, m))
    along_x = np.stack([np.sin(t), 0 * t, np.cos(t)]).astype(np.float32)
    along_y = along_x[[1, 0, 2]]
    np.testing.assert_allclose(ggx_lambda_aniso(along_x, ax, ay), ggx_lambda(along_x, ax), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(ggx_lambda_aniso(along_y, ax, ay), ggx_lambda(along_y, ay), rtol=1e-5, atol=1e-7)
    wo, wi, h = _unit(rng, m), _unit(rng, m), _unit(rng, m)
    swap = [1, 0, 2]
    np.testing.assert_allclose(ggx_d_aniso(h[swap], ay, ax), ggx_d_aniso(h, ax, ay), rtol=1e-6)
    np.testing.assert_allclose(ggx_g2_aniso(wo[swap], wi[swap], ay, ax), ggx_g2_aniso(wo, wi, ax, ay), rtol=1e-6)
    np.testing.assert_allclose(visible_normal_reflection_pdf_sa_aniso(wo[swap], wi[swap], ay, ax),
                               visible_normal_reflection_pdf_sa_aniso(wo, wi, ax, ay), rtol=1e-5)
    angle = rng.uniform(-np.pi, np.pi, m)
    c, s = np.cos(angle).astype(np.float32), np.sin(angle).astype(np.float32)
    r = to_aniso_frame(wo, c, s)
    assert np.array_equal(r[2], wo[2])
    np.testing.assert_allclose(r[0], wo[0] * c + wo[1] * s, atol=1e-6)  # x' = the projection on (c, s)
    np.testing.assert_allclose(from_aniso_frame(r, c, s), wo, atol=1e-6)
    np.testing.assert_allclose(ggx_d_aniso(to_aniso_frame(h, c, s), ax, ax), ggx_d_aniso(h, ax, ax), rtol=1e-4)


@pytest.mark.filterwarnings("error")
def test_grazing_directions_give_finite_values_and_no_warnings():
    """wo at and just above the horizon (cos 0 ... 1e-3), alphas down to ALPHA_MIN: unit normals
    above the surface, Lambda = inf and G = 0 at the horizon, densities finite and >= 0."""
    z = np.float32([0, 1e-30, 1e-20, 1e-7, 1e-3, 1])
    r = np.sqrt(1 - z * z)
    wo = np.stack([0.6 * r, 0.8 * r, z]).astype(np.float32)
    for ax, ay in ((1e-3, 1.0), (1.0, 1e-3), (1e-3, 1e-3)):
        ax, ay = _full(ax, len(z)), _full(ay, len(z))
        u = _full(0.3, len(z))
        h = sample_visible_normal_aniso(wo, ax, ay, u, u)
        wi = reflect(wo, h)
        np.testing.assert_allclose(np.linalg.norm(h, axis=0), 1, atol=2e-6)
        assert np.all(h[2] >= 0)
        g1, g2 = ggx_g1_aniso(wo, ax, ay), ggx_g2_aniso(wo, wi, ax, ay)
        assert g1[0] == 0 and np.all((g1 >= 0) & (g1 <= 1)) and np.all((g2 >= 0) & (g2 <= g1))
        for p in (visible_normal_pdf_aniso(wo, h, ax, ay), visible_normal_reflection_pdf_sa_aniso(wo, wi, ax, ay),
                  ggx_d_aniso(h, ax, ay)):
            assert np.all(np.isfinite(p) & (p >= 0)) and p.dtype == np.float32


# ---- quadratures: D normalised, the visible-normal identity of G1 -----------------------------------

@pytest.mark.parametrize("alpha_x, alpha_y", [(0.05, 0.5), (0.3, 1.0), (1.0, 0.2), (0.02, 0.02)])
def test_d_is_normalised(alpha_x, alpha_y):
    """int D(h) cos theta_h d omega_h = 1 over the hemisphere."""
    ax, ay = np.float32(alpha_x), np.float32(alpha_y)
    total = integrate_bins(lambda h: ggx_d_aniso(h, ax, ay) * h[2], 90, 120).sum()
    assert abs(total - 1) < 1e-3, total


@pytest.mark.parametrize("alpha_x, alpha_y", [(0.05, 0.5), (0.3, 1.0)])
@pytest.mark.parametrize("theta, phi", [(0.0, 0.0), (45.0, 0.0), (45.0, 90.0), (70.0, 30.0), (85.0, 120.0)])
def test_g1_is_the_visible_normal_normalisation(alpha_x, alpha_y, theta, phi):
    """int G1(wo) max(0, wo.h) D(h) d omega_h = cos theta_o (the projected area of the microsurface
    seen from wo is that of the macrosurface); with Lambda of the wrong axis it is not."""
    ax, ay = np.float32(alpha_x), np.float32(alpha_y)
    wo = _direction(theta, phi)

    def visible(h):
        return np.maximum(np.einsum("ij,ij->j", np.repeat(wo, h.shape[1], axis=1), h), 0) * ggx_d_aniso(h, ax, ay)

    projected = integrate_bins(visible, 90, 120).sum()
    g1 = float(ggx_g1_aniso(wo, ax, ay)[0])
    assert abs(g1 * projected - np.cos(np.radians(theta))) < 2e-3 * np.cos(np.radians(theta)), (g1 * projected,)
    swapped = float(ggx_g1_aniso(wo, ay, ax)[0])
    if theta >= 45 and phi not in (45.0, 135.0):
        assert abs(swapped * projected - np.cos(np.radians(theta))) > 1e-2 * np.cos(np.radians(theta))


# ---- sampling ----------------------------------------------------------------------------------------

def _reflection_samples(alpha_x, alpha_y, theta, phi, seed):
    rng = np.random.default_rng(seed)
    ax, ay = _full(alpha_x, N), _full(alpha_y, N)
    wo = _direction(theta, phi, N)
    u = rng.random((2, N), dtype=np.float32)
    h = sample_visible_normal_aniso(wo, ax, ay, u[0], u[1])
    return wo, h, reflect(wo, h)


@pytest.mark.parametrize("theta, phi", INCIDENCE)
@pytest.mark.parametrize("alpha_x, alpha_y", ALPHAS)
def test_chi2_visible_normal_reflection_matches_its_density(alpha_x, alpha_y, theta, phi):
    """wi = reflect(wo, h), h ~ sample_visible_normal_aniso, against
    visible_normal_reflection_pdf_sa_aniso, in 40 x 80 (theta, phi) bins; the mass the sampler
    loses below the horizon is what the density misses above it."""
    wo, h, wi = _reflection_samples(alpha_x, alpha_y, theta, phi, seed=int(theta * 7 + phi + 100 * alpha_x))
    assert h.dtype == np.float32 and wi.dtype == np.float32 and np.all(h[2] >= 0)
    np.testing.assert_allclose(np.linalg.norm(h, axis=0), 1, atol=2e-6)
    ax, ay = np.float32(alpha_x), np.float32(alpha_y)

    def pdf_sa(dirs):
        return visible_normal_reflection_pdf_sa_aniso(wo[:, :1].repeat(dirs.shape[1], axis=1), dirs, ax, ay)

    p, sampled, expected = chi2_of_sampler(wi, pdf_sa)
    assert p > SIGNIFICANCE, p
    assert abs(sampled - expected) < 5e-3, (sampled, expected)


@pytest.mark.parametrize("theta, phi", [(0.0, 0.0), (60.0, 90.0), (89.0, 30.0)])
def test_chi2_visible_normals_match_their_density(theta, phi):
    """The normals h themselves against visible_normal_pdf_aniso = G1 max(0, wo.h) D / wo_z."""
    wo, h, _ = _reflection_samples(0.05, 0.5, theta, phi, seed=int(theta + phi) + 7)
    ax, ay = np.float32(0.05), np.float32(0.5)

    def pdf(dirs):
        return visible_normal_pdf_aniso(wo[:, :1].repeat(dirs.shape[1], axis=1), dirs, ax, ay)

    p, sampled, expected = chi2_of_sampler(h, pdf)
    assert p > SIGNIFICANCE, p
    assert sampled == 1.0 and abs(expected - 1) < 2e-3, expected


def test_sampled_slopes_have_the_analytic_medians_along_each_axis():
    """At normal incidence h ~ D(h) h_z, whose slopes (h_x / h_z, h_y / h_z), divided by (alpha_x,
    alpha_y), are GGX's of alpha = 1, with marginal cdf 1/2 + x / (2 sqrt(1 + x^2)): the median
    of |slope_x| is alpha_x / sqrt(3), that of |slope_y| alpha_y / sqrt(3). Also in a frame
    rotated by 30 degrees (from_aniso_frame of the samples) the axes follow the rotation."""
    _, h, _ = _reflection_samples(0.05, 0.5, 0.0, 0.0, seed=3)
    sx, sy = np.abs(h[0] / h[2]), np.abs(h[1] / h[2])
    # the sample median of N draws: standard error 1 / (2 p(median) sqrt(N)), p(x) = 1 / (2 (1 + x^2)^1.5)
    se = 1 / (2 * 2 * 0.5 * (1 + 1 / 3) ** -1.5 * np.sqrt(N))
    assert abs(np.median(sx) / 0.05 - 1 / np.sqrt(3)) < 5 * se, np.median(sx) / 0.05
    assert abs(np.median(sy) / 0.5 - 1 / np.sqrt(3)) < 5 * se, np.median(sy) / 0.5
    c, s = _full(np.cos(np.pi / 6), N), _full(np.sin(np.pi / 6), N)
    world = from_aniso_frame(h, c, s)  # the anisotropy direction is (cos 30, sin 30) in this frame
    along = np.abs(world[0] * c + world[1] * s) / world[2]
    assert abs(np.median(along) / 0.05 - 1 / np.sqrt(3)) < 5 * se


def test_d_against_its_formula_in_float64():
    rng = np.random.default_rng(6)
    m = 100_000
    h = _unit(rng, m)
    ax = np.maximum(rng.random(m, dtype=np.float32), np.float32(1e-3))
    ay = np.maximum(rng.random(m, dtype=np.float32), np.float32(1e-3))
    h64, ax64, ay64 = h.astype(np.float64), ax.astype(np.float64), ay.astype(np.float64)
    exact = 1 / (np.pi * ax64 * ay64 * ((h64[0] / ax64) ** 2 + (h64[1] / ay64) ** 2 + h64[2] ** 2) ** 2)
    np.testing.assert_allclose(ggx_d_aniso(h, ax, ay), exact, rtol=2e-6)
    lam = (np.sqrt(1 + ((ax64 * h64[0]) ** 2 + (ay64 * h64[1]) ** 2) / h64[2] ** 2) - 1) / 2
    np.testing.assert_allclose(ggx_lambda_aniso(h, ax, ay), lam, rtol=2e-6, atol=1e-7)
    assert np.all(ggx_d_aniso(-h, ax, ay) == 0)  # no microfacets face down


# ---- white furnace -----------------------------------------------------------------------------------

@pytest.mark.parametrize("theta, phi", [(0.0, 0.0), (45.0, 30.0), (75.0, 90.0), (89.0, 0.0)])
@pytest.mark.parametrize("alpha_x, alpha_y", [(0.05, 0.5), (0.3, 1.0), (1.0, 1.0)])
def test_reflection_lobe_furnace(alpha_x, alpha_y, theta, phi):
    """f = D G2 / (4 cos_o cos_i) (F = 1): its albedo int f cos_i d omega by quadrature equals the
    mean of the sampled weights G2 / G1 (0 below the horizon), and is at most 1."""
    wo, h, wi = _reflection_samples(alpha_x, alpha_y, theta, phi, seed=11)
    ax, ay = np.float32(alpha_x), np.float32(alpha_y)
    above = wi[2] > 0
    weight = np.where(above, ggx_g2_aniso(wo, wi, ax, ay) / ggx_g1_aniso(wo, ax, ay), 0).astype(np.float64)
    mean, err = weight.mean(), weight.std() / np.sqrt(N)

    def f_cos(dirs):
        w = wo[:, :1].repeat(dirs.shape[1], axis=1)
        hm = (w + dirs) / np.linalg.norm(w + dirs, axis=0)
        return ggx_d_aniso(hm, ax, ay) * ggx_g2_aniso(w, dirs, ax, ay) / (4 * w[2])

    quadrature = integrate_bins(f_cos, 60, 120).sum()
    assert abs(mean - quadrature) < 5 * err + 2e-3, (mean, quadrature, err)
    assert quadrature <= 1 and mean <= 1 + 4 * err, (quadrature, mean)


# ---- the distribution objects lobes hold ------------------------------------------------------------

def test_gltf_ggx_is_isotropic_without_anisotropy_and_the_extension_alphas_with_it():
    """No lane with strength > 0: Isotropic, the isotropic functions bit for bit. Otherwise
    alpha_t = mix(alpha, 1, s^2) along the direction, alpha_b = alpha; lanes of strength 0 in such
    a batch equal the isotropic values to float32 rounding (their samples are distributed alike but
    not the same: the sampler's azimuth is measured from the anisotropy direction); strength 1
    gives alpha_t = 1."""
    rng = np.random.default_rng(8)
    m = 50_000
    alpha = np.maximum(rng.random(m, dtype=np.float32), np.float32(0.05))
    wo, wi, h = _unit(rng, m), _unit(rng, m), _unit(rng, m)
    angle = rng.uniform(-np.pi, np.pi, m)
    c, s = np.cos(angle).astype(np.float32), np.sin(angle).astype(np.float32)
    iso = gltf_ggx(alpha, np.zeros(m, np.float32), c, s)
    assert isinstance(iso, Isotropic) and isinstance(gltf_ggx(alpha), Isotropic)
    assert np.array_equal(iso.g2(wo, wi), ggx_g2(wo, wi, alpha)) and np.array_equal(iso.d(h), ggx_d(h[2], alpha))
    strength = np.where(rng.random(m) < 0.5, rng.random(m), 0).astype(np.float32)
    strength[:2] = 1, 0
    ggx = gltf_ggx(alpha, strength, c, s)
    assert isinstance(ggx, Anisotropic) and ggx.alpha_x[0] == 1
    np.testing.assert_allclose(ggx.alpha_x, alpha * (1 - strength ** 2) + strength ** 2, rtol=1e-6)
    assert np.array_equal(ggx.alpha_y, alpha)
    zero = strength == 0
    for a, b in ((ggx.d(h), iso.d(h)), (ggx.g1(wo), iso.g1(wo)), (ggx.g2(wo, wi), iso.g2(wo, wi))):
        assert a.dtype == np.float32
        np.testing.assert_allclose(a[zero], b[zero], rtol=5e-5)
        assert not np.allclose(a[~zero], b[~zero], rtol=1e-2)
    sub = ggx.lanes(np.flatnonzero(zero))
    assert all(np.array_equal(a, b[zero]) for a, b in zip(sub, ggx))


def test_anisotropic_object_turns_with_its_direction():
    """Rotating the anisotropy direction and all directions by the same angle about the normal
    changes nothing: values in the lobe's frame are those of the frame functions."""
    rng = np.random.default_rng(9)
    m = 50_000
    ax, ay = _full(0.1, m), _full(0.6, m)
    wo, wi, h = _unit(rng, m), _unit(rng, m), _unit(rng, m)
    angle = rng.uniform(-np.pi, np.pi, m)
    c, s = np.cos(angle).astype(np.float32), np.sin(angle).astype(np.float32)
    ggx = Anisotropic(ax, ay, c, s)
    turned = [from_aniso_frame(w, c, s) for w in (wo, wi, h)]
    np.testing.assert_allclose(ggx.d(turned[2]), ggx_d_aniso(h, ax, ay), rtol=2e-5)
    np.testing.assert_allclose(ggx.g2(turned[0], turned[1]), ggx_g2_aniso(wo, wi, ax, ay), rtol=2e-5)
    u = rng.random((2, m), dtype=np.float32)
    np.testing.assert_allclose(ggx.sample(turned[0], u[0], u[1]),
                               from_aniso_frame(sample_visible_normal_aniso(wo, ax, ay, u[0], u[1]), c, s), atol=3e-5)


@pytest.mark.parametrize("theta, phi", [(45.0, 0.0), (75.0, 100.0), (89.0, 30.0)])
def test_chi2_anisotropic_object_sampling_in_the_lobe_frame(theta, phi):
    """Anisotropic(0.05, 0.4) along 30 degrees: reflect(wo, sample) against
    G1(wo) D(h) / (4 cos_o) of the object's methods, wo at azimuth phi of the lobe's frame."""
    rng = np.random.default_rng(int(theta + phi))

    def ggx(k):
        return Anisotropic(_full(0.05, k), _full(0.4, k), _full(np.cos(np.pi / 6), k), _full(np.sin(np.pi / 6), k))

    wo = _direction(theta, phi, N)
    u = rng.random((2, N), dtype=np.float32)
    wi = reflect(wo, ggx(N).sample(wo, u[0], u[1]))

    def pdf_sa(dirs):
        k = dirs.shape[1]
        w = wo[:, :1].repeat(k, axis=1)
        hm = (w + dirs) / np.linalg.norm(w + dirs, axis=0)
        return np.where(dirs[2] > 0, visible_normal_reflection_pdf_sa(ggx(k).g1(w), ggx(k).d(hm), w[2]), 0)

    p, sampled, expected = chi2_of_sampler(wi, pdf_sa)
    assert p > 0.01 / 3, p
    assert abs(sampled - expected) < 5e-3, (sampled, expected)


# ---- GltfLayered with KHR_materials_anisotropy --------------------------------------------------------
from pathtracer.materials.gltf_layered import GltfLayered  # noqa: E402
from pathtracer.materials.base import density_in, sample_in
from pathtracer.core.measures import Convention  # noqa: E402
from pathtracer.materials.params import Parameters

LAYERED_DEFAULTS = {"albedo": (0.8, 0.6, 0.4), "metallic": 0.0, "roughness": 0.3, "ior": 1.5, "spec_weight": 1.0,
                    "spec_color": (1.0, 1.0, 1.0), "transmission": 0.0, "thin": 1.0, "clearcoat": 0.0,
                    "clearcoat_roughness": 0.1, "sheen_color": (0.0, 0.0, 0.0), "sheen_roughness": 0.5,
                    "anisotropy": 0.0}


def layered_params(m, direction_deg=0.0, **values):
    """GltfLayered's columns (m lanes) and the anisotropy direction (aniso_cos, aniso_sin) at
    direction_deg from the local x axis (scalars or (m,) arrays)."""
    v = dict(LAYERED_DEFAULTS)
    v.update(values)
    P = {}
    for name in GltfLayered.columns:
        a = np.asarray(v[name], dtype=np.float32)
        P[name] = (np.broadcast_to(a[..., None], a.shape + (m,)) if a.ndim < 2 and a.shape != (m,) else a).copy()
    P = Parameters(**P)
    angle = np.radians(np.broadcast_to(np.asarray(direction_deg, np.float64), (m,)))
    P.aniso_cos, P.aniso_sin = np.cos(angle).astype(np.float32), np.sin(angle).astype(np.float32)
    return P


LAYERED_CASES = {
    "metal": ({"metallic": 1.0, "roughness": 0.3, "anisotropy": 0.8}, 30.0),
    "dielectric": ({"roughness": 0.2, "anisotropy": 1.0}, 0.0),
    "volume": ({"roughness": 0.3, "anisotropy": 0.6, "transmission": 1.0, "thin": 0.0}, 45.0),
    "thin-coat-sheen": ({"roughness": 0.4, "anisotropy": 0.5, "transmission": 0.5, "thin": 1.0, "clearcoat": 0.5,
                         "sheen_color": (0.3, 0.3, 0.3)}, -60.0),
    "volume-inside": ({"roughness": 0.5, "anisotropy": 0.9, "transmission": 1.0, "thin": 0.0, "_entering": False}, 100.0),
}
LAYERED_INCIDENCE = [(0.0, 0.0), (30.0, 45.0), (60.0, 90.0), (80.0, 135.0), (89.0, 0.0), (89.0, 60.0)]
LAYERED_SIGNIFICANCE = 1 - 0.99 ** (1 / (len(LAYERED_CASES) * len(LAYERED_INCIDENCE)))


@pytest.mark.parametrize("theta, phi", LAYERED_INCIDENCE)
@pytest.mark.parametrize("case", LAYERED_CASES)
def test_chi2_layered_anisotropic_sampling_matches_density(case, theta, phi):
    """GltfLayered's samples against its density over the sphere (40 x 80 bins), wo at azimuth phi
    of the local frame, the anisotropy direction at its own angle (a volume also seen from
    inside); the mass the sampler loses (invalid samples) is what the density misses."""
    values, direction = LAYERED_CASES[case]
    side = values.get("_entering", True)
    values = {k: v for k, v in values.items() if not k.startswith("_")}
    rng = np.random.default_rng(int(theta * 3 + phi) + len(case))
    P = layered_params(N, direction, **values)
    wo = _direction(theta, phi, N)
    u = rng.random((3, N), dtype=np.float32)
    wi, weight, _, delta = sample_in(GltfLayered, P, wo, u, Convention.SOLID_ANGLE, np.full(N, side))
    assert not delta.any()
    wi = np.where((weight.max(axis=0) > 0), wi, 0)

    def pdf_sa(dirs):
        k = dirs.shape[1]
        return density_in(GltfLayered, layered_params(k, direction, **values), wo[:, :1].repeat(k, axis=1), dirs,
                          Convention.SOLID_ANGLE, np.full(k, side))

    p, sampled, expected = chi2_of_sampler(wi, pdf_sa, theta_max=np.pi)
    assert p > LAYERED_SIGNIFICANCE, p
    assert abs(sampled - expected) < 5e-3, (sampled, expected)


def _random_layered(m, seed, **values):
    """m lanes of random wo (above), wi (sphere), anisotropy directions and strengths (a quarter of
    the lanes isotropic), for identities that hold lane by lane."""
    rng = np.random.default_rng(seed)
    strength = np.where(rng.random(m) < 0.25, 0, rng.random(m)).astype(np.float32)
    P = layered_params(m, rng.uniform(-180, 180, m), anisotropy=strength, **values)
    return P, _unit(rng, m), _unit(rng, m, upper=False), rng.random((3, m), dtype=np.float32)


LAYERED_MIXES = {
    "dielectric": {"roughness": 0.3}, "metal": {"metallic": 1.0, "roughness": 0.5},
    "volume": {"roughness": 0.4, "transmission": 1.0, "thin": 0.0},
    "thin-coat-sheen": {"roughness": 0.2, "transmission": 0.5, "clearcoat": 0.7, "sheen_color": (0.5, 0.4, 0.3)},
}


@pytest.mark.parametrize("mix", LAYERED_MIXES)
def test_layered_anisotropic_sample_eval_density_agree(mix):
    """Per lane, in every convention: density() reports what sample() reported, and the weight is
    f |cos| / p_sa of eval; the direction does not depend on the convention."""
    m = 20_000
    P, wo, _, u = _random_layered(m, 3, **LAYERED_MIXES[mix])
    entering = np.ones(m, bool)
    results = {conv: sample_in(GltfLayered, P, wo, u, conv, entering) for conv in Convention.measures()}
    wi = results[Convention.PROJECTED].wi
    assert all(np.array_equal(r.wi, wi) for r in results.values())
    sa = results[Convention.SOLID_ANGLE].density.astype(np.float64)
    ok = (np.abs(wi[2]) > 1e-3) & (sa > 0)
    f = GltfLayered.eval(P, wo, wi, entering).astype(np.float64)
    kept = results[Convention.PROJECTED].weight.max(axis=0) > 0
    for conv, r in results.items():
        np.testing.assert_allclose(density_in(GltfLayered, P, wo, wi, conv, entering)[ok], r.density[ok], rtol=1e-5)
        expected = f * np.abs(wi[2]) / np.where(sa > 0, sa, 1)
        np.testing.assert_allclose(r.weight[:, ok & kept], expected[:, ok & kept], rtol=5e-4, atol=1e-7)
        assert np.all(np.isfinite(r.weight)) and np.all(r.weight >= 0)


@pytest.mark.parametrize("mix", ["dielectric", "metal", "thin-coat-sheen"])
def test_layered_anisotropic_reciprocity(mix):
    """f(wo, wi) = f(wi, wo) for reflection with anisotropy (the same direction for both)."""
    m = 20_000
    P, a, _, _ = _random_layered(m, 4, **LAYERED_MIXES[mix])
    b = _unit(np.random.default_rng(5), m)
    e = np.ones(m, bool)
    np.testing.assert_allclose(GltfLayered.eval(P, a, b, e), GltfLayered.eval(P, b, a, e), rtol=2e-4, atol=1e-6)


def test_strength_zero_is_the_isotropic_lobe():
    """A batch with no anisotropic lane runs the isotropic code: bit for bit what GltfLayered gives
    without the anisotropy column. In a batch with anisotropic lanes, those of strength 0 evaluate
    to the isotropic values to float32 rounding, and their density likewise."""
    m = 20_000
    P, wo, wi, u = _random_layered(m, 6, **LAYERED_MIXES["thin-coat-sheen"])
    e = np.ones(m, bool)
    iso = dataclasses.replace(P, anisotropy=None, aniso_cos=None, aniso_sin=None)
    zero = dataclasses.replace(P, anisotropy=np.zeros(m, np.float32))
    for conv in Convention.measures():
        assert all(np.array_equal(a, b) for a, b in zip(sample_in(GltfLayered, zero, wo, u, conv, e),
                                                         sample_in(GltfLayered, iso, wo, u, conv, e)))
        assert np.array_equal(density_in(GltfLayered, zero, wo, wi, conv, e), density_in(GltfLayered, iso, wo, wi, conv, e))
    assert np.array_equal(GltfLayered.eval(zero, wo, wi, e), GltfLayered.eval(iso, wo, wi, e))
    lanes = P.anisotropy == 0
    assert 0 < lanes.sum() < m
    np.testing.assert_allclose(GltfLayered.eval(P, wo, wi, e)[:, lanes], GltfLayered.eval(iso, wo, wi, e)[:, lanes],
                               rtol=2e-4, atol=1e-6)
    np.testing.assert_allclose(density_in(GltfLayered, P, wo, wi, Convention.SOLID_ANGLE, e)[lanes],
                               density_in(GltfLayered, iso, wo, wi, Convention.SOLID_ANGLE, e)[lanes], rtol=2e-4, atol=1e-6)


def test_the_rough_direction_is_the_anisotropy_direction():
    """A smooth metal (roughness 0.1) of strength 1 seen from the normal: the reflected directions
    spread along (aniso_cos, aniso_sin) (alpha_t = 1) and barely across it (alpha_b = 0.01)."""
    P = layered_params(N, 30.0, metallic=1.0, roughness=0.1, anisotropy=1.0)
    u = np.random.default_rng(7).random((3, N), dtype=np.float32)
    wi, _, _, _ = sample_in(GltfLayered, P, _direction(0.0, 0.0, N), u, Convention.SOLID_ANGLE, np.ones(N, bool))
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    along, across = wi[0] * c + wi[1] * s, wi[1] * c - wi[0] * s
    assert np.std(along) > 0.5 and np.std(across) < 0.05, (np.std(along), np.std(across))


FURNACE_ANGLES = [(0.0, 0.0), (30.0, 45.0), (60.0, 90.0), (80.0, 0.0), (80.0, 90.0), (86.0, 0.0), (86.0, 90.0),
                  (89.0, 0.0), (89.0, 45.0), (89.0, 90.0)]


def _layered_furnace(values, theta, phi, n=N):
    """(mean (3,), standard error (3,)) of GltfLayered's sampled weights f |cos| / p_sa at wo
    (theta, phi from the anisotropy direction, along the local x axis): its directional albedo."""
    P = layered_params(n, 0.0, **values)
    wo = _direction(theta, phi, n)
    u = np.random.default_rng(int(theta * 10 + phi)).random((3, n), dtype=np.float32)
    _, weight, _, _ = sample_in(GltfLayered, P, wo, u, Convention.PROJECTED, np.ones(n, bool))
    weight = weight.astype(np.float64)
    return weight.mean(axis=1), weight.std(axis=1) / np.sqrt(n)


@pytest.mark.parametrize("theta, phi", FURNACE_ANGLES)
@pytest.mark.parametrize("mix", ["dielectric", "metal", "thin-coat-sheen", "rough-dielectric"])
def test_layered_anisotropic_furnace(mix, theta, phi):
    """White base colour (grey sheen), strength 0.6 along 0 degrees: the mean sampled weight (the
    directional albedo) equals the quadrature of f |cos| over the sphere, and is <= 1 (+ 3 standard
    errors) at every angle up to 89 degrees and every azimuth (the diffuse share reads the
    anisotropic albedo table; with the isotropic tables at alpha_b it reached 1.027 at 89 degrees)."""
    values = dict(LAYERED_MIXES.get(mix, {"roughness": 0.5}), albedo=(1, 1, 1), anisotropy=0.6)
    if "sheen_color" in values:
        values["sheen_color"] = (0.5, 0.5, 0.5)  # grey: the three channels agree
    mean, err = _layered_furnace(values, theta, phi)
    wo = _direction(theta, phi)

    def f_cos(dirs):
        k = dirs.shape[1]
        f = GltfLayered.eval(layered_params(k, 0.0, **values), wo.repeat(k, axis=1), dirs, np.ones(k, bool))
        return f[1] * np.abs(dirs[2])  # white: the three channels agree

    quadrature = integrate_bins(f_cos, 40, 80, theta_max=np.pi, tol=1e-7, levels=8).sum()
    assert np.all(np.abs(mean - quadrature) < 5 * err + 3e-3 * quadrature), (mean, quadrature, err)
    assert np.all(mean <= 1 + 3 * err), (mean, err)


@pytest.mark.parametrize("theta, phi", FURNACE_ANGLES)
@pytest.mark.parametrize("roughness, strength", [(0.3, 0.6), (0.1, 0.9), (0.6, 0.3)])
def test_white_anisotropic_dielectric_reflects_everything(roughness, strength, theta, phi):
    """A white dielectric (ior 1.5, metallic 0, no transmission) with anisotropy conserves energy:
    its directional albedo E_spec(wo) + (1 - E_s(wo)) is 1 to the albedo table's error (3e-3
    allowed) plus 3 standard errors of the sampled mean, at 0-89 degrees, along, across and
    between the anisotropy axes."""
    mean, err = _layered_furnace({"roughness": roughness, "albedo": (1, 1, 1), "anisotropy": strength}, theta, phi)
    assert np.all(np.abs(mean - 1) <= 3e-3 + 3 * err), (mean, err)


@pytest.mark.parametrize("roughness, strength, direction", [(0.3, 0.6, 0.0), (0.05, 1.0, 40.0), (0.5, 0.2, -100.0)])
def test_diffuse_share_integrates_to_what_the_specular_layer_leaves(roughness, strength, direction):
    """(1/pi) int K(wo, wi) cos_i d omega_i = 1 - E_s(wo) for the anisotropic diffuse share K
    (E_s_avg the exact average of the table's lookup): by quadrature over wi, at several wo."""
    from pathtracer.materials.gltf_base import _diffuse_share, _specular_albedo  # the share and E_s themselves

    for theta, phi in ((0.0, 0.0), (50.0, 30.0), (85.0, 90.0), (89.0, 10.0)):
        wo = _direction(theta, phi + direction)  # phi from the anisotropy direction

        def share_cos(dirs):
            k = dirs.shape[1]
            P = layered_params(k, direction, roughness=roughness, anisotropy=strength)
            w = wo.repeat(k, axis=1)
            return _diffuse_share(P, w, dirs, GltfLayered._ggx(P)) * dirs[2] / np.pi

        albedo_diffuse = integrate_bins(share_cos, 30, 60, tol=1e-9, levels=6).sum()
        P1 = layered_params(1, direction, roughness=roughness, anisotropy=strength)
        a, b = _specular_albedo(GltfLayered._ggx(P1), wo)
        e_s = 0.04 * a[0] + b[0]  # ior 1.5: f0 = 0.04, specular weight 1
        assert abs(albedo_diffuse - (1 - e_s)) < 2e-4, (theta, phi, albedo_diffuse, 1 - e_s)
