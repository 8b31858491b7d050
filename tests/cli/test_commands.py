"""The command line end to end (click's CliRunner), and every bad input it must refuse cleanly."""
import os
import stat

import numpy as np
import pytest
from click.testing import CliRunner

from pathtracer.cli import main
from pathtracer.io.exr import read_exr

from tests.conftest import CORNELL_GLTF, CORNELL_OBJ, shared_scene


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_render_writes_exr_with_header_and_preview(tmp_path):
    out, png = tmp_path / "c.exr", tmp_path / "c.png"
    result = run("render", CORNELL_OBJ, "-o", out, "--width", 24, "--height", 16, "--spp", 4,
                 "--seed", 5, "--max-depth", 3, "--pdf-convention", "reciprocal", "--preview", png)
    assert result.exit_code == 0, result.output
    image, header = read_exr(str(out))
    assert image.shape == (16, 24, 3) and np.all(np.isfinite(image)) and image.max() > 0
    assert header["spp"] == 4 and header["seed"] == 5 and header["max_depth"] == 3  # typed attributes
    assert header["pdf_convention"] == "reciprocal" and "version" in header and header["seconds"] >= 0
    assert header["interrupted"] == "false" and header["background"] == (0.0, 0.0, 0.0)
    assert header["width"] == 24 and header["height"] == 16 and isinstance(header["relative_error"], float)
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_render_is_deterministic_from_the_cli(tmp_path):
    for name in ("a.exr", "b.exr"):
        assert run("render", CORNELL_GLTF, "-o", tmp_path / name, "--width", 16, "--spp", 2, "-q").exit_code == 0
    assert np.array_equal(read_exr(str(tmp_path / "a.exr"))[0], read_exr(str(tmp_path / "b.exr"))[0])


def test_camera_aspect_sets_the_height(tmp_path):
    path = shared_scene("TransmissionTest/TransmissionTest.glb")
    result = run("render", path, "-o", tmp_path / "t.exr", "--width", 40, "--spp", 1, "-q")
    assert result.exit_code == 0, result.output
    assert read_exr(str(tmp_path / "t.exr"))[0].shape == (30, 40, 3)  # aspectRatio 4:3


def test_look_at_options(tmp_path):
    result = run("render", CORNELL_OBJ, "-o", tmp_path / "l.exr", "--width", 8, "--spp", 1, "-q",
                 "--look-from", "-278,273,800", "--look-at", "-278,273,0", "--fov", "39.3")
    assert result.exit_code == 0, result.output


def test_info_lists_the_scene():
    result = run("info", CORNELL_GLTF)
    assert result.exit_code == 0
    for text in ("triangles  32", "gltf-pbr", "emitters   2", "cameras    1", "fov_y 39.31", "bounds"):
        assert text in result.output


@pytest.mark.parametrize("args, message, status", [
    (["render", "missing.obj"], "no such file", 1),
    (["render", "{tmp}"], "is a directory", 1),
    (["render", "{tmp}/scene.txt"], "unknown scene format", 1),
    (["render", "{tmp}/empty.obj"], "no faces", 1),
    (["render", "{tmp}/dark.obj", "--no-default-light"], "no emitter and no --background", 1),
    (["render", "{tmp}/flatlight.obj"], "zero area", 1),
    (["render", "{tmp}/hot.obj"], "power (pi area Le)", 1),
    (["render", CORNELL_OBJ, "--spp", "0"], "'--spp'", 2),
    (["render", CORNELL_OBJ, "--width", "-5"], "'--width'", 2),
    (["render", CORNELL_OBJ, "--seed", "-1"], "'--seed'", 2),
    (["render", CORNELL_OBJ, "--time-limit", "nan"], "not a finite number", 2),
    (["render", CORNELL_OBJ, "--fov", "180"], "'--fov'", 2),
    (["render", CORNELL_OBJ, "--no-such-option"], "No such option", 2),
    (["render", CORNELL_OBJ, "-o", "{tmp}/nodir/x.exr"], "does not exist", 1),
    (["render", CORNELL_OBJ, "-o", "/proc/x.exr"], "not writable", 1),
    (["render", CORNELL_OBJ, "-o", "{tmp}"], "must be an .exr", 2),
    (["render", CORNELL_OBJ, "-o", "{tmp}/dir.exr"], "is a directory", 1),
    (["render", CORNELL_OBJ, "-o", "{tmp}/link.exr"], "symbolic link", 1),
    (["render", CORNELL_OBJ, "-o", "{tmp}/fifo.exr"], "FIFO", 1),
    (["render", CORNELL_OBJ, "-o", "{tmp}/x.exr", "--preview", "{tmp}/x.exr"], "must be a .png", 2),
    (["render", CORNELL_OBJ, "-o", "{tmp}/x.exr", "--environment", "{tmp}/x.exr"], "the same file", 2),
    (["render", CORNELL_GLTF, "--camera", "3"], "camera 3 does not exist", 1),
    (["render", CORNELL_OBJ, "--max-depth", "0"], "--max-depth", 2),
    (["render", CORNELL_OBJ, "--max-depth", "-2"], "'--max-depth' must be -1 (unlimited) or at least 1", 2),
    (["render", CORNELL_OBJ, "--threads", "0"], "'--threads' must be in [1, 1024]", 2),
    (["render", CORNELL_OBJ, "--camera", "-1"], "'--camera' must be at least 0", 2),
    (["render", CORNELL_OBJ, "--target-error", "inf"], "'--target-error' is not a finite number", 2),
    (["render", CORNELL_OBJ, "--background", "1,-1,1"], "'--background'", 2),
    (["render", CORNELL_OBJ, "--look-from", "1,2"], "expected three numbers", 2),
    (["render", CORNELL_OBJ, "--look-from", "nan,0,0", "--look-at", "0,0,0"], "three finite numbers", 2),
    (["render", CORNELL_OBJ, "--look-from", "1,2,3"], "must be given together", 2),
    (["render", CORNELL_OBJ, "--look-from", "1,2,3", "--look-at", "1,2,3"], "same point", 2),
    (["render", CORNELL_OBJ, "-o", "{tmp}/x.png"], "must be an .exr", 2),
    (["info", "missing.gltf"], "no such file", 1),
    (["info", "{tmp}/hot.obj"], "power (pi area Le)", 1),
    (["render", CORNELL_OBJ, "--environment", "{tmp}/missing.exr"], "no such file", 1),
    (["render", CORNELL_OBJ, "--environment", "{tmp}/scene.txt"], "cannot read EXR", 1),
    (["render", CORNELL_OBJ, "--environment", "{tmp}/fifo.exr"], "FIFO", 1),
    (["render", CORNELL_OBJ, "--environment", "{tmp}/scene.txt", "--background", "1,1,1"],
     "'--environment' and '--background' cannot be used together", 2),
    (["render", "{tmp}/broken.glb"], "truncated GLB", 1),
    (["render", "{tmp}/broken.gltf"], "not a valid glTF", 1),
])
def test_bad_input_gives_one_clear_line(tmp_path, args, message, status):
    """The rule of docs/usage.md, "Bad input": one 'error:' line, exit 2 for a bad command line, 1 for a bad file; no
    traceback, nothing written, and nothing that is not a regular file replaced."""
    (tmp_path / "scene.txt").write_text("hello")
    (tmp_path / "empty.obj").write_text("# nothing\n")
    (tmp_path / "dark.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "flat.mtl").write_text("newmtl lamp\nKe 1 1 1\n")
    (tmp_path / "flatlight.obj").write_text("mtllib flat.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\n"
                                            "f 1 2 3\nusemtl lamp\nf 1 2 4\n")
    (tmp_path / "hot.mtl").write_text("newmtl lamp\nKe 1e18 1e18 1e18\n")
    (tmp_path / "hot.obj").write_text("mtllib hot.mtl\nusemtl lamp\nv 0 0 0\nv 100 0 0\nv 0 100 0\nf 1 2 3\n")
    (tmp_path / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    (tmp_path / "broken.gltf").write_text("{\"asset\": ")
    (tmp_path / "dir.exr").mkdir()
    (tmp_path / "target.exr").write_bytes(b"keep")
    (tmp_path / "link.exr").symlink_to(tmp_path / "target.exr")
    os.mkfifo(tmp_path / "fifo.exr")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "-o" not in args and args[0] == "render":
        args += ["-o", str(tmp_path / "out.exr")]
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        result = CliRunner().invoke(main, args)
    finally:
        os.chdir(cwd)
    assert result.exit_code == status, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and message in errors[0], result.output
    assert "Traceback" not in result.output and not isinstance(result.exception, Exception) or \
        isinstance(result.exception, SystemExit), result.exception
    assert not (tmp_path / "out.exr").exists() and not (tmp_path / "x.exr").exists()
    assert (tmp_path / "target.exr").read_bytes() == b"keep" and (tmp_path / "link.exr").is_symlink()
    assert (tmp_path / "dir.exr").is_dir() and stat.S_ISFIFO(os.lstat(tmp_path / "fifo.exr").st_mode)
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".pathtracer-")]


def test_bom_before_the_first_keyword_is_read(tmp_path):
    """A UTF-8 byte-order mark must not hide the first line (here the mtllib: no light without it)."""
    (tmp_path / "l.mtl").write_bytes("\ufeffnewmtl lamp\nKe 1 1 1\n".encode())
    (tmp_path / "l.obj").write_bytes("\ufeffmtllib l.mtl\nusemtl lamp\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
                                     .encode())
    result = run("render", tmp_path / "l.obj", "-o", tmp_path / "l.exr", "--width", 8, "--spp", 1, "-q")
    assert result.exit_code == 0, result.output
    assert read_exr(str(tmp_path / "l.exr"))[0].max() > 0


def test_files_outside_the_scene_folder_are_refused_unless_allowed(tmp_path):
    """An MTL library or map_Kd that resolves outside the scene's folder (.., a symlink) is not read."""
    scene, outside = tmp_path / "scene", tmp_path / "secret"
    scene.mkdir()
    outside.mkdir()
    (outside / "l.mtl").write_text("newmtl lamp\nKe 1 1 1\n")
    (scene / "link.mtl").symlink_to(outside / "l.mtl")
    for name in ("../secret/l.mtl", "link.mtl"):
        (scene / "l.obj").write_text(f"mtllib {name}\nusemtl lamp\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
        args = ["render", scene / "l.obj", "-o", tmp_path / "l.exr", "--width", 8, "--spp", 1, "-q"]
        result = run(*args)
        assert result.exit_code == 1 and "outside the scene's folder" in result.output, result.output
        assert run(*args, "--allow-outside-files").exit_code == 0


def test_allow_dark_renders_black(tmp_path):
    (tmp_path / "dark.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    result = run("render", tmp_path / "dark.obj", "-o", tmp_path / "d.exr", "--allow-dark", "--no-default-light",
                 "--width", 8, "--spp", 1, "-q")
    assert result.exit_code == 0, result.output
    assert np.all(read_exr(str(tmp_path / "d.exr"))[0] == 0)


def test_target_error_and_variance_layer(tmp_path):
    out = tmp_path / "p.exr"
    result = run("render", CORNELL_GLTF, "-o", out, "--width", 32, "--target-error", 0.1, "--aov", "variance")
    assert result.exit_code == 0, result.output
    assert "stopped by --target-error" in result.output and "estimated relative RMS error" in result.output
    import OpenEXR
    exr = OpenEXR.File(str(out))
    assert "variance" in exr.channels()
    header = exr.header()
    assert header["pathtracer.stopped_by"] == "target-error" and float(header["pathtracer.relative_error"]) <= 0.1
    variance = np.asarray(exr.channels()["variance"].pixels)
    assert variance.shape == (32, 32, 3) and np.all(variance >= 0) and variance.max() > 0


def test_time_limit_stops_the_render(tmp_path):
    result = run("render", CORNELL_GLTF, "-o", tmp_path / "t.exr", "--width", 16, "--time-limit", 0.5)
    assert result.exit_code == 0, result.output
    assert "stopped by --time-limit" in result.output
