"""Issue 13's polish of the command line: progress of time-limited and error-targeted renders, a
target error that is not overshot, -t, warnings for options that have no effect, the default view,
`pathtracer info`, and packaging (version, licence, typed EXR header attributes)."""
import io

import numpy as np
import pytest
from click.testing import CliRunner

import pathtracer
import pathtracer.cli
import pathtracer.io.exr
from pathtracer.cli import main, status_text
from pathtracer.render.passes import PassStatus, _PassLoop

from tests.conftest import CORNELL_GLTF, CORNELL_OBJ

MAX = 2 ** 31 - 1


@pytest.fixture(scope="module")
def cornell():
    return pathtracer.load_scene(CORNELL_GLTF)


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


# --- 1. progress of progressive renders, and a target error that stops at or below it ----------

def test_status_text_shows_time_against_the_limit_and_error_against_the_target():
    assert status_text(PassStatus(256, MAX, 12.34, None, 30.0, None)) == "rendering  41%  256 spp, 12.3 s of 30 s"
    # the error's share is (target / error)^2: the share of the samples needed at 1/sqrt(N)
    assert status_text(PassStatus(256, MAX, 12.34, 0.1, None, 0.05)) == \
        "rendering  25%  256 spp, 12.3 s, error 0.1 (target 0.05)"
    # both limits and a maximum spp: the share of whichever ends the render first
    assert status_text(PassStatus(600, 1000, 12.34, 0.1, 30.0, 0.05)) == \
        "rendering  60%  600 of 1,000 spp, 12.3 s of 30 s, error 0.1 (target 0.05)"
    assert status_text(PassStatus(1, MAX, 0.1, None, None, 0.05)) == "rendering   0%  1 spp, 0.1 s, error - (target 0.05)"
    assert status_text(PassStatus(8, MAX, 0.5, 0.01, None, 0.05)).startswith("rendering 100%")


def test_status_line_is_rewritten_after_each_pass_and_ended_once():
    stream = io.StringIO()
    line = pathtracer.cli._StatusLine(stream)
    line(PassStatus(4, MAX, 1.0, None, 10.0, None))
    line(PassStatus(8, MAX, 2.0, None, 10.0, None))
    line.close()
    assert stream.getvalue() == ("\rrendering  10%  4 spp, 1.0 s of 10 s"
                                 "\rrendering  20%  8 spp, 2.0 s of 10 s\n")


@pytest.mark.parametrize("limit, expected", [(["--time-limit", "0.3"], " s of 0.3 s"),
                                             (["--target-error", "0.1"], "(target 0.1)")])
def test_progressive_renders_show_progress_on_a_terminal_only(tmp_path, monkeypatch, limit, expected):
    args = ["render", CORNELL_GLTF, "-o", tmp_path / "p.exr", "--width", 16, *limit]
    monkeypatch.setattr(pathtracer.cli, "_stderr_is_terminal", lambda: False)
    assert "\rrendering" not in run(*args).stderr
    monkeypatch.setattr(pathtracer.cli, "_stderr_is_terminal", lambda: True)
    result = run(*args)
    assert result.exit_code == 0, result.output
    lines = result.stderr.split("\r")[1:]
    assert lines and all(line.startswith("rendering ") and expected in line for line in lines), result.stderr
    assert "%  " in lines[0] and lines[-1].count("\n") == 2  # the status line ends, then the summary
    quiet = run(*args, "-q")
    assert quiet.exit_code == 0 and quiet.stderr == ""


def _trace(scene, **options):
    """(result, [(spp, error estimate)] after each pass)."""
    seen = []
    result = pathtracer.render(scene, 16, 16, status=lambda s: seen.append((s.samples, s.relative_error)), **options)
    return result, seen


@pytest.mark.parametrize("sampler", ["independent", "sobol"])
def test_target_error_stops_at_or_below_the_target_without_a_pass_too_many(cornell, sampler):
    """Passes of 4 spp: the render ends with its estimate at or below the target, no later than one
    pass after the first pass whose estimate reached the target (and kept it one more pass): the
    next pass is started only when the error predicted after the pass in flight is above it."""
    target, per_pass = 0.12, 4
    for seed in range(3):
        options = dict(seed=seed, sampler=sampler, batch_size=16 * 16 * per_pass, spp=200)
        _, full = _trace(cornell, target_error=1e-9, **options)  # never reached: the estimate after every pass
        result, seen = _trace(cornell, target_error=target, **options)
        assert seen == full[:len(seen)]  # the same passes, the same film: only where it stops differs
        assert result.stopped_by == "target-error" and result.relative_error <= target
        errors = dict(full)
        first = min(n for n, e in full if e <= target)
        settled = min(n for n, e in full if e <= target and errors.get(n + per_pass, 0) <= target)
        assert first <= result.spp <= settled + per_pass, (seed, first, settled, result.spp, full)
        if result.target_reached_at is not None:  # the summary says the pass in flight was kept
            assert result.target_reached_at < result.spp and errors[result.target_reached_at] <= target


def test_a_wrong_prediction_resumes_and_the_image_is_that_of_the_spp(cornell, monkeypatch):
    """Scripted estimates: after 6 spp the prediction for 8 is below the target (no pass starts),
    but the estimate at 8 is above it, so passes start again; 10 reaches it with 12 in flight (kept,
    and said). The passes are the same as those of a render stopped by spp: the same image."""
    script = {2: 1.0, 4: 0.5, 6: 0.11, 8: 0.12, 10: 0.09, 12: 0.085}
    monkeypatch.setattr(_PassLoop, "_error", lambda self: script[self.film.samples])
    done = []
    options = dict(seed=4, sampler="independent", batch_size=16 * 16 * 2)
    result = pathtracer.render(cornell, 16, 16, target_error=0.1, progress=lambda n, total: done.append(n), **options)
    assert done == [2, 4, 6, 8, 10, 12] and result.spp == 12 and result.stopped_by == "target-error"
    assert result.target_reached_at == 10
    monkeypatch.undo()
    plain = pathtracer.render(cornell, 16, 16, spp=12, **options)
    assert plain.stopped_by == "spp" and np.array_equal(plain.image, result.image)


def test_summary_names_the_limit_that_stopped_the_render(tmp_path):
    result = run("render", CORNELL_GLTF, "-o", tmp_path / "t.exr", "--width", 16, "--target-error", 0.2)
    assert result.exit_code == 0 and "stopped by --target-error 0.2" in result.stderr, result.output
    result = run("render", CORNELL_GLTF, "-o", tmp_path / "t.exr", "--width", 16, "--time-limit", 0.2)
    assert result.exit_code == 0 and "stopped by --time-limit 0.2 s" in result.stderr, result.output


# --- 2. -t, and warnings for options that have no effect ------------------------------------------

def test_t_is_threads(tmp_path):
    result = run("render", CORNELL_GLTF, "-o", tmp_path / "t.exr", "--width", 8, "--spp", 1, "-q", "-t", 1)
    assert result.exit_code == 0, result.output
    result = run("render", CORNELL_GLTF, "-o", tmp_path / "t.exr", "-t", 0)
    assert result.exit_code == 2 and "'-t' / '--threads' must be in [1, 1024]" in result.stderr


CAMERAS = "Cameras/glTF/Cameras.gltf"  # camera 0 perspective, camera 1 orthographic


@pytest.mark.parametrize("args, warning", [
    (["--up", "0,1,0"], "warning: '--up' has no effect without '--look-from' and '--look-at'"),
    (["--camera", "1", "--fov", "30"], "warning: '--fov' has no effect on the orthographic camera 'camera1'"),
    (["--camera", "0", "--look-from", "0,0,3", "--look-at", "0,0,0"],
     "warning: '--camera' has no effect with '--look-from', whose camera replaces the scene's"),
])
def test_options_without_effect_warn_once(tmp_path, args, warning):
    from tests.conftest import shared_scene
    result = run("render", shared_scene(CAMERAS), "-o", tmp_path / "c.exr", "--width", 8, "--spp", 1, "-q",
                 "--background", "1", *args)
    assert result.exit_code == 0, result.output
    assert result.stderr.splitlines() == [warning]


def test_options_with_effect_do_not_warn(tmp_path):
    from tests.conftest import shared_scene
    for args in (["--camera", "0", "--fov", "30"], ["--look-from", "0,0,3", "--look-at", "0,0,0", "--up", "0,1,0"]):
        result = run("render", shared_scene(CAMERAS), "-o", tmp_path / "c.exr", "--width", 8, "--spp", 1, "-q",
                     "--background", "1", *args)
        assert result.exit_code == 0 and result.stderr == "", result.output


def test_the_library_warns_with_its_own_names(cornell):
    from pathtracer.render.setup import view
    from pathtracer.render.settings import IgnoredSetting
    with pytest.warns(IgnoredSetting, match="^up has no effect without look_from and look_at$"):
        view(cornell, pathtracer.RenderSettings(up=(0, 1, 0)))
    with pytest.warns(IgnoredSetting, match="^camera_index has no effect with look_from"):
        view(cornell, pathtracer.RenderSettings(camera_index=0, look_from=(0, 0, 3), look_at=(0, 0, 0)))


def test_a_warning_is_printed_once():
    pathtracer.cli._SHOWN_WARNINGS.clear()
    out = io.StringIO()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(pathtracer.cli.click, "echo", lambda text, err=False: out.write(text + "\n"))
        for _ in range(3):
            pathtracer.cli._warning_line(UserWarning("the same\n  thing"), UserWarning, "f.py", 1)
    assert out.getvalue() == "warning: the same thing\n"


# --- 3. the default view of a scene without a camera ----------------------------------------------

def test_a_flat_scene_in_the_xz_plane_is_seen_from_above(tmp_path):
    """A floor facing +y, the scene's only surface and an emitter: from the front (+z) it was a line
    (an empty image); the raised three-quarter view sees it across much of the image."""
    from tests.conftest import make_scene, quad
    floor = quad((-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1))  # counter-clockwise seen from +y
    scene = make_scene([(floor, {"albedo": (0, 0, 0), "emission": (1, 1, 1)})])
    from pathtracer.scene.camera import frame_bbox
    front = frame_bbox(scene.bbox_min, scene.bbox_max, direction=(0, 0, 1))  # the view before issue 13
    assert pathtracer.render(scene, 32, 32, spp=2, camera=front).image.max() == 0
    result = pathtracer.render(scene, 32, 32, spp=2)
    assert result.settings["camera"] == "framed" and (result.image.max(axis=2) > 0).mean() > 0.15


@pytest.mark.parametrize("lo, hi", [((-1, -1, -1), (1, 1, 1)), ((0, 0, 0), (10, 0, 4)), ((-5, 2, 0), (-4, 30, 1)),
                                    ((1e5, 0, 0), (1e5 + 1, 1, 1)), ((0, 0, 0), (0, 0, 0))])
@pytest.mark.parametrize("aspect", [1.0, 16 / 9, 0.5])
def test_the_framed_view_holds_the_whole_box_and_fills_it(lo, hi, aspect):
    """Every corner of the box projects inside the image, and the widest one to within the 5% margin
    of its edge (horizontally or vertically), from a direction raised above the front's."""
    from pathtracer.scene.camera import DEFAULT_FOV, FRAME_MARGIN, frame_bbox
    camera = frame_bbox(lo, hi, DEFAULT_FOV, aspect)
    forward = camera.forward / np.linalg.norm(camera.forward)
    assert forward[1] < -0.2 and forward[2] < -0.5 and forward[0] < -0.2  # down, into -z, from +x
    right = np.cross(forward, camera.up)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])], float)
    d = corners - camera.position
    depth = d @ forward
    if np.all(corners == corners[0]):  # a point: looked at, nothing to frame
        assert np.allclose(camera.position, corners[0])
        return
    assert np.all(depth > 0)
    tan_half = np.tan(np.radians(DEFAULT_FOV) / 2)
    sx, sy = (d @ right) / (depth * tan_half * aspect), (d @ up) / (depth * tan_half)
    extent = max(np.abs(sx).max(), np.abs(sy).max())
    assert extent <= 1 / FRAME_MARGIN + 1e-9 and extent == pytest.approx(1 / FRAME_MARGIN, rel=1e-6)


def test_the_box_rendered_from_the_default_view_is_not_cut(tmp_path):
    """A glowing cube on black: lit pixels in the middle, none on the image's border."""
    from tests.conftest import box_triangles, make_scene
    scene = make_scene([(box_triangles((-1, -1, -1), (1, 1, 1), inward=False), {"albedo": (0, 0, 0),
                                                                                  "emission": (1, 1, 1)})])
    image = pathtracer.render(scene, 48, 32, spp=4).image.max(axis=2)
    border = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])
    assert image[16, 24] > 0 and border.max() == 0 and (image > 0).mean() > 0.25


# --- 4. pathtracer info ---------------------------------------------------------------------------

def _lights_gltf(path):
    """One triangle and a point, a spot and a directional light (glTF lights shine along their -z)."""
    import base64
    import json
    data = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32).tobytes()
    half = float(np.sqrt(0.5))
    path.write_text(json.dumps({
        "asset": {"version": "2.0"}, "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "point", "name": "bulb", "intensity": 2.0, "color": [1, 0.5, 0.25]},
            {"type": "spot", "name": "torch", "intensity": 3.0, "range": 10.0,
             "spot": {"innerConeAngle": 0.0, "outerConeAngle": float(np.pi / 4)}},
            {"type": "directional", "name": "sun", "intensity": 1.5}]}},
        "scene": 0, "scenes": [{"nodes": [0, 1, 2, 3]}],
        "nodes": [{"mesh": 0},
                  {"translation": [1, 2, 3], "extensions": {"KHR_lights_punctual": {"light": 0}}},
                  {"translation": [0, 5, 0], "rotation": [-half, 0, 0, half],  # -z turned to -y: down
                   "extensions": {"KHR_lights_punctual": {"light": 1}}},
                  {"extensions": {"KHR_lights_punctual": {"light": 2}}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0, 0, 0], "max": [1, 1, 0]}],
        "bufferViews": [{"buffer": 0, "byteLength": len(data)}],
        "buffers": [{"byteLength": len(data),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}]}))
    return path


def test_info_lists_punctual_lights_with_position_direction_and_units(tmp_path):
    result = run("info", _lights_gltf(tmp_path / "lights.gltf"))
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert "lights     3 punctual" in lines
    assert "  [0] point bulb at (1, 2, 3), intensity (RGB) 2, 1, 0.5 W/sr (candela)" in lines
    assert ("  [1] spot torch at (0, 5, 0) towards (0, -1, 0), cone 0-45 deg, range 10, "
            "intensity (RGB) 3, 3, 3 W/sr (candela)") in lines
    assert "  [2] directional sun towards (0, 0, -1), irradiance (RGB) 1.5, 1.5, 1.5 W/m^2 (lux)" in lines
    assert not [line for line in lines if line.startswith("hint")]  # lights light it


def test_info_bounds_have_no_negative_zero_and_a_dark_scene_gets_a_hint(tmp_path):
    result = run("info", CORNELL_OBJ)  # the OBJ's corners are written -0
    assert result.exit_code == 0 and "bounds     (-556, 0, -559.2) .. (0, 548.8, 0)" in result.stdout
    assert "-0," not in result.stdout and "-0)" not in result.stdout and "hint" not in result.stdout
    (tmp_path / "dark.obj").write_text("v -0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    result = run("info", tmp_path / "dark.obj")
    assert result.exit_code == 0
    assert result.stdout.splitlines()[-1] == (
        "hint       no emitter and no light: render lights it by a default white background (or give "
        "--background R,G,B or --environment FILE.exr; --no-default-light --allow-dark renders it black)")


def test_info_material_column_fits(tmp_path):
    """Kinds in a column as wide as the longest, counts aligned, names cut to the line width (40
    characters a name at most) with the number left out."""
    names = [f"material_with_a_rather_long_name_number_{k:02d}_and_more" for k in range(30)]
    (tmp_path / "m.mtl").write_text("".join(f"newmtl {n}\nKd 0.5 0.5 0.5\n" +
                                            ("Ks 0.2 0.2 0.2\nNs 10\n" if k % 10 == 0 else "")
                                            for k, n in enumerate(names)))
    faces = "".join(f"usemtl {n}\nf 1 2 3\n" for n in names)
    (tmp_path / "m.obj").write_text(f"mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n{faces}")
    result = run("info", tmp_path / "m.obj")
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    i = lines.index("materials  30 used of 30")
    diffuse, phong = sorted(lines[i + 1:i + 3])
    assert diffuse.startswith("  diffuse  27  material_with_a_rather_long_name_numb...")
    assert phong.startswith("  phong     3  material_with_a_rather_long_name_numb...")
    assert len(diffuse) <= 100 and len(phong) <= 100
    shown = diffuse.count("material_with")
    assert shown >= 1 and diffuse.endswith(f", ... (+{27 - shown} more)"), diffuse
    assert phong.count("material_with") == 1 and phong.endswith(", ... (+2 more)"), phong


def test_info_prints_each_warning_once(tmp_path):
    """The same warning twice (two mtllib lines naming a missing file) is one line."""
    import warnings
    (tmp_path / "two.obj").write_text("mtllib nope.mtl\nmtllib nope.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # Python's own filter would hide the repeat here
        result = run("info", tmp_path / "two.obj")
    assert result.exit_code == 0
    assert result.stderr.count("material library 'nope.mtl' not found") == 1, result.stderr


# --- 5. packaging: one version, the licence, OpenEXR's lower bound, typed EXR header attributes ---

def _pyproject() -> str:
    import os
    from tests.conftest import ROOT
    with open(os.path.join(ROOT, "pyproject.toml"), encoding="utf-8") as handle:
        return handle.read()


def test_the_version_has_one_place():
    import re
    text = _pyproject()
    assert 'dynamic = ["version"]' in text and 'version = {attr = "pathtracer.__version__"}' in text
    assert not re.search(r'^version\s*=\s*"', text, re.MULTILINE)  # no second copy in [project]
    result = run("--version")
    assert result.exit_code == 0 and result.output == f"pathtracer, version {pathtracer.__version__}\n"


def test_licence_and_classifiers():
    import os
    from tests.conftest import ROOT
    text = _pyproject()
    assert 'license = "MIT"' in text and 'license-files = ["LICENSE"]' in text
    with open(os.path.join(ROOT, "LICENSE"), encoding="utf-8") as handle:
        licence = handle.read()
    assert licence.startswith("MIT License") and "pathtracer contributors" in licence
    for minor in (10, 11, 12):
        assert f'"Programming Language :: Python :: 3.{minor}"' in text


def test_openexr_lower_bound_has_the_api_used():
    """read_exr parses bytes it has already checked (a regular file, within the size limit) with
    OpenEXR.File(stream), which OpenEXR 3.5 introduced (3.3 and 3.4 have File, not from a stream)."""
    import re
    import OpenEXR
    bound = re.search(r'"OpenEXR>=([0-9.]+)"', _pyproject()).group(1)
    assert bound == "3.5"
    installed = tuple(int(p) for p in re.match(r"(\d+)\.(\d+)", OpenEXR.__version__).groups())
    assert installed >= (3, 5)


def test_exr_header_attributes_have_their_natural_types(tmp_path):
    out = tmp_path / "h.exr"
    result = run("render", CORNELL_GLTF, "-o", out, "--width", 8, "--spp", 2, "-q", "--seed", 2 ** 40,
                 "--background", "0.25,0.5,1", "--target-error", "1e-9")
    assert result.exit_code == 0, result.output
    _, header = pathtracer.io.exr.read_exr(str(out))
    types = {key: type(value) for key, value in header.items()}
    assert types["spp"] is int and types["width"] is int and types["max_depth"] is int
    assert types["seconds"] is float and types["relative_error"] is float and header["target_error"] == 1e-9
    assert header["background"] == (0.25, 0.5, 1.0) and header["interrupted"] == "false"
    assert header["seed"] == str(2 ** 40)  # beyond the 32 bits of an EXR int: its decimal string
    assert header["stopped_by"] == "spp" and header["sampler"] == "sobol"
