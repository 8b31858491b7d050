"""The albedo tables (pathtracer/materials/albedo.py) against independent references, the
energy-conserving glTF dielectric (a white one reflects 1 at every angle and roughness), and the
layered glTF lobe (clearcoat, sheen over metallic-roughness with transmission): chi-square of
sampling, weight = f |cos| / p_sa, density() = sample's, reciprocity, white furnace <= 1."""
import dataclasses
import numpy as np
import pytest

from pathtracer.materials import albedo
from pathtracer.materials.registry import LOBES
from pathtracer.materials.gltf_layered import GltfLayered
from pathtracer.materials.gltf_base import GltfPBR, GltfTransmission
from pathtracer.materials.base import sample_in
from pathtracer.core.measures import Convention
from pathtracer.materials.registry import KIND_GLTF_LAYERED
from pathtracer.materials.params import Parameters

from tests.materials.test_lobes import _params, _wo, check_chi2, check_conventions, check_furnace, check_reciprocity, furnace

ANGLES = [0.0, 30.0, 60.0, 89.0]
BASE = {"albedo": (0.7, 0.5, 0.3), "roughness": 0.5}
LAYERED = {
    "coat": {**BASE, "clearcoat": 1.0, "clearcoat_roughness": 0.15, "roughness": 0.7},
    "sheen": {**BASE, "sheen_color": (0.9, 0.7, 0.5), "sheen_roughness": 0.4},
    "coat+sheen": {**BASE, "clearcoat": 0.7, "clearcoat_roughness": 0.3, "sheen_color": (1.0, 1.0, 1.0),
                   "sheen_roughness": 0.2, "metallic": 0.5, "roughness": 0.4},
    "coat+sheen-thin-transmission": {**BASE, "clearcoat": 0.5, "clearcoat_roughness": 0.2, "sheen_color": (0.5, 0.5, 0.8),
                                     "sheen_roughness": 0.5, "transmission": 0.8, "thin": 1.0},
    "coat+sheen-volume": {**BASE, "clearcoat": 0.8, "clearcoat_roughness": 0.25, "sheen_color": (0.6, 0.6, 0.6),
                          "sheen_roughness": 0.6, "transmission": 1.0, "thin": 0.0},
    "coat+sheen-volume-inside": {**BASE, "clearcoat": 0.8, "clearcoat_roughness": 0.25, "sheen_color": (0.6, 0.6, 0.6),
                                 "sheen_roughness": 0.6, "transmission": 1.0, "thin": 0.0, "_entering": False},
}
SIGNIFICANCE = 1 - 0.99 ** (1 / (len(ANGLES) * len(LAYERED)))  # Sidak: 1% for the whole family


# ------------------------------------------------------------------------------ albedo tables
def _midpoints(top, n):
    """Midpoint nodes and widths on (0, top): n uniform intervals and n/2 more in the last 0.1
    (where lobes seen at grazing angles lie: near the horizon and the mirror azimuth pi)."""
    edges = np.r_[np.linspace(0, top - 0.1, n + 1), np.linspace(top - 0.1, top, n // 2 + 1)[1:]]
    return (edges[1:] + edges[:-1]) / 2, np.diff(edges)


def _hemisphere(n):
    """Nodes (3, k) over theta_i in (0, pi/2) and phi_i in (0, pi) (the lobes are symmetric about
    the plane of wo), with weights 2 sin theta dtheta dphi, float64."""
    th, dth = _midpoints(np.pi / 2, n)
    ph, dph = _midpoints(np.pi, n)
    tt, pp = np.meshgrid(th, ph, indexing="ij")
    wi = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)]).reshape(3, -1)
    return wi, (2 * np.sin(tt) * np.outer(dth, dph)).ravel()


def _ggx_reference(mu, alpha, n=600):
    """(A, B): int F D G2 / (4 cos_o cos_i) cos_i d omega_i with F = f0 (1 - (1-c)^5) + (1-c)^5
    split in two, written out in float64 (no pathtracer code)."""
    wi, w = _hemisphere(n)
    wo = np.array([np.sqrt(1 - mu * mu), 0.0, mu])[:, None]
    h = wo + wi
    h /= np.linalg.norm(h, axis=0)
    c = (wo * h).sum(axis=0)
    a2 = alpha * alpha
    d = a2 / (np.pi * (h[2] ** 2 * (a2 - 1) + 1) ** 2)
    lam = lambda z: (np.sqrt(1 + a2 * (1 - z * z) / (z * z)) - 1) / 2  # noqa: E731
    lobe = d / (1 + lam(mu) + lam(wi[2])) / (4 * mu) * w
    m5 = (1 - c) ** 5
    return float(((1 - m5) * lobe).sum()), float((m5 * lobe).sum())


def _sheen_reference(mu, alpha, n=600):
    """int D_charlie V cos_i d omega_i with V = 1 / (4 (cos_i + cos_o - cos_i cos_o)), float64."""
    wi, w = _hemisphere(n)
    wo = np.array([np.sqrt(1 - mu * mu), 0.0, mu])[:, None]
    h = wo + wi
    hz = h[2] / np.linalg.norm(h, axis=0)
    d = (2 + 1 / alpha) * (1 - hz * hz) ** (0.5 / alpha) / (2 * np.pi)
    v = 1 / (4 * (wi[2] + mu - wi[2] * mu))
    return float((d * v * wi[2] * w).sum())


@pytest.mark.parametrize("alpha", [0.04, 0.2, 0.6, 1.0])
def test_ggx_table_matches_an_independent_quadrature(alpha):
    """E_spec = f0 A + B at f0 = 0.04 (the coat, a dielectric) and 1 (no Fresnel) against a
    (theta, phi) midpoint rule of the BRDF written out here, 89 degrees included."""
    for mu in (1.0, 0.7, 0.3, 0.1, 0.0175):
        a, b = albedo.ggx_albedo(np.float32([mu]), np.float32([alpha]))
        ref_a, ref_b = _ggx_reference(mu, alpha)
        for f0 in (0.04, 1.0):
            assert abs(f0 * a[0] + b[0] - (f0 * ref_a + ref_b)) < 2e-3, (mu, f0, f0 * a[0] + b[0], f0 * ref_a + ref_b)


@pytest.mark.parametrize("roughness", [0.0, 0.05, 0.1, 0.2])
def test_ggx_table_matches_monte_carlo_of_smooth_metals(roughness):
    """Near-mirror lobes, which a direction grid cannot resolve: a metal's directional albedo
    (metallic 1, base colour f0) is f0 A + B; its sampled weights' mean must agree."""
    for theta in (0.0, 60.0, 85.0, 89.0):
        mu, alpha = np.cos(np.radians(theta)), max(roughness ** 2, 1e-3)
        a, b = albedo.ggx_albedo(np.float32([mu]), np.float32([alpha]))
        for f0 in (0.04, 1.0):
            mean, err, _ = furnace(GltfPBR, {"albedo": (f0,) * 3, "metallic": 1.0, "roughness": roughness}, theta,
                                   n=200_000)
            assert abs(mean[0] - (f0 * a[0] + b[0])) < 5 * err[0] + 2e-3, (theta, f0, mean[0], f0 * a[0] + b[0])


@pytest.mark.parametrize("roughness", [0.07, 0.3, 0.6, 1.0])
def test_sheen_table_matches_an_independent_quadrature(roughness):
    alpha = roughness ** 2
    for mu in (1.0, 0.5, 0.1, 0.0175):
        reference = _sheen_reference(mu, alpha)
        e = albedo.sheen_albedo(np.float32([mu]), np.float32([alpha]))[0]
        assert abs(e - reference) < 2e-3 + 5e-3 * reference, (mu, e, reference)


def test_sheen_albedo_exceeds_one_at_grazing_angles_so_the_layer_caps_it():
    """The specification's simple sheen visibility gains energy near the horizon: the reason
    gltf_layered._sheen_reflection divides by max(1, E(mu_o), E(mu_i))."""
    assert _sheen_reference(0.0175, 0.07 ** 2) > 2.5
    assert albedo.sheen_albedo(np.float32([0.0175]), np.float32([0.07 ** 2]))[0] > 2.5


def test_averages_are_the_cosine_weighted_integrals_of_the_lookups():
    """E_avg(alpha) = 2 int E(mu) mu dmu of the very lookup (what makes the diffuse share's
    albedo exactly 1 - E_s(mu_o)), at node and off-node alphas."""
    mu = ((np.arange(200_000) + 0.5) / 200_000).astype(np.float32)
    for alpha in (1e-3, 0.0123, 0.09, 0.37, 1.0):
        a, b = albedo.ggx_albedo(mu, np.full(mu.shape, alpha, np.float32))
        a_avg, b_avg = albedo.ggx_albedo_average(np.float32([alpha]))
        assert abs(2 * np.mean(a.astype(np.float64) * mu) - a_avg[0]) < 2e-6
        assert abs(2 * np.mean(b.astype(np.float64) * mu) - b_avg[0]) < 2e-6


def test_tables_are_deterministic_and_cached():
    t = albedo.tables()
    assert t is albedo.tables()
    fresh = albedo._table(albedo._ggx_column, float(albedo.ALPHA_MIN))
    assert np.array_equal(fresh.values, t["ggx"].values) and np.array_equal(fresh.average, t["ggx"].average)


# ------------------------------------------------------------------------------ the energy fix
@pytest.mark.parametrize("extra", [{}, {"ior": 2.5}, {"spec_weight": 0.5}], ids=["ior1.5", "ior2.5", "specular0.5"])
@pytest.mark.parametrize("roughness", [0.0, 0.05, 0.1, 0.3, 0.6, 1.0])
def test_white_dielectric_reflects_exactly_what_it_receives(roughness, extra):
    """Issue 14: white base colour, metallic 0: the directional albedo is 1 at 0-89 degrees (the
    specification's fresnel_mix gave 1.36 at 89 degrees, roughness 0.3), up to the tables' error."""
    values = {"albedo": (1.0, 1.0, 1.0), "metallic": 0.0, "roughness": roughness, **extra}
    for theta in (0.0, 30.0, 60.0, 80.0, 89.0):
        mean, err, _ = furnace(GltfPBR, values, theta, n=200_000)
        assert np.all(np.abs(mean - 1) < 5 * err + 2.5e-3), (theta, mean, err)


@pytest.mark.parametrize("theta", [0.0, 60.0, 89.0])
def test_white_thin_transmission_and_coloured_specular_stay_below_one(theta):
    for lobe, values in ((GltfTransmission, {"transmission": 0.5, "thin": 1.0, "roughness": 0.3}),
                         (GltfPBR, {"spec_color": (1.0, 0.3, 0.1), "roughness": 0.2})):
        check_furnace(lobe, {**values, "albedo": (1.0, 1.0, 1.0)}, theta, quadrature=False)


# ------------------------------------------------------------------------------ GltfLayered
@pytest.mark.parametrize("theta", ANGLES)
@pytest.mark.parametrize("name", list(LAYERED))
def test_layered_chi2_sampling_matches_density(name, theta):
    """(Seeds of their own: test_bsdf's seed for 60 degrees gave the coat case p = 2.2e-4, a
    statistic 3.7 standard deviations high, while over 20 other seeds it had mean 796 and standard
    deviation 46 on 800 cells, as a chi-square distribution has.)"""
    check_chi2(GltfLayered, LAYERED[name], theta, SIGNIFICANCE, seed=7001)


@pytest.mark.parametrize("name", list(LAYERED))
def test_layered_weight_is_f_cos_over_p_sa_and_density_is_samples(name):
    check_conventions(GltfLayered, LAYERED[name])


@pytest.mark.parametrize("name", list(LAYERED))
def test_layered_reflection_is_reciprocal(name):
    check_reciprocity(GltfLayered, LAYERED[name])


WHITE = {
    "coat-over-white-dielectric": {"clearcoat": 1.0, "clearcoat_roughness": 0.3, "roughness": 0.5},
    "coat-over-metal": {"clearcoat": 1.0, "clearcoat_roughness": 0.4, "metallic": 1.0, "roughness": 0.3},
    "sheen-smoothest": {"sheen_color": (1.0, 1.0, 1.0), "sheen_roughness": 0.0, "roughness": 0.5},
    "sheen-rough": {"sheen_color": (1.0, 1.0, 1.0), "sheen_roughness": 1.0, "roughness": 0.8},
    "coat+sheen": {"clearcoat": 1.0, "clearcoat_roughness": 0.3, "sheen_color": (1.0, 1.0, 1.0),
                   "sheen_roughness": 0.5, "roughness": 0.4},
    "coat+sheen-thin-transmission": {"clearcoat": 1.0, "clearcoat_roughness": 0.3, "sheen_color": (1.0, 1.0, 1.0),
                                     "sheen_roughness": 0.5, "transmission": 1.0, "thin": 1.0, "roughness": 0.4},
    "coat+sheen-volume": {"clearcoat": 1.0, "clearcoat_roughness": 0.3, "sheen_color": (1.0, 1.0, 1.0),
                          "sheen_roughness": 0.5, "transmission": 0.7, "thin": 0.0, "roughness": 0.4},
}


@pytest.mark.parametrize("theta", [0.0, 30.0, 60.0, 80.0, 89.0])
@pytest.mark.parametrize("name", list(WHITE))
def test_layered_white_furnace_is_at_most_one(name, theta):
    """Every mixture with white colours returns <= 1 of what it receives (sampled), and the
    sampled albedo equals the quadrature of f |cos| where the lobes are wide enough for it."""
    values = {**WHITE[name], "albedo": (1.0, 1.0, 1.0)}
    check_furnace(GltfLayered, values, theta, quadrature=name != "sheen-smoothest" and theta < 89)


def test_layered_without_layers_is_the_transmission_lobe():
    """clearcoat 0 and sheen 0 on every lane: the same f, density and samples as GltfTransmission."""
    rng = np.random.default_rng(7)
    m = 20_000
    values = {"roughness": 0.4, "transmission": 0.6, "thin": 0.0, "metallic": 0.3}
    P = _params(GltfLayered, m, **values)
    Pt = Parameters(**{k: getattr(P, k) for k in GltfTransmission.columns})
    wo = _wo(50.0, m)
    entering = rng.random(m) < 0.5
    u = rng.random((3, m), dtype=np.float32)
    for conv in Convention.measures():
        a, b = sample_in(GltfLayered, P, wo, u, conv, entering), sample_in(GltfTransmission, Pt, wo, u, conv, entering)
        for x, y in zip(a, b):
            np.testing.assert_allclose(np.asarray(x, np.float64), np.asarray(y, np.float64), rtol=1e-6, atol=1e-7)
    wi = rng.normal(size=(3, m)).astype(np.float32)
    wi /= np.linalg.norm(wi, axis=0)
    np.testing.assert_allclose(GltfLayered.eval(P, wo, wi, entering), GltfTransmission.eval(Pt, wo, wi, entering), rtol=1e-6)


def test_coat_is_the_specification_layer_at_normal_incidence():
    """Seen and lit along the normal (v.h = n.v = 1) the coat is c F(1) D(1) G2 / 4 with F(1) = 0.04,
    over the base times 1 - c E_c(1), whichever Fresnel (v.h or n.v) weighs it."""
    m = 1
    P = _params(GltfLayered, m, clearcoat=0.6, clearcoat_roughness=0.3, albedo=(0.2, 0.2, 0.2), roughness=0.8)
    Pb = _params(GltfPBR, m, albedo=(0.2, 0.2, 0.2), roughness=0.8)
    n = np.float32([[0.0], [0.0], [1.0]])
    e = np.ones(m, bool)
    alpha = np.float32(0.09)
    a, b = albedo.ggx_albedo(np.float32([1.0]), np.float32([alpha]))
    coat = 0.6 * 0.04 * (alpha ** 2 / np.pi / alpha ** 4) / 4  # D(1) = 1 / (pi alpha^2), G2 = 1
    expected = coat + GltfPBR.eval(Pb, n, n, e) * (1 - 0.6 * (0.04 * a[0] + b[0]))
    np.testing.assert_allclose(GltfLayered.eval(P, n, n, e), expected, rtol=2e-5)


def test_layers_are_registered():
    assert LOBES[KIND_GLTF_LAYERED] is GltfLayered
    assert GltfLayered.transmits and GltfLayered.smooth


# ------------------------------------------------------------------------------ in the renderer
def _furnace_image(row, spp=32):
    """A convex box of one material under a uniform white background, seen whole: each camera ray
    reflects once and leaves, so a pixel on the box is its directional albedo (or emission)."""
    import pathtracer
    from tests.conftest import box_triangles, make_scene
    from tests.integrator.test_analytic import _camera
    scene = make_scene([(box_triangles((-1, -1, -1), (1, 1, 1), inward=False), row)])
    return pathtracer.render(scene, 32, 32, spp=spp, max_depth=2, background=(1, 1, 1), seed=3,
                             camera=_camera((2.5, 2.0, 4.0), (0, 0, 0))).image


def test_renderer_white_dielectric_box_vanishes_and_layers_render():
    """The lobes in the integrator: a white glTF dielectric box (roughness 0.3) has mean pixel 1
    (with the specification's fresnel_mix the lobe's albedo reached 1.35 at 89 degrees); a white coated, sheened, thin-transmitting layered box stays <= 1
    (an unlit box: tests/materials/test_unlit.py)."""
    white = _furnace_image({"kind": 3, "albedo": (1, 1, 1), "roughness": 0.3, "ior": 1.5})
    assert abs(white.mean() - 1) < 3e-3 and white.max() < 1.2
    layered = _furnace_image({"kind": KIND_GLTF_LAYERED, "albedo": (1, 1, 1), "roughness": 0.4, "clearcoat": 1.0,
                              "clearcoat_roughness": 0.3, "sheen_color": (1, 1, 1), "sheen_roughness": 0.5,
                              "transmission": 1.0, "thin": 1.0})
    assert layered.mean() < 1 and np.isfinite(layered).all()


@pytest.mark.parametrize("lobe", [GltfPBR, GltfTransmission, GltfLayered])
@pytest.mark.parametrize("values", [{}, {"spec_color": (1.0, 0.5, 0.2), "metallic": 0.6},
                                    {"clearcoat": 0.5, "sheen_color": (0.5, 0.5, 0.5), "sheen_roughness": 0.3},
                                    {"clearcoat": 0.8, "_coat_normal": (0.3, -0.2, 0.93)}])
def test_prepare_changes_no_value(lobe, values):
    """Lobe.prepare (the integrator's once-per-interaction lookups, and dropping an all-white
    spec_color) gives the same f, densities and samples, bit for bit, as the lobe without it."""
    rng = np.random.default_rng(17)
    m = 4096
    P = _params(lobe, m, **values, **({"transmission": 0.5} if lobe is not GltfPBR else {}))
    theta, phi = rng.uniform(0, 89, (2, m)) * np.float32([[1], [4]])
    wo = np.stack([np.sin(np.radians(theta)) * np.cos(np.radians(phi)), np.sin(np.radians(theta)) * np.sin(np.radians(phi)),
                   np.cos(np.radians(theta))]).astype(np.float32)
    u = rng.random((3, m), dtype=np.float32)
    entering = np.ones(m, bool)
    if "_coat_normal" in values and P.clearcoat is not None:  # the coat's own normal, as the integrator gives it
        n = np.float32(values["_coat_normal"]) / np.float32(np.linalg.norm(values["_coat_normal"]))
        P.coat_normal = np.repeat(n[:, None], m, axis=1)
    prepared = dataclasses.replace(P)
    lobe.prepare(prepared, wo)
    a, b = lobe.sample(P, wo, u, entering), lobe.sample(prepared, wo, u, entering)
    assert np.array_equal(a.wi, b.wi) and np.array_equal(a.f, b.f)
    for field in a.density._fields:
        assert np.array_equal(np.broadcast_to(getattr(a.density, field), (m,)), np.broadcast_to(getattr(b.density, field), (m,)))
    assert np.array_equal(lobe.eval(P, wo, a.wi, entering), lobe.eval(prepared, wo, a.wi, entering))


@pytest.mark.parametrize("prepare", [False, True])
@pytest.mark.parametrize("lobe", [GltfPBR, GltfTransmission, GltfLayered])
def test_specular_colour_tints_the_dielectric_reflection(lobe, prepare):
    """KHR_materials_specular's colour c tints f0 per channel: at normal incidence (h = n, F = f0)
    a black base reflects f0 c, so f's channels stand as c's do; prepare keeps a coloured c and
    drops only an all-white one (a dropped c once left every specular layer untinted)."""
    m, c = 64, (1.0, 0.3, 0.1)
    z = np.zeros((3, m), dtype=np.float32)
    z[2] = 1
    entering = np.ones(m, bool)
    for colour in (c, (1.0, 1.0, 1.0)):
        P = _params(lobe, m, albedo=(0.0, 0.0, 0.0), roughness=0.3, spec_color=colour)
        if prepare:
            lobe.prepare(P, z)
            assert (P.spec_color is not None) == (colour != (1.0, 1.0, 1.0))
        f = lobe.eval(P, z, z, entering)
        assert np.all(f[0] > 0)
        np.testing.assert_allclose(f[1] / f[0], colour[1], rtol=1e-5)
        np.testing.assert_allclose(f[2] / f[0], colour[2], rtol=1e-5)
