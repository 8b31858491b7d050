"""glTF node transforms and the static pose: TRS matrices, normal matrices, skins (linear blend
skinning), morph targets and EXT_mesh_gpu_instancing.
"""
from __future__ import annotations

import numpy as np

from pathtracer.io.gltf.data import GltfData


def _node_matrix(node: dict) -> np.ndarray:
    """Local 4x4 transform of a node (float64): its matrix, or T * R * S."""
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    return _trs_matrices(np.array([node["translation"]], dtype=np.float64), np.array([node["rotation"]], dtype=np.float64),
                         np.array([node["scale"]], dtype=np.float64))[0]


def _trs_matrices(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(n, 4, 4) float64 T * R * S from translations t (n, 3), unit quaternions q (n, 4) (x, y, z, w)
    and scales s (n, 3)."""
    x, y, z, w = q.T
    rotation = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)
    matrix = np.repeat(np.eye(4)[None], len(t), axis=0)
    matrix[:, :3, :3] = rotation * s[:, None, :]
    matrix[:, :3, 3] = t
    return matrix


def _instance_matrices(data: GltfData, attributes: dict) -> np.ndarray:
    """(n, 4, 4) EXT_mesh_gpu_instancing transforms T * R * S of the n instances (a missing attribute:
    identity; rotations normalised, a zero one the identity); one identity without any of them."""
    read = {name: data.accessor(attributes[name]) for name in ("TRANSLATION", "ROTATION", "SCALE") if name in attributes}
    n = len(next(iter(read.values()))) if read else 1
    t = read.get("TRANSLATION", np.zeros((n, 3)))
    s = read.get("SCALE", np.ones((n, 3)))
    q = read.get("ROTATION", np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))
    length = np.linalg.norm(q, axis=1, keepdims=True)
    q = np.where(length > 1e-6, q / np.where(length > 0, length, 1.0), [0.0, 0.0, 0.0, 1.0])
    return _trs_matrices(t, q, s)


def _normal_matrix(linear: np.ndarray) -> tuple:
    """(C, det) of a 3x3 linear part M: normals (rows n) transform as n C^T with C the cofactor
    matrix times sign(det), rows r1 x r2, r2 x r0, r0 x r1. C = |det| M^-T, so it gives the
    inverse transpose's directions (normalised later) and is defined for singular M too: a node
    scaled to 0 in one axis flattens its mesh, whose normals become the plane's; det = r0 . (r1 x r2)."""
    normal_matrix, det = _normal_matrices(linear[None])
    return normal_matrix[0], float(det[0])


def _normal_matrices(linear: np.ndarray) -> tuple:
    """_normal_matrix of k linear parts (k, 3, 3) at once: ((k, 3, 3) C, (k,) det)."""
    r0, r1, r2 = linear[:, 0], linear[:, 1], linear[:, 2]
    cofactor = np.stack([np.cross(r1, r2), np.cross(r2, r0), np.cross(r0, r1)], axis=1)
    det = np.einsum("ki,ki->k", r0, cofactor[:, 0])
    return cofactor * np.where(det < 0, -1.0, 1.0)[:, None, None], det


def _world_matrices(header: dict) -> list:
    """The world 4x4 (float64) of every node, parent @ local down each tree (the walk's order of
    products): a skin's joints need theirs even outside the scene rendered."""
    nodes = header["nodes"]
    parent = {child: i for i, node in enumerate(nodes) for child in node["children"]}
    worlds: list = [None] * len(nodes)
    for start in range(len(nodes)):
        chain, i = [], start
        while i is not None and worlds[i] is None:
            chain.append(i)
            i = parent.get(i)
        world = np.eye(4) if i is None else worlds[i]
        for i in reversed(chain):
            world = world @ _node_matrix(nodes[i])
            worlds[i] = world
    return worlds


class _Rigid:
    """One node's transform for every vertex: points by world, normals by its cofactor matrix
    (_normal_matrix), tangents by its linear part, faces reversed where it mirrors."""

    def __init__(self, world: np.ndarray) -> None:
        self.world = world
        self.normal_matrix, self.det = _normal_matrix(world[:3, :3])

    def points(self, v: np.ndarray) -> np.ndarray:
        return v @ self.world[:3, :3].T + self.world[:3, 3]

    def normals(self, n: np.ndarray) -> np.ndarray:
        return n @ self.normal_matrix.T

    def tangents(self, t: np.ndarray) -> np.ndarray:
        """xyz by the linear part; w (handedness) flipped by a mirror, 0 where singular."""
        return np.concatenate([t[:, :3] @ self.world[:3, :3].T, t[:, 3:4] * np.sign(self.det)], axis=1)

    def faces(self, f: np.ndarray, vertices: int) -> np.ndarray:
        """The faces over the placed points (`vertices` of the primitive), reversed where it mirrors."""
        return f[:, ::-1] if self.det < 0 else f


class _Skinned(_Rigid):
    """A matrix per vertex (v, 4, 4), linear blend skinning's: the same rules vertex by vertex (the
    cofactor rows r1 x r2, r2 x r0, r0 x r1 times sign(det)); a face is reversed where its corners'
    determinants sum below 0."""

    def __init__(self, blend: np.ndarray) -> None:
        self.linear, self.offset = blend[:, :3, :3], blend[:, :3, 3]
        self.normal_matrix, self.det = _normal_matrices(self.linear)

    def points(self, v: np.ndarray) -> np.ndarray:
        return np.einsum("vij,vj->vi", self.linear, v) + self.offset

    def normals(self, n: np.ndarray) -> np.ndarray:
        return np.einsum("vij,vj->vi", self.normal_matrix, n)

    def tangents(self, t: np.ndarray) -> np.ndarray:
        return np.concatenate([np.einsum("vij,vj->vi", self.linear, t[:, :3]),
                               t[:, 3:4] * np.sign(self.det)[:, None]], axis=1)

    def faces(self, f: np.ndarray, vertices: int) -> np.ndarray:
        flip = self.det[f].sum(axis=1) < 0
        if not flip.any():
            return f
        f = f.copy()
        f[flip] = f[flip, ::-1]
        return f


class _Instances(_Rigid):
    """EXT_mesh_gpu_instancing: the rigid rules for n transforms (n, 4, 4) at once, instances that
    flatten the mesh (a zero cofactor matrix) left out. Points, normals and tangents are (n v, k),
    instance after instance; faces (n f, 3) index them (instance i's from i v), reversed in the
    instances that mirror."""

    def __init__(self, worlds: np.ndarray) -> None:
        normal_matrix, det = _normal_matrices(worlds[:, :3, :3])
        keep = normal_matrix.reshape(len(worlds), -1).any(axis=1)
        self.worlds, self.det, self.normal_matrix = worlds[keep], det[keep], normal_matrix[keep]

    def points(self, v: np.ndarray) -> np.ndarray:
        return (np.einsum("nij,vj->nvi", self.worlds[:, :3, :3], v) + self.worlds[:, None, :3, 3]).reshape(-1, 3)

    def normals(self, n: np.ndarray) -> np.ndarray:
        return np.einsum("nij,vj->nvi", self.normal_matrix, n).reshape(-1, 3)

    def tangents(self, t: np.ndarray) -> np.ndarray:
        xyz = np.einsum("nij,vj->nvi", self.worlds[:, :3, :3], t[:, :3])
        w = t[None, :, 3:4] * np.sign(self.det)[:, None, None]
        return np.concatenate([xyz, np.broadcast_to(w, xyz.shape[:2] + (1,))], axis=2).reshape(-1, 4)

    def faces(self, f: np.ndarray, vertices: int) -> np.ndarray:
        out = f[None] + (np.arange(len(self.worlds)) * vertices)[:, None, None]
        out[self.det < 0] = out[self.det < 0][:, :, ::-1]
        return out.reshape(-1, 3)
