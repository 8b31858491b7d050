"""Command-line interface: parses options and calls the library, nothing more."""
from __future__ import annotations

import logging
import os
import signal
import sys
import time
import traceback
import warnings

import click
import numpy as np

from pathtracer import __version__
from pathtracer.core.errors import PathtracerError, SettingsError
from pathtracer.core.measures import Convention
from pathtracer.io.loader import suffixes
from pathtracer.io.preview import FORMATS as PREVIEW_FORMATS
from pathtracer.io.preview import TONEMAPS
from pathtracer.render.settings import (
    AOVS,
    GUIDING_MODES,
    MAX_THREADS,
    PARALLEL_MODES,
    SAMPLERS,
    IgnoredSetting,
    RenderSettings,
)

EXIT_INPUT, EXIT_USAGE, EXIT_ABORTED = 1, 2, 130  # see docs/usage.md, "Bad input"


def _triple(grey: bool = False):
    """Parses X,Y,Z (with grey, also one number V for V,V,V) into three floats; the values
    themselves are checked by RenderSettings."""
    def convert(ctx, param, value):
        if value is None:
            return None
        try:
            parts = [float(x) for x in value.replace(" ", "").split(",")]
        except ValueError:
            parts = []
        if len(parts) == 1 and grey:
            parts = parts * 3
        if len(parts) != 3:
            raise click.BadParameter(f"expected three numbers {'R,G,B' if grey else 'X,Y,Z'}, got {value!r}")
        return tuple(parts)
    return convert


class _Size(click.ParamType):
    name = "bytes"

    def convert(self, value, param, ctx):
        from pathtracer.core.limits import parse_size
        try:
            size = parse_size(value)
        except ValueError as exc:
            self.fail(str(exc), param, ctx)
        if size <= 0:
            self.fail("must be positive", param, ctx)
        return size


_SHOWN_WARNINGS = set()  # the warning lines this command has printed: each is printed once


def _warning_line(message, category, filename, lineno, file=None, line=None):
    """A warning as one 'warning:' line, once; a settings.IgnoredSetting names the command's options."""
    if isinstance(message, IgnoredSetting):
        ctx = click.get_current_context(silent=True)
        hints = {param.name: param.get_error_hint(ctx) for param in ctx.command.params} if ctx else {}
        message = message.named(lambda name: hints.get(name, name))
    text = "warning: " + " ".join(str(message).split())
    if text not in _SHOWN_WARNINGS:
        _SHOWN_WARNINGS.add(text)
        click.echo(text, err=True)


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
    from pathtracer.core.limits import DEFAULT_MAX_FILE_BYTES, DEFAULT_MAX_IMAGE_PIXELS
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
    from pathtracer.core.limits import InputLimits
    return InputLimits(allow_outside=allow_outside_files, max_file_bytes=max_file_bytes,
                       max_image_pixels=max_image_pixels)


def _address(ctx, param, value):
    """--display-server HOST:PORT checked (a click error otherwise)."""
    if value is None:
        return None
    from pathtracer.io.tev import parse_address
    try:
        parse_address(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    return value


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
    _SHOWN_WARNINGS.clear()


@main.command()
@click.argument("scene_path", metavar="SCENE")
@click.option("-o", "--output", default=None, metavar="OUT.exr",
              help="Output EXR file (linear RGB float32). Default: SCENE's name with .exr, here.")
@click.option("--width", type=int, default=None, help="Image width in pixels [default: 512].")
@click.option("--height", type=int, default=None,
              help="Image height in pixels [default: from the camera's aspect ratio, else the width].")
@click.option("--spp", type=int, default=None,
              help="Samples per pixel [default: 64; with --time-limit or --target-error, the maximum, "
                   "unlimited by default].")
@click.option("--time-limit", type=float, default=None, metavar="SECONDS",
              help="Render for at most this long (a pass starts only if it is predicted to end in "
                   "time; the first, 1 spp, always runs), then write the image.")
@click.option("--target-error", type=float, default=None, metavar="REL",
              help="Render passes until the estimated relative RMS error of the image is this small "
                   "(with --sampler sobol, two independently scrambled sequences per pixel, so that "
                   "the spread of their means gives an unbiased estimate).")
@click.option("--aov", "aovs", multiple=True, metavar="LIST",
              help=f"Extra EXR layers, comma-separated (or --aov repeated), from {', '.join(AOVS)}: "
                   "albedo (albedo.R/G/B: the reflectance of the first non-delta surface, seen through "
                   "mirrors and glass), normal (normal.X/Y/Z: its shading normal, world space), depth "
                   "(depth.Z: distance along the camera ray to the first hit), position (position.X/Y/Z: "
                   "that hit, world space), variance (variance.R/G/B: the sample variance of each pixel's mean, "
                   "its squared error exactly for --sampler independent, an overestimate for sobol, 3-6x "
                   "on the Cornell box). Averaged over the pixel's samples; computed only when asked for.")
@click.option("--seed", type=int, default=RenderSettings.seed, show_default=True,
              help="Random seed (a non-negative integer): the same seed gives a bit-identical image.")
@click.option("--sampler", type=click.Choice(SAMPLERS), default=RenderSettings.sampler, show_default=True,
              help="sobol: pixel positions, and every number of the first bounce's light and BSDF "
                   "samples, from shuffled Owen-scrambled Sobol sequences (lower error at equal spp, "
                   "unbiased); independent: pseudo-random numbers throughout.")
@click.option("--max-depth", type=int, default=RenderSettings.max_depth, show_default=True,
              help="Longest path, counted as in Mitsuba 3: 1 = emitters seen directly, "
                   "2 = direct lighting, -1 = unlimited (Russian roulette ends paths).")
@click.option("--guiding", type=click.Choice(GUIDING_MODES), default=RenderSettings.guiding, show_default=True,
              help="Path guiding (Mueller et al. 2017): BSDF samples of non-delta surfaces mixed half and "
                   "half with a learned distribution of incoming light (an SD-tree), trained in passes of "
                   "doubling length from the light the paths bring back; all samples stay in the image. "
                   "auto: from 256 spp, and only while the guided passes measure more efficient than "
                   "the first, unguided one (rays counted, not timed: the same image in every run).")
@click.option("--adaptive", is_flag=True,
              help="Adaptive sampling: after a pilot of a quarter of --spp (at least 8), the rest of the samples "
                   "go to the pixels by their estimated relative error per unit cost (unbiased: each of two "
                   "independent halves of the samples is allocated from the other's pilot). Needs a fixed "
                   "--spp; not with --time-limit, --target-error, --aov other than variance, --denoise or "
                   "--guiding on yet.")
@click.option("--pdf-convention", type=click.Choice([c.value for c in Convention]),
              default=RenderSettings.pdf_convention.value, show_default=True,
              help="Measure sampling routines report densities in: per projected solid angle (weight "
                   "f/p_proj), per solid angle (f|cos|/p_sa), the reciprocal (f * 1/p_proj), or "
                   "flagged (each lobe its own measure, converted for MIS). All give the same "
                   "expected image.")
@click.option("--background", callback=_triple(grey=True), default=None, metavar="R,G,B",
              help="Constant environment radiance seen by escaping paths [default: black].")
@click.option("--environment", default=None, metavar="FILE.exr",
              help="Equirectangular environment map (linear RGB EXR, +y up, image centre towards -z), "
                   "importance-sampled and combined with BSDF sampling by MIS.")
@click.option("--default-light/--no-default-light", default=True, show_default=True,
              help="Light a scene that nothing lights (no punctual light, no --background or --environment, "
                   "and emitters that light little of the view, or none) by a uniform white background, as "
                   "glTF viewers do; the summary line says so.")
@click.option("--allow-dark", is_flag=True,
              help="With --no-default-light: render even if the scene has no light at all.")
@click.option("--camera", "camera_index", type=int, default=None,
              help="Index of the scene camera to use [default: the first, if any].")
@click.option("--look-from", callback=_triple(), default=None, metavar="X,Y,Z",
              help="Camera position (world units); with --look-at, replaces the scene's cameras.")
@click.option("--look-at", callback=_triple(), default=None, metavar="X,Y,Z",
              help="Point the camera looks at.")
@click.option("--up", callback=_triple(), default=None, metavar="X,Y,Z",
              help="Camera up direction [default: 0,1,0].")
@click.option("--fov", type=float, default=None,
              help="Vertical field of view in degrees, in (0, 180) [default: 40].")
@click.option("--preview", default=None, metavar="FILE.png|.jpg",
              help="Also write an 8-bit sRGB preview here, PNG or JPEG by the suffix.")
@click.option("--denoise", is_flag=True,
              help="Denoise the image with Intel Open Image Denoise on the CPU (HDR, guided by the albedo "
                   "and normal layers, which are then rendered and written too); the EXR keeps the noisy "
                   "image as noisy.R/G/B and the preview shows the denoised one. Needs pip install "
                   "'pathtracer[denoise]'.")
@click.option("--exposure", type=float, default=0.0, show_default=True, metavar="EV",
              help="Preview exposure in stops: the image is scaled by 2^EV before the tone curve.")
@click.option("--tonemap", type=click.Choice(TONEMAPS), default="clip", show_default=True,
              help="Preview tone curve: clip (values above 1 saturate) or aces (Narkowicz's 2016 fit of "
                   "the ACES filmic transform: highlights roll off instead of clipping).")
@click.option("-t", "--threads", type=int, default=None, help=f"Workers, 1 to {MAX_THREADS} [default: every core].")
@click.option("--parallel", type=click.Choice(PARALLEL_MODES), default=RenderSettings.parallel, show_default=True,
              help="How workers run: forked processes (no shared GIL, faster; Linux), threads, or auto "
                   "(processes for renders of 2^18 samples or more). The image is the same either way.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Render on a Dask cluster: the address of its scheduler (tcp://host:8786, or "
                   "tls://host:8786 with Dask's own security configuration: the distributed.comm.tls "
                   "settings or DASK_DISTRIBUTED__COMM__TLS__* variables). This process is the client: "
                   "it sends the scene to the workers once and adds their samples to the image, which "
                   "is the same as on this machine. Needs pip install 'pathtracer[distributed]' here "
                   "and the same pathtracer, embreex and numpy versions on every worker.")
@click.option("--scheduler-timeout", type=float, default=RenderSettings.scheduler_timeout, show_default=True,
              metavar="SECONDS", help="How long to wait for the scheduler to answer and to have a worker.")
@click.option("--display-server", default=None, metavar="HOST:PORT", callback=_address,
              help="Show the image in a running tev viewer as it renders (tev listens on 127.0.0.1:14158), "
                   "each pass updating it in place, with the --aov layers; needs the tev extra. A viewer "
                   "that is not there or goes away costs a warning: the render goes on.")
@click.option("--ref", "ref_path", default=None, metavar="REF.exr",
              help="A reference image of the render's size: after each pass the relative MSE against it "
                   "(mean((I - R)^2 / (R^2 + 0.01))) on the status line.")
@click.option("--error-log", default=None, metavar="OUT.csv",
              help="With --ref: a CSV row per pass (seconds, spp, relmse, flip where flip-evaluator is "
                   "installed, measured when the render ends; measure_seconds), an error-versus-time curve "
                   "for `pathtracer plot`.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary line.")
@_input_options
@click.pass_context
def render(ctx, scene_path, output, preview, quiet, allow_outside_files, max_file_bytes, max_image_pixels,
           display_server, ref_path, error_log, **options):
    """Render SCENE (SCENE_SUFFIXES) to an EXR file.

    Without a camera in the scene and without --look-from/--look-at, the
    camera looks at the centre of the bounding box from the front (+z), 30
    degrees to the right (+x) and 25 degrees above, and frames the whole box.
    Ctrl-C stops at the end of the current pass and writes what it has
    (the header records the samples reached); a second Ctrl-C aborts.

    Exit status: 0 done; 1 a file is missing, unreadable, malformed or unsafe, or
    the scene cannot be rendered; 2 the command line is wrong; 130 aborted.
    """
    from pathtracer.bench import metrics
    from pathtracer.cli.watch import Watchers, check_log_path, read_reference
    from pathtracer.io.files import check_writable
    from pathtracer.io.loader import load_scene
    from pathtracer.io.tev import require_tevclient
    from pathtracer.render.denoise import NEEDED_AOVS, require_oidn
    from pathtracer.render.denoise import denoise as denoise_result

    # the command line first (exit 2), before any file is read
    denoise = options.pop("denoise")
    if denoise:  # OIDN is guided by the albedo and normal layers: render them (and write them)
        options["aovs"] = tuple(options["aovs"]) + NEEDED_AOVS
    look = _preview_look(options.pop("exposure"), options.pop("tonemap"))
    output = _output_names(scene_path, output, preview, options["environment"])
    limits = _limits(allow_outside_files, max_file_bytes, max_image_pixels)
    settings = _settings(ctx, options, limits)
    if error_log is not None:
        check_log_path(error_log, ref_path)
    watchers = None
    try:
        if denoise:
            require_oidn()  # a missing `denoise` extra fails here, before the scene is read or rendered
        if display_server is not None:
            require_tevclient()
        check_writable(output)
        if preview:
            check_writable(preview)
        reference = None if ref_path is None else read_reference(ref_path, limits)
        scene = load_scene(scene_path, limits)
        if reference is not None:
            _check_reference_size(scene, settings, reference, ref_path)
        watchers = Watchers(os.path.basename(output), display_server, reference, error_log,
                            flip=error_log is not None and metrics.flip_version() is not None)
        result = _render_until_stopped(scene, settings, quiet, watchers)
        if denoise:
            result = denoise_result(result)  # the denoised image, the noisy one as layer "noisy"
        watchers.finish(result)
        _write_outputs(scene_path, output, (preview, look), result)
        if not quiet:
            click.echo(_summary(output, result), err=True)
    except PathtracerError as exc:
        _fail(str(exc))
    except KeyboardInterrupt:
        _error_line("aborted; nothing was written")
        sys.exit(EXIT_ABORTED)
    except MemoryError:
        _fail("out of memory")
    finally:
        if watchers is not None:
            watchers.close()


def _check_reference_size(scene, settings, reference, ref_path) -> None:
    """--ref's image must have the render's size (PathtracerError before anything is rendered)."""
    from pathtracer.render.setup import view
    with warnings.catch_warnings():  # the render's own set-up says them
        warnings.simplefilter("ignore")
        _, width, height = view(scene, settings)
    if reference.shape[:2] != (height, width):
        raise PathtracerError(f"{ref_path} is {reference.shape[1]}x{reference.shape[0]} pixels but the render is "
                              f"{width}x{height}: --ref needs an image of the render's size")


render.help = render.help.replace("SCENE_SUFFIXES", suffixes())  # the formats io/loader.py READERS reads


def _output_names(scene_path, output, preview, environment) -> str:
    """The EXR path (-o, else SCENE's name with .exr, here), after the rules on the files the
    command names: -o an .exr, --preview a .png, no two of them the same file (click errors)."""
    from pathtracer.io.files import same_file
    if output == "":
        raise click.BadParameter("an empty file name", param_hint="'-o'")
    output = output or os.path.splitext(os.path.basename(scene_path))[0] + ".exr"
    if not output.lower().endswith(".exr"):
        raise click.BadParameter(f"{output!r}: the output must be an .exr file", param_hint="'-o'")
    if preview is not None and os.path.splitext(preview)[1].lower() not in PREVIEW_FORMATS:
        raise click.BadParameter(f"{preview!r}: the preview must be a {' or '.join(PREVIEW_FORMATS)} file",
                                 param_hint="'--preview'")
    named = [("-o", output), ("--preview", preview), ("--environment", environment), ("SCENE", scene_path)]
    for i, (name_a, path_a) in enumerate(named):
        for name_b, path_b in named[i + 1:]:
            if path_a is not None and path_b is not None and same_file(path_a, path_b):
                raise click.UsageError(f"{name_a} and {name_b} name the same file {path_a!r}")
    return output


def _settings(ctx, options: dict, limits) -> RenderSettings:
    """The render options as RenderSettings; a value it refuses is a wrong command line (a click
    UsageError, exit 2) that names the options (their names are the settings' field names)."""
    try:
        return RenderSettings(**options, input_limits=limits)
    except SettingsError as exc:
        hints = {param.name: param.get_error_hint(ctx) for param in ctx.command.params}
        raise click.UsageError(exc.named(lambda name: hints.get(name, name)), ctx) from None


def _stderr_is_terminal() -> bool:
    return sys.stderr.isatty()


def _render_until_stopped(scene, settings: RenderSettings, quiet: bool, watchers=None):
    """render() with its progress on a terminal (unless quiet) and Ctrl-C handled: the first stops
    after the current pass, a second aborts. The progress is a bar of samples per pixel, or for a
    time-limited or error-targeted render (whose length is not known) a status line (_StatusLine);
    watchers (cli/watch.py) after each pass, with their error on the bar or the line."""
    watch = watchers if watchers is not None and watchers.active else None
    from pathtracer.render import render as run_render
    stop = {"requested": False}

    def on_sigint(signum, frame):
        if stop["requested"]:
            raise KeyboardInterrupt
        stop["requested"] = True
        click.echo("\nstopping after this pass (Ctrl-C again to abort)", err=True)

    if settings.scheduler is not None:  # Dask (and its event loop's asyncio) log to stderr; failures reach us as errors
        for name in ("distributed", "asyncio"):
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    previous = signal.signal(signal.SIGINT, on_sigint)
    show = not quiet and _stderr_is_terminal()
    # a cluster's dashboard address, printed with the first pass (on a terminal the bar's line is drawn by then)
    dashboard = _DashboardLine(sys.stderr, erase=show and not settings.progressive) if not quiet else None
    try:
        if settings.progressive:
            line = _StatusLine(sys.stderr, watchers) if show else None
            try:
                return run_render(scene, settings, status=_each(dashboard, line), should_stop=lambda: stop["requested"],
                                  watch=watch)
            finally:
                if line is not None:
                    line.close()
        with click.progressbar(length=settings.samples_per_pixel, label="rendering", file=sys.stderr,
                               hidden=not show) as bar:
            def on_pass(status) -> None:  # the bar follows the status, so that it is redrawn after the dashboard line
                error = watchers.error_text() if watchers is not None else ""
                bar.label = f"rendering ({error})" if error else "rendering"
                bar.update(status.samples - bar.pos)
            return run_render(scene, settings, status=_each(dashboard, on_pass), should_stop=lambda: stop["requested"],
                              watch=watch)
    finally:
        signal.signal(signal.SIGINT, previous)


class _StatusLine:
    """The progress of a time-limited or error-targeted render: one line on `stream`, rewritten
    after each pass (render's status callback) and ended by close()."""

    def __init__(self, stream, watchers=None) -> None:
        self.stream, self.width, self.watchers = stream, 0, watchers

    def __call__(self, status) -> None:
        text = status_text(status)
        error = self.watchers.error_text() if self.watchers is not None else ""
        text += f", {error}" if error else ""
        self.stream.write("\r" + text.ljust(self.width))
        self.stream.flush()
        self.width = len(text)

    def close(self) -> None:
        if self.width:
            self.stream.write("\n")
            self.stream.flush()


class _DashboardLine:
    """A cluster render's Dask dashboard address (PassStatus.dashboard) on a line of its own, once,
    with the first pass's status, before that pass's progress; erase: first clear the progress
    bar's line (drawn on a terminal from the start)."""

    def __init__(self, stream, erase: bool) -> None:
        self.stream, self.erase, self.done = stream, erase, False

    def __call__(self, status) -> None:
        if self.done:
            return
        self.done = True
        if status.dashboard:
            self.stream.write(("\r\x1b[2K" if self.erase else "") + f"dashboard: {status.dashboard}\n")
            self.stream.flush()


def _each(*callbacks):
    """One callback calling those given that are not None, in order (None if none is given)."""
    callbacks = [callback for callback in callbacks if callback is not None]
    if not callbacks:
        return None

    def call(*args) -> None:
        for callback in callbacks:
            callback(*args)
    return call


def status_text(status) -> str:
    """The status line of a pass (passes.PassStatus): how far the render is towards what ends it
    first, then the samples, the time against the time limit and the error estimate against the
    target. The error's share is (target / error)^2, the share of the samples needed if the error
    falls as 1/sqrt(samples)."""
    from pathtracer.render.settings import MAX_SPP
    shares = [status.samples / status.max_samples] if status.max_samples < MAX_SPP else []
    parts = [f"{status.samples:,}" + (f" of {status.max_samples:,}" if shares else "") + " spp"]
    seconds = f"{status.seconds:.1f} s"
    if status.time_limit is not None:
        shares.append(status.seconds / status.time_limit)
        seconds += f" of {status.time_limit:g} s"
    parts.append(seconds)
    if status.target_error is not None:
        error = status.relative_error
        if error is not None and np.isfinite(error):
            shares.append((status.target_error / error) ** 2 if error > 0 else 1.0)
        shown = "-" if error is None else f"{error:.3g}"
        parts.append(f"error {shown} (target {status.target_error:g})")
    share = min(max(shares, default=0.0), 1.0)
    return f"rendering {100 * share:3.0f}%  " + ", ".join(parts)


def _preview_look(exposure: float, tonemap: str) -> tuple:
    """(exposure, tonemap) of the preview; a non-finite exposure is a wrong command line."""
    if not np.isfinite(exposure) or abs(exposure) > 100:
        raise click.BadParameter(f"{exposure!r}: the exposure must be finite, within +-100 stops",
                                 param_hint="'--exposure'")
    return float(exposure), tonemap


def _write_outputs(scene_path, output, preview_look, result) -> None:
    """The EXR (settings and run in its header, the AOV layers asked for) and the preview
    (preview_look: its path or None, and (exposure, tonemap))."""
    from pathtracer.io.exr import write_exr
    from pathtracer.io.preview import write_preview
    preview, (exposure, tonemap) = preview_look
    attributes = dict(result.settings)
    attributes.update({"scene": os.path.basename(scene_path), "seconds": round(result.seconds, 3),
                       "version": __version__, "interrupted": result.interrupted,
                       "date": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    attributes.update({"stopped_by": result.stopped_by, "relative_error": float(f"{result.relative_error:.6g}")})
    write_exr(output, result.image, attributes, result.aovs or None)
    if preview:
        write_preview(preview, result.image, exposure, tonemap)


def _summary(output, result) -> str:
    """The line every render ends with: size, spp, time, rate, error and what stopped it."""
    width, height = result.settings["width"], result.settings["height"]
    rate = (result.spp * width * height + result.cut_samples) / max(result.seconds, 1e-9)
    spp = f"{result.spp} spp" if not result.cut_samples else \
        f"{result.spp} spp (+{result.cut_samples / (width * height):.2f} of a pass the time limit cut)"
    stopped = {"spp": "", "interrupt": ", interrupted",
               "time-limit": f", stopped by --time-limit {result.settings.get('time_limit', 0):g} s",
               "target-error": f", stopped by --target-error {result.settings.get('target_error', 0):g}"
               }[result.stopped_by]
    if result.target_reached_at is not None:
        stopped += f" (reached at {result.target_reached_at} spp; the pass already in flight was kept)"
    cluster = f" on {result.settings['workers']} Dask worker(s)" if "workers" in result.settings else ""
    if "default_light" in result.settings:
        stopped += (f", lit by a default {result.settings['default_light']} (nothing in the scene lights most "
                    "of the view; --no-default-light, --background or --environment to choose)")
    return (f"{output}: {width}x{height}, {spp} in {result.seconds:.2f} s{cluster} "
            f"({rate:,.0f} samples/s), estimated relative RMS error {result.relative_error:.3g}{stopped}")


@main.command()
@click.argument("scene_path", metavar="SCENE")
@_input_options
def info(scene_path, allow_outside_files, max_file_bytes, max_image_pixels):
    """Print what SCENE contains: triangles, materials, emitters, punctual lights, cameras, bounds,
    and what a render of it needs if it has no light."""
    from pathtracer.integrator.lights import EmitterTable
    from pathtracer.io.loader import load_scene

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
    for line in _material_lines(scene):
        click.echo(line)
    power = _numbers(emitters.total_power, 6)
    click.echo(f"emitters   {emitters.count:,} triangle(s), total power (RGB) {power} (pi x area x radiance)")
    for line in _light_lines(scene):
        click.echo(line)
    click.echo(f"cameras    {len(scene.cameras)}")
    for i, cam in enumerate(scene.cameras):
        aspect = f", aspect {_number(cam.aspect)}" if cam.aspect else ""
        kind = (f"orthographic, half-height {_number(cam.ortho_height)}" if cam.ortho_height is not None
                else f"perspective, fov_y {_number(cam.fov_y)} deg")
        click.echo(f"  [{i}] {_label(cam.name)}: {kind}{aspect}, at ({_numbers(cam.position)})")
    click.echo(f"bounds     ({_numbers(scene.bbox_min, 6)}) .. ({_numbers(scene.bbox_max, 6)})")
    if emitters.count == 0 and (scene.lights is None or not len(scene.lights)):
        click.echo("hint       " + (
            f"its {scene.dropped_emitters} emissive triangle(s) were dropped (zero area or beyond float32): "
            "only --environment FILE.exr can light it" if scene.dropped_emitters else
            "no emitter and no light: render lights it by a default white background (or give "
            "--background R,G,B or --environment FILE.exr; --no-default-light --allow-dark renders it black)"))
    for note in scene.notes:
        click.echo(f"not used   {note}")


INFO_WIDTH = 100  # the longest line of a material list in `info`


def _number(value, digits: int = 4) -> str:
    """value with `digits` significant digits, and 0 for -0."""
    return f"{float(value) + 0.0:.{digits}g}"


def _numbers(values, digits: int = 4) -> str:
    return ", ".join(_number(v, digits) for v in values)


def _label(name: str, longest: int = 40) -> str:
    """A name from a scene file on one line, at most `longest` characters."""
    name = " ".join("".join(c if c.isprintable() else " " for c in str(name)).split())
    return name if len(name) <= longest else name[:longest - 3] + "..."


def _material_lines(scene) -> list:
    """The materials line and one line per kind: the kind, how many, their names up to INFO_WIDTH."""
    from pathtracer.materials.registry import KIND_NAMES
    used = np.unique(scene.material)
    kinds = {}
    for m in used:
        kinds.setdefault(KIND_NAMES[int(scene.materials.kind[m])], []).append(_label(scene.materials.names[m]))
    lines = [f"materials  {len(used)} used of {len(scene.materials)}"]
    column = max((len(kind) for kind in kinds), default=0)
    digits = max((len(str(len(names))) for names in kinds.values()), default=1)
    for kind, names in kinds.items():
        head = f"  {kind:<{column}}  {len(names):>{digits}}  "
        shown = []
        for k, name in enumerate(names):
            rest = f", ... (+{len(names) - k - 1} more)" if k < len(names) - 1 else ""
            if shown and len(head + ", ".join(shown + [name]) + rest) > INFO_WIDTH:
                shown.append(f"... (+{len(names) - k} more)")
                break
            shown.append(name)
        lines.append(head + ", ".join(shown))
    return lines


def _light_lines(scene) -> list:
    """The punctual lights, in world coordinates, with their units (glTF candela and lux map 1:1 to
    W/sr and W/m^2)."""
    from pathtracer.scene.lights import DIRECTIONAL, POINT, PUNCTUAL_NAMES, SPOT
    lights = scene.lights
    if lights is None or not len(lights):
        return []
    lines = [f"lights     {len(lights)} punctual"]
    for i in range(len(lights)):
        kind = int(lights.kind[i])
        where = "" if kind == DIRECTIONAL else f" at ({_numbers(lights.position[i] + scene.center)})"
        if kind != POINT:
            where += f" towards ({_numbers(np.round(lights.direction[i], 6))})"  # unit: no 2e-16 noise
        if kind == SPOT:
            inner, outer = np.degrees(np.arccos(np.clip([lights.cos_inner[i], lights.cos_outer[i]], -1, 1)))
            where += f", cone {_number(inner)}-{_number(outer)} deg"
        if np.isfinite(lights.range[i]):
            where += f", range {_number(lights.range[i])}"
        amount = "irradiance" if kind == DIRECTIONAL else "intensity"
        unit = "W/m^2 (lux)" if kind == DIRECTIONAL else "W/sr (candela)"
        lines.append(f"  [{i}] {PUNCTUAL_NAMES[kind]} {_label(lights.names[i])}{where}, "
                     f"{amount} (RGB) {_numbers(lights.intensity[i])} {unit}")
    return lines


@main.group()
def bench():
    """Benchmarks (see benchmarks/ for the scripts)."""


@bench.command("conventions")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output directory.")
@click.option("--quick", is_flag=True, help="Small sizes: a smoke test, not a measurement.")
@click.option("-t", "--threads", type=click.IntRange(1, MAX_THREADS), default=None,
              help="Worker threads for the renders.")
def bench_conventions(out, quick, threads):
    """Compare the pdf conventions: kernel speed and float32 error, render error against time.
    Writes OUT/report.md, OUT/results.json and OUT/error_vs_time.png."""
    from pathtracer.bench import run
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        _fail(f"{out}: {exc.strerror}")
    try:
        run(out, quick=quick, threads=threads)
    except PathtracerError as exc:
        _fail(str(exc))
    click.echo(f"wrote {os.path.join(out, 'report.md')}", err=True)


from pathtracer.cli.compare import compare  # noqa: E402 (they import the helpers above only inside the command)
from pathtracer.cli.plot import plot  # noqa: E402

main.add_command(compare)
main.add_command(plot)
