"""Per-hit surface data that loaders hand to shading: vertex colours (glTF COLOR_0), MTL cut-outs
(alpha_tex), bump maps (bump_tex) and the anisotropy direction, on scenes built in the tests."""
import numpy as np
import pytest

import pathtracer
from pathtracer.scene.materials import ALPHA_MASK, Materials
from pathtracer.materials.registry import KIND_UNLIT
from pathtracer.scene.camera import Camera
from pathtracer.scene.scene import CornerData, build_scene
from pathtracer.materials.frames import ShadingFrames
from pathtracer.materials.params import params
from pathtracer.scene.textures import Texture
from pathtracer.materials.params import Parameters

IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)


def _quad(size=1.0, z=0.0):
    """Two CCW triangles covering [0, size]^2 at height z, facing +z, and their uvs (u = x / size,
    v = y / size)."""
    s = size
    corners = np.array([[[0, 0, z], [s, 0, z], [s, s, z]], [[0, 0, z], [s, s, z], [0, s, z]]], float)
    uv = corners[:, :, :2] / s
    return corners, uv


def _camera():
    return Camera(position=np.array([0.5, 0.5, 2.0]), forward=np.array([0, 0, -1.0]), up=np.array([0, 1.0, 0]),
                  fov_y=2 * np.degrees(np.arctan(0.25)))


def test_vertex_colours_multiply_the_albedo_exactly_per_corner():
    corners, _ = _quad()
    colors = np.array([[[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1]], [[0.5, 0.5, 0.5, 1], [0.25, 0.5, 1, 1],
                                                                    [1, 1, 1, 1]]], float)
    mats = Materials.from_rows([{"name": "m", "albedo": (0.5, 1.0, 0.8)}])
    scene = build_scene(corners, np.zeros(2), mats, [], corner_data=CornerData(colors=colors))
    prim = np.array([0, 0, 0, 1, 0])
    bu = np.array([0, 1, 0, 1, 0.25], np.float32)
    bv = np.array([0, 0, 1, 0, 0.5], np.float32)
    P = params(scene, ("albedo",), np.zeros(5, np.int32), prim, bu, bv)
    expected = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.25, 0.5, 1],
                         [0.25 * 1 + 0.25 * 0 + 0.5 * 0, 0.25 * 0 + 0.25 * 1 + 0.5 * 0, 0.5]]).T
    np.testing.assert_allclose(P.albedo, expected * np.array([0.5, 1.0, 0.8])[:, None], rtol=1e-6)


def test_white_vertex_colours_cost_nothing_and_missing_ones_are_white():
    corners, _ = _quad()
    mats = Materials.from_rows([{"name": "m"}])
    white = np.ones((2, 3, 4))
    assert build_scene(corners, np.zeros(2), mats, [], corner_data=CornerData(colors=white)).color is None
    partial = np.full((2, 3, 4), np.nan)
    partial[1] = [0.2, 0.4, 0.6, 1.0]
    scene = build_scene(corners, np.zeros(2), mats, [], corner_data=CornerData(colors=partial))
    assert np.all(scene.color[0] == 1) and np.allclose(scene.color[1].reshape(3, 4)[:, :3], [0.2, 0.4, 0.6])


def _lamp_behind(scene_corners, rows, material, **data):
    """The scene's triangles in front of an emitter of radiance 1 at z = -1 facing +z."""
    back = np.array([[[-5, -5, -1], [5, -5, -1], [5, 5, -1]], [[-5, -5, -1], [5, 5, -1], [-5, 5, -1]]], float)
    rows = rows + [{"name": "lamp", "albedo": (0, 0, 0), "emission": (1, 1, 1)}]
    return np.concatenate([scene_corners, back]), np.concatenate([material, [len(rows) - 1] * 2]), rows


def test_vertex_colour_alpha_cuts_out_a_masked_surface():
    corners, _ = _quad()
    colors = np.ones((2, 3, 4))
    colors[1, :, 3] = 0.0  # the upper-left triangle transparent
    c, mat, rows = _lamp_behind(corners, [{"name": "m", "albedo": (0, 0, 0), "alpha_mode": ALPHA_MASK}], [0, 0])
    colors = np.concatenate([colors, np.ones((2, 3, 4))])
    scene = build_scene(c, mat, Materials.from_rows(rows), [], corner_data=CornerData(colors=colors))
    image = pathtracer.render(scene, 4, 4, spp=4, max_depth=1, camera=_camera()).image
    # rows run top (y = 1) to bottom; the triangle x < y (upper left) shows the lamp
    assert image[0, 0].min() == 1 and image[3, 3].max() == 0


def test_alpha_texture_cuts_out_like_mtl_map_d():
    corners, uv = _quad()
    mask = np.zeros((1, 2, 1), np.float32)
    mask[0, 0, 0] = 1.0  # left texel opaque, right texel cut out
    rows = [{"name": "m", "albedo": (0, 0, 0), "alpha_mode": ALPHA_MASK, "alpha_tex": (0, 0, IDENTITY)}]
    c, mat, rows = _lamp_behind(corners, rows, [0, 0])
    uvs = np.concatenate([uv, np.zeros((2, 3, 2))])
    scene = build_scene(c, mat, Materials.from_rows(rows), [], corner_data=CornerData(uvs={0: uvs}),
                        textures=[Texture(mask, 33071, 33071)])
    image = pathtracer.render(scene, 4, 4, spp=4, max_depth=1, camera=_camera()).image
    assert np.all(image[:, 0] == 0) and np.all(image[:, 3] == 1)


def test_unlit_emission_is_multiplied_by_the_vertex_colour():
    corners, _ = _quad()
    colors = np.ones((2, 3, 4))
    colors[:, :, :3] = [0.25, 0.5, 1.0]
    rows = [{"name": "u", "kind": KIND_UNLIT, "albedo": (1, 1, 1), "emission": (0.8, 0.8, 0.8)}]
    scene = build_scene(corners, np.zeros(2), Materials.from_rows(rows), [], corner_data=CornerData(colors=colors))
    image = pathtracer.render(scene, 4, 4, spp=1, max_depth=1, camera=_camera()).image
    np.testing.assert_allclose(image.reshape(-1, 3), np.tile([0.2, 0.4, 0.8], (16, 1)), rtol=1e-6)


def _bump_frames(size, bump_scale, slope):
    """ShadingFrames of a quad of side `size` with a height ramp h = slope u (one-channel float
    texture, texel centres (i + 0.5) / W, so bilinear lookups are exactly linear inside)."""
    corners, uv = _quad(size)
    width = 64
    ramp = (slope * (np.arange(width) + 0.5) / width).astype(np.float32).reshape(1, width, 1)
    rows = [{"name": "m", "bump_tex": (0, 0, IDENTITY), "bump_scale": bump_scale}]
    scene = build_scene(corners, np.zeros(2), Materials.from_rows(rows), [], corner_data=CornerData(uvs={0: uv}),
                        textures=[Texture(np.repeat(ramp, 4, axis=0), 33071, 33071)])
    return scene, ShadingFrames(scene, np.ascontiguousarray(scene.normal.T))


@pytest.mark.parametrize("size", [1.0, 1000.0, 1e-3])
@pytest.mark.parametrize("bump_scale", [0.5, -2.0])
def test_bump_map_tilts_the_normal_by_the_height_slope_at_any_scale(size, bump_scale):
    scene, frames = _bump_frames(size, bump_scale, slope=0.5)
    m = 6
    prim, bu, bv = np.array([0, 0, 1, 1, 0, 1]), np.float32([0.5, 0.3, 0.2, 0.4, 0.6, 0.1]), \
        np.float32([0.2, 0.1, 0.5, 0.2, 0.1, 0.6])
    normal = np.tile(np.float32([0, 0, 1])[:, None], (1, m))
    direction = np.tile(np.float32([0, 0, -1])[:, None], (1, m))
    n = frames.normal(prim, bu, bv, np.ones(m, np.float32), normal, direction, np.zeros(m, np.int32))
    # displacement d = s h, s = bump_scale sqrt|dP/du x dP/dv| = bump_scale size: n' ~ (-s dh/dx, 0, 1)
    k = bump_scale * 0.5
    expected = np.array([-k, 0.0, 1.0]) / np.hypot(k, 1.0)
    np.testing.assert_allclose(n, np.tile(expected[:, None], (1, m)), atol=2e-5)


def test_flat_bump_map_leaves_the_normal_unchanged():
    scene, frames = _bump_frames(1.0, 1.0, slope=0.0)
    normal = np.float32([[0], [0], [1]])
    n = frames.normal(np.array([0]), np.float32([0.3]), np.float32([0.3]), np.ones(1, np.float32), normal,
                      -normal, np.zeros(1, np.int32))
    np.testing.assert_array_equal(n, normal)


@pytest.mark.parametrize("rotation", [0.0, 0.7, -2.0])
def test_anisotropy_direction_follows_the_uv_tangent_and_rotation(rotation):
    corners, uv = _quad()
    rows = [{"name": "m", "anisotropy": 0.5, "anisotropy_rotation": rotation}]
    scene = build_scene(corners, np.zeros(2), Materials.from_rows(rows), [], corner_data=CornerData(uvs={0: uv}))
    frames = ShadingFrames(scene, np.ascontiguousarray(scene.normal.T))
    m = 3
    shade = np.tile(np.float32([0, 0, 1])[:, None], (1, m))
    tangent = np.tile(np.float32([0, 1, 0])[:, None], (1, m))  # a local frame turned 90 degrees from u
    bitangent = np.tile(np.float32([-1, 0, 0])[:, None], (1, m))
    P = Parameters()
    frames.anisotropy_directions(P, np.zeros(m, np.int32), np.array([0, 1, 0]), np.float32([0.2, 0.3, 0.5]),
                                 np.float32([0.1, 0.3, 0.2]), shade, tangent, bitangent)
    # world direction: cos r dP/du + sin r (-dP/dv) = (cos r, -sin r, 0) (uv v runs along +y here)
    world = np.array([np.cos(rotation), -np.sin(rotation), 0.0])
    np.testing.assert_allclose(P.aniso_cos, np.full(m, world @ [0, 1, 0]), atol=1e-6)
    np.testing.assert_allclose(P.aniso_sin, np.full(m, world @ [-1, 0, 0]), atol=1e-6)


def test_bump_map_normal_does_not_depend_on_how_the_uv_transform_flips_v():
    """The same height field on the surface, once from uvs with v running down (identity transform),
    once from OBJ-style uvs with v up and the map's flip v' = 1 - v: the same normal."""
    corners, uv = _quad()
    height = 64
    ramp = (0.5 * (np.arange(height) + 0.5) / height).astype(np.float32).reshape(height, 1, 1)
    texture = Texture(np.repeat(ramp, 4, axis=1), 33071, 33071)
    normals = []
    for stored, transform in ((np.stack([uv[..., 0], 1 - uv[..., 1]], -1), IDENTITY), (uv, (1, 0, 0, 0, -1, 1))):
        rows = [{"name": "m", "bump_tex": (0, 0, transform), "bump_scale": 1.0}]
        scene = build_scene(corners, np.zeros(2), Materials.from_rows(rows), [],
                            corner_data=CornerData(uvs={0: stored}), textures=[texture])
        frames = ShadingFrames(scene, np.ascontiguousarray(scene.normal.T))
        normal = np.float32([[0], [0], [1]])
        normals.append(frames.normal(np.array([0]), np.float32([0.4]), np.float32([0.3]), np.ones(1, np.float32),
                                     normal, -normal, np.zeros(1, np.int32)))
    np.testing.assert_allclose(normals[0], normals[1], atol=1e-6)
    assert abs(normals[0][1, 0]) > 0.1  # the ramp along v tilts the normal in y
