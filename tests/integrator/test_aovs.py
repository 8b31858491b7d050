"""AOVs (albedo, normal, depth, position) as the integrator records them."""
from __future__ import annotations

import numpy as np
import pytest

from pathtracer.integrator.path import AOV_LAYOUT, AOV_ROWS, PathIntegrator
from pathtracer.render.settings import RenderSettings
from pathtracer.materials.registry import KIND_MIRROR

from tests.conftest import make_scene, quad


def _trace(scene, origin, direction, max_depth=4):
    integ = PathIntegrator(scene, RenderSettings(max_depth=max_depth, background=(0.2, 0.2, 0.2)))
    aov = np.zeros((AOV_ROWS, direction.shape[1]), np.float32)
    radiance = integ.trace(origin, direction, np.random.default_rng(0), None, aov)
    plain = integ.trace(origin, direction, np.random.default_rng(0), None)
    return aov, radiance, plain


def _rays(scene, n, origin, target_lo, target_hi, rng):
    """n rays from the world point origin towards random world points of the box [target_lo,
    target_hi], in scene coordinates: (origins, directions) (3, n) float32."""
    t = rng.uniform(target_lo, target_hi, (n, 3))
    d = t - np.asarray(origin, float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.asarray(origin, float) - scene.center
    return np.repeat(o.astype(np.float32)[:, None], n, axis=1), np.ascontiguousarray(d.T, np.float32)


@pytest.mark.parametrize("max_depth", [1, 4])
def test_first_hit_aovs_of_a_diffuse_floor_and_the_radiance_is_unchanged(max_depth):
    """A floor y = 0 of albedo (0.2, 0.5, 0.8) seen from (0, 2, 0) (scene centre at its middle):
    every ray hits it; depth is the distance along the ray, position the world hit point (y = 0),
    the normal +y, the albedo the floor's; asking for AOVs does not change the radiance."""
    floor = quad((-5, 0, -5), (-5, 0, 5), (5, 0, 5), (5, 0, -5))
    scene = make_scene([(floor, {"albedo": (0.2, 0.5, 0.8)})])
    rng = np.random.default_rng(1)
    world_origin = np.array([0.3, 2.0, -0.4])
    o, d = _rays(scene, 2000, world_origin, (-4, 0, -4), (4, 0, 4), rng)
    aov, radiance, plain = _trace(scene, o, d, max_depth)
    assert np.array_equal(radiance, plain)
    position = aov[AOV_LAYOUT["position"]].astype(np.float64)
    np.testing.assert_allclose(position[1], 0.0, atol=1e-5)
    t = aov[AOV_LAYOUT["depth"]][0]
    np.testing.assert_allclose(t, np.linalg.norm(position.T - world_origin, axis=1), rtol=1e-5)
    np.testing.assert_allclose(aov[AOV_LAYOUT["normal"]], np.array([[0], [1], [0]]) * np.ones((1, 2000)), atol=1e-6)
    np.testing.assert_allclose(aov[AOV_LAYOUT["albedo"]], np.array([[0.2], [0.5], [0.8]]) * np.ones((1, 2000)),
                               rtol=1e-6)


def test_albedo_and_normal_pass_through_a_mirror_to_the_first_non_delta_hit():
    """A mirror (tint 0.5) at y = 0 facing up and a diffuse ceiling (albedo 0.6) at y = 3 facing
    down; rays from y = 1 going down see the ceiling in the mirror: albedo 0.5 x 0.6, normal -y;
    depth and position stay those of the mirror hit."""
    mirror = quad((-50, 0, -50), (-50, 0, 50), (50, 0, 50), (50, 0, -50))
    ceiling = quad((-50, 3, -50), (50, 3, -50), (50, 3, 50), (-50, 3, 50))
    scene = make_scene([(mirror, {"kind": KIND_MIRROR, "specular": (0.5, 0.5, 0.5)}),
                        (ceiling, {"albedo": (0.6, 0.6, 0.6)})])
    rng = np.random.default_rng(2)
    o, d = _rays(scene, 1000, (0.0, 1.0, 0.0), (-1, 0, -1), (1, 0, 1), rng)
    aov, _, _ = _trace(scene, o, d)
    np.testing.assert_allclose(aov[AOV_LAYOUT["albedo"]], 0.3, rtol=1e-6)
    np.testing.assert_allclose(aov[AOV_LAYOUT["normal"]][1], -1.0, atol=1e-6)
    np.testing.assert_allclose(aov[AOV_LAYOUT["position"]][1], 0.0, atol=1e-5)


def test_rays_that_miss_everything_have_zero_aovs():
    floor = quad((-1, 0, -1), (-1, 0, 1), (1, 0, 1), (1, 0, -1))
    scene = make_scene([(floor, {"albedo": (1, 1, 1)})])
    o, d = _rays(scene, 50, (0.0, 1.0, 0.0), (-1, 5, -1), (1, 5, 1), np.random.default_rng(3))  # up, away
    aov, radiance, _ = _trace(scene, o, d)
    assert (aov == 0).all() and np.allclose(radiance, 0.2)


def test_render_aov_layers_have_their_channels_and_leave_the_image_unchanged(tmp_path):
    """render(aovs=...) gives the layers asked for, (H, W, k), averaged over the samples; the
    beauty image is bit-identical to the render without AOVs; the CLI writes them as named EXR
    channels (albedo.R/G/B, normal.X/Y/Z, depth.Z, position.X/Y/Z, variance.R/G/B)."""
    import OpenEXR

    import pathtracer
    from pathtracer.cli import main
    from click.testing import CliRunner

    from tests.conftest import CORNELL_OBJ
    from pathtracer.scene.camera import frame_bbox
    scene = pathtracer.load_scene(CORNELL_OBJ)
    front = frame_bbox(scene.bbox_min, scene.bbox_max, aspect=20 / 12, direction=(0, 0, 1))  # into the box's opening
    kw = dict(width=20, height=12, spp=4, seed=3, camera=front)
    plain = pathtracer.render(scene, **kw)
    with_aovs = pathtracer.render(scene, **kw, aovs="albedo,normal, depth,position,variance")
    assert np.array_equal(plain.image, with_aovs.image)
    shapes = {name: layer.shape for name, layer in with_aovs.aovs.items()}
    assert shapes == {"albedo": (12, 20, 3), "normal": (12, 20, 3), "depth": (12, 20, 1),
                      "position": (12, 20, 3), "variance": (12, 20, 3)}
    # the image is wider than the box's opening: its sides see nothing (every AOV 0 there)
    depth = with_aovs.aovs["depth"][..., 0]
    normal_length = np.linalg.norm(with_aovs.aovs["normal"], axis=2)
    assert (normal_length <= 1 + 1e-5).all() and (normal_length[depth == 0] == 0).all()
    inside = normal_length > 1 - 1e-5  # every sample of the pixel hit one wall: a unit normal
    assert inside.mean() > 0.15 and (depth[inside] > 0).all()
    albedo = with_aovs.aovs["albedo"]
    assert (albedo >= 0).all() and (albedo <= 1).all() and albedo.max() > 0.3 and (albedo[depth == 0] == 0).all()
    # world positions of those pixels lie in the scene's bounding box
    lo, hi = scene.bbox_min - 1e-3 * scene.extent, scene.bbox_max + 1e-3 * scene.extent
    pos = with_aovs.aovs["position"][inside]
    assert ((pos >= lo) & (pos <= hi)).all()

    out = tmp_path / "a.exr"
    result = CliRunner().invoke(main, ["render", CORNELL_OBJ, "-o", str(out), "--width", "20", "--height", "12",
                                       "--spp", "4", "--seed", "3", "--aov", "albedo,normal", "--aov", "depth", "-q"])
    assert result.exit_code == 0, result.output
    channels = {c.name for c in OpenEXR.File(str(out)).parts[0].header["channels"]}
    assert {"albedo.R", "albedo.G", "albedo.B", "normal.X", "normal.Y", "normal.Z", "depth.Z"} <= channels


def test_bad_aov_names_are_refused_with_the_option_named():
    from click.testing import CliRunner

    from pathtracer.cli import main
    from pathtracer.render.settings import RenderSettings, SettingsError

    from tests.conftest import CORNELL_OBJ
    with pytest.raises(SettingsError, match="aovs"):
        RenderSettings(aovs="albedo,colour")
    assert RenderSettings(aovs=["depth,albedo", "depth"]).aovs == ("depth", "albedo")
    result = CliRunner().invoke(main, ["render", CORNELL_OBJ, "--aov", "albedo,bogus"])
    assert result.exit_code == 2 and "--aov" in result.output
