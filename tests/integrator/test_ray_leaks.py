"""Rays that leak through closed meshes, cast as the renderer casts them (issue 11).

accel.Accelerator has two Embree scene modes (robust=True: RTC_SCENE_FLAG_ROBUST, robust=False:
RTC_SCENE_FLAG_NONE). Every test runs in both. A closed mesh seen from inside must stop every ray;
a ray that enters a closed cube through one of its edges or vertices must stop there. In the
default mode (accel.EMBREE_ROBUST) the leaks asserted zero below must be zero; the other mode
reports its leaks as an expected failure (pytest -rx shows the counts), or passes if it has none.

Measured with this file's rays and seeds (Embree 4 via embreex 4.4.0.post1), leaks ROBUST / NONE:
  sphere (1,280 triangles) seen from inside:
    random rays from interior points                      0 / 0      of 20,000
    rays leaving offset surface points (RayOffsets)       0 / 2      of 400,000 (the 2: grazing, near edges)
    rays aimed at edge points, from inside                0 / 537    of 11,520
    grazing rays through edge points                      0 / 71     of 7,680
    rays aimed at vertices, from inside                   2 / 554    of 5,136
    grazing rays through vertices                         0 / 232    of 5,136
  6 cubes seen from outside, rays entering through
    edge points (cube edges and face diagonals)           0 / 1,051  of 13,824
    vertices                                              0 / 329    of 2,304
  closed Cornell box, diffuse paths, rays escaping        0 / 0      of 1.6M (40M measured: 0 / 0)
ROBUST is watertight along shared edges (its test tolerates rounding), not exactly at shared
vertices: a ray aimed exactly at one can still slip through (0-0.5% of such rays over icospheres
of 80 to 5,120 triangles, 0.02% of grazing ones). The renderer's rays (from offset surface points)
never aim exactly at an edge or a vertex: no ROBUST leak; NONE leaked 2 in 400,000 grazing rays
from points within 1e-4 of an edge, none of the cosine-distributed ones.

"exact corners" are the float32 scene coordinates of the shared vertices. scene.scene.corners() (what
the integrator gives Embree) is exactly those (test_scene_corners_are_watertight); it once rebuilt
corners as v0 + (v1 - v0) in float32, which moved 0.6-5% of the corners of these meshes by an ulp
and opened cracks that ROBUST leaked through too.
"""
from __future__ import annotations

import numpy as np
import pytest

import pathtracer.io.obj
from pathtracer.integrator import accel
from pathtracer.integrator.accel import Accelerator, RayOffsets
from pathtracer.bench.scenes import icosphere, quad
from pathtracer.core.vector import orthonormal_basis
from pathtracer.core.warps import square_to_cosine_hemisphere
from pathtracer.scene.materials import Materials
from pathtracer.scene.scene import build_scene

from tests.conftest import CORNELL_OBJ

F32 = np.float32
MODES = [pytest.param(True, id="robust"), pytest.param(False, id="none")]
VERTEX_LEAKS = 0.01  # the share of rays aimed exactly at vertices that the default mode may leak


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def edges_of(faces):
    """(k, 2) the undirected edges, and for each the (2,) faces that share it."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(directed, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    owner = np.tile(np.arange(len(faces)), 3)[order]
    assert np.all(key[order][0::2] == key[order][1::2]), "not closed"
    return key[order][0::2], owner.reshape(-1, 2)


def vertex_faces(faces, n_vertices):
    return [np.flatnonzero(np.any(faces == i, axis=1)) for i in range(n_vertices)]


class Mesh:
    """A closed mesh as the renderer holds it: world corners through build_scene (float32, recentred)."""

    def __init__(self, vertices, faces) -> None:
        self.faces = faces
        self.scene = build_scene(vertices[faces], np.zeros(len(faces), int), Materials.from_rows([{"name": "m"}]))
        self.v32 = (vertices - self.scene.center).astype(F32)  # the shared vertices in scene coordinates
        self.exact = self.v32[faces]  # corners exactly shared between triangles
        c = self.exact.astype(np.float64)
        self.normal = unit(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]))
        self.edges, self.edge_faces = edges_of(faces)
        self.vertex_faces = vertex_faces(faces, len(vertices))

    def targets(self, rng):
        """Points on edges (midpoints and random points, float32) and the faces that share them."""
        a, b = self.v32[self.edges[:, 0]], self.v32[self.edges[:, 1]]
        f = rng.uniform(0.1, 0.9, (len(a), 1)).astype(F32)
        points = np.concatenate([(a + b) * F32(0.5), a + f * (b - a)])
        return points.astype(np.float64), np.concatenate([self.edge_faces, self.edge_faces])


def cast(acc, o, d, t_max):
    """Both of the renderer's casts: (prim of intersect, occluded) for rays (n, 3) float64."""
    o, d = np.ascontiguousarray(o.T, F32), np.ascontiguousarray(d.T, F32)
    _, prim, _, _ = acc.intersect(o, d)
    return prim, acc.occluded(o, d, np.broadcast_to(F32(t_max), o.shape[1:]).copy())


def check(leaks: int, n: int, robust: bool, what: str, allowed: float = 0.0) -> None:
    """Zero leaks (or a share up to `allowed`) in the default mode; in the other, an expected
    failure that reports the count."""
    message = f"{what}: {leaks} of {n} rays leak with robust={robust}"
    if robust == accel.EMBREE_ROBUST:
        assert leaks <= allowed * n, message
    elif leaks:
        pytest.xfail(message)


# ------------------------------------------------------------------ (a) a sphere seen from inside
SPHERE = (3, 1.3, (10.3, -4.2, 7.1))  # level (1,280 triangles), radius, centre


@pytest.fixture(scope="module")
def sphere():
    level, radius, centre = SPHERE
    v, f = icosphere(level)
    mesh = Mesh(v * radius + np.array(centre), f)
    mesh.centre = (np.array(centre) - mesh.scene.center)
    mesh.inradius = float(np.min(np.abs(np.sum((mesh.exact[:, 0] - mesh.centre) * mesh.normal, axis=1))))
    return mesh


def interior_points(mesh, rng, n):
    """Uniform points of the ball of 0.95 x the mesh's inradius (inside the polyhedron)."""
    return mesh.centre + 0.95 * mesh.inradius * unit(rng.normal(size=(n, 3))) * rng.random((n, 1)) ** (1 / 3)


def escapes(mesh, corners, robust, o, d):
    prim, occluded = cast(Accelerator(corners, robust=robust), o, d, 1e4)
    return int(np.count_nonzero((prim < 0) | ~occluded))


@pytest.mark.parametrize("robust", MODES)
def test_sphere_random_rays_from_inside(sphere, robust):
    rng = np.random.default_rng(1)
    o = interior_points(sphere, rng, 20000)
    d = unit(rng.normal(size=o.shape))
    leaks = escapes(sphere, sphere.scene.corners(), robust, o, d)
    assert leaks == 0, f"{leaks} of {len(o)} random rays escape with robust={robust}"  # either mode


def surface_rays(scene, rng, n, near_edges: bool, grazing: bool):
    """Rays as the integrator casts them from a hit: p = v0 + u e1 + v e2 (float32), origin
    p + eps n with n the normal facing into the sphere and eps from accel.RayOffsets; cosine
    directions, or grazing ones (cos 1e-6 .. 1e-2). near_edges: points within 1e-7 .. 1e-4 (in
    barycentrics) of an edge or a vertex."""
    offsets = RayOffsets(scene)
    tri = rng.integers(0, scene.n_triangles, n)
    b = rng.random(n)
    if near_edges:
        small = np.exp(rng.uniform(np.log(1e-7), np.log(1e-4), n))
        which = rng.integers(0, 4, n)
        u = np.choose(which, [small, b, (1 - small) * b, small])
        v = np.choose(which, [b * (1 - small), small, (1 - small) * (1 - b), small])
    else:
        s = np.sqrt(rng.random(n))
        u, v = s * (1 - b), s * b
    u, v = u.astype(F32), v.astype(F32)
    p = scene.v0[tri].T + u * scene.e1[tri].T + v * scene.e2[tri].T
    normal = -scene.normal[tri].T  # the faces look out of the sphere
    origin = p + offsets.at(p, offsets.err[tri]) * normal
    if grazing:
        z = np.exp(rng.uniform(np.log(1e-6), np.log(1e-2), n)).astype(F32)
        phi = rng.uniform(0, 2 * np.pi, n)
        x, y = (np.sqrt(1 - z * z) * np.cos(phi)).astype(F32), (np.sqrt(1 - z * z) * np.sin(phi)).astype(F32)
    else:
        x, y, z = square_to_cosine_hemisphere(rng.random(n, dtype=F32), rng.random(n, dtype=F32))
    t, bt = orthonormal_basis(np.ascontiguousarray(normal))
    return origin.T.astype(np.float64), (x * t + y * bt + z * normal).T.astype(np.float64)


@pytest.mark.parametrize("robust", MODES)
def test_sphere_rays_leaving_its_surface(sphere, robust):
    """Measured, ROBUST / NONE of 100,000 each: cosine 0 / 0, cosine near edges 0 / 0, grazing 0 / 0,
    grazing near edges 0 / 2 (0 / 2-5 with other seeds)."""
    leaks = {}
    for seed, near_edges, grazing in ((1, False, False), (2, True, False), (3, False, True), (4, True, True)):
        o, d = surface_rays(sphere.scene, np.random.default_rng(seed), 100000, near_edges, grazing)
        leaks[(near_edges, grazing)] = escapes(sphere, sphere.scene.corners(), robust, o, d)
    check(sum(leaks.values()), 400000, robust, f"rays from offset surface points {leaks}")


def aimed(mesh, rng, points, faces, per_point: int, grazing: bool):
    """Rays from inside through `points` on the surface, each shared by `faces`: from random
    interior points (one from the centre), or grazing: along one of the faces at X (at 1e-4 .. 0.3
    rad to its plane), from a point below it, so leaving the polyhedron exactly through X."""
    index = np.repeat(np.arange(len(points)), per_point)
    x = points[index]
    if not grazing:
        o = interior_points(mesh, rng, len(x))
        o[::per_point] = mesh.centre
        return o, x - o.astype(F32)
    tri = np.array([rng.choice(faces[i]) for i in index])
    n = mesh.normal[tri]
    toward = mesh.exact[tri].astype(np.float64).mean(axis=1) - x  # into the face from X
    size = np.linalg.norm(toward, axis=1, keepdims=True)
    w = unit(toward + 0.3 * size * unit(np.cross(n, rng.normal(size=x.shape))))
    g = np.exp(rng.uniform(np.log(1e-4), np.log(0.3), (len(x), 1)))
    d = -w * np.cos(g) + n * np.sin(g)
    return x - size * rng.uniform(0.2, 1.0, (len(x), 1)) * d, d


@pytest.mark.parametrize("grazing", [False, True], ids=["from-inside", "grazing"])
@pytest.mark.parametrize("robust", MODES)
def test_sphere_rays_through_edges(sphere, robust, grazing):
    """Measured (exact corners), ROBUST / NONE: from inside 0 / 537 of 11,520, grazing 0 / 71 of
    7,680 (over icospheres of 80-5,120 triangles: NONE ~5% and ~0.5-0.8%, ROBUST 0)."""
    rng = np.random.default_rng(5 + grazing)
    points, faces = sphere.targets(rng)
    o, d = aimed(sphere, rng, points, faces, 3 if not grazing else 2, grazing)
    check(escapes(sphere, sphere.exact, robust, o, d), len(o), robust, "rays through edges")


@pytest.mark.parametrize("grazing", [False, True], ids=["from-inside", "grazing"])
@pytest.mark.parametrize("robust", MODES)
def test_sphere_rays_through_vertices(sphere, robust, grazing):
    """Measured (exact corners), ROBUST / NONE: from inside 2 / 554 of 5,136, grazing 0 / 232 of
    5,136. Over icospheres of 80-5,120 triangles ROBUST leaks 0-0.5% from inside and ~0.02%
    grazing, NONE 7-14% and 3-8%: hence VERTEX_LEAKS, not 0, for the default mode."""
    rng = np.random.default_rng(7 + grazing)
    o, d = aimed(sphere, rng, sphere.v32.astype(np.float64), sphere.vertex_faces, 8, grazing)
    check(escapes(sphere, sphere.exact, robust, o, d), len(o), robust, "rays through vertices", VERTEX_LEAKS)


# ------------------------------------------------------------------ (b) a cube seen from outside
def cube(rng, rotate: bool):
    """A closed cube (shared corners) of side 1.54, rotated at random (or not), off the origin;
    12 triangles facing out, the diagonal of each face chosen at random."""
    p = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) * 0.77
    faces = []
    for axis in range(3):
        for side in (0, 1):
            a, b = [k for k in range(3) if k != axis]
            ring = []
            for i, j in ((0, 0), (1, 0), (1, 1), (0, 1)):
                bits = [0, 0, 0]
                bits[axis], bits[a], bits[b] = side, i, j
                ring.append(4 * bits[0] + 2 * bits[1] + bits[2])
            outward = np.eye(3)[axis] * (1 if side else -1)
            if np.dot(np.cross(p[ring[1]] - p[ring[0]], p[ring[2]] - p[ring[0]]), outward) < 0:
                ring = ring[::-1]
            if rng.random() < 0.5:
                ring = ring[1:] + ring[:1]
            faces += quad(*ring)
    q = np.eye(3)
    if rotate:
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.diag(r))
        q[:, 0] *= np.sign(np.linalg.det(q))  # a rotation, not a reflection: the faces still look out
    return Mesh(p @ q.T + np.array([3.13, -0.41, 1.29]), np.array(faces))


def entering(mesh, rng, points, faces, per_point: int, length: float = 1.0):
    """Rays from outside that enter the solid through `points` (every face at X has d . n < 0),
    grazing the plane of one of them at 1e-4 .. 0.5 rad."""
    o, d, incident = [], [], []
    for x, inc in zip(points, faces):
        normals = np.unique(np.round(mesh.normal[inc], 6), axis=0)
        for _ in range(per_point):
            g = np.exp(rng.uniform(np.log(1e-4), np.log(0.5)))
            while True:
                a = normals[rng.integers(len(normals))]
                ray = -a * np.sin(g) + unit(np.cross(a, rng.normal(size=3))) * np.cos(g)
                if np.all(normals @ ray < -1e-3 * np.sin(g)):
                    break
                g = min(1.0, 1.1 * g)
            o.append(x - length * ray)
            d.append(ray)
            incident.append(inc)
    return np.array(o), np.array(d), incident


@pytest.mark.parametrize("target", ["edges", "vertices"])
@pytest.mark.parametrize("robust", MODES)
def test_cube_rays_entering_through_edges_and_vertices(robust, target):
    """A ray that enters through X must stop at X: intersect must report one of the faces at X
    (not the far side), occluded must see a hit before X + 0.05. Edges are the cube's and the
    faces' diagonals. Measured (exact corners), ROBUST / NONE: edges 0 / 1,051 of 13,824,
    vertices 0 / 329 of 2,304."""
    rng = np.random.default_rng(11 if target == "edges" else 12)
    leaks = n = 0
    for k in range(6):
        mesh = cube(rng, rotate=k > 0)
        if target == "edges":
            points, faces = mesh.targets(rng)
        else:
            points, faces = mesh.v32.astype(np.float64), mesh.vertex_faces
        o, d, incident = entering(mesh, rng, points, faces, 64 if target == "edges" else 48)
        prim, occluded = cast(Accelerator(mesh.exact, robust=robust), o, d, 1.05)
        through = np.array([p not in inc for p, inc in zip(prim, incident)])
        leaks += int(np.count_nonzero(through | ~occluded))
        n += len(o)
    check(leaks, n, robust, f"rays into the cube's {target}", 0.0 if target == "edges" else VERTEX_LEAKS)


# ------------------------------------------------------------------ the renderer's corners
def test_scene_corners_are_watertight(sphere):
    """scene.scene.corners() (the corners the integrator gives Embree) are the shared vertices, bit for
    bit: a closed mesh stays closed. They were once rebuilt as v0 + e1, v0 + e2 in float32, which
    moved 24 of the 3,840 corners of this sphere (33 of the 102 of the closed Cornell box below) by
    an ulp; then ROBUST too leaked rays aimed at the cracks (2 of the 11,520 aimed at the sphere's
    edge points, 4 of the 13,824 into the cubes' edges; 0 with the shared corners)."""
    corners = sphere.scene.corners()
    moved = int(np.count_nonzero(np.any(corners != sphere.exact, axis=2)))
    assert moved == 0, f"scene.corners() moves {moved} of {corners.size // 3} shared corners"


# ------------------------------------------------------------------ the closed Cornell box
def closed_cornell(monkeypatch):
    """The bundled Cornell box (open at +z) closed by a front wall on the four corners of its open
    edges, as a scene; and its light's material."""
    seen = {}
    original = pathtracer.io.obj.build_scene

    def spy(corners, *args, **kwargs):
        seen["corners"] = np.asarray(corners, dtype=np.float64)
        return original(corners, *args, **kwargs)
    monkeypatch.setattr(pathtracer.io.obj, "build_scene", spy)
    scene = pathtracer.load_scene(CORNELL_OBJ)
    monkeypatch.undo()
    world, names = seen["corners"], scene.materials.names
    shell = np.isin(scene.material, [names.index(m) for m in ("red", "green")])
    shell[:6] = True  # floor, ceiling, back wall
    tris = world[shell]
    count = {}
    for t in tris:
        for i in range(3):
            edge = tuple(sorted([tuple(t[i]), tuple(t[(i + 1) % 3])]))
            count[edge] = count.get(edge, 0) + 1
    open_edges = [e for e, k in count.items() if k == 1]
    front = np.array(sorted({p for e in open_edges for p in e}))
    assert len(open_edges) == 4 and len(front) == 4 and np.all(front[:, 2] == front[0, 2]), open_edges
    m = front.mean(axis=0)
    a, b, c, d = front[np.argsort(np.arctan2(front[:, 1] - m[1], front[:, 0] - m[0]))]
    wall = np.array([[a, b, c], [a, c, d]])
    if np.cross(b - a, c - a)[2] > 0:  # face into the box (-z)
        wall = wall[:, ::-1]
    closed = build_scene(np.concatenate([world, wall]), np.concatenate([scene.material, [names.index("white")] * 2]),
                         scene.materials, source="closed Cornell box")
    return closed, names.index("light")


def diffuse_paths(scene, robust, light, n_paths, depth, rng):
    """Diffuse random walks from the front wall, cast as the integrator casts them (hit point from
    v0, e1, e2; origin p + eps n on the incoming side, RayOffsets; cosine directions). Returns
    (rays, escapes, rays that reach the back of a wall or block face: through a surface)."""
    acc, offsets = Accelerator(scene.corners(), robust=robust), RayOffsets(scene)
    tri = rng.integers(scene.n_triangles - 2, scene.n_triangles, n_paths)  # the front wall
    s, b = np.sqrt(rng.random(n_paths, dtype=F32)), rng.random(n_paths, dtype=F32)
    bu, bv, side = s * (1 - b), s * b, np.ones(n_paths, F32)
    rays = escaped = behind = 0
    for _ in range(depth):
        p = scene.v0[tri].T + bu * scene.e1[tri].T + bv * scene.e2[tri].T
        n = scene.normal[tri].T * side
        origin = p + offsets.at(p, offsets.err[tri]) * n
        x, y, z = square_to_cosine_hemisphere(rng.random(len(tri), dtype=F32), rng.random(len(tri), dtype=F32))
        t, bt = orthonormal_basis(np.ascontiguousarray(n))
        d = x * t + y * bt + z * n
        _, prim, hu, hv = acc.intersect(origin, d)
        rays += len(tri)
        hit = prim >= 0
        escaped += int(np.count_nonzero(~hit))
        prim, hu, hv, d = prim[hit], hu[hit], hv[hit], d[:, hit]
        cos = np.sum(d * scene.normal[prim].T, axis=0)
        back = (cos > 0) & (scene.material[prim] != light)  # only the light is seen from behind
        behind += int(np.count_nonzero(back))
        tri, bu, bv, side = prim[~back], hu[~back], hv[~back], -np.sign(cos[~back]).astype(F32)
    return rays, escaped, behind


@pytest.mark.parametrize("robust", MODES)
def test_closed_cornell_box_paths_do_not_escape(monkeypatch, robust):
    """No ray escapes the closed box (measured: 0 of 40M rays in either mode). A ray can graze a
    block's edge within an ulp and be seen on the back of one face only (ROBUST: its tolerance
    takes the exit face; NONE: it misses the entry face): measured 1-2 in 40M rays in either
    mode, so a few are allowed here."""
    scene, light = closed_cornell(monkeypatch)
    rays, escaped, behind = diffuse_paths(scene, robust, light, 200000, 8, np.random.default_rng(21))
    assert escaped == 0, f"{escaped} of {rays} rays escaped the closed box (robust={robust})"
    assert behind <= 3, f"{behind} of {rays} rays went through a surface (robust={robust})"
