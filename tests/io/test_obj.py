"""OBJ/MTL files as found in the wild."""
import warnings

import numpy as np
import pytest

from pathtracer.core.errors import SceneError
from pathtracer.io.loader import load_scene
from pathtracer.io.obj import parse_obj


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


MTL = "newmtl red\nKd 0.123456789 0.2 0.3\t# trailing comment\nnewmtl lamp\nKe 1.5 2.25 3.125\nKd 0 0 0\n"


def test_tabs_comments_negative_indices_polygons_and_usemtl_switching(tmp_path):
    write(tmp_path, "wild.mtl", MTL)
    path = write(tmp_path, "wild.obj", (
        "# a wild file\n"
        "mtllib wild.mtl\n"
        "v 0 0 0\t# comment after values\n"
        "v\t1 0 0\n"
        "v 1 1 0 \n"
        "v 0  1 0\n"
        "g group\n"
        "usemtl red\n"
        "f -4 -3 -2 -1\n"            # a quad with relative indices
        "v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0.5 1.5 1\nv 0 1 1\n"
        "usemtl lamp\n"
        "f 5/1/1 6/2/2 7/3/3 8 9\n"  # a pentagon with vt/vn parts
        "usemtl red\n"
        "f -5// -4// \\\n -3//\n"     # back to red, line continuation
    ))
    corners, material, rows, normals, uvs = parse_obj(path)
    assert len(corners) == 2 + 3 + 1
    names = [rows[m]["name"] for m in material]
    assert names == ["red", "red", "lamp", "lamp", "lamp", "red"]
    np.testing.assert_array_equal(corners[0], [[0, 0, 0], [1, 0, 0], [1, 1, 0]])
    np.testing.assert_array_equal(corners[1], [[0, 0, 0], [1, 1, 0], [0, 1, 0]])
    np.testing.assert_array_equal(corners[5], [[0, 0, 1], [1, 0, 1], [1, 1, 1]])


def test_mtl_values_are_exact_floats(tmp_path):
    write(tmp_path, "m.mtl", MTL)
    path = write(tmp_path, "m.obj", "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n"
                                     "usemtl lamp\nf 1 3 2\n")
    scene = load_scene(path)
    red = scene.materials.names.index("red")
    lamp = scene.materials.names.index("lamp")
    assert scene.materials.albedo[red, 0] == np.float32(0.123456789)  # not 8-bit: 31/255 != 0.1235
    np.testing.assert_array_equal(scene.materials.emission[lamp], np.float32([1.5, 2.25, 3.125]))


def test_missing_mtl_gives_grey_with_warning(tmp_path):
    path = write(tmp_path, "nomtl.obj", "mtllib absent.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl x\nf 1 2 3\n")
    with pytest.warns(UserWarning, match="absent.mtl"):
        scene = load_scene(path)
    np.testing.assert_array_equal(scene.materials.albedo[scene.material[0]], np.float32([0.5, 0.5, 0.5]))


def test_undefined_material_and_no_usemtl_warn(tmp_path):
    write(tmp_path, "m.mtl", MTL)
    path = write(tmp_path, "u.obj", "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nusemtl nope\nf 1 3 2\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_scene(path)
    text = " ".join(str(w.message) for w in caught)
    assert "nope" in text and "without a usemtl" in text
    assert np.all(scene.materials.albedo[scene.material] == np.float32(0.5))


def test_degenerate_and_nonfinite_triangles_are_dropped_and_counted(tmp_path):
    path = write(tmp_path, "d.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nv nan 0 0\n"
                                     "f 1 2 3\nf 1 2 4\nf 1 1 2\nf 1 2 5\n")
    with pytest.warns(UserWarning, match=r"1 non-finite, 2 degenerate"):
        scene = load_scene(path)
    assert scene.n_triangles == 1
    assert scene.dropped == {"non-finite": 1, "degenerate": 2}


@pytest.mark.parametrize("text, message", [
    ("v 0 0 0\nf 1 2 3\n", "refers to no vertex"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "refers to no vertex"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n", "refers to no vertex"),
    ("v 0 zero 0\n", "expected numbers"),
    ("v 0 0 0\n", "no faces"),
    ("", "no faces"),
])
def test_broken_obj_files_raise_scene_errors(tmp_path, text, message):
    path = write(tmp_path, "bad.obj", text)
    with pytest.raises(SceneError, match=message):
        load_scene(path)


def test_map_kd_texture_with_obj_texture_coordinates(tmp_path):
    """map_Kd (with -s/-o options) times Kd; OBJ v runs up from the bottom of the image."""
    from PIL import Image

    from pathtracer.materials import params as shading
    rgba = np.zeros((2, 1, 4), np.uint8)
    rgba[0, 0] = (255, 255, 255, 255)   # top row white (sRGB 1 -> linear 1)
    rgba[1, 0] = (0, 0, 0, 255)         # bottom row black
    Image.fromarray(rgba, "RGBA").save(tmp_path / "tex.png")
    write(tmp_path, "t.mtl", "newmtl tex\nKd 0.5 0.25 1\nmap_Kd -s 1 1 1 tex.png\n")
    path = write(tmp_path, "t.obj", "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
                                     "vt 0 0.75\nvt 1 0.75\nvt 0 0.75\nusemtl tex\nf 1/1 2/2 3/3\n")
    scene = load_scene(path)
    P = shading.params(scene, ("albedo",), np.array([0]), np.array([0]), np.float32([0.3]), np.float32([0.3]))
    np.testing.assert_allclose(P.albedo[:, 0], [0.5, 0.25, 1.0], rtol=1e-6)  # v = 0.75: the centre of the top (white) row
