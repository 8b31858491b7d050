"""Shading normals: smooth spheres without black pixels, no light through surfaces."""
import numpy as np

import pathtracer
from pathtracer.scene.camera import Camera
from pathtracer.scene.scene import CornerData, build_scene
from pathtracer.scene.materials import Materials


def _sphere(n_theta=6, n_phi=12, radius=1.0):
    """A coarse UV sphere: corners (k, 3, 3) wound outward and its exact normals."""
    tris = []
    for i in range(n_theta):
        t0, t1 = np.pi * i / n_theta, np.pi * (i + 1) / n_theta
        for j in range(n_phi):
            p0, p1 = 2 * np.pi * j / n_phi, 2 * np.pi * (j + 1) / n_phi
            pt = lambda t, p: radius * np.array([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)])
            a, b, c, d = pt(t0, p0), pt(t0, p1), pt(t1, p1), pt(t1, p0)
            if i > 0:
                tris.append([a, b, c])
            if i < n_theta - 1:
                tris.append([a, c, d])
    corners = np.array(tris)
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    corners[np.sum(n * corners.mean(axis=1), axis=1) < 0] = corners[np.sum(n * corners.mean(axis=1), axis=1) < 0][:, ::-1]
    return corners, corners / radius


def _cam(position, target, fov=40.0):
    position = np.asarray(position, float)
    return Camera(position=position, forward=np.asarray(target, float) - position,
                  up=np.array([0.0, 1.0, 0.0]), fov_y=fov)


def test_smooth_low_poly_sphere_has_no_black_pixels_in_a_furnace():
    corners, normals = _sphere()
    mats = Materials.from_rows([{"name": "white", "albedo": (0.8, 0.8, 0.8)}])
    scene = build_scene(corners, np.zeros(len(corners)), mats, [], corner_data=CornerData(normals=normals))
    assert scene.shading_normal is not None
    result = pathtracer.render(scene, 48, 48, spp=16, max_depth=-1, background=(1, 1, 1),
                               camera=_cam((0, 0.3, 4), (0, 0, 0), fov=35))
    image = result.image[:, :, 0]
    assert np.all(np.isfinite(image)) and image.min() > 0.3, image.min()
    assert image.max() <= 1.0 + 1e-6


def test_tilted_shading_normals_do_not_leak_light_through_a_floor():
    """A floor whose shading normals lean 80 degrees, with the only light below it: nothing above
    the floor may be lit, whatever the shading normal claims."""
    floor = np.array([[[-5, 0, -5], [-5, 0, 5], [5, 0, 5]], [[-5, 0, -5], [5, 0, 5], [5, 0, -5]]], float)
    tilt = np.array([np.sin(np.radians(80)), np.cos(np.radians(80)), 0.0])
    normals = np.broadcast_to(tilt, (2, 3, 3)).copy()
    lamp = np.array([[[-1, -1, -1], [1, -1, -1], [1, -1, 1]], [[-1, -1, -1], [1, -1, 1], [-1, -1, 1]]], float)
    lamp = lamp[:, ::-1]  # faces +y: towards the floor's underside
    corners = np.concatenate([floor, lamp])
    all_normals = np.concatenate([normals, np.full((2, 3, 3), np.nan)])
    mats = Materials.from_rows([{"name": "floor", "albedo": (0.9, 0.9, 0.9)},
                                {"name": "lamp", "albedo": (0, 0, 0), "emission": (10, 10, 10)}])
    scene = build_scene(corners, np.array([0, 0, 1, 1]), mats, [], corner_data=CornerData(normals=all_normals))
    result = pathtracer.render(scene, 16, 16, spp=16, max_depth=4,
                               camera=_cam((0, 3, 3), (0, 0, 0), fov=50))
    assert np.all(result.image == 0)
