"""Chi-square tests of every sampling routine against the density it reports. Directions, points
and colours are (3, m) component-major, as the renderer holds them."""
import numpy as np
import pytest

from pathtracer.materials.diffuse import Diffuse
from pathtracer.materials.params import Parameters
from pathtracer.materials.base import density_in, sample_in
from pathtracer.integrator.lights import EmitterTable
from pathtracer.core.measures import Convention
from pathtracer.core.vector import INV_PI, orthonormal_basis
from pathtracer.core.warps import square_to_cosine_hemisphere, square_to_uniform_triangle, uniform_triangle_pdf_area

from tests.conftest import chi2_test, make_scene

N = 1_000_000
SIGNIFICANCE = 0.01


def test_cosine_hemisphere_chi2():
    rng = np.random.default_rng(1)
    u = rng.random((2, N), dtype=np.float32)
    x, y, z = square_to_cosine_hemisphere(u[0], u[1])
    # Bins uniform in (cos theta, phi): not the parametrisation the warp uses.
    n_cos, n_phi = 40, 80
    phi = np.mod(np.arctan2(y, x), 2 * np.pi)
    i = np.minimum((z * n_cos).astype(int), n_cos - 1)
    j = np.minimum((phi / (2 * np.pi) * n_phi).astype(int), n_phi - 1)
    observed = np.bincount(i * n_phi + j, minlength=n_cos * n_phi)
    # P(bin) = integral of cos/pi over the bin = (dphi / pi) * (z1^2 - z0^2) / 2
    z_edges = np.linspace(0, 1, n_cos + 1)
    p_cos = (z_edges[1:] ** 2 - z_edges[:-1] ** 2) / 2
    expected = np.outer(p_cos, np.full(n_phi, 2 * np.pi / n_phi / np.pi)) * N
    p, dof = chi2_test(observed, expected)
    assert dof > 1000
    assert p > SIGNIFICANCE, p


def test_uniform_triangle_chi2_against_its_density():
    """square_to_uniform_triangle against its twin uniform_triangle_pdf_area on the triangle
    (0, 0), (1, 0), (0, 1): the point is (b1, b2); a 40 x 40 grid of cells, those on the diagonal
    exactly half inside, expected count = N pdf_area x (cell area inside)."""
    rng = np.random.default_rng(4)
    u = rng.random((2, N), dtype=np.float32)
    b1, b2 = square_to_uniform_triangle(u[0], u[1])
    assert np.all((b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1 + 1e-6))
    n = 40
    i, j = np.minimum((b1 * n).astype(int), n - 1), np.minimum((b2 * n).astype(int), n - 1)
    observed = np.bincount(i * n + j, minlength=n * n)
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    inside = np.where(ii + jj < n - 1, 1.0, np.where(ii + jj == n - 1, 0.5, 0.0))
    expected = (N * float(uniform_triangle_pdf_area(np.float32(0.5))) * inside / n ** 2).ravel()
    p, dof = chi2_test(observed, expected)
    assert dof > 500
    assert p > SIGNIFICANCE, p


def test_cosine_hemisphere_unit_and_above():
    rng = np.random.default_rng(2)
    u = rng.random((2, 100_000), dtype=np.float32)
    x, y, z = square_to_cosine_hemisphere(u[0], u[1])
    assert np.all(z >= 0)
    np.testing.assert_allclose(x * x + y * y + z * z, 1.0, atol=1e-6)


def test_diffuse_densities_agree_across_conventions():
    """p_proj = p_sa / cos and reciprocal = 1 / p_proj for the Lambertian lobe."""
    cos = np.linspace(0.01, 1, 100, dtype=np.float32)
    wi = np.stack([np.sqrt(1 - cos * cos), 0 * cos, cos])
    sa = density_in(Diffuse, {}, None, wi, Convention.SOLID_ANGLE)
    proj = density_in(Diffuse, {}, None, wi, Convention.PROJECTED)
    rec = density_in(Diffuse, {}, None, wi, Convention.RECIPROCAL)
    np.testing.assert_allclose(proj, sa / cos, rtol=1e-6)
    np.testing.assert_allclose(rec * proj, 1.0, rtol=1e-6)
    assert np.all(proj == INV_PI)


def test_diffuse_projected_weight_is_exactly_the_albedo():
    rng = np.random.default_rng(3)
    albedo = rng.random((3, 10_000), dtype=np.float32)
    u = rng.random((2, 10_000), dtype=np.float32)
    _, weight, density, delta = sample_in(Diffuse, Parameters(albedo=albedo), None, u, Convention.PROJECTED)
    assert np.array_equal(weight, albedo) and not delta.any()
    for convention in (Convention.SOLID_ANGLE, Convention.RECIPROCAL):
        _, weight, _, _ = sample_in(Diffuse, Parameters(albedo=albedo), None, u, convention)
        np.testing.assert_allclose(weight, albedo, rtol=2e-6)


def test_orthonormal_basis():
    rng = np.random.default_rng(4)
    n = rng.normal(size=(3, 10_000)).astype(np.float32)
    n[:, :5] = np.float32([[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, -1, 0], [1e-8, 0, -1]]).T
    n /= np.linalg.norm(n, axis=0)
    t, b = orthonormal_basis(n)
    for a, c in ((t, b), (t, n), (b, n)):
        np.testing.assert_allclose(np.sum(a * c, axis=0), 0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(t, axis=0), 1, atol=1e-6)
    np.testing.assert_allclose(np.cross(t, b, axis=0), n, atol=1e-5)


@pytest.mark.parametrize("reuse", [False, True], ids=["independent", "reused-remainder"])
def test_emitter_point_sampling_chi2(reuse):
    """Triangles are picked in proportion to area * Le, points uniformly on each: also when the
    point's first number is the remainder of the choice (stratified pairs)."""
    tris = [
        [[0, 0, 0], [2, 0, 0], [0, 1, 0]],     # area 1, Le 1
        [[5, 0, 0], [6, 0, 0], [5, 3, 0]],     # area 1.5, Le 2
        [[0, 5, 0], [0.5, 5, 0], [0, 5.5, 0]],  # area 0.125, Le 4
    ]
    groups = [([tris[0]], {"emission": (1, 1, 1)}), ([tris[1]], {"emission": (2, 2, 2)}),
              ([tris[2]], {"emission": (4, 4, 4)}), ([[[9, 9, 9], [10, 9, 9], [9, 10, 9]]], {})]
    scene = make_scene(groups)
    table = EmitterTable(scene)
    rng = np.random.default_rng(5)
    u = rng.random((3, N), dtype=np.float32)
    point, normal, pdf_area, le, _, _ = table.sample(u[0], u[1], u[2], u[1] if reuse else None)
    prim = table.sample_prim(u[0])
    grid = 8
    observed = np.zeros((table.count, grid * grid))
    expected = np.zeros_like(observed)
    weight = scene.area[table.index] * scene.materials.emission[scene.material[table.index], 0]
    for slot, tri in enumerate(table.index):
        sel = prim == tri
        v0, e1, e2 = (a[tri].astype(np.float64) for a in (scene.v0, scene.e1, scene.e2))
        d = point[:, sel].astype(np.float64) - v0[:, None]
        # barycentrics from the 2x2 normal equations
        g = np.array([[e1 @ e1, e1 @ e2], [e1 @ e2, e2 @ e2]])
        b1, b2 = np.linalg.solve(g, np.stack([e1 @ d, e2 @ d]))
        i = np.clip((b1 * grid).astype(int), 0, grid - 1)
        j = np.clip((b2 * grid).astype(int), 0, grid - 1)
        upper = (b1 * grid - i) + (b2 * grid - j) > 1
        # cells (i, j) with i + j < grid - 1 have a lower and an upper triangle
        cell = np.where(i + j >= grid - 1, i * grid + j, np.where(upper, grid * grid - 1 - (i * grid + j), i * grid + j))
        observed[slot] = np.bincount(cell, minlength=grid * grid)
        expected[slot] = N * weight[slot] / weight.sum() / (grid * grid)
        # reported density: P(triangle) / area
        np.testing.assert_allclose(pdf_area[sel], weight[slot] / weight.sum() / scene.area[tri], rtol=1e-5)
    p, dof = chi2_test(observed, expected)
    assert dof > 150
    assert p > SIGNIFICANCE, p
    assert np.all(prim != 3)


# ---- low-discrepancy sampler ------------------------------------------------------------------
from pathtracer.core.sobol import SOBOL2, SobolSampler, owen_scramble, reverse_bits, sobol1_reversed  # noqa: E402


def _sobol1_reference(i: int) -> int:
    """Second Sobol dimension from its direction numbers v_0 = 2^31, v_j = v_(j-1) ^ (v_(j-1) >> 1)."""
    v, acc = 1 << 31, 0
    for bit in range(32):
        if i >> bit & 1:
            acc ^= v
        v ^= v >> 1
    return acc


def test_bit_reversal_and_second_sobol_dimension_are_exact():
    rng = np.random.default_rng(0)
    idx = np.concatenate([np.arange(256), rng.integers(0, 2 ** 32, 2000)]).astype(np.uint32)
    assert [int(r) for r in reverse_bits(idx)] == [int(f"{int(i):032b}"[::-1], 2) for i in idx]
    assert [int(x) for x in reverse_bits(sobol1_reversed(idx))] == [_sobol1_reference(int(i)) for i in idx]


def _is_net(u0, u1) -> bool:
    """Every elementary interval of area 1/n (n = len, a power of two) holds exactly one point."""
    n = len(u0)
    m = n.bit_length() - 1
    for a in range(m + 1):
        cols, rows = 2 ** a, n // 2 ** a
        cells = np.floor(u0 * cols).astype(np.int64) * rows + np.floor(u1 * rows).astype(np.int64)
        if len(np.unique(cells)) != n:
            return False
    return True


def test_sobol_pairs_are_nets_in_every_aligned_block():
    """Samples 0-63 of a pixel, and 16-31 of it (progressive), are (0,m,2)-nets in every pair."""
    for pixel in (0, 7, 123456):
        s = SobolSampler(np.full(64, pixel), np.arange(64), seed=5)
        for d in range(5):
            u0, u1 = s.pair(d)
            assert u0.dtype == np.float32 and 0 <= u0.min() and u0.max() < 1 and u1.max() < 1
            assert _is_net(u0, u1) and _is_net(u0[16:32], u1[16:32]) and _is_net(u0[:4], u1[:4])


def test_sobol_pairs_are_uniform_and_independent_across_pixels_and_pairs_chi2():
    """One sample of 2^16 pixels: each pair uniform on the square (16x16 cells), and the first
    coordinates of two different pairs jointly uniform (no correlation between dimensions)."""
    n = 1 << 16
    s = SobolSampler(np.arange(n), np.full(n, 3), seed=11)
    for d in (0, 1, 4):
        assert _uniform_square_p(*s.pair(d), 16) > 1e-3, d
    assert _uniform_square_p(s.pair(1)[0], s.pair(2)[0], 16) > 1e-3
    # and within one pixel, across its samples: pairs 1 and 2 of 4096 samples
    s = SobolSampler(np.full(4096, 9), np.arange(4096), seed=11)
    assert _uniform_square_p(s.pair(1)[0], s.pair(2)[0], 8) > 1e-3


def _uniform_square_p(a, b, bins: int) -> float:
    """The chi-square p-value of points (a, b) against the uniform density on the unit square."""
    observed, _, _ = np.histogram2d(a, b, bins=bins, range=[[0, 1], [0, 1]])
    return chi2_test(observed.ravel(), np.full(bins * bins, len(a) / bins ** 2))[0]


def test_emitter_choice_is_the_inverse_cdf_for_small_large_and_skewed_tables():
    """The comparison count (<= 8 emitters) and the guide table pick exactly the rows a binary
    search of the float32 cdf picks, at u = 0, just below 1 and in between."""
    rng = np.random.default_rng(8)
    u = rng.random(50_000, dtype=np.float32)
    u[:3] = [0.0, 1 - 2 ** -24, 0.5]
    for weights in (rng.random(1), rng.random(5), rng.random(300), rng.random(70_000),
                    np.r_[1e6, np.full(20_000, 1e-3)], rng.random(3000) ** 30):
        tris = [[[i, 0, 0], [i + 1, 0, 0], [i, 1, 0]] for i in range(len(weights))]
        groups = [([t], {"emission": (w, w, w)}) for t, w in zip(tris, weights)] if len(weights) < 400 else None
        if groups is None:  # large tables: set the cdf directly, the choice only reads it
            table = EmitterTable.__new__(EmitterTable)
            cdf = np.cumsum(weights) / weights.sum()
            cdf[-1] = 1.0
            table.count, table.cdf, table.cdf32, table._guide = len(weights), cdf, cdf.astype(np.float32), None
            table.index = np.arange(len(weights))
        else:
            table = EmitterTable(make_scene(groups))
        expected = np.minimum(np.searchsorted(table.cdf32, u, side="right"), table.count - 1)
        assert np.array_equal(table.sample_prim(u), table.index[expected])


def test_sobol_replicates_are_nets_each_and_differ():
    """With two replicates, the even- and the odd-numbered samples of a pixel are each a
    (0,m,2)-net (their own scrambled sequence), and the two sequences are not the same points."""
    s = SobolSampler(np.full(64, 17), np.arange(64), seed=4, replicates=2)
    for d in range(3):
        u0, u1 = s.pair(d)
        assert _is_net(u0[0::2], u1[0::2]) and _is_net(u0[1::2], u1[1::2])
        assert not np.array_equal(np.sort(u0[0::2]), np.sort(u0[1::2]))


def _is_t_net(points, t: int) -> bool:
    """points (s, n) in [0, 1), n = 2^m: every elementary box of volume 2^(t - m) (all splits of
    m - t binary digits over the s axes) holds exactly 2^t points: a (t,m,s)-net."""
    import itertools
    s, n = points.shape
    m = n.bit_length() - 1
    for digits in itertools.product(range(m - t + 1), repeat=s):
        if sum(digits) != m - t:
            continue
        cell = np.zeros(n, dtype=np.int64)
        for axis, a in enumerate(digits):
            cell = cell * 2 ** a + np.floor(points[axis] * 2 ** a).astype(np.int64)
        if not np.all(np.bincount(cell, minlength=2 ** (m - t)) == 2 ** t):
            return False
    return True


def test_third_sobol_dimension_direction_numbers():
    """x^2 + x + 1 with m = (1, 3): Joe and Kuo's third dimension, as in pbrt's SobolMatrices32."""
    assert SOBOL2[:16] == [0x80000000, 0xC0000000, 0x60000000, 0x90000000, 0xE8000000, 0x5C000000, 0x8E000000,
                           0xC5000000, 0x68800000, 0x9CC00000, 0xEE600000, 0x55900000, 0x80680000, 0xC09C0000,
                           0x60EE0000, 0x90550000]


def test_owen_scramble_is_nested_permutation_of_every_low_bit_block():
    """In the reversed space, the low b bits of the result depend only on the low b bits of the
    input, bijectively: a permutation of every aligned block of every size once reversed back."""
    rng = np.random.default_rng(3)
    v = np.arange(1 << 16, dtype=np.uint16)
    for _ in range(3):
        add, mul = (np.full(len(v), x, dtype=np.uint16) for x in rng.integers(0, 1 << 16, 2) | (0, 1))
        out = owen_scramble(v.copy(), add, mul).astype(np.int64)
        assert len(np.unique(out)) == len(v)
        for b in (1, 2, 5, 9, 15):
            low, low_out = v.astype(np.int64) % 2 ** b, out % 2 ** b
            first = np.zeros(2 ** b, dtype=np.int64)
            first[low] = low_out  # the function low -> low_out, which must be well defined
            assert np.array_equal(first[low], low_out) and len(np.unique(first)) == 2 ** b


def test_sobol_triples_are_nets_stratified_and_extend_the_pair():
    """triple(d) is pair(d) and a third number: every aligned block of 2^m samples of a pixel is a
    (1,m,3)-net, its third number alone one point per interval of length 2^-m, and every 2-D
    projection a (0,m,2)-net (the pair) or a (1,m,2)-net."""
    for pixel in (0, 99):
        s = SobolSampler(np.full(64, pixel), np.arange(64), seed=8)
        for d in range(4):
            u = np.stack(s.triple(d))
            assert u.dtype == np.float32 and 0 <= u.min() and u.max() < 1
            assert all(np.array_equal(a, b) for a, b in zip(s.pair(d), u[:2]))
            for lo, hi in ((0, 64), (16, 32), (32, 64), (8, 12)):
                block = u[:, lo:hi]
                assert _is_t_net(block, 1) and _is_t_net(block[:2], 0)
                assert _is_t_net(block[[0, 2]], 1) and _is_t_net(block[[1, 2]], 1)
                assert len(np.unique(np.floor(block[2] * (hi - lo)))) == hi - lo


def test_sobol_triples_are_uniform_and_independent_across_pixels_chi2():
    """One sample of 2^16 pixels: each triple uniform on the cube (8^3 cells), and its third number
    independent of another pair's numbers; and within one pixel the third numbers of two
    different triples jointly uniform over its samples."""
    n = 1 << 16
    s = SobolSampler(np.arange(n), np.full(n, 5), seed=12)
    for d in (1, 2):
        u = np.stack(s.triple(d))
        observed, _ = np.histogramdd(u.T, bins=8, range=[[0, 1]] * 3)
        p, _ = chi2_test(observed.ravel(), np.full(512, n / 512))
        assert p > 1e-3, (d, p)
    for a, b in ((s.triple(1)[2], s.pair(2)[0]), (s.triple(1)[2], s.triple(2)[2])):
        assert _uniform_square_p(a, b, 16) > 1e-3
    s = SobolSampler(np.full(4096, 3), np.arange(4096), seed=12)
    assert _uniform_square_p(s.triple(1)[2], s.triple(2)[2], 8) > 1e-3


def test_sobol_lanes_select_the_same_values_and_24_bit_fractions():
    """pair/triple of a subset of lanes are those lanes' values; values are multiples of 2^-24
    whose low 8 bits vary (they are not a coarser grid)."""
    n = 4096
    s = SobolSampler(np.arange(n) // 16, np.arange(n) % 16, seed=2)
    lanes = np.flatnonzero(np.random.default_rng(0).random(n) < 0.3)
    for full, part in ((s.pair(3), s.pair(3, lanes)), (s.triple(4), s.triple(4, lanes))):
        assert all(np.array_equal(a[lanes], b) for a, b in zip(full, part))
    u = np.concatenate(s.triple(1)).astype(np.float64) * 2 ** 24
    assert np.array_equal(u, np.floor(u)) and len(np.unique(u % 256)) == 256


def test_sobol_blocks_beyond_two_to_the_sixteen_samples_are_nets_of_their_own():
    """Sample indices >= 2^16 start independently scrambled sequences per block of 2^16."""
    s = SobolSampler(np.full(128, 4), np.r_[np.arange(64), np.arange(1 << 16, (1 << 16) + 64)], seed=1)
    u0, u1 = s.pair(2)
    assert _is_net(u0[:64], u1[:64]) and _is_net(u0[64:], u1[64:])
    assert not np.array_equal(np.sort(u0[:64]), np.sort(u0[64:]))


def test_sobol_pairs_integrate_a_smooth_function_like_owen_scrambled_nets():
    """exp(-3xy) at 64 samples in each of 4096 pixels: the RMS error of the pixel means is 0.040
    of independent sampling's (an exact per-digit-hashed Owen scramble of the same nets: 0.040
    too); a scramble as weak as a per-pixel XOR gives 0.13. Likewise exp(-x - y - z) with a
    triple's third number (0.042; XOR 0.12)."""
    n, spp = 4096, 64
    s = SobolSampler(np.repeat(np.arange(n), spp), np.tile(np.arange(spp), n), seed=3)
    x, y, z = (a.astype(np.float64) for a in s.triple(1))
    xs, w = np.polynomial.legendre.leggauss(60)
    xs, w = (xs + 1) / 2, w / 2
    exact = np.sum(w[:, None] * w[None, :] * np.exp(-3 * xs[:, None] * xs[None, :]))
    sigma = np.sqrt(np.sum(w[:, None] * w[None, :] * np.exp(-6 * xs[:, None] * xs[None, :])) - exact ** 2)
    error = np.sqrt(np.mean((np.exp(-3 * x * y).reshape(n, spp).mean(axis=1) - exact) ** 2))
    assert error < 0.06 * sigma / np.sqrt(spp), error / (sigma / np.sqrt(spp))
    exact3, sigma3 = (1 - np.exp(-1)) ** 3, np.sqrt(((1 - np.exp(-2)) / 2) ** 3 - (1 - np.exp(-1)) ** 6)
    error3 = np.sqrt(np.mean((np.exp(-x - y - z).reshape(n, spp).mean(axis=1) - exact3) ** 2))
    assert error3 < 0.07 * sigma3 / np.sqrt(spp), error3 / (sigma3 / np.sqrt(spp))


@pytest.mark.parametrize("convention", [Convention.PROJECTED, Convention.SOLID_ANGLE, Convention.RECIPROCAL])
def test_power_heuristic_weights_sum_to_one_for_near_delta_densities(convention):
    """Densities of near-delta lobes (1e30) or reciprocals of them (1e-30): no overflow, no NaN,
    and the two strategies' weights still sum to 1."""
    from pathtracer.core.measures import power_heuristic
    big = np.float32([1e30, 3e38, 1e20, 1e30, 1.0, 0.0])
    other = np.float32([1e30, 1.0, 1e25, 0.0, 1e30, 5.0])
    if convention is Convention.RECIPROCAL:
        with np.errstate(divide="ignore"):  # 1/0 = inf: an impossible strategy, in the reciprocal's measure
            big, other = np.float32(1) / big, np.float32(1) / other
    with np.errstate(over="raise", invalid="raise", divide="raise"):  # underflow to a weight of 0 is fine
        w_a = power_heuristic(big, other, convention)
        w_b = power_heuristic(other, big, convention)
    assert np.all(np.isfinite(w_a)) and np.all(np.isfinite(w_b))
    np.testing.assert_allclose(w_a + w_b, 1.0, atol=1e-6)


def test_cross_is_numpys_cross_bit_for_bit():
    """vector.cross (component-major, the normal-map frames' hot path) gives np.cross's values
    exactly, float32 and float64, broadcasting a (3, 1) operand."""
    from pathtracer.core.vector import cross
    rng = np.random.default_rng(0)
    for dtype in (np.float32, np.float64):
        a, b = rng.normal(size=(3, 999)).astype(dtype), rng.normal(size=(3, 999)).astype(dtype)
        assert np.array_equal(cross(a, b), np.cross(a, b, axis=0)) and cross(a, b).dtype == dtype
        assert np.array_equal(cross(a[:, :1], b), np.cross(a[:, :1], b, axis=0))
