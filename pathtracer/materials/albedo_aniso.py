"""Directional albedo of the anisotropic GGX reflection lobe, tabulated: what bsdf's diffuse layer
under an anisotropic specular layer (KHR_materials_anisotropy) is scaled by, as materials/albedo.py's
isotropic tables are for the isotropic one (Kulla & Conty 2017).

    A, B (mu, x; alpha_b, alpha_t)   the single-scatter lobe F(v.h) D G2 / (4 cos_o cos_i) of
                                     anisotropic GGX (materials/microfacet.py's *_aniso functions) with
                                     roughness alpha_t along the anisotropy direction and alpha_b
                                     across it, Schlick's F split as in materials/albedo.py: E = f0 A + B
    E_avg(alpha_b, alpha_t) = (1/pi) int E cos d omega = (2/pi) int_0^pi/2 dphi 2 int_0^1 E mu dmu

mu = cos theta_o, x = |cos phi_o| with phi_o the azimuth of wo from the anisotropy direction:
D is symmetric under w_x -> -w_x and w_y -> -w_y, so E depends on phi_o only through |cos phi_o|
(x = 1 looks along the rough direction, x = 0 across it). Grid (N_MU x N_X x N_B x N_V = 48 x 20 x
32 x 20): mu_k = (k/47)^3 as materials/albedo.py's; x_q = (q/19)^2 (dense across the rough direction, where
the roughness seen from wo, sqrt(x^2 alpha_t^2 + (1-x^2) alpha_b^2), changes fastest); uniform in
y_b = alpha_b^(1/3) on [ALPHA_MIN^(1/3), 1]; v_l = (l/19)^1.5 in v = (y_t - y_b) / (1 - y_b),
y_t = alpha_t^(1/3) (v = 0 isotropic, v = 1 alpha_t = 1: glTF's alpha_t = mix(alpha_b, 1,
strength^2) covers the square; dense near v = 0, where E falls fastest at grazing angles).

The lookup is E = blend + residual. blend = (1 - w) E_iso(mu, alpha_b) + w E_iso(mu, alpha_t),
materials/albedo.py's isotropic tables (48 x 48), w = sqrt(x_q) at the x nodes and linear between them: it
carries most of the steep dependence on the roughnesses at grazing angles; the residual, the nodes
less the blend at the nodes (0 at v = 0: strength 0 looks up exactly the isotropic tables'
values), is multilinear in (mu, x, y_b, v). E_avg is the exact integral of that lookup: the
blend's is albedo's exact averages blended by w's average over phi; the residual (and w) are
piecewise linear in mu and in x, so int (hat in mu) 2 mu dmu and int (hat in x) dphi are closed
forms (_hat_weights), and multilinear in (y_b, v) as its average is. So a layer of directional albedo
(1 - E(wo)) (1 - E(wi)) / (1 - E_avg) integrates to 1 - E(wo) exactly (float32 rounding), and a
white anisotropic dielectric's furnace is off by the table's error in E alone.

The nodes are computed (``python -m pathtracer.albedo_aniso --write``, deterministic: the same
values each run) as materials/albedo.py computes its GGX columns: Gauss-Legendre quadrature over the
visible-normal square of microfacet.sample_visible_normal_aniso of F G2 / G1 (ggx_g2_aniso,
ggx_g1_aniso), directions in the renderer's float32, weights and sums in float64 (a float32 sum of
3200 terms drifts by 1e-5); the lobe is not symmetric about the plane of wo, so the whole azimuth
range: N_PHI = 20 nodes on each half circle starting at the stretched wo's azimuth, times N_Z = 80
in the cap's z (node error <= 2.5e-4). 614400 nodes x (A, B) take 220 s (one core), too long for
first use: they ship as package data, albedo_aniso.npz (1.9 MB; uint16 fixed point, A and B in
[0, 1], rounding <= 7.7e-6), read once per process on first use by a batch with anisotropy
(0.14 s, with the residual and averages). A lookup costs about 9 isotropic lookups.
Error of E = f0 A + B (f0 = 0.04 and 1) against an independent float64 quadrature (Heitz's
stretched-disk visible normals, tests/materials/test_albedo_aniso.py) at 1000 random points, half of them
at mu 0.0175-0.1 (84-89 degrees) with roughness 0.03-0.2, strength uniform: 99th percentile
1.5e-3, worst 2.2e-3 (1 point in 1000 above 2e-3: grazing, nearly across the rough direction of
a smooth, strongly anisotropic surface); elsewhere <= 1.5e-3; mean error <= 1.3e-4.
"""
from __future__ import annotations

import argparse
import functools
import os
import time
from typing import NamedTuple

import numpy as np

from pathtracer.materials.albedo import (
    _gauss,
    ggx_albedo,
    ggx_albedo_average,
    power_cell,
)
from pathtracer.materials.microfacet import (
    ALPHA_MIN,
    ggx_g1_aniso,
    ggx_g2_aniso,
    reflect,
    sample_visible_normal_aniso,
)

N_MU, N_X, N_B, N_V = 48, 20, 32, 20
N_PHI, N_Z = 20, 80  # quadrature nodes per half circle of azimuth, and in the cap's z
MU_NODES = (np.arange(N_MU) / (N_MU - 1)) ** 3  # float64
X_NODES = (np.arange(N_X) / (N_X - 1)) ** 2
Y0 = float(ALPHA_MIN) ** (1 / 3)
YB_NODES = Y0 + (1 - Y0) * np.arange(N_B) / (N_B - 1)
V_NODES = (np.arange(N_V) / (N_V - 1)) ** 1.5
PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "albedo_aniso.npz")
SCALE = 65535.0  # uint16 fixed point
F0_, F1_ = np.float32(0.0), np.float32(1.0)


class Table(NamedTuple):
    """nodes (2, N_MU, N_X, N_B, N_V) float32 A and B at the nodes; residual the same less the
    isotropic blend (_blend_isotropic) at the nodes, what the lookup interpolates; average
    (2, N_B, N_V) float32 the residual's E_avg, the exact integral of its lookup; packed the
    residual flattened as complex64 A + iB, so that one 1-D take gathers both."""

    nodes: np.ndarray
    residual: np.ndarray
    average: np.ndarray
    packed: np.ndarray


# ---------------------------------------------------------------------------------- quadrature
def node_alphas(yb: np.ndarray, v: np.ndarray):
    """(alpha_b, alpha_t) float64 of grid coordinates y_b, v: alpha_b = y_b^3 (>= ALPHA_MIN),
    alpha_t = (y_b + (1 - y_b) v)^3."""
    return np.maximum(yb ** 3, float(ALPHA_MIN)), (yb + (1 - yb) * v) ** 3


def albedo_at(mu: float, x: np.ndarray, alpha_b: np.ndarray, alpha_t: np.ndarray) -> np.ndarray:
    """(2, k) float64: A and B at one mu and k points (x, alpha_b, alpha_t), as the expectation of
    F G2(wo, wi) / G1(wo) over visible normals h (Heitz 2018), wi = reflect(wo, h), 0 where wi is
    below the horizon; wo = (s x, s sqrt(1 - x^2), mu) in the anisotropy frame (x along alpha_t)."""
    x1, w1 = _gauss(N_PHI)
    x2, w2 = _gauss(N_Z)
    u1, u2 = np.meshgrid(np.r_[x1, x1 + 1] / 2, x2, indexing="ij")  # both half circles
    weight = np.outer(np.r_[w1, w1] / 2, w2).ravel()
    k, n = len(x), u1.size
    mu = max(mu, 1e-6)  # E is continuous at the horizon; the formula's 0 / 0 is not
    s = np.sqrt(1 - mu * mu)
    wo64 = np.stack([s * x, s * np.sqrt(1 - x * x), np.full(k, mu)])
    ax, ay = alpha_t.astype(np.float32), alpha_b.astype(np.float32)
    # azimuths measured from the stretched wo's (the sampler's u1 = 0 is the x axis)
    start = np.arctan2(ay * wo64[1], ax * wo64[0]) / (2 * np.pi)
    u1 = np.mod(u1.ravel()[None] + start[:, None], 1).ravel().astype(np.float32)
    u2 = np.tile(u2.ravel(), k).astype(np.float32)
    wo = np.repeat(wo64.astype(np.float32), n, axis=1)
    ax, ay = np.repeat(ax, n), np.repeat(ay, n)
    h = sample_visible_normal_aniso(wo, ax, ay, u1, u2)
    wi = reflect(wo, h)
    c = np.clip(np.einsum("ij,ij->j", wo, h).astype(np.float64), 0, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(wi[2] > 0, ggx_g2_aniso(wo, wi, ax, ay).astype(np.float64)
                     / ggx_g1_aniso(wo, ax, ay).astype(np.float64), 0.0)
    g = np.where(np.isfinite(g), g, 0.0).reshape(k, n)
    m5 = ((1 - c) ** 5).reshape(k, n)
    return np.stack([((1 - m5) * g) @ weight, (m5 * g) @ weight])


def compute_nodes(i: int, q: int) -> np.ndarray:
    """(2, N_B, N_V) float64: A and B at mu node i, x node q, every (y_b, v) node."""
    yb, v = np.meshgrid(YB_NODES, V_NODES, indexing="ij")
    alpha_b, alpha_t = node_alphas(yb.ravel(), v.ravel())
    e = albedo_at(MU_NODES[i], np.full(alpha_b.size, X_NODES[q]), alpha_b, alpha_t)
    return e.reshape(2, N_B, N_V)


def quantize(values: np.ndarray) -> np.ndarray:
    """A, B in [0, 1] as uint16 fixed point (round to nearest)."""
    return np.round(np.clip(values, 0, 1) * SCALE).astype(np.uint16)


def write(path: str = PATH) -> None:
    """Compute every node and write them to path (np.savez_compressed, uint16)."""
    q16 = np.zeros((2, N_MU, N_X, N_B, N_V), np.uint16)
    start = time.perf_counter()
    for i in range(N_MU):
        for q in range(N_X):
            q16[:, i, q] = quantize(compute_nodes(i, q))
    seconds = time.perf_counter() - start
    grid = np.array([N_MU, N_X, N_B, N_V, N_PHI, N_Z])
    np.savez_compressed(path, values=q16, grid=grid)
    print(f"{path}: {q16.size} values in {seconds:.1f} s, {os.path.getsize(path)} bytes")


# ---------------------------------------------------------------------------------- averages
def _hat_weights(nodes: np.ndarray, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
    """w (len(nodes),) with int E = w . E for E linear between the nodes, given each interval's
    integrals i0 = int 1 and i1 = int t (t from 0 to 1 across the interval) of the measure."""
    w = np.zeros(len(nodes))
    w[:-1] += i0 - i1
    w[1:] += i1
    return w


def mu_weights(nodes: np.ndarray = MU_NODES) -> np.ndarray:
    """2 int_0^1 E(mu) mu dmu = w . E: on [a, b], int 2 mu dmu = b^2 - a^2 and
    int t 2 mu dmu = (2/3 (b^3 - a^3) - a (b^2 - a^2)) / (b - a)."""
    a, b = nodes[:-1], nodes[1:]
    i0 = b * b - a * a
    return _hat_weights(nodes, i0, (2 / 3 * (b ** 3 - a ** 3) - a * i0) / (b - a))


def x_weights(nodes: np.ndarray = X_NODES) -> np.ndarray:
    """(2/pi) int_0^pi/2 E(|cos phi|) dphi = w . E: on x = cos phi in [a, b], int dphi =
    arccos a - arccos b and int x dphi = sqrt(1 - a^2) - sqrt(1 - b^2)."""
    a, b = nodes[:-1], nodes[1:]
    i0 = np.arccos(a) - np.arccos(b)
    i1 = (np.sqrt(1 - a * a) - np.sqrt(1 - b * b) - a * i0) / (b - a)
    return _hat_weights(nodes, i0, i1) * (2 / np.pi)


def average(values: np.ndarray) -> np.ndarray:
    """(2, N_B, N_V) float32: E_avg of each (y_b, v) node's lookup, exactly (float64 sums)."""
    return np.einsum("i,q,kiqbv->kbv", mu_weights(), x_weights(), values.astype(np.float64)).astype(np.float32)


_SQRT_X32 = np.sqrt(X_NODES).astype(np.float32)  # the blend's weight at the x nodes


def _blend_isotropic(mu, w, alpha_b, alpha_t):
    """(A, B) float32 of the isotropic tables (materials/albedo.py) at alpha_b and alpha_t blended by w:
    (1 - w) E_iso(mu, alpha_b) + w E_iso(mu, alpha_t), w ~ sqrt(x) (_blend_weight). Most of the
    anisotropic albedo's steep dependence on the roughnesses at grazing angles, at the isotropic
    tables' resolution; the table interpolates what this leaves (interpolating E itself had
    twice the error at the 99th percentile, measured)."""
    low, high = ggx_albedo(mu, alpha_b), ggx_albedo(mu, alpha_t)
    return tuple(lo + w * (hi - lo) for lo, hi in zip(low, high))


def _blend_weight(q, t_x):
    """w: sqrt(x) at the x nodes, linear between them (x cell q, position t_x) as the residual
    is, so that the residual can follow what the blend leaves (with sqrt x itself, steep at
    x = 0, the residual's linear lookup erred by up to 5.8e-3 there)."""
    low = _SQRT_X32.take(q)
    return low + (_SQRT_X32.take(q + 1) - low) * t_x


def _blend_average(alpha_b, alpha_t):
    """(A_avg, B_avg) (m,) float32 of _blend_isotropic, exactly: albedo's averages at alpha_b and
    alpha_t blended by the average of w, (2/pi) int_0^pi/2 w(cos phi) dphi = x_weights . sqrt(x_q)."""
    w = np.float32(x_weights() @ np.sqrt(X_NODES))
    low, high = ggx_albedo_average(alpha_b), ggx_albedo_average(alpha_t)
    return tuple(lo + w * (hi - lo) for lo, hi in zip(low, high))


@functools.lru_cache(maxsize=None)
def table() -> Table:
    """The Table read from albedo_aniso.npz (once per process), its residual and average."""
    with np.load(PATH) as data:
        grid = tuple(int(g) for g in data["grid"])
        if grid != (N_MU, N_X, N_B, N_V, N_PHI, N_Z):
            raise RuntimeError(f"{PATH} has grid {grid}: regenerate it (python -m pathtracer.albedo_aniso --write)")
        nodes = (data["values"].astype(np.float64) / SCALE).astype(np.float32)
    mu, x, yb, v = np.meshgrid(MU_NODES, X_NODES, YB_NODES, V_NODES, indexing="ij")
    alpha_b, alpha_t = node_alphas(yb, v)
    f32 = np.float32
    blend = _blend_isotropic(mu.ravel().astype(f32), np.sqrt(x.ravel()).astype(f32), alpha_b.ravel().astype(f32),
                             alpha_t.ravel().astype(f32))
    residual = nodes - np.stack(blend).reshape(nodes.shape)
    residual[..., 0] = 0  # v = 0 is isotropic: the isotropic tables' values, so strength 0 looks up exactly those
    return Table(nodes, residual, average(residual), (residual[0] + 1j * residual[1]).astype(np.complex64).ravel())


# ---------------------------------------------------------------------------------- lookups
_SHRINK = 1 - 1e-6  # index scales just below the node count: the last interval takes 1
_MU32, _X32 = MU_NODES.astype(np.float32), X_NODES.astype(np.float32)
_INV_MU32, _INV_X32 = (1 / np.diff(MU_NODES)).astype(np.float32), (1 / np.diff(X_NODES)).astype(np.float32)
_V32, _INV_V32 = V_NODES.astype(np.float32), (1 / np.diff(V_NODES)).astype(np.float32)


def _uniform_cell(value, n):
    """(i, t) of value in [0, 1] on n uniform nodes."""
    x = np.clip(value, F0_, F1_) * np.float32((n - 1) * _SHRINK)
    floor = np.floor(x)
    return floor.astype(np.intp), x - floor


def _roughness_cell(alpha_b, alpha_t):
    """(j, s, l, r): the y_b and v intervals of each lane and the positions in them."""
    y0 = np.float32(Y0)
    yb = np.clip(np.cbrt(alpha_b), y0, F1_)
    yt = np.clip(np.cbrt(alpha_t), yb, F1_)
    rest = F1_ - yb
    v = np.where(rest > 0, (yt - yb) / np.where(rest > 0, rest, F1_), F0_)  # alpha_b = 1: isotropic
    j, s = _uniform_cell((yb - y0) / (F1_ - y0), N_B)
    l, r = power_cell(v, _V32, _INV_V32, lambda t: np.cbrt(t * t))
    return j, s, l, r


def _blend(packed, base, t_mu, t_x, corners):
    """The multilinear lookup of the packed residual (complex64 A + iB): base the (mu, x) cell's
    first flat index, corners [(offset, weight)] of the (y_b, v) cell."""
    out = None
    for dm, wm in ((0, F1_ - t_mu), (N_X * N_B * N_V, t_mu)):
        for dx, wx in ((0, F1_ - t_x), (N_B * N_V, t_x)):
            w = wm * wx
            for o, wc in corners:
                term = packed.take(base + (dm + dx + o)) * (w * wc)
                out = term if out is None else out + term
    return out


def ggx_albedo_aniso(mu, x, alpha_b, alpha_t):
    """(A, B) float32 of mu's shape: E_spec = f0 A + B of anisotropic GGX seen from wo with
    cos theta_o = mu and |cos phi_o| = x ((m,) or (n, m), n directions of the same lanes),
    alpha_b, alpha_t (m,) float32 (alpha_t >= alpha_b; clipped so)."""
    i, t_mu = power_cell(mu, _MU32, _INV_MU32, np.cbrt)
    q, t_x = power_cell(x, _X32, _INV_X32, np.sqrt)
    j, s, l, r = _roughness_cell(alpha_b, alpha_t)
    corners = [(0, (F1_ - s) * (F1_ - r)), (1, (F1_ - s) * r), (N_V, s * (F1_ - r)), (N_V + 1, s * r)]
    base = ((i * N_X + q) * N_B + j) * N_V + l
    residual = _blend(table().packed, base, t_mu, t_x, corners)
    a, b = _blend_isotropic(mu, _blend_weight(q, t_x), alpha_b, np.maximum(alpha_t, alpha_b))
    return a + residual.real, b + residual.imag


def ggx_albedo_average_aniso(alpha_b, alpha_t):
    """(A_avg, B_avg) (m,) float32: E_spec_avg = f0 A_avg + B_avg, the exact hemispherical
    average of ggx_albedo_aniso's lookup (bilinear in (y_b, v) like it)."""
    j, s, l, r = _roughness_cell(alpha_b, alpha_t)
    f = j * N_V + l
    out = []
    for b, a in zip(_blend_average(alpha_b, np.maximum(alpha_t, alpha_b)), table().average.reshape(2, -1)):
        low = a.take(f) + (a.take(f + 1) - a.take(f)) * r
        high = a.take(f + N_V) + (a.take(f + N_V + 1) - a.take(f + N_V)) * r
        out.append(b + low + (high - low) * s)
    return tuple(out)


def azimuth_cos(w, cos_a, sin_a):
    """x = |cos phi| (float32, w's shape[1:]) of directions w ((3, m) or (3, n, m)) from the unit
    direction (cos_a, sin_a, 0) of the lobe's local frame; 1 along the normal (E does not depend
    on phi there)."""
    along = w[0] * cos_a + w[1] * sin_a
    r2 = w[0] * w[0] + w[1] * w[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.abs(along) / np.sqrt(r2)
    return np.where(r2 > 0, np.minimum(x, F1_), F1_).astype(np.float32)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="Compute the anisotropic GGX albedo table (albedo_aniso.npz).")
    parser.add_argument("--write", action="store_true", help=f"compute every node and write {PATH}")
    if parser.parse_args(argv).write:
        write()


if __name__ == "__main__":
    main()
