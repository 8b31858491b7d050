"""Directional albedos of the glTF lobes, tabulated: what bsdf's energy-conserving layers scale
the layers below them by (Kulla & Conty 2017; the albedo scaling of KHR_materials_sheen).

    A(mu, alpha), B(mu, alpha)   the single-scatter GGX reflection lobe
                                 F(v.h) D G2 / (4 cos_o cos_i) (materials/microfacet.py, alpha = roughness^2)
                                 with Schlick's F = f0 (1 - (1-c)^5) + (1-c)^5 split in two, so that
                                 its directional albedo is E_spec(mu, alpha, f0) = f0 A + B
    E_sheen(mu, alpha)           the sheen lobe D_charlie V of KHR_materials_sheen (alpha =
                                 sheenRoughness^2, V = 1 / (4 (n.l + n.v - n.l n.v))); with this V
                                 it exceeds 1 near the horizon (3.5 at 89 degrees, roughness 0.07):
                                 gltf_layered._sheen_reflection caps the layer
    E_avg(alpha) = 2 int_0^1 E(mu) mu dmu   their cosine-weighted hemispherical averages

mu = cos theta_o. Each table has 48 nodes mu_k = (k/47)^3 by 48 nodes uniform in y = alpha^(1/3)
(from the smallest alpha used to 1): both dense where the albedos change fastest, at grazing
angles of smooth surfaces (E depends on alpha / mu there; uniform in sqrt(alpha) the error was 3x
larger). Lookups are bilinear (linear in mu between nodes, linear in y; vectorised, float32 out).
E_avg is the exact integral of that piecewise-linear-in-mu lookup (and linear in y too), so a
layer of directional albedo 1 - E(mu_o) built from the lookups, (1 - E(mu_o)) (1 - E(mu_i)) /
(1 - E_avg), integrates to 1 - E(mu_o) exactly: a white furnace is off by the tables' error in E.

The tables are computed deterministically on first use (then cached) by Gauss-Legendre
quadrature: GGX over the visible-normal square of microfacet.sample_visible_normal, where the
integrand is F G2 / G1 (bounded, smooth but for a kink where wi meets the horizon), 16 x 64 nodes
(the lobe is symmetric about the plane of wo: half the azimuths); the sheen over (cos theta_i,
phi_i), 40 x 40 nodes. Directions are the renderer's float32 (the tables integrate the functions
the lobes evaluate), weights and sums float64 (a float32 sum of 10^3 terms drifts by 1e-5).
Cost: about 0.2 s for both, once per process. Error of the GGX lookups against a fine float64
quadrature at 4000 points drawn where it is worst (mu 0.0175-0.1, i.e. up to 89 degrees,
roughness 0.03-0.2) and elsewhere: <= 1.7e-3 in 0.04 A + B and A + B, 1e-3 at the 99th
percentile; the sheen's <= 4e-3 (0.1%) at grazing angles of roughness 0.07, 1e-4 elsewhere
(tests/materials/test_gltf_layered.py checks both against independent references).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from pathtracer.materials.microfacet import (
    ALPHA_MIN,
    ggx_g1,
    ggx_g2,
    reflect,
    sample_visible_normal,
)

N_MU, N_ALPHA = 48, 48
MU_NODES = (np.arange(N_MU) / (N_MU - 1)) ** 3  # float64: node k at mu = (k / 47)^3
SHEEN_R_MIN = 0.07  # sheenRoughness is clamped to [0.07, 1] (as three.js does): alpha >= 0.0049
F0_, F1_ = np.float32(0.0), np.float32(1.0)


class Table(NamedTuple):
    """k tables on one grid: values (k, N_MU, N_ALPHA) float32, average (k, N_ALPHA) float32
    the 2 int E mu dmu of each alpha node's piecewise-linear lookup, y0 = alpha_min^(1/3) the
    y of the first alpha node (y nodes uniform on [y0, 1], alpha = y^3)."""

    values: np.ndarray
    average: np.ndarray
    y0: float


# ---------------------------------------------------------------------------------- the sheen lobe
def charlie_d(hz: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """The "Charlie" sheen distribution (Estevez & Kulla 2017): D = (2 + 1/alpha) sin^(1/alpha) theta_h / (2 pi)."""
    inv = F1_ / alpha
    sin2 = np.clip(F1_ - hz * hz, F0_, F1_)
    return (np.float32(2.0) + inv) * np.power(sin2, np.float32(0.5) * inv) * np.float32(0.5 / np.pi)


def sheen_visibility(cos_o: np.ndarray, cos_i: np.ndarray) -> np.ndarray:
    """KHR_materials_sheen's simple visibility V = 1 / (4 (n.l + n.v - n.l n.v)) (Ashikhmin & Premoze 2007)."""
    return F1_ / (np.float32(4.0) * (cos_i + cos_o - cos_i * cos_o))


# ---------------------------------------------------------------------------------- quadrature
def _gauss(n: int):
    """Gauss-Legendre nodes and weights on [0, 1] (float64)."""
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1) / 2, w / 2


def _ggx_column(mu: float, alpha: np.ndarray, n_phi: int = 16, n_z: int = 64) -> np.ndarray:
    """(2, len(alpha)) float64: A and B at one mu for every alpha, as the expectation of
    F G2(wo, wi) / G1(wo) over visible normals h (Heitz 2018: f cos_i / p_sa = F G2 / G1),
    wi = reflect(wo, h), 0 where wi is below the horizon; F split as (1 - (1-c)^5, (1-c)^5)."""
    x1, w1 = _gauss(n_phi)
    x2, w2 = _gauss(n_z)
    u1, u2 = np.meshgrid(x1 * 0.5, x2, indexing="ij")  # azimuths of one side of the plane of wo
    weight = np.outer(w1, w2).ravel()
    k, n = len(alpha), u1.size
    a = np.repeat(alpha.astype(np.float32), n)
    mu = max(mu, 1e-6)  # E is continuous at the horizon; the formula's 0 / 0 is not
    wo = np.repeat(np.float32([[np.sqrt(1 - mu * mu)], [0.0], [mu]]), k * n, axis=1)
    h = sample_visible_normal(wo, a, np.tile(u1.ravel(), k).astype(np.float32), np.tile(u2.ravel(), k).astype(np.float32))
    wi = reflect(wo, h)
    c = np.clip(np.einsum("ij,ij->j", wo, h).astype(np.float64), 0, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(wi[2] > 0, ggx_g2(wo, wi, a).astype(np.float64) / ggx_g1(wo, a).astype(np.float64), 0.0)
    g = np.where(np.isfinite(g), g, 0.0).reshape(k, n)
    m5 = ((1 - c) ** 5).reshape(k, n)
    return np.stack([((1 - m5) * g) @ weight, (m5 * g) @ weight])


def _sheen_column(mu: float, alpha: np.ndarray, n: int = 40) -> np.ndarray:
    """(1, len(alpha)) float64: int D_charlie V cos_i d omega_i at one mu, over (cos theta_i, phi_i)
    in [0, 1] x [0, pi] (the lobe is symmetric about the plane of wo), d omega = dcos dphi."""
    x, w = _gauss(n)
    ci, phi = np.meshgrid(x, np.pi * x, indexing="ij")
    weight = 2 * np.pi * np.outer(w, w)
    mu = max(mu, 1e-6)
    cos_oi = np.sqrt(1 - mu * mu) * np.sqrt(1 - ci * ci) * np.cos(phi) + mu * ci
    hz = (mu + ci) / np.sqrt(2 + 2 * cos_oi)  # (wo + wi)_z / |wo + wi|
    a = alpha[:, None, None]
    f_cos = charlie_d(hz[None], a) * sheen_visibility(mu, ci)[None] * ci[None]
    return (f_cos * weight[None]).sum(axis=(1, 2))[None]


def _average_weights() -> np.ndarray:
    """(N_MU,) float64 w with 2 int_0^1 E(mu) mu dmu = w . E for E linear between the mu nodes:
    on [m_k, m_k + h], int (E_k (1-t) + E_k+1 t)(m_k + t h) h dt = h (E_k (m_k/2 + h/6) + E_k+1 (m_k/2 + h/3))."""
    m, h = MU_NODES[:-1], np.diff(MU_NODES)
    w = np.zeros(N_MU)
    w[:-1] += h * (m / 2 + h / 6)
    w[1:] += h * (m / 2 + h / 3)
    return 2 * w


def _table(column, alpha_min: float) -> Table:
    """A Table from column(mu, alpha) -> (k, N_ALPHA) at every mu node, alpha from alpha_min to 1."""
    y0 = alpha_min ** (1 / 3)
    y = y0 + (1 - y0) * np.arange(N_ALPHA) / (N_ALPHA - 1)
    alpha = np.maximum(y ** 3, alpha_min)
    values = np.stack([column(mu, alpha) for mu in MU_NODES], axis=1).astype(np.float32)  # (k, N_MU, N_ALPHA)
    average = np.einsum("m,kma->ka", _average_weights(), values.astype(np.float64)).astype(np.float32)
    return Table(values, average, y0)


@functools.lru_cache(maxsize=None)
def tables() -> dict:
    """{"ggx": Table of (A, B), "sheen": Table of (E_sheen,)}, computed once (module docstring)."""
    return {"ggx": _table(_ggx_column, float(ALPHA_MIN)), "sheen": _table(_sheen_column, SHEEN_R_MIN ** 2)}


# ---------------------------------------------------------------------------------- lookups
_MU32 = MU_NODES.astype(np.float32)
_INV_WIDTH32 = (1 / np.diff(MU_NODES)).astype(np.float32)
_SHRINK = 1 - 1e-6  # index scales just below the node count: the last node's interval takes mu = 1


def power_cell(value, nodes32, inv_width32, root):
    """(i, t) of value in [0, 1] on nodes (k/(n-1))^p (float32 nodes32, 1/widths inv_width32; root
    takes the p-th root): i = floor(value^(1/p) (n-1)), t linear between nodes i and i + 1."""
    value = np.clip(value, F0_, F1_)
    i = (root(value) * np.float32((len(nodes32) - 1) * _SHRINK)).astype(np.intp)
    return i, np.clip((value - nodes32.take(i)) * inv_width32.take(i), F0_, F1_)


def _alpha_coordinate(alpha: np.ndarray, y0: float):
    """(j, s): the alpha interval of each lane and the position in it, linear in y = alpha^(1/3)
    clipped to [y0, 1]."""
    x = (np.clip(np.cbrt(alpha), np.float32(y0), F1_) - np.float32(y0)) * np.float32((N_ALPHA - 1) * _SHRINK / (1 - y0))
    floor = np.floor(x)
    return floor.astype(np.intp), x - floor


def lookup(table: Table, mu: np.ndarray, alpha: np.ndarray) -> list:
    """The k tables at (mu, alpha), bilinearly (mu clipped to [0, 1]): k float32 arrays of mu's
    shape; alpha (m,) float32, mu (m,) or (n, m) (n cosines of the same lanes share the alpha
    coordinate). Gathers from each flattened table by one index (1-D takes: 5x faster than
    v[:, i, j] or a take along an axis)."""
    i, t = power_cell(mu, _MU32, _INV_WIDTH32, np.cbrt)
    j, s = _alpha_coordinate(alpha, table.y0)
    f00 = i * N_ALPHA + j
    f01, f10, f11 = f00 + 1, f00 + N_ALPHA, f00 + (N_ALPHA + 1)
    out = []
    for flat in table.values.reshape(len(table.values), -1):
        c00, c01, c10, c11 = flat.take(f00), flat.take(f01), flat.take(f10), flat.take(f11)
        low = c00 + (c01 - c00) * s
        high = c10 + (c11 - c10) * s
        out.append(low + (high - low) * t)
    return out


def lookup_average(table: Table, alpha: np.ndarray) -> list:
    """The tables' E_avg at alpha (m,), linear in y like lookup: k float32 arrays (m,)."""
    j, s = _alpha_coordinate(alpha, table.y0)
    out = []
    for a in table.average:
        low = a.take(j)
        out.append(low + (a.take(j + 1) - low) * s)
    return out


def ggx_albedo(mu: np.ndarray, alpha: np.ndarray):
    """(A, B) float32, each of mu's shape ((m,) or (n, m)): E_spec(mu, alpha, f0) = f0 A + B."""
    a, b = lookup(tables()["ggx"], mu, alpha)
    return a, b


def ggx_albedo_average(alpha: np.ndarray):
    """(A_avg, B_avg) (m,) float32: E_spec_avg(alpha, f0) = f0 A_avg + B_avg."""
    a, b = lookup_average(tables()["ggx"], alpha)
    return a, b


def sheen_albedo(mu: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """E_sheen(mu, alpha) float32 of mu's shape, alpha = sheenRoughness^2 (clamped to >= SHEEN_R_MIN^2)."""
    return lookup(tables()["sheen"], mu, alpha)[0]
