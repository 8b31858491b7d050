"""Command-line interface: parses options and calls the library, nothing more."""
from __future__ import annotations

import dataclasses
import os
import signal
import sys
import time
import traceback
import warnings

import click
import numpy as np

from . import __version__
from .errors import PathtracerError
from .scene import check_power

CONVENTIONS = ["projected", "solid-angle", "reciprocal", "flagged"]


EXIT_INPUT, EXIT_USAGE, EXIT_ABORTED = 1, 2, 130  # see the README's "Bad input"


def _triple(name: str):
    def convert(ctx, param, value):
        if value is None:
            return None
        try:
            parts = [float(x) for x in value.replace(" ", "").split(",")]
        except ValueError:
            parts = []
        if len(parts) == 1 and name == "colour":
            parts = parts * 3
        if len(parts) != 3 or not all(np.isfinite(parts)):
            raise click.BadParameter(f"expected three finite numbers X,Y,Z, got {value!r}")
        if name == "colour":
            try:
                check_power(4 * np.pi * np.asarray(parts), "4 pi x radiance")
            except PathtracerError as exc:
                raise click.BadParameter(str(exc)) from None
        return tuple(parts)
    return convert


class _Number(click.ParamType):
    """A finite float, optionally > low (or >= low), < high."""

    def __init__(self, low=None, high=None, low_open=True):
        self.low, self.high, self.low_open = low, high, low_open
        self.name = "number"

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not np.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        below = self.low is not None and (number <= self.low if self.low_open else number < self.low)
        if below or (self.high is not None and number >= self.high):
            bounds = ("(" if self.low_open else "[") + f"{self.low}, {self.high if self.high is not None else 'inf'})"
            self.fail(f"{value} is not in {bounds}", param, ctx)
        return number


class _Size(click.ParamType):
    name = "bytes"

    def convert(self, value, param, ctx):
        from .files import parse_size
        try:
            size = parse_size(value)
        except ValueError as exc:
            self.fail(str(exc), param, ctx)
        if size <= 0:
            self.fail("must be positive", param, ctx)
        return size


def _max_depth(ctx, param, value):
    if value == 0 or value < -1:
        raise click.BadParameter(f"{value}: use -1 (unlimited) or a depth of at least 1")
    return value


def _image_size(width, height, aspect) -> tuple:
    """(width, height): as given, the missing one from the camera's aspect ratio (width / height),
    512 wide when neither is given; a derived size beyond 2^16 pixels is refused."""
    if width is None and height is None:
        width = 512
    if width is not None and height is not None:
        return width, height
    given = width if width is not None else height
    derived = given if not aspect else (given / aspect if height is None else given * aspect)
    if not 0.5 <= derived <= 1 << 16:  # a finite, sane image (aspect ratios of 1e-300 exist in files)
        raise PathtracerError(f"the camera's aspect ratio {aspect:.4g} gives an image {derived:.4g} pixels "
                              f"{'high' if height is None else 'wide'}; give both --width and --height")
    derived = max(1, round(derived))
    return (width, derived) if height is None else (derived, height)


def _warning_line(message, category, filename, lineno, file=None, line=None):
    click.echo(f"warning: {message}", err=True)


def _error_line(message: str) -> None:
    """One 'error:' line on stderr, whatever the message holds."""
    click.echo("error: " + " ".join(str(message).split()), err=True)


def _fail(message: str) -> None:
    _error_line(message)
    sys.exit(EXIT_INPUT)


class _Main(click.Group):
    """click's group, with every error as one 'error:' line: a bad command line (click's usage
    errors and ours) exits EXIT_USAGE, bad input files EXIT_INPUT (see _fail)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, False, **extra)
        except click.ClickException as exc:
            where = getattr(getattr(exc, "ctx", None), "command_path", None)
            hint = f" (see '{where} --help')" if where and isinstance(exc, click.UsageError) else ""
            _error_line(f"{exc.format_message()}{hint}")
            sys.exit(exc.exit_code)
        except click.Abort:
            _error_line("aborted")
            sys.exit(EXIT_ABORTED)
        except Exception as exc:  # a bug, not bad input: say so on one line (the traceback on request)
            if os.environ.get("PATHTRACER_DEBUG"):
                traceback.print_exc()
            _error_line(f"internal error ({type(exc).__name__}: {exc}); this is a bug in pathtracer "
                        "(set PATHTRACER_DEBUG=1 for the traceback and report it with the input)")
            sys.exit(EXIT_INPUT)
        sys.exit(code if isinstance(code, int) else 0)


def _input_options(command):
    """Options on what the scene loaders may read (render and info)."""
    from .files import DEFAULT_MAX_FILE_BYTES, DEFAULT_MAX_IMAGE_PIXELS
    for option in reversed([
        click.option("--allow-outside-files", is_flag=True,
                     help="Let the scene read files (textures, buffers, MTL libraries) outside its own "
                          "folder; by default anything that resolves outside it (.., absolute paths, "
                          "symlinks) is refused."),
        click.option("--max-file-bytes", type=_Size(), default=str(DEFAULT_MAX_FILE_BYTES), show_default=True,
                     help="Largest file a scene may read, in bytes (suffixes K, M, G)."),
        click.option("--max-image-pixels", type=click.IntRange(min=1), default=DEFAULT_MAX_IMAGE_PIXELS,
                     show_default=True, help="Largest texture or environment image, in pixels, checked "
                                             "before decoding."),
    ]):
        command = option(command)
    return command


def _limits(allow_outside_files, max_file_bytes, max_image_pixels):
    from .files import InputLimits
    return InputLimits(allow_outside=allow_outside_files, max_file_bytes=max_file_bytes,
                       max_image_pixels=max_image_pixels)


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="pathtracer")
def main():
    """Render OBJ/MTL and glTF 2.0 scenes to OpenEXR with a NumPy wavefront path tracer.

    Run 'pathtracer render --help' for the renderer's options and
    'pathtracer info SCENE' to see what a scene file contains.

    Exit status: 0 done; 1 a file is missing, unreadable, malformed or unsafe (or the render
    failed); 2 the command line is wrong; 130 aborted by a second Ctrl-C.
    """
    warnings.showwarning = _warning_line


@main.command()
@click.argument("scene_path", metavar="SCENE")
@click.option("-o", "--output", default=None, metavar="OUT.exr",
              help="Output EXR file (linear RGB float32). Default: SCENE's name with .exr, here.")
@click.option("--width", type=click.IntRange(min=1), default=None, help="Image width in pixels [default: 512].")
@click.option("--height", type=click.IntRange(min=1), default=None,
              help="Image height in pixels [default: from the camera's aspect ratio, else the width].")
@click.option("--spp", type=click.IntRange(1, (1 << 31) - 1), default=None,
              help="Samples per pixel [default: 64; with --time-limit or --target-error, the maximum, "
                   "unlimited by default].")
@click.option("--time-limit", type=_Number(0), default=None, metavar="SECONDS",
              help="Render passes until this much time is spent, then write the image.")
@click.option("--target-error", type=_Number(0), default=None, metavar="REL",
              help="Render passes until the estimated relative RMS error of the image is this small "
                   "(with --sampler sobol, two independently scrambled sequences per pixel, so that "
                   "the spread of their means gives an unbiased estimate).")
@click.option("--aov", type=click.Choice(["variance"]), multiple=True,
              help="Extra EXR layers: 'variance' = per-pixel variance of the pixel estimate.")
@click.option("--seed", type=click.IntRange(0, (1 << 63) - 1), default=0, show_default=True,
              help="Random seed (a non-negative integer): the same seed gives a bit-identical image.")
@click.option("--sampler", type=click.Choice(["sobol", "independent"]), default="sobol", show_default=True,
              help="sobol: pixel positions, and the light point and BSDF direction of the first "
                   "bounce, from shuffled Owen-scrambled Sobol (0,2)-sequences (lower error at equal "
                   "spp, unbiased); independent: pseudo-random numbers throughout.")
@click.option("--max-depth", type=int, default=8, show_default=True, callback=_max_depth,
              help="Longest path, counted as in Mitsuba 3: 1 = emitters seen directly, "
                   "2 = direct lighting, -1 = unlimited (Russian roulette ends paths).")
@click.option("--pdf-convention", type=click.Choice(CONVENTIONS), default="projected", show_default=True,
              help="Measure sampling routines report densities in: per projected solid angle (weight "
                   "f/p_proj), per solid angle (f|cos|/p_sa), the reciprocal (f * 1/p_proj), or "
                   "flagged (each lobe its own measure, converted for MIS). All give the same "
                   "expected image.")
@click.option("--background", callback=_triple("colour"), default=None, metavar="R,G,B",
              help="Constant environment radiance seen by escaping paths [default: black].")
@click.option("--environment", default=None, metavar="FILE.exr",
              help="Equirectangular environment map (linear RGB EXR, +y up, image centre towards -z), "
                   "importance-sampled and combined with BSDF sampling by MIS.")
@click.option("--allow-dark", is_flag=True, help="Render even if the scene has no light at all.")
@click.option("--camera", "camera_index", type=click.IntRange(min=0), default=None,
              help="Index of the scene camera to use [default: the first, if any].")
@click.option("--look-from", callback=_triple("point"), default=None, metavar="X,Y,Z",
              help="Camera position (world units); with --look-at, replaces the scene's cameras.")
@click.option("--look-at", callback=_triple("point"), default=None, metavar="X,Y,Z",
              help="Point the camera looks at.")
@click.option("--up", callback=_triple("vector"), default=None, metavar="X,Y,Z",
              help="Camera up direction [default: 0,1,0].")
@click.option("--fov", type=_Number(0, 180), default=None,
              help="Vertical field of view in degrees, in (0, 180) [default: 40].")
@click.option("--preview", default=None, metavar="FILE.png",
              help="Also write an 8-bit sRGB PNG preview here.")
@click.option("--threads", type=click.IntRange(1, 1024), default=None, help="Workers [default: every core].")
@click.option("--parallel", type=click.Choice(["auto", "threads", "processes"]), default="auto", show_default=True,
              help="How workers run: forked processes (no shared GIL, faster; Linux), threads, or auto "
                   "(processes for renders of 2^18 samples or more). The image is the same either way.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary line.")
@_input_options
def render(scene_path, output, width, height, spp, time_limit, target_error, aov, seed, sampler, max_depth,
           pdf_convention, background, environment, allow_dark, camera_index, look_from, look_at, up, fov, preview,
           threads, parallel, quiet, allow_outside_files, max_file_bytes, max_image_pixels):
    """Render SCENE (.obj, .gltf or .glb) to an EXR file.

    Without a camera in the scene and without --look-from/--look-at, the
    camera looks down -z at the centre of the bounding box and frames it.
    Ctrl-C stops at the end of the current pass and writes what it has
    (the header records the samples reached); a second Ctrl-C aborts.
    """
    from .camera import DEFAULT_FOV, frame_bbox, look_at as make_look_at
    from .exr import write_exr
    from .environment import load_environment
    from .files import check_writable, same_file
    from .loader import load_scene
    from .preview import write_png
    from .render import check_lighting, choose_camera, render as run_render

    # the command line first (exit 2), before any file is read
    if output == "":
        raise click.BadParameter("an empty file name", param_hint="'-o'")
    output = output or os.path.splitext(os.path.basename(scene_path))[0] + ".exr"
    progressive = time_limit is not None or target_error is not None
    if spp is None:
        spp = (1 << 31) - 1 if progressive else 64
    if not output.lower().endswith(".exr"):
        raise click.BadParameter(f"{output!r}: the output must be an .exr file", param_hint="'-o'")
    if preview is not None and not preview.lower().endswith(".png"):
        raise click.BadParameter(f"{preview!r}: the preview must be a .png file", param_hint="'--preview'")
    named = [("-o", output), ("--preview", preview), ("--environment", environment), ("SCENE", scene_path)]
    for i, (name_a, path_a) in enumerate(named):
        for name_b, path_b in named[i + 1:]:
            if path_a is not None and path_b is not None and same_file(path_a, path_b):
                raise click.UsageError(f"{name_a} and {name_b} name the same file {path_a!r}")
    if (look_from is None) != (look_at is None):
        raise click.UsageError("--look-from and --look-at must be given together")
    if environment is not None and background is not None:
        raise click.UsageError("--environment and --background cannot be used together")
    camera = None
    if look_from is not None:
        try:
            camera = make_look_at(look_from, look_at, up or (0.0, 1.0, 0.0), fov or DEFAULT_FOV)
        except PathtracerError as exc:
            raise click.UsageError(str(exc)) from None

    try:
        check_writable(output)
        if preview:
            check_writable(preview)
        limits = _limits(allow_outside_files, max_file_bytes, max_image_pixels)
        scene = load_scene(scene_path, limits)
        env_map = load_environment(environment, limits) if environment is not None else None
        check_lighting(scene, background or (0.0, 0.0, 0.0), allow_dark, env_map)

        if camera is None and camera_index is None and not scene.cameras:
            aspect = (width / height) if (width and height) else 1.0
            camera = frame_bbox(scene.bbox_min, scene.bbox_max, fov or DEFAULT_FOV, aspect)
        camera = choose_camera(scene, camera_index, camera)
        if fov is not None and camera.ortho_height is None:
            camera = dataclasses.replace(camera, fov_y=fov)  # the scene's camera stays as loaded
        width, height = _image_size(width, height, camera.aspect)
        if camera.aspect and abs(width / height - camera.aspect) > 0.01:
            warnings.warn(f"image aspect {width / height:.4g} differs from the camera's "
                          f"{camera.aspect:.4g}; keeping the vertical field of view")

        stop = {"requested": False}

        def on_sigint(signum, frame):
            if stop["requested"]:
                raise KeyboardInterrupt
            stop["requested"] = True
            click.echo("\nstopping after this pass (Ctrl-C again to abort)", err=True)

        previous = signal.signal(signal.SIGINT, on_sigint)
        show_bar = not quiet and sys.stderr.isatty()
        try:
            # a progressive render has no known length: no bar, the summary line says what stopped it
            with click.progressbar(length=spp, label="rendering", file=sys.stderr,
                                   hidden=not show_bar or progressive) as bar:
                result = run_render(scene, width=width, height=height, spp=spp, seed=seed,
                                    max_depth=max_depth, pdf_convention=pdf_convention,
                                    background=background or (0.0, 0.0, 0.0), camera=camera,
                                    threads=threads, allow_dark=True, environment=env_map,
                                    progress=lambda done, total: bar.update(done - bar.pos),
                                    should_stop=lambda: stop["requested"],
                                    time_limit=time_limit, target_error=target_error, sampler=sampler,
                                    parallel=parallel)
        finally:
            signal.signal(signal.SIGINT, previous)

        attributes = dict(result.settings)
        attributes.update({"scene": os.path.basename(scene_path), "seconds": f"{result.seconds:.3f}",
                           "version": __version__, "interrupted": str(result.interrupted).lower(),
                           "date": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
        attributes.update({"stopped_by": result.stopped_by, "relative_error": f"{result.relative_error:.6g}"})
        layers = {"variance": result.variance} if "variance" in aov else None
        write_exr(output, result.image, attributes, layers)
        if preview:
            write_png(preview, result.image)
        if not quiet:
            rate = result.spp * width * height / max(result.seconds, 1e-9)
            stopped = {"spp": "", "interrupt": ", interrupted", "time-limit": ", stopped by --time-limit",
                       "target-error": ", stopped by --target-error"}[result.stopped_by]
            click.echo(f"{output}: {width}x{height}, {result.spp} spp in {result.seconds:.2f} s "
                       f"({rate:,.0f} samples/s), estimated relative RMS error {result.relative_error:.3g}"
                       f"{stopped}", err=True)
    except PathtracerError as exc:
        _fail(str(exc))
    except KeyboardInterrupt:
        _error_line("aborted; nothing was written")
        sys.exit(EXIT_ABORTED)
    except MemoryError:
        _fail("out of memory")


@main.command()
@click.argument("scene_path", metavar="SCENE")
@_input_options
def info(scene_path, allow_outside_files, max_file_bytes, max_image_pixels):
    """Print what SCENE contains: triangles, materials, emitters, cameras, bounds."""
    from .lights import EmitterTable
    from .loader import load_scene
    from .scene import KIND_NAMES

    try:
        scene = load_scene(scene_path, _limits(allow_outside_files, max_file_bytes, max_image_pixels))
        emitters = EmitterTable(scene)
    except PathtracerError as exc:
        _fail(str(exc))
    except MemoryError:
        _fail(f"{scene_path}: out of memory")
    click.echo(f"scene      {scene_path}")
    dropped = ", ".join(f"{n} {k}" for k, n in scene.dropped.items())
    click.echo(f"triangles  {scene.n_triangles:,}" + (f" ({dropped} dropped)" if dropped else ""))
    used = np.unique(scene.material)
    kinds = {}
    for m in used:
        kinds.setdefault(KIND_NAMES[int(scene.materials.kind[m])], []).append(scene.materials.names[m])
    click.echo(f"materials  {len(used)} used of {len(scene.materials)}")
    for kind, names in kinds.items():
        click.echo(f"  {kind:11s}{len(names)}: {', '.join(names[:8])}{' ...' if len(names) > 8 else ''}")
    power = ", ".join(f"{p:.6g}" for p in emitters.total_power)
    click.echo(f"emitters   {emitters.count} triangle(s), total power (RGB) {power}")
    if scene.lights is not None:
        from .lights import PUNCTUAL_NAMES
        click.echo(f"lights     {len(scene.lights)} punctual")
        for i in range(len(scene.lights)):
            rgb = ", ".join(f"{c:.4g}" for c in scene.lights.intensity[i])
            click.echo(f"  [{i}] {PUNCTUAL_NAMES[int(scene.lights.kind[i])]}: {rgb}")
    click.echo(f"cameras    {len(scene.cameras)}")
    for i, cam in enumerate(scene.cameras):
        pos = ", ".join(f"{c:.4g}" for c in cam.position)
        aspect = f", aspect {cam.aspect:.4g}" if cam.aspect else ""
        kind = (f"orthographic, half-height {cam.ortho_height:.4g}" if cam.ortho_height is not None
                else f"perspective, fov_y {cam.fov_y:.4g} deg")
        click.echo(f"  [{i}] {cam.name}: {kind}{aspect}, at ({pos})")
    lo = ", ".join(f"{c:.6g}" for c in scene.bbox_min)
    hi = ", ".join(f"{c:.6g}" for c in scene.bbox_max)
    click.echo(f"bounds     ({lo}) .. ({hi})")


@main.group()
def bench():
    """Benchmarks (see benchmarks/ for the scripts)."""


@bench.command("conventions")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output directory.")
@click.option("--quick", is_flag=True, help="Small sizes: a smoke test, not a measurement.")
@click.option("--threads", type=click.IntRange(1, 1024), default=None, help="Worker threads for the renders.")
def bench_conventions(out, quick, threads):
    """Compare the pdf conventions: kernel speed and float32 error, render error against time.
    Writes OUT/report.md, OUT/results.json and OUT/error_vs_time.png."""
    from .bench import run
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        _fail(f"{out}: {exc.strerror}")
    try:
        run(out, quick=quick, threads=threads)
    except PathtracerError as exc:
        _fail(str(exc))
    click.echo(f"wrote {os.path.join(out, 'report.md')}", err=True)


if __name__ == "__main__":
    main()
