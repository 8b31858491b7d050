"""Command-line interface: parses options and calls the library, nothing more."""
from __future__ import annotations

import os
import signal
import sys
import time
import warnings

import click
import numpy as np

from . import __version__
from .errors import PathtracerError

CONVENTIONS = ["projected", "solid-angle", "reciprocal", "flagged"]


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
            raise click.BadParameter(f"expected three numbers X,Y,Z, got {value!r}")
        return tuple(parts)
    return convert


def _warning_line(message, category, filename, lineno, file=None, line=None):
    click.echo(f"warning: {message}", err=True)


def _fail(message: str) -> None:
    click.echo(f"error: {message}", err=True)
    sys.exit(1)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="pathtracer")
def main():
    """Render OBJ/MTL and glTF 2.0 scenes to OpenEXR with a NumPy wavefront path tracer.

    Run 'pathtracer render --help' for the renderer's options and
    'pathtracer info SCENE' to see what a scene file contains.
    """
    warnings.showwarning = _warning_line


@main.command()
@click.argument("scene_path", metavar="SCENE", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Output EXR file (linear RGB float32). Default: SCENE's name with .exr, here.")
@click.option("--width", type=int, default=None, help="Image width in pixels [default: 512].")
@click.option("--height", type=int, default=None,
              help="Image height in pixels [default: from the camera's aspect ratio, else the width].")
@click.option("--spp", type=int, default=None,
              help="Samples per pixel [default: 64; with --time-limit or --target-error, the maximum, "
                   "unlimited by default].")
@click.option("--time-limit", type=float, default=None, metavar="SECONDS",
              help="Render passes until this much time is spent, then write the image.")
@click.option("--target-error", type=float, default=None, metavar="REL",
              help="Render passes until the estimated relative RMS error of the image is this small "
                   "(with --sampler sobol, two independently scrambled sequences per pixel, so that "
                   "the spread of their means gives an unbiased estimate).")
@click.option("--aov", type=click.Choice(["variance"]), multiple=True,
              help="Extra EXR layers: 'variance' = per-pixel variance of the pixel estimate.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Random seed: the same seed gives a bit-identical image.")
@click.option("--sampler", type=click.Choice(["sobol", "independent"]), default="sobol", show_default=True,
              help="sobol: pixel positions, and the light point and BSDF direction of the first "
                   "bounce, from shuffled Owen-scrambled Sobol (0,2)-sequences (lower error at equal "
                   "spp, unbiased); independent: pseudo-random numbers throughout.")
@click.option("--max-depth", type=int, default=8, show_default=True,
              help="Longest path, counted as in Mitsuba 3: 1 = emitters seen directly, "
                   "2 = direct lighting, -1 = unlimited (Russian roulette ends paths).")
@click.option("--pdf-convention", type=click.Choice(CONVENTIONS), default="projected", show_default=True,
              help="Measure sampling routines report densities in: per projected solid angle (weight "
                   "f/p_proj), per solid angle (f|cos|/p_sa), the reciprocal (f * 1/p_proj), or "
                   "flagged (each lobe its own measure, converted for MIS). All give the same "
                   "expected image.")
@click.option("--background", callback=_triple("colour"), default=None, metavar="R,G,B",
              help="Constant environment radiance seen by escaping paths [default: black].")
@click.option("--environment", type=click.Path(dir_okay=False), default=None, metavar="FILE.exr",
              help="Equirectangular environment map (linear RGB EXR, +y up, image centre towards -z), "
                   "importance-sampled and combined with BSDF sampling by MIS.")
@click.option("--allow-dark", is_flag=True, help="Render even if the scene has no light at all.")
@click.option("--camera", "camera_index", type=int, default=None,
              help="Index of the scene camera to use [default: the first, if any].")
@click.option("--look-from", callback=_triple("point"), default=None, metavar="X,Y,Z",
              help="Camera position (world units); with --look-at, replaces the scene's cameras.")
@click.option("--look-at", callback=_triple("point"), default=None, metavar="X,Y,Z",
              help="Point the camera looks at.")
@click.option("--up", callback=_triple("vector"), default=None, metavar="X,Y,Z",
              help="Camera up direction [default: 0,1,0].")
@click.option("--fov", type=float, default=None, help="Vertical field of view in degrees [default: 40].")
@click.option("--preview", type=click.Path(dir_okay=False), default=None,
              help="Also write an 8-bit sRGB PNG preview here.")
@click.option("--threads", type=int, default=None, help="Workers [default: every core].")
@click.option("--parallel", type=click.Choice(["auto", "threads", "processes"]), default="auto", show_default=True,
              help="How workers run: forked processes (no shared GIL, faster; Linux), threads, or auto "
                   "(processes for renders of 2^18 samples or more). The image is the same either way.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary line.")
def render(scene_path, output, width, height, spp, time_limit, target_error, aov, seed, sampler, max_depth,
           pdf_convention, background,
           environment, allow_dark, camera_index, look_from, look_at, up, fov, preview, threads, parallel, quiet):
    """Render SCENE (.obj, .gltf or .glb) to an EXR file.

    Without a camera in the scene and without --look-from/--look-at, the
    camera looks down -z at the centre of the bounding box and frames it.
    Ctrl-C stops at the end of the current pass and writes what it has
    (the header records the samples reached); a second Ctrl-C aborts.
    """
    from .camera import DEFAULT_FOV, frame_bbox, look_at as make_look_at
    from .exr import write_exr
    from .files import check_writable
    from .loader import load_scene
    from .preview import write_png
    from .render import check_lighting, choose_camera, render as run_render

    try:
        output = output or os.path.splitext(os.path.basename(scene_path))[0] + ".exr"
        progressive = time_limit is not None or target_error is not None
        if spp is None:
            spp = (1 << 31) - 1 if progressive else 64
        if not output.lower().endswith(".exr"):
            raise PathtracerError(f"{output}: the output must be an .exr file")
        for name, value in (("--spp", spp), ("--width", width), ("--height", height), ("--threads", threads),
                            ("--time-limit", time_limit), ("--target-error", target_error)):
            if value is not None and value <= 0:
                raise PathtracerError(f"{name} must be a positive number (got {value})")
        if (look_from is None) != (look_at is None):
            raise PathtracerError("--look-from and --look-at must be given together")
        check_writable(output)
        if preview:
            check_writable(preview)
        scene = load_scene(scene_path)
        env_map = None
        if environment is not None:
            if background is not None:
                raise PathtracerError("--environment and --background cannot be used together")
            if not os.path.isfile(environment):
                raise PathtracerError(f"{environment}: no such file")
            from .environment import EnvironmentMap
            from .exr import read_exr
            env_map = EnvironmentMap(read_exr(environment)[0], name=os.path.basename(environment))
        check_lighting(scene, background or (0.0, 0.0, 0.0), allow_dark, env_map)

        camera = None
        if look_from is not None:
            camera = make_look_at(look_from, look_at, up or (0.0, 1.0, 0.0), fov or DEFAULT_FOV)
        elif camera_index is None and not scene.cameras:
            aspect = (width / height) if (width and height) else 1.0
            camera = frame_bbox(scene.bbox_min, scene.bbox_max, fov or DEFAULT_FOV, aspect)
        camera = choose_camera(scene, camera_index, camera)
        if fov is not None:
            camera.fov_y = fov
        if width is None and height is None:
            width = 512
        if height is None:
            height = max(1, round(width / camera.aspect)) if camera.aspect else width
        if width is None:
            width = max(1, round(height * camera.aspect)) if camera.aspect else height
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
        _fail("aborted; nothing was written")
    except MemoryError:
        _fail("out of memory")


@main.command()
@click.argument("scene_path", metavar="SCENE", type=click.Path(dir_okay=False))
def info(scene_path):
    """Print what SCENE contains: triangles, materials, emitters, cameras, bounds."""
    from .lights import EmitterTable
    from .loader import load_scene
    from .scene import KIND_NAMES

    try:
        scene = load_scene(scene_path)
        emitters = EmitterTable(scene)
    except PathtracerError as exc:
        _fail(str(exc))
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
@click.option("--threads", type=int, default=None, help="Worker threads for the renders.")
def bench_conventions(out, quick, threads):
    """Compare the pdf conventions: kernel speed and float32 error, render error against time.
    Writes OUT/report.md, OUT/results.json and OUT/error_vs_time.png."""
    from .bench import run
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        _fail(f"{out}: {exc.strerror}")
    run(out, quick=quick, threads=threads)
    click.echo(f"wrote {os.path.join(out, 'report.md')}", err=True)


if __name__ == "__main__":
    main()
