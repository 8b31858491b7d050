"""Every non-delta lobe: chi-square of its sampling against its density at several incident angles
(grazing included), consistency of sample/eval/density across the three conventions, reciprocity,
energy; delta lobes: Fresnel and the smooth dielectric's energy split. Directions and colours are
(3, m) component-major, as the lobes take them."""
import numpy as np
import pytest

from pathtracer.materials.specular import Dielectric, Mirror
from pathtracer.materials.diffuse import Diffuse
from pathtracer.materials.gltf_base import GltfPBR, GltfTransmission
from pathtracer.materials.phong import Phong
from pathtracer.materials.base import density_in, sample_in
from pathtracer.materials.fresnel import fresnel_dielectric, schlick
from pathtracer.core.measures import Convention
from pathtracer.materials.params import Parameters

from tests.conftest import chi2_test

N = 400_000
ANGLES = [0.0, 30.0, 60.0, 89.0]


def _params(lobe, m, **values):
    """The lobe's per-lane columns: (m,) scalars, (3, m) colours."""
    defaults = {"albedo": (0.7, 0.5, 0.3), "specular": (0.25, 0.25, 0.25), "metallic": 0.0,
                "roughness": 0.5, "ior": 1.5, "exponent": 10.0, "transmission": 0.0, "thin": 1.0,
                "spec_weight": 1.0, "spec_color": (1.0, 1.0, 1.0), "clearcoat": 0.0, "clearcoat_roughness": 0.0,
                "sheen_color": (0.0, 0.0, 0.0), "sheen_roughness": 0.0, "anisotropy": 0.0,
                "dt_color": (1.0, 1.0, 1.0)}
    values = {k: v for k, v in values.items() if not k.startswith("_")}
    defaults.update(values)
    P = {}
    optional = tuple(c for group in getattr(lobe, "optional", ()) if group[0] in values for c in group)
    for name in lobe.columns + optional:  # an optional group when its first column is given
        v = np.asarray(defaults[name], dtype=np.float32)
        P[name] = np.broadcast_to(v[..., None], v.shape + (m,)).copy()
    return Parameters(**P)


def _wo(theta_deg, m):
    """(3, m): the outgoing direction theta_deg from the normal, in the xz plane."""
    t = np.radians(theta_deg)
    return np.repeat(np.array([[np.sin(t)], [0.0], [np.cos(t)]], np.float32), m, axis=1)


def _expected_counts(lobe, values, theta, n_cos, n_phi, sub_z=96, sub_phi=48, z_min=0.0, entering=True):
    """Probability of each (cos theta, phi) bin, z from z_min to 1: p_sa integrated with
    d omega = dz dphi. Inside a bin, z = edge + dz (1 - cos(pi t)) / 2 puts the nodes close to
    both edges, the horizon (GGX at grazing incidence peaks there) and the pole (narrow lobes at
    normal incidence); a plain midpoint rule misses such peaks by 10% or more. Likewise
    phi = edge -+ dphi t^2 towards the edge nearer pi, the mirror azimuth (wo is at phi = 0),
    where narrow lobes at grazing incidence peak (roughness 0.15 at 89 degrees: uniform nodes
    missed 40% of the two bins beside it)."""
    t = (np.arange(sub_z) + 0.5) / sub_z
    dz = (1.0 - z_min) / n_cos
    lower = z_min + np.arange(n_cos) * dz
    z = lower[:, None] + dz * (1 - np.cos(np.pi * t[None, :])) / 2  # (n_cos, sub_z)
    jac = (dz * np.pi / 2 * np.sin(np.pi * t) / sub_z)[None, :].repeat(n_cos, axis=0)
    dphi = 2 * np.pi / n_phi
    low_phi = np.arange(n_phi)[:, None] * dphi
    t_phi = (np.arange(sub_phi) + 0.5) / sub_phi
    ph = np.where(low_phi < np.pi, low_phi + dphi - dphi * t_phi ** 2, low_phi + dphi * t_phi ** 2)  # (n_phi, sub_phi)
    jac_phi = 2 * t_phi * dphi / sub_phi
    zz, pp = np.meshgrid(z.ravel(), ph.ravel(), indexing="ij")
    s = np.sqrt(1 - zz ** 2)
    dirs = np.stack([s * np.cos(pp), s * np.sin(pp), zz]).reshape(3, -1).astype(np.float32)
    m = dirs.shape[1]
    P = _params(lobe, m, **values)
    pdf = density_in(lobe, P, _wo(theta, m), dirs, Convention.SOLID_ANGLE, np.full(m, entering))
    pdf = pdf.astype(np.float64).reshape(n_cos, sub_z, n_phi, sub_phi)
    weights = jac[:, :, None, None] * jac_phi[None, None, None, :]
    return (pdf * weights).sum(axis=(1, 3))


CASES = [
    (Diffuse, {}),
    (GltfPBR, {"roughness": 0.3}), (GltfPBR, {"roughness": 0.7, "metallic": 1.0}),
    (GltfPBR, {"roughness": 1.0, "metallic": 0.5}), (GltfPBR, {"roughness": 0.5, "ior": 2.5}),
    (GltfPBR, {"roughness": 0.4, "spec_weight": 0.5, "spec_color": (1.0, 0.5, 0.2)}),
    (GltfPBR, {"roughness": 0.15, "metallic": 1.0}),  # narrow: at 89 degrees a few milliradians wide in phi
    (Phong, {"exponent": 2.0}), (Phong, {"exponent": 30.0, "specular": (0.6, 0.6, 0.6), "albedo": (0.1, 0.1, 0.1)}),
    (GltfTransmission, {"roughness": 0.4, "transmission": 1.0, "thin": 1.0}),
    (GltfTransmission, {"roughness": 0.5, "transmission": 0.6, "thin": 0.0}),
    (GltfTransmission, {"roughness": 0.5, "transmission": 1.0, "thin": 0.0, "_entering": False}),
]
# Sidak correction: a 1% chance that any of the chi-square tests below fails by chance
SIGNIFICANCE = 1 - 0.99 ** (1 / (len(ANGLES) * len(CASES)))
IDS = [f"{lobe.__name__}-{'-'.join(f'{k}{v}' for k, v in p.items())}" for lobe, p in CASES]


@pytest.mark.parametrize("theta", ANGLES)
@pytest.mark.parametrize("lobe, values", CASES, ids=IDS)
def test_chi2_sampling_matches_density(lobe, values, theta):
    check_chi2(lobe, values, theta, SIGNIFICANCE)


def check_chi2(lobe, values, theta, significance, seed=1):
    """Chi-square of the lobe's sampled directions against its density, (cos theta, phi) bins."""
    rng = np.random.default_rng(int(theta * 10) + seed)
    P = _params(lobe, N, **values)
    wo = _wo(theta, N)
    u = rng.random((3, N), dtype=np.float32)
    entering = values.get("_entering", True)
    wi, weight, density, delta = sample_in(lobe, P, wo, u, Convention.SOLID_ANGLE, np.full(N, entering))
    assert not delta.any()
    z_min = -1.0 if getattr(lobe, "transmits", False) else 0.0
    valid = (weight.max(axis=0) > 0) & (wi[2] != 0)
    wi = wi[:, valid]
    n_cos, n_phi = (40 if z_min < 0 else 20), 40
    phi = np.mod(np.arctan2(wi[1], wi[0]), 2 * np.pi)
    i = np.clip(((wi[2] - z_min) / (1 - z_min) * n_cos).astype(int), 0, n_cos - 1)
    j = np.minimum((phi / (2 * np.pi) * n_phi).astype(int), n_phi - 1)
    observed = np.bincount(i * n_phi + j, minlength=n_cos * n_phi)
    expected = _expected_counts(lobe, values, theta, n_cos, n_phi, z_min=z_min, entering=entering) * N
    # the sampler may lose mass below the horizon: compare the mass it puts above, with that total
    assert observed.sum() <= N
    p, dof = chi2_test(observed, expected * observed.sum() / max(expected.sum(), 1e-300))
    assert p > significance, (p, dof)
    # mass lost below the horizon must equal what the density misses (within 1%)
    assert abs(observed.sum() / N - expected.sum() / N) < 0.01


@pytest.mark.parametrize("lobe, values", CASES, ids=IDS)
def test_sample_eval_density_agree_in_every_convention(lobe, values):
    check_conventions(lobe, values)


def check_conventions(lobe, values):
    """sample's directions, weights (f |cos| / p_sa) and densities agree in every convention, and
    density() reports what sample() reported."""
    rng = np.random.default_rng(3)
    m = 20_000
    P = _params(lobe, m, **values)
    theta = rng.uniform(0, 89.5, m)
    wo = np.stack([np.sin(np.radians(theta)), 0 * theta, np.cos(np.radians(theta))]).astype(np.float32)
    u = rng.random((3, m), dtype=np.float32)
    results = {}
    for conv in Convention.measures():
        wi, weight, density, _ = sample_in(lobe, P, wo, u, conv, np.ones(m, bool))
        results[conv] = (wi, weight, density)
    wi = results[Convention.PROJECTED][0]
    for conv in Convention.measures():
        assert np.array_equal(results[conv][0], wi)  # the direction does not depend on the convention
    ok = (wi[2] > 1e-3) & (results[Convention.PROJECTED][2] > 0)
    sa, proj, rec = (results[c][2][ok].astype(np.float64) for c in (Convention.SOLID_ANGLE, Convention.PROJECTED, Convention.RECIPROCAL))
    np.testing.assert_allclose(proj, sa / wi[2, ok], rtol=2e-4)
    np.testing.assert_allclose(rec * proj, 1.0, rtol=2e-5)
    f = lobe.eval(P, wo, wi, np.ones(m, bool))[:, ok].astype(np.float64)
    # a component may produce a direction on the side it does not serve (a transmission sample
    # mirrored above the surface): such samples are discarded with weight 0, and the mixture
    # density leaves them out, so only kept samples must satisfy weight = f |cos| / p_sa
    kept = results[Convention.PROJECTED][1][:, ok].max(axis=0) > 0
    if not getattr(lobe, "transmits", False):
        assert kept.all()
    for conv in Convention.measures():
        w = results[conv][1][:, ok]
        np.testing.assert_allclose(w[:, kept], (f * wi[2, ok] / sa)[:, kept], rtol=5e-4, atol=1e-7)
        assert np.all(np.isfinite(results[conv][1])) and np.all(results[conv][1] >= 0)
    # density() reports what sample() reported
    for conv in Convention.measures():
        np.testing.assert_allclose(density_in(lobe, P, wo, wi, conv, np.ones(m, bool))[ok], results[conv][2][ok], rtol=1e-5)


@pytest.mark.parametrize("lobe, values", CASES, ids=IDS)
def test_reciprocity(lobe, values):
    check_reciprocity(lobe, values)


def check_reciprocity(lobe, values):
    """f(a, b) = f(b, a) for directions a, b above the surface."""
    rng = np.random.default_rng(4)
    m = 5000
    P = _params(lobe, m, **values)
    a = rng.normal(size=(3, m)).astype(np.float32)
    b = rng.normal(size=(3, m)).astype(np.float32)
    a[2], b[2] = np.abs(a[2]), np.abs(b[2])
    a /= np.linalg.norm(a, axis=0)
    b /= np.linalg.norm(b, axis=0)
    e = np.ones(m, bool)
    np.testing.assert_allclose(lobe.eval(P, a, b, e), lobe.eval(P, b, a, e), rtol=1e-4, atol=1e-6)


def _refined_midpoints(top, n, fine):
    """Midpoints and widths of n uniform intervals on (0, top) and n/2 more within fine = (lo, hi)."""
    edges = np.linspace(0, top, n + 1)
    edges = np.union1d(edges, np.linspace(max(fine[0], 0), min(fine[1], top), n // 2 + 1))
    return (edges[1:] + edges[:-1]) / 2, np.diff(edges)


def _albedo_quadrature(lobe, P1, theta, n=600, entering=True):
    """Directional albedo: f |cos| integrated over the hemisphere, or the sphere for lobes that
    transmit, by the midpoint rule in (theta, phi), d omega = sin theta d theta d phi (nodes
    dense at the poles, where lobes at normal incidence peak, and within 0.1 of the horizon and
    of the mirror azimuth pi, where narrow lobes at grazing incidence lie)."""
    top = np.pi if getattr(lobe, "transmits", False) else np.pi / 2
    th, dth = _refined_midpoints(top, n, (np.pi / 2 - 0.1, np.pi / 2 + 0.1))
    ph, dph = _refined_midpoints(2 * np.pi, 2 * n, (np.pi - 0.1, np.pi + 0.1))
    tt, pp = np.meshgrid(th, ph, indexing="ij")
    dirs = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)]).reshape(3, -1)
    w = (np.sin(tt) * np.outer(dth, dph)).reshape(-1)
    dirs = dirs.astype(np.float32)
    m = dirs.shape[1]
    P = P1.map(lambda v: np.broadcast_to(v[..., :1], v.shape[:-1] + (m,)).copy())
    f = lobe.eval(P, _wo(theta, m), dirs, np.full(m, entering)).astype(np.float64)
    return (f * (np.abs(dirs[2]) * w)).sum(axis=1)


@pytest.mark.parametrize("theta", ANGLES)
@pytest.mark.parametrize("lobe, values", CASES, ids=IDS)
def test_no_lobe_returns_more_than_it_receives(lobe, values, theta):
    """Furnace per lobe: with white parameters the mean weight (directional albedo) is <= 1 and
    equals the quadrature of f |cos|. The glTF lobes included: their diffuse layer is scaled by the
    specular layer's albedo (gltf_base._diffuse_share), where the specification's fresnel_mix gained
    up to 36% at grazing angles (KhronosGroup/glTF#1853, issue 14)."""
    white = dict(values)
    white.update({"albedo": (1, 1, 1)})
    if lobe is Phong:  # Kd + Ks <= 1 is the MTL energy condition
        white.update({"albedo": (0.5, 0.5, 0.5), "specular": (0.5, 0.5, 0.5)})
    check_furnace(lobe, white, theta, quadrature=True)


def furnace(lobe, values, theta, n=N, seed=5):
    """(mean, standard error) (3,) of the projected-measure weights at theta: the directional albedo."""
    rng = np.random.default_rng(seed)
    P = _params(lobe, n, **values)
    u = rng.random((3, n), dtype=np.float32)
    entering = values.get("_entering", True)
    _, weight, _, _ = sample_in(lobe, P, _wo(theta, n), u, Convention.PROJECTED, np.full(n, entering))
    weight = weight.astype(np.float64)  # a float32 sum of 4e5 terms drifts by 1e-4
    return weight.mean(axis=1), weight.std(axis=1) / np.sqrt(n), P


def check_furnace(lobe, values, theta, quadrature: bool):
    """The directional albedo (sampled) is <= 1 (refraction out of a denser medium raises radiance
    by eta^2, radiance / eta^2 is what is conserved: the bound seen from inside a volume is
    ior^2), and equals the quadrature of f |cos| if asked."""
    mean, err, P = furnace(lobe, values, theta)
    entering = values.get("_entering", True)
    if quadrature:
        reference = _albedo_quadrature(lobe, P, theta, entering=entering)
        assert np.all(np.abs(mean - reference) < 5 * err + 2e-3 * reference), (mean, reference, err)
    inside = getattr(lobe, "transmits", False) and not entering and not values.get("thin", 1)
    bound = values.get("ior", 1.5) ** 2 if inside else 1.0
    assert np.all(mean <= bound * (1 + 4 * err)), (mean, err)
    return mean, err


def test_fresnel_against_analytic_values():
    f, _ = fresnel_dielectric(np.float32([1.0]), np.float32([1.5]))
    assert f[0] == pytest.approx(0.04, rel=1e-6)  # ((1.5-1)/(1.5+1))^2
    # Brewster angle: r_p = 0, F = r_s^2 / 2
    tb = np.arctan(1.5)
    f, cos_t = fresnel_dielectric(np.float32([np.cos(tb)]), np.float32([1.5]))
    r_s = (np.cos(tb) - 1.5 * cos_t[0]) / (np.cos(tb) + 1.5 * cos_t[0])
    assert f[0] == pytest.approx(0.5 * r_s ** 2, rel=1e-5)
    # total internal reflection beyond the critical angle from the dense side
    crit = np.arcsin(1 / 1.5)
    f, cos_t = fresnel_dielectric(np.float32([np.cos(crit + 0.01), np.cos(crit - 0.01)]), np.float32([1 / 1.5] * 2))
    assert f[0] == 1.0 and cos_t[0] == 0.0 and f[1] < 1.0
    assert fresnel_dielectric(np.float32([0.0]), np.float32([1.5]))[0][0] == 1.0  # grazing
    np.testing.assert_allclose(schlick(np.float32([0.04]), np.float32([0.0])), [1.0])


@pytest.mark.parametrize("entering", [True, False])
def test_smooth_dielectric_splits_energy_by_fresnel(entering):
    m = 200_000
    rng = np.random.default_rng(6)
    P = _params(Dielectric, m, specular=(1, 1, 1), ior=1.5)
    wo = _wo(40.0, m)
    wi, weight, density, delta = sample_in(Dielectric, P, wo, rng.random((3, m), dtype=np.float32),
                                           Convention.PROJECTED, np.full(m, entering))
    assert delta.all()
    eta = 1.5 if entering else 1 / 1.5
    f, cos_t = fresnel_dielectric(np.float32([np.cos(np.radians(40))]), np.float32([eta]))
    reflected = wi[2] > 0
    assert abs(reflected.mean() - f[0]) < 4 * np.sqrt(f[0] * (1 - f[0]) / m)
    np.testing.assert_allclose(np.linalg.norm(wi, axis=0), 1, atol=1e-6)
    if f[0] < 1:  # Snell: eta sin t = sin i, and radiance scales by 1/eta^2
        t = wi[:, ~reflected]
        np.testing.assert_allclose(eta * np.hypot(t[0], t[1]), np.sin(np.radians(40)), rtol=1e-5)
        np.testing.assert_allclose(weight[:, ~reflected], 1 / eta ** 2, rtol=1e-6)


def test_mirror_reflects():
    m = 10
    P = _params(Mirror, m, specular=(0.9, 0.8, 0.7))
    wo = _wo(30.0, m)
    wi, weight, density, delta = sample_in(Mirror, P, wo, np.zeros((3, m), np.float32), Convention.PROJECTED, None)
    np.testing.assert_allclose(wi, wo * np.float32([[-1], [-1], [1]]))
    np.testing.assert_allclose(weight, np.repeat(np.float32([[0.9], [0.8], [0.7]]), m, axis=1))
    assert delta.all()


def test_density_conversions_are_one_formula_per_measure():
    """measures.density_in: p_sa = sa + (q |cos|) proj, p_proj = sa / |cos| + q proj, 1 / p_proj;
    0 outside `valid`, and 0 where a solid-angle part divided by a grazing cosine overflows."""
    from pathtracer.core.measures import Density, density_in as convert
    rng = np.random.default_rng(3)
    m = 10_000
    sa, q = rng.random(m, dtype=np.float32), rng.random(m, dtype=np.float32)
    cos = (rng.random(m, dtype=np.float32) * 2 - 1).astype(np.float32)
    cos[:3] = 0, np.float32(1e-45), np.float32(-1e-45)  # grazing directions: sa / cos overflows
    valid = rng.random(m) < 0.9
    d = Density(sa=sa, proj=np.float32(1 / np.pi), q=q, valid=valid)
    p_sa = convert(d, cos, Convention.SOLID_ANGLE)
    p_proj = convert(d, cos, Convention.PROJECTED)
    inv = convert(d, cos, Convention.RECIPROCAL)
    c64, sa64, q64 = np.abs(cos.astype(np.float64)), sa.astype(np.float64), q.astype(np.float64)
    ok = valid & (c64 > 1e-30)
    np.testing.assert_allclose(p_sa[ok], (sa64 + q64 * c64 / np.pi)[ok], rtol=2e-7)
    np.testing.assert_allclose(p_proj[ok], (sa64[ok] / c64[ok] + q64[ok] / np.pi), rtol=3e-7)
    np.testing.assert_allclose(inv[ok], 1 / p_proj[ok].astype(np.float64), rtol=1e-7)
    assert (p_sa[~valid] == 0).all() and (p_proj[~valid] == 0).all() and (inv[~valid] == 0).all()
    assert np.isfinite(p_proj).all() and np.isfinite(inv).all() and (p_proj[:3][valid[:3]] == 0).all()
    # a lobe with one part: the Lambertian p_perp = 1/pi exactly, its p_sa = |cos|/pi
    lam = Density(proj=np.float32(1 / np.pi))
    assert (convert(lam, cos, Convention.PROJECTED) == np.float32(1 / np.pi)).all()
    assert (convert(lam, cos, Convention.SOLID_ANGLE) == np.abs(cos) * np.float32(1 / np.pi)).all()
    assert (convert(lam, cos, Convention.RECIPROCAL) == np.float32(np.pi)).all()
