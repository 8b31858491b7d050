"""MTL as exporters and classic scenes write it: map_d cut-outs, bump / norm maps, map_Ks / map_Ns,
the PBR extension (Pr, Pm, Ps, Pc, Pcr, aniso, anisor and their maps), OBJ vertex colours; what
reaches the material columns, slots and textures, and what is still named as ignored."""
import math
import re
import warnings

import numpy as np
import pytest
from PIL import Image

import pathtracer
from pathtracer.io.loader import load_scene
from pathtracer.io.mtl_maps import channels, is_normal_map
from pathtracer.scene.materials import ALPHA_BLEND, ALPHA_MASK, ALPHA_OPAQUE
from pathtracer.materials.registry import KIND_DIELECTRIC, KIND_DIFFUSE, KIND_GLTF, KIND_GLTF_LAYERED, KIND_GLTF_TRANSMISSION, KIND_PHONG
from pathtracer.scene.camera import Camera
from pathtracer.scene.textures import CLAMP, REPEAT, srgb_to_linear

QUAD = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
        "usemtl m\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
LAMP = "v -5 -5 -1\nv 5 -5 -1\nv 5 5 -1\nv -5 5 -1\nusemtl lamp\nf 5 6 7\nf 5 7 8\n"


def png(tmp_path, name, pixels, mode=None):
    Image.fromarray(np.asarray(pixels, dtype=np.uint8), mode).save(tmp_path / name)
    return name


def load(tmp_path, mtl, obj=QUAD, record=False):
    """The scene of `obj` with material library `mtl`; with record, also the warnings' texts."""
    (tmp_path / "s.mtl").write_text(mtl)
    (tmp_path / "s.obj").write_text("mtllib s.mtl\n" + obj)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_scene(str(tmp_path / "s.obj"))
    return (scene, [str(w.message) for w in caught]) if record else scene


def texture_of(scene, slot, material="m"):
    m = scene.materials.names.index(material)
    index = scene.materials.slots[slot].index[m]
    assert index >= 0
    return scene.textures[index]


def column(scene, name, material="m"):
    return getattr(scene.materials, name)[scene.materials.names.index(material)]


RGBA = [[[10, 20, 30, 0], [200, 100, 50, 128]], [[0, 0, 0, 255], [255, 255, 255, 64]]]


# --- map_d: cut-outs --------------------------------------------------------------------------

def test_map_d_with_an_alpha_channel_is_a_one_channel_mask_of_that_alpha(tmp_path):
    name = png(tmp_path, "leaf.png", RGBA, "RGBA")
    scene = load(tmp_path, f"newmtl m\nKd 1 1 1\nmap_Kd {name}\nmap_d {name}\n")
    assert column(scene, "alpha_mode") == ALPHA_MASK and column(scene, "alpha_cutoff") == np.float32(0.5)
    assert column(scene, "alpha") == 1.0
    tex = texture_of(scene, "alpha_tex")
    assert tex.texels.shape == (2, 2, 1)
    np.testing.assert_array_equal(tex.texels[..., 0], [[0, 128], [255, 64]])
    # linear data: a texel centre returns code / 255, not the sRGB decoding of it
    value = tex.lookup(np.float32([[0.75, 0.25]]))[0, 0]
    assert value == pytest.approx(128 / 255, abs=1e-6) and value != pytest.approx(srgb_to_linear(128 / 255), abs=1e-3)
    # the colour texture of the same file keeps its colours but not its alpha (coverage is map_d's)
    base = texture_of(scene, "base_tex")
    assert np.all(base.texels[..., 3] == 255)
    np.testing.assert_array_equal(base.texels[..., :3], np.asarray(RGBA, np.uint8)[..., :3])


def test_map_d_without_alpha_reads_the_grey_value_or_the_luminance(tmp_path):
    grey = png(tmp_path, "mask.png", [[0, 255], [77, 128]], "L")
    colour = png(tmp_path, "colour.png", [[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [10, 10, 10]]], "RGB")
    scene = load(tmp_path, f"newmtl m\nmap_d {grey}\nnewmtl c\nmap_d {colour}\n",
                 QUAD + "usemtl c\nf 1/1 2/2 3/3\n")
    np.testing.assert_array_equal(texture_of(scene, "alpha_tex").texels[..., 0], [[0, 255], [77, 128]])
    lum = np.rint(np.array([[255 * 0.2126, 255 * 0.7152], [255 * 0.0722, 10.0]]))
    np.testing.assert_array_equal(texture_of(scene, "alpha_tex", "c").texels[..., 0], lum)


@pytest.mark.parametrize("letter, expected", [("r", [[10, 200], [0, 255]]), ("g", [[20, 100], [0, 255]]),
                                              ("b", [[30, 50], [0, 255]]), ("m", [[0, 128], [255, 64]]),
                                              ("l", None)])
def test_imfchan_chooses_the_channel(tmp_path, letter, expected):
    name = png(tmp_path, "t.png", RGBA, "RGBA")
    scene = load(tmp_path, f"newmtl m\nmap_d -imfchan {letter} {name}\n")
    rgb = np.asarray(RGBA, np.float64)[..., :3]
    if expected is None:  # luminance, even though the image has an alpha channel
        expected = np.rint(rgb @ [0.2126, 0.7152, 0.0722])
    np.testing.assert_array_equal(texture_of(scene, "alpha_tex").texels[..., 0], expected)


def test_d_below_one_is_still_glass_without_map_d_and_coverage_with_it(tmp_path):
    mask = png(tmp_path, "mask.png", [[255]], "L")
    scene = load(tmp_path, "newmtl m\nKd 0.5 0.5 0.5\nd 0.5\nnewmtl c\nKd 0.5 0.5 0.5\nd 0.75\nmap_d mask.png\n"
                           "newmtl t\nTr 0.25\n", QUAD + "usemtl c\nf 1/1 2/2 3/3\nusemtl t\nf 1/1 3/3 4/4\n")
    assert mask == "mask.png"
    assert column(scene, "kind") == KIND_DIELECTRIC and column(scene, "alpha_mode") == ALPHA_OPAQUE
    assert column(scene, "kind", "t") == KIND_DIELECTRIC
    assert column(scene, "kind", "c") == KIND_DIFFUSE and column(scene, "alpha_mode", "c") == ALPHA_MASK
    assert column(scene, "alpha", "c") == np.float32(0.75)


def test_white_tf_alone_does_not_make_glass(tmp_path):
    """3ds Max and Crytek Sponza write "Tf 1 1 1" (with d 1, Tr 0, illum 2) on every opaque material."""
    scene = load(tmp_path, "newmtl m\nNs 10\nNi 1.5\nd 1.0\nTr 0.0\nTf 1.0 1.0 1.0\nillum 2\nKd 0.588 0.588 0.588\n"
                           "Ks 0 0 0\nnewmtl g\nTf 0.5 0.9 1\nillum 7\n", QUAD + "usemtl g\nf 1/1 2/2 3/3\n")
    assert column(scene, "kind") == KIND_DIFFUSE
    assert column(scene, "kind", "g") == KIND_DIELECTRIC
    np.testing.assert_array_equal(column(scene, "specular", "g"), np.float32([0.5, 0.9, 1]))


def test_cut_out_renders_light_through_the_masked_part(tmp_path):
    """A black quad with a map_d mask (left half opaque, right half cut away) in front of an
    emitter of radiance 1: the image is 0 on the left and 1 on the right."""
    png(tmp_path, "mask.png", [[255, 0]], "L")
    scene = load(tmp_path, "newmtl m\nKd 0 0 0\nmap_d -clamp on mask.png\nnewmtl lamp\nKd 0 0 0\nKe 1 1 1\n", QUAD + LAMP)
    cam = Camera(position=np.array([0.5, 0.5, 2.0]), forward=np.array([0, 0, -1.0]),
                 up=np.array([0, 1.0, 0]), fov_y=2 * np.degrees(np.arctan(0.25)))
    image = pathtracer.render(scene, 4, 4, spp=16, max_depth=1, camera=cam).image
    assert np.all(image[:, 0] == 0) and np.all(image[:, 3] == 1)


# --- bump, norm ---------------------------------------------------------------------------------

def test_bump_is_a_one_channel_height_times_bm(tmp_path):
    heights = [[0, 64], [128, 255]]
    png(tmp_path, "h.png", heights, "L")
    scene = load(tmp_path, "newmtl m\nbump -bm 0.25 h.png\nnewmtl a\nmap_bump h.png\nnewmtl b\nmap_Bump -bm -2 h.png\n",
                 QUAD + "usemtl a\nf 1/1 2/2 3/3\nusemtl b\nf 1/1 3/3 4/4\n")
    for name, scale in (("m", 0.25), ("a", 1.0), ("b", -2.0)):
        tex = texture_of(scene, "bump_tex", name)
        assert tex.texels.shape == (2, 2, 1) and tex.lut is not None
        np.testing.assert_array_equal(tex.texels[..., 0], heights)
        np.testing.assert_array_equal(tex.lut[0], np.float32(np.arange(256) / 255.0))  # linear
        assert column(scene, "bump_scale", name) == np.float32(scale)
    assert "normal_tex" not in scene.materials.slots


def _normal_map(size=16):
    """A tangent-space normal map of the height field sin(x) sin(y): unit normals, z > 0."""
    x, y = np.meshgrid(np.linspace(0, 6, size), np.linspace(0, 6, size))
    n = np.stack([-0.5 * np.cos(x) * np.sin(y), -0.5 * np.sin(x) * np.cos(y), np.ones_like(x)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.round((n * 0.5 + 0.5) * 255).astype(np.uint8)


def test_is_normal_map_tells_normal_maps_from_height_fields():
    rgba = lambda rgb: np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 255, np.uint8)], axis=-1)
    rng = np.random.default_rng(1)
    assert is_normal_map(rgba(_normal_map()))
    assert is_normal_map(rgba(np.full((4, 4, 3), (128, 128, 255), np.uint8)))  # flat
    # grey heights of 0.79 decode to unit-length (1, 1, 1)/sqrt(3): still heights (grey)
    assert not is_normal_map(rgba(np.full((4, 4, 3), 201, np.uint8)))
    assert not is_normal_map(rgba(rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)))  # a colour photo
    assert not is_normal_map(rgba(np.full((4, 4, 3), (0, 0, 255), np.uint8)))  # length sqrt(3)


def test_a_bump_statement_holding_a_normal_map_fills_normal_tex(tmp_path):
    """Blender writes its Normal Map node's image as map_Bump -bm strength."""
    png(tmp_path, "n.png", _normal_map(), "RGB")
    png(tmp_path, "h.png", [[0, 255]], "L")
    scene = load(tmp_path, "newmtl m\nmap_Bump -bm 0.7 n.png\nnewmtl both\nnorm h.png\nbump n.png\n",
                 QUAD + "usemtl both\nf 1/1 2/2 3/3\n")
    tex = texture_of(scene, "normal_tex")
    assert tex.texels.shape == (16, 16, 4) and column(scene, "normal_scale") == np.float32(0.7)
    np.testing.assert_array_equal(tex.lut[0], np.float32(np.arange(256) / 255.0))  # linear, not sRGB
    assert column(scene, "bump_scale") == 1.0 and scene.materials.slots.get("bump_tex") is None
    # an explicit norm wins over a bump statement's normal map
    assert texture_of(scene, "normal_tex", "both").name == "h.png"


@pytest.mark.parametrize("keyword", ["norm", "map_Kn"])
def test_norm_is_a_linear_tangent_space_normal_map(tmp_path, keyword):
    png(tmp_path, "n.png", _normal_map(), "RGB")
    scene = load(tmp_path, f"newmtl m\nKd 0.5 0.5 0.5\n{keyword} n.png\n")
    tex = texture_of(scene, "normal_tex")
    np.testing.assert_array_equal(tex.texels[..., :3], _normal_map())
    np.testing.assert_array_equal(tex.lut[:3], np.tile(np.float32(np.arange(256) / 255.0), (3, 1)))
    assert column(scene, "normal_scale") == 1.0


# --- map_Ks, map_Ns ---------------------------------------------------------------------------

def test_map_ks_is_srgb_and_map_ns_one_linear_channel(tmp_path):
    png(tmp_path, "ks.png", [[[128, 64, 255]]], "RGB")
    png(tmp_path, "ns.png", [[[100, 100, 100]]], "RGB")
    scene = load(tmp_path, "newmtl m\nKd 0.2 0.2 0.2\nKs 0.5 0.25 0.125\nNs 200\nmap_Ks ks.png\nmap_Ns ns.png\n")
    assert column(scene, "kind") == KIND_PHONG
    np.testing.assert_array_equal(column(scene, "specular"), np.float32([0.5, 0.25, 0.125]))
    assert column(scene, "exponent") == 200
    ks = texture_of(scene, "ks_tex")
    np.testing.assert_allclose(ks.lookup(np.float32([[0.5, 0.5]]))[0, :3], srgb_to_linear(np.array([128, 64, 255]) / 255),
                               rtol=1e-6)
    ns = texture_of(scene, "exponent_tex")
    assert ns.texels.shape == (1, 1, 1) and ns.lookup(np.float32([[0.5, 0.5]]))[0, 0] == pytest.approx(100 / 255)


def test_map_ks_alone_is_the_specular_colour(tmp_path):
    """Without Ks the map is the value (Ks 1), as map_Kd without Kd; Kd + Ks is kept <= 1."""
    png(tmp_path, "ks.png", [[[255, 255, 255]]], "RGB")
    scene = load(tmp_path, "newmtl m\nKd 0 0 0\nmap_Ks ks.png\nNs 20\n")
    assert column(scene, "kind") == KIND_PHONG
    np.testing.assert_array_equal(column(scene, "specular"), np.float32([1, 1, 1]))


# --- the PBR extension --------------------------------------------------------------------------

def test_pbr_values_make_a_metallic_roughness_material(tmp_path):
    scene = load(tmp_path, "newmtl m\nKd 0.8 0.6 0.4\nPr 0.3\nPm 0.7\nNi 1.45\nKe 0.5 0 0\n"
                           "newmtl n\nPm 1\nNs 250\nnewmtl o\nPm 0\nNi 0.5\n",
                 QUAD + "usemtl n\nf 1/1 2/2 3/3\nusemtl o\nf 1/1 3/3 4/4\n")
    assert column(scene, "kind") == KIND_GLTF
    np.testing.assert_array_equal(column(scene, "albedo"), np.float32([0.8, 0.6, 0.4]))
    assert (column(scene, "roughness"), column(scene, "metallic"), column(scene, "ior")) == \
        (np.float32(0.3), np.float32(0.7), np.float32(1.45))
    np.testing.assert_array_equal(column(scene, "emission"), np.float32([0.5, 0, 0]))
    # without Pr: Blender's reading of Ns, 1 - sqrt(Ns / 1000); without Ns either, 1; Ni < 1: 1.5
    assert column(scene, "roughness", "n") == np.float32(0.5) and column(scene, "ior", "n") == np.float32(1.5)
    assert column(scene, "roughness", "o") == 1.0 and column(scene, "ior", "o") == np.float32(1.5)
    assert column(scene, "albedo", "o")[0] == np.float32(0.5)  # no Kd: the default grey


def test_pbr_maps_are_one_linear_channel_and_the_value_without_a_factor(tmp_path):
    """Blender omits Pr / Pm when it writes map_Pr / map_Pm: the factor is then 1. An ORM texture
    read with -imfchan g (roughness) and b (metallic)."""
    orm = [[[255, 40, 200], [255, 90, 10]]]
    png(tmp_path, "orm.png", orm, "RGB")
    scene = load(tmp_path, "newmtl m\nmap_Pr -imfchan g orm.png\nmap_Pm -imfchan b orm.png\nnewmtl f\nPr 0.5\nPm 0.5\n"
                           "map_Pr -imfchan g orm.png\n", QUAD + "usemtl f\nf 1/1 2/2 3/3\n")
    assert column(scene, "kind") == KIND_GLTF
    assert column(scene, "roughness") == 1.0 and column(scene, "metallic") == 1.0
    r, m = texture_of(scene, "roughness_tex"), texture_of(scene, "metallic_tex")
    np.testing.assert_array_equal(r.texels[..., 0], [[40, 90]])
    np.testing.assert_array_equal(m.texels[..., 0], [[200, 10]])
    assert r.lookup(np.float32([[0.25, 0.5]]))[0, 0] == pytest.approx(40 / 255)
    assert column(scene, "roughness", "f") == np.float32(0.5)
    assert texture_of(scene, "roughness_tex", "f") is r  # one texture per (file, channel)


def test_pbr_layers(tmp_path):
    scene = load(tmp_path, "newmtl m\nPr 0.4\nPm 0\nPc 1\nPcr 0.1\nPs 0.5\naniso 0.6\nanisor 0.25\n"
                           "newmtl c\nPr 0.4\nPs 0.1 0.2 0.3\nanisor 1.75\nnewmtl blender\nPr 0.5\nPm 0\nPs 0\nPc 0\n"
                           "Pcr 0.03\naniso 0\nanisor 0\n",
                 QUAD + "usemtl c\nf 1/1 2/2 3/3\nusemtl blender\nf 1/1 3/3 4/4\n")
    assert column(scene, "kind") == KIND_GLTF_LAYERED
    assert column(scene, "clearcoat") == np.float32(0.25)  # Blender: Coat Weight = Pc / 4
    assert column(scene, "clearcoat_roughness") == np.float32(0.1)
    np.testing.assert_array_equal(column(scene, "sheen_color"), np.float32([0.5, 0.5, 0.5]))
    assert column(scene, "sheen_roughness") == np.float32(0.5)
    assert column(scene, "anisotropy") == np.float32(0.6)
    assert column(scene, "anisotropy_rotation") == np.float32(math.pi / 2)
    assert column(scene, "kind", "c") == KIND_GLTF_LAYERED
    np.testing.assert_array_equal(column(scene, "sheen_color", "c"), np.float32([0.1, 0.2, 0.3]))
    assert column(scene, "anisotropy_rotation", "c") == np.float32(1.5 * math.pi)  # turns modulo 1
    # what Blender writes for a material without layers: the plain metallic-roughness kind
    assert column(scene, "kind", "blender") == KIND_GLTF


def test_map_ps_is_a_linear_grey_sheen_colour(tmp_path):
    png(tmp_path, "s.png", [[51, 204]], "L")
    scene = load(tmp_path, "newmtl m\nPr 0.5\nmap_Ps s.png\n")
    assert column(scene, "kind") == KIND_GLTF_LAYERED
    np.testing.assert_array_equal(column(scene, "sheen_color"), np.float32([1, 1, 1]))
    tex = texture_of(scene, "sheen_color_tex")
    assert tex.texels.shape == (1, 2, 3)
    np.testing.assert_allclose(tex.lookup(np.float32([[0.25, 0.5]]))[0], [0.2, 0.2, 0.2], rtol=1e-6)


def test_pbr_transparency(tmp_path):
    """Tf is the transmission (Blender's Transmission Weight) through the same lobe, refracting; d
    < 1 is coverage (Blender's Alpha), blended."""
    scene = load(tmp_path, "newmtl m\nPr 0.1\nPm 0\nTf 1 1 1\nNi 1.33\nillum 2\nnewmtl a\nPr 0.5\nd 0.25\nillum 9\n"
                           "newmtl l\nPr 0.1\nTf 0.5 0.5 0.5\nPc 2\n",
                 QUAD + "usemtl a\nf 1/1 2/2 3/3\nusemtl l\nf 1/1 3/3 4/4\n")
    assert column(scene, "kind") == KIND_GLTF_TRANSMISSION
    assert (column(scene, "transmission"), column(scene, "thin"), column(scene, "ior")) == (1.0, 0.0, np.float32(1.33))
    assert column(scene, "kind", "a") == KIND_GLTF
    assert column(scene, "alpha_mode", "a") == ALPHA_BLEND and column(scene, "alpha", "a") == 0.25
    assert column(scene, "kind", "l") == KIND_GLTF_LAYERED and column(scene, "transmission", "l") == 0.5
    assert column(scene, "clearcoat", "l") == 0.5


def test_pbr_material_renders(tmp_path):
    """A metallic-roughness MTL material lit by a lamp renders finite, non-negative and not black."""
    scene = load(tmp_path, "newmtl m\nKd 0.8 0.8 0.8\nPr 0.5\nPm 0\nnewmtl lamp\nKd 0 0 0\nKe 1 1 1\n",
                 "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl m\nf 1 2 3\nf 1 3 4\n"
                 "v 0 0 2\nv 0 1 2\nv 1 1 2\nv 1 0 2\nusemtl lamp\nf 5 6 7\nf 5 7 8\n")
    cam = Camera(position=np.array([0.5, -1.0, 1.0]), forward=np.array([0, 1.0, -0.8]),
                 up=np.array([0, 0, 1.0]), fov_y=40.0)
    image = pathtracer.render(scene, 8, 8, spp=8, max_depth=2, camera=cam).image
    assert np.all(np.isfinite(image)) and image.min() >= 0 and image.max() > 0


# --- missing files, no texture coordinates, ignored fields ------------------------------------

MAP_LINES = {"map_Kd": "Kd 0.5 0.5 0.5", "map_Ks": "Kd 0.2 0.2 0.2\nNs 30", "map_Ke": "Kd 0.5 0.5 0.5",
             "map_Ns": "Ks 0.5 0.5 0.5\nNs 30", "map_d": "d 1", "bump": "Kd 0.5 0.5 0.5",
             "norm": "Kd 0.5 0.5 0.5", "map_Pr": "Kd 0.5 0.5 0.5", "map_Pm": "Pr 0.5",
             "map_Ps": "Pr 0.5"}


@pytest.mark.parametrize("keyword", sorted(MAP_LINES))
def test_a_missing_texture_warns_and_the_material_is_as_without_the_statement(tmp_path, keyword):
    base = f"newmtl m\n{MAP_LINES[keyword]}\n"
    scene, messages = load(tmp_path, base + f"{keyword} -bm 3 absent.png\n", record=True)
    assert any("absent.png not found" in m for m in messages), messages
    reference = load(tmp_path, base)
    assert not scene.materials.slots and not scene.textures
    for name in ("kind", "albedo", "emission", "specular", "roughness", "metallic", "exponent", "alpha_mode",
                 "sheen_color", "bump_scale", "normal_scale"):
        np.testing.assert_array_equal(column(scene, name), column(reference, name), err_msg=name)


def test_without_texture_coordinates_maps_are_ignored_with_a_warning(tmp_path):
    png(tmp_path, "t.png", [[255]], "L")
    scene, messages = load(tmp_path, "newmtl m\nmap_Ke t.png\nmap_Pm t.png\n",
                           "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n", record=True)
    assert any("no texture coordinates" in m for m in messages), messages
    assert column(scene, "kind") == KIND_DIFFUSE and not np.any(column(scene, "emission"))
    assert not scene.materials.slots


def test_the_ignored_warning_names_only_what_is_still_ignored(tmp_path):
    for name in ("t.png",):
        png(tmp_path, name, [[255]], "L")
    read = ("Kd 0.5 0.5 0.5\nKs 0.1 0.1 0.1\nKe 0 0 0\nTf 1 1 1\nNs 10\nNi 1.5\nd 1\nTr 0\nillum 2\n"
            "map_Kd t.png\nmap_Ks t.png\nmap_Ke t.png\nmap_Ns t.png\nmap_d -imfchan l t.png\nbump -bm 1 t.png\n"
            "map_bump t.png\nmap_Bump t.png\nnorm t.png\nmap_Kn t.png\n")
    pbr = "Pr 0.5\nPm 0\nPs 0\nPc 0\nPcr 0\naniso 0\nanisor 0\nmap_Pr t.png\nmap_Pm t.png\nmap_Ps t.png\nKd 1 1 1\n"
    still = "Ka 1 1 1\nmap_Ka t.png\ndisp t.png\nrefl -type sphere t.png\nsharpness 60\nmap_d -imfchan z t.png\n"
    scene, messages = load(tmp_path, f"newmtl m\n{read}newmtl p\n{pbr}newmtl q\n{still}",
                           QUAD + "usemtl p\nf 1/1 2/2 3/3\nusemtl q\nf 1/1 3/3 4/4\n", record=True)
    lines = [m for m in messages if "ignored MTL field(s)" in m]
    assert len(lines) == 1, messages
    named = set(re.sub(r".*ignored MTL field\(s\): ", "", lines[0]).split(", "))
    assert named == {"disp", "refl", "sharpness", "-imfchan z"}
    # an ambient colour and texture have no meaning in a path tracer: noted on the scene, no warning
    assert not any("Ka" in m for m in messages)
    assert len(scene.notes) == 1 and "Ka (an ambient colour), map_Ka (an ambient texture)" in scene.notes[0]


def test_classic_fields_of_a_pbr_material_are_named(tmp_path):
    """Blender's PBR files write Ks (its Specular IOR Level); a metallic-roughness row does not read it."""
    png(tmp_path, "t.png", [[255]], "L")
    _, messages = load(tmp_path, "newmtl m\nPr 0.5\nKs 0.5 0.5 0.5\nNs 100\nmap_Ns t.png\n", record=True)
    lines = [m for m in messages if "ignored MTL field(s)" in m]
    assert len(lines) == 1 and lines[0].endswith("Ks (with Pr/Pm), Ns (with Pr/Pm), map_Ns (with Pr/Pm)"), lines


def test_map_options_clamp_scale_offset(tmp_path):
    png(tmp_path, "t.png", [[0, 255]], "L")
    scene = load(tmp_path, "newmtl m\nmap_d -clamp on -s 2 3 1 -o 0.5 0.25 0 t.png\nnewmtl r\nmap_d t.png\n",
                 QUAD + "usemtl r\nf 1/1 2/2 3/3\n")
    tex = texture_of(scene, "alpha_tex")
    assert (tex.wrap_s, tex.wrap_t) == (CLAMP, CLAMP)
    assert texture_of(scene, "alpha_tex", "r").wrap_s == REPEAT
    m = scene.materials.names.index("m")
    np.testing.assert_array_equal(scene.materials.slots["alpha_tex"].transform[m], np.float32([2, 0, 0.5, 0, -3, 0.75]))


def test_map_ke_multiplies_ke_and_is_the_radiance_alone(tmp_path):
    png(tmp_path, "e.png", [[[255, 128, 0]]], "RGB")
    scene = load(tmp_path, "newmtl m\nmap_Ke e.png\nnewmtl k\nKe 2 2 2\nmap_Ke e.png\n", QUAD + "usemtl k\nf 1/1 2/2 3/3\n")
    np.testing.assert_array_equal(column(scene, "emission"), np.float32([1, 1, 1]))
    np.testing.assert_array_equal(column(scene, "emission", "k"), np.float32([2, 2, 2]))
    np.testing.assert_allclose(texture_of(scene, "emissive_tex").lookup(np.float32([[0.5, 0.5]]))[0, :3],
                               srgb_to_linear(np.array([1.0, 128 / 255, 0.0])), rtol=1e-6)


# --- vertex colours ------------------------------------------------------------------------------

def test_vertex_colours_are_srgb_decoded_corner_colours(tmp_path):
    scene = load(tmp_path, "newmtl m\nKd 1 1 1\n",
                 "v 0 0 0 1 0.5 0\nv 1 0 0 0 0 1\nv 1 1 0\nv 0 1 0 0.2 0.2 0.2\nusemtl m\nf 1 2 3\nf 1 3 4\n")
    assert scene.color.shape == (2, 12) and scene.color.dtype == np.float32
    corners = scene.color.reshape(2, 3, 4)
    np.testing.assert_allclose(corners[0, 0], [1, srgb_to_linear(0.5), 0, 1], rtol=1e-6)
    np.testing.assert_allclose(corners[0, 1], [0, 0, 1, 1])
    np.testing.assert_array_equal(corners[0, 2], [1, 1, 1, 1])  # a vertex without a colour: white
    np.testing.assert_allclose(corners[1, 2], [srgb_to_linear(0.2)] * 3 + [1], rtol=1e-6)


def test_vertex_colour_codes_above_one_are_read_as_bytes(tmp_path):
    scene, messages = load(tmp_path, "newmtl m\n", "v 0 0 0 255 0 0\nv 1 0 0 0 255 0\nv 0 1 0 0 0 51\nusemtl m\nf 1 2 3\n",
                           record=True)
    assert any("0-255" in m for m in messages)
    np.testing.assert_allclose(scene.color.reshape(3, 4)[2], [0, 0, srgb_to_linear(0.2), 1], rtol=1e-6)


def test_obj_without_vertex_colours_has_none(tmp_path):
    assert load(tmp_path, "newmtl m\n").color is None
    assert channels(np.zeros((1, 1, 4), np.uint8), "grey").shape == (1, 1, 1)


# --- whole material blocks as written ------------------------------------------------------------

def test_a_crytek_sponza_leaf_block(tmp_path):
    """McGuire's Crytek Sponza: Windows paths, Tf 1 1 1 on an opaque material, a grey cut-out mask,
    the same height map as map_bump and bump."""
    (tmp_path / "textures").mkdir()
    png(tmp_path, "textures/sponza_thorn_diff.png", [[[40, 90, 20]]], "RGB")
    png(tmp_path, "textures/sponza_thorn_mask.png", [[0, 255]], "L")
    png(tmp_path, "textures/sponza_thorn_bump.png", [[10, 200]], "L")
    block = ("newmtl m\n\tNs 10.0000\n\tNi 1.5000\n\td 1.0000\n\tTr 0.0000\n\tTf 1.0000 1.0000 1.0000 \n\tillum 2\n"
             "\tKa 0.5880 0.5880 0.5880\n\tKd 0.5880 0.5880 0.5880\n\tKs 0.0000 0.0000 0.0000\n\tKe 0.0000 0.0000 0.0000\n"
             "\tmap_Ka textures\\sponza_thorn_diff.png\n\tmap_Kd textures\\sponza_thorn_diff.png\n"
             "\tmap_d textures\\sponza_thorn_mask.png\n\tmap_bump textures\\sponza_thorn_bump.png\n"
             "\tbump textures\\sponza_thorn_bump.png\n")
    scene, messages = load(tmp_path, block, record=True)
    assert column(scene, "kind") == KIND_DIFFUSE and column(scene, "alpha_mode") == ALPHA_MASK
    np.testing.assert_array_equal(texture_of(scene, "alpha_tex").texels[..., 0], [[0, 255]])
    np.testing.assert_array_equal(texture_of(scene, "bump_tex").texels[..., 0], [[10, 200]])
    assert texture_of(scene, "base_tex").name == "sponza_thorn_diff.png"
    assert [m for m in messages if "ignored" in m or "Ka" in m] == []  # Ka, map_Ka: scene.notes
    assert scene.notes and "no meaning in a path tracer" in scene.notes[0]


def test_a_blender_pbr_block(tmp_path):
    """Blender 4's exporter with PBR extensions: Ks (its Specular IOR Level) and illum besides the
    P* values, and its Normal Map node's image as map_Bump -bm strength."""
    png(tmp_path, "normal.png", _normal_map(), "RGB")
    block = ("newmtl m\nKd 0.800000 0.800000 0.800000\nKs 0.500000 0.500000 0.500000\nKe 0.000000 0.000000 0.000000\n"
             "Ni 1.450000\nd 1.000000\nillum 2\nPr 0.500000\nPm 0.000000\nPs 0.000000\nPc 0.000000\nPcr 0.030000\n"
             "aniso 0.000000\nanisor 0.000000\nmap_Bump -bm 0.500000 normal.png\n")
    scene, messages = load(tmp_path, block, record=True)
    assert column(scene, "kind") == KIND_GLTF
    assert (column(scene, "roughness"), column(scene, "metallic"), column(scene, "ior")) == \
        (np.float32(0.5), 0.0, np.float32(1.45))
    assert texture_of(scene, "normal_tex").name == "normal.png" and column(scene, "normal_scale") == 0.5
    assert [m for m in messages if "ignored" in m] == [f"{tmp_path / 's.mtl'}: ignored MTL field(s): Ks (with Pr/Pm)"]
