"""The default light of a scene that nothing lights (render/default_light.py), on the Khronos
models in ../shared/scenes and on scenes made here."""
import numpy as np
import pytest
from click.testing import CliRunner

import pathtracer
from pathtracer.cli import main
from pathtracer.render.default_light import DEFAULT_BACKGROUND, needs_default_light
from tests.conftest import CORNELL_GLTF, shared_scene


def _render(path, **options):
    return pathtracer.render(pathtracer.load_scene(path), width=24, spp=2, **options)


def test_a_model_without_any_light_is_lit_by_the_default():
    """Box.glb (Khronos): no emitter, no light; a glTF viewer shows it under an environment."""
    r = _render(shared_scene("Box/Box.glb"), default_light=True)
    assert r.settings["default_light"] == "white background 1,1,1" and r.settings["background"] == DEFAULT_BACKGROUND
    assert r.image.mean() > 0.1
    assert "default_light" not in _render(shared_scene("Box/Box.glb"), allow_dark=True).settings  # off by default


@pytest.mark.parametrize("path, lit", [
    (CORNELL_GLTF, False),  # its ceiling light lights the room
    ("EmissiveStrengthTest/EmissiveStrengthTest.glb", False),  # emitting cubes: most of what is seen emits
    ("LightsPunctualLamp/glTF/LightsPunctualLamp.gltf", False),  # punctual lights: no probe at all
    ("TransmissionTest/TransmissionTest.glb", False),  # its emissive backdrop lights 0.86 of the seen pixels
    ("SpecularTest/SpecularTest.glb", True),  # no emitter, no light
])
def test_which_scenes_get_the_default(path, lit):
    path = path if path == CORNELL_GLTF else shared_scene(path)
    scene = pathtracer.load_scene(path)
    assert needs_default_light(scene, pathtracer.RenderSettings(default_light=True, width=48)) is lit


def test_a_scene_lit_by_its_emitters_renders_bit_for_bit_as_without_the_option():
    a, b = _render(CORNELL_GLTF, default_light=True), _render(CORNELL_GLTF)
    assert np.array_equal(a.image, b.image) and "default_light" not in a.settings


def test_emitters_that_light_nothing_seen_get_the_default(tmp_path):
    """A floor seen from above, its only emitter under it facing down (an emissive texture's glow
    on a dark model, as DamagedHelmet's): the camera sees no lit pixel."""
    (tmp_path / "s.mtl").write_text("newmtl floor\nKd 0.8 0.8 0.8\nnewmtl lamp\nKd 0 0 0\nKe 5 5 5\n")
    (tmp_path / "s.obj").write_text(
        "mtllib s.mtl\nv -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nv -0.1 -1 -0.1\nv 0.1 -1 -0.1\nv 0.1 -1 0.1\nv -0.1 -1 0.1\n"
        "usemtl floor\nf 1 4 3\nf 1 3 2\nusemtl lamp\nf 5 6 7\nf 5 7 8\n")
    scene = pathtracer.load_scene(str(tmp_path / "s.obj"))
    settings = dict(look_from=(0, 3, 0.01), look_at=(0, 0, 0), width=24, spp=2)
    assert needs_default_light(scene, pathtracer.RenderSettings(default_light=True, **settings))
    r = pathtracer.render(scene, default_light=True, **settings)
    assert "default_light" in r.settings and r.image.mean() > 0.1
    assert not needs_default_light(scene, pathtracer.RenderSettings(default_light=True, background=(0.1, 0.1, 0.1),
                                                                    **settings))


def test_the_cli_lights_a_dark_model_and_says_so(tmp_path):
    runner = CliRunner()
    out = tmp_path / "box.exr"
    result = runner.invoke(main, ["render", shared_scene("Box/Box.glb"), "-o", str(out), "--width", "16", "--spp", "1"])
    assert result.exit_code == 0, result.output
    assert "lit by a default white background 1,1,1" in result.output and out.exists()
    result = runner.invoke(main, ["render", shared_scene("Box/Box.glb"), "-o", str(out), "--no-default-light"])
    assert result.exit_code == 1 and "no emitter and no --background" in result.output
