"""Per-lane vector helpers and constants.

Layout: per-lane vectors and colours are component-major, (3, m) float32 with contiguous rows
v[0], v[1], v[2] (arithmetic on them is 2-8x faster than on the columns of (m, 3) rows, and a
per-lane scalar (m,) broadcasts against them without reshaping); per-lane scalars are (m,).
Gathers index the last axis (``take``), so tables are stored component-major as well.
"""
from __future__ import annotations

import numpy as np

PI = np.float32(np.pi)
INV_PI = np.float32(1.0 / np.pi)
TWO_PI = np.float32(2.0 * np.pi)
# Rec. 709 / linear sRGB luminance weights, float64 (float32 users take LUMINANCE.astype(np.float32))
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def orthonormal_basis(n: np.ndarray):
    """Tangents (t, b) (3, m) with (t, b, n) right-handed, for unit normals n (3, m).

    Duff et al. 2017, "Building an orthonormal basis, revisited": no branch on n.
    """
    x, y, z = n
    sign = np.copysign(np.float32(1.0), z)
    a = np.float32(-1.0) / (sign + z)
    b = x * y * a
    t = np.empty_like(n)
    bt = np.empty_like(n)
    t[0] = np.float32(1.0) + sign * x * x * a
    t[1] = sign * b
    t[2] = -sign * x
    bt[0] = b
    bt[1] = sign + y * y * a
    bt[2] = -y
    return t, bt


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-lane dot product of (3, m) arrays (einsum: 1.5x faster than written out on rows)."""
    return np.einsum("ij,ij->j", a, b)


def unit(v: np.ndarray) -> np.ndarray:
    """v / |v| per lane of (3, m) arrays (0 stays 0, in any float dtype)."""
    return v / np.sqrt(np.maximum(dot(v, v), np.finfo(v.dtype).tiny))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-lane cross product of (3, m) arrays: np.cross's products and differences, component by
    component (np.cross(a, b, axis=0) moves the axis and costs 2x)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def max3(a: np.ndarray) -> np.ndarray:
    """Per-lane maximum of the three components of a (3, m) array."""
    return np.maximum(np.maximum(a[0], a[1]), a[2])


def take(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """a[..., index]: the lanes `index` of a per-lane array, (m,) or (k, m) component-major."""
    return np.take(a, index, axis=-1)


def stack3(x, y, z) -> np.ndarray:
    """(3, m) float32 from three (m,) components."""
    out = np.empty((3, len(x)), dtype=np.float32)
    out[0], out[1], out[2] = x, y, z
    return out


def add_columns(a: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
    """a[:, index] += values for unique lane indices of a (k, n) array, row by row."""
    for row, v in zip(a, values):
        row[index] += v
