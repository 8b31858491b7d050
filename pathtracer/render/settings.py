"""What a render is asked to do: RenderSettings, every render option, validated once.

The rule for each option lives here and nowhere else. The CLI parses its options into a
RenderSettings (a SettingsError is then a wrong command line: exit status 2, before any file is
read) and render() trusts what it is given. The rules that need the scene (a camera index that
exists, an image size from the camera's aspect ratio, a light to render with, the environment
file itself, a film that fits in memory) belong to the render's set-up in render/setup.py, and raise
PathtracerError.
"""
from __future__ import annotations

import math
import numbers
import os
import sys
from dataclasses import dataclass

from pathtracer.core.errors import PathtracerError, SettingsError
from pathtracer.core.limits import InputLimits, check_power
from pathtracer.core.measures import Convention
from pathtracer.scene.camera import DEFAULT_FOV, Camera, look_at
from pathtracer.scene.environment import EnvironmentMap

SAMPLERS = ("sobol", "independent")
GUIDING_MODES = ("auto", "on", "off")
PARALLEL_MODES = ("auto", "threads", "processes")
# extra EXR layers: the first-hit AOVs (path.AOV_LAYOUT) and the variance of the pixel mean
AOVS = ("albedo", "normal", "depth", "position", "variance")
# Forked worker processes need fork: Linux only (fork is unsafe on macOS and absent on Windows).
FORK_OK = sys.platform.startswith("linux")
DEFAULT_WIDTH = 512       # pixels, when neither the width nor the height is given
DEFAULT_SPP = 64
MAX_SPP = (1 << 31) - 1   # also the spp of a render that only a time limit or target error ends
MAX_SEED = (1 << 63) - 1
MAX_THREADS = 1024
DEFAULT_BATCH = 1 << 15   # paths per batch: amortises Python overhead, bounded memory, >1 batch per pass for threads
DEFAULT_SCHEDULER_TIMEOUT = 10.0  # seconds to reach a Dask scheduler (and for it to have a worker)
# Dask's communication schemes (distributed.comm): an address without one is tcp
SCHEDULER_SCHEMES = ("tcp", "tls", "inproc", "ucx", "ws", "wss")
BLACK = (0.0, 0.0, 0.0)


class IgnoredSetting(UserWarning):
    """A setting that has no effect with the others or with the scene's camera (warned by
    setup.view). As SettingsError, the message is a template whose {0}, {1}, ... are the settings
    concerned (`fields`); str() names them as in Python, named(rename) as a caller calls them."""

    def __init__(self, template: str, *fields: str, **values) -> None:
        self.template, self.fields, self.values = template, fields, values
        super().__init__(self.named(str))

    def named(self, rename) -> str:
        return self.template.format(*map(rename, self.fields), **self.values)


@dataclass(frozen=True)
class RenderSettings:
    """Every option of a render, validated (and normalised: integers to int, colours and points
    to float tuples, the convention to a Convention) on construction; SettingsError names the
    first bad field. dataclasses.replace() validates the copy again."""

    # --- the image ---
    #: pixels across; None: from the height and the camera's aspect ratio (DEFAULT_WIDTH if neither is given)
    width: int | None = None
    #: pixels down; None: from the width and the camera's aspect ratio (else the width)
    height: int | None = None
    #: samples per pixel, 1 .. MAX_SPP; None: DEFAULT_SPP, or MAX_SPP (the maximum) with a time limit or target error
    spp: int | None = None
    #: 0 .. MAX_SEED: the same seed gives a bit-identical image, whatever the workers
    seed: int = 0
    #: "sobol" (pixel position, light point and BSDF direction of the first bounces from shuffled
    #: Owen-scrambled Sobol pairs, see core/sobol.py) or "independent" (all pseudo-random)
    sampler: str = "sobol"
    #: seconds (finite, > 0): the render ends by then (a pass starts only if predicted to end within
    #: them; the first pass always runs); None: no limit
    time_limit: float | None = None
    #: relative RMS error (finite, > 0, see RenderResult.relative_error) that ends the render; None: none
    target_error: float | None = None
    #: extra layers for RenderResult.aovs, names from AOVS (a sequence, or one string of
    #: comma-separated names): albedo, normal, depth, position of the first hit (docs/usage.md, "AOV
    #: layers"), variance of the pixel estimate (the sample variance of the mean:
    #: its squared error for independent samples, an overestimate for Sobol's, 3-6x on the Cornell box)
    aovs: tuple = ()
    # --- light transport ---
    #: longest path as in Mitsuba 3: 1 = emitters seen directly, 2 = direct lighting, -1 = unlimited
    max_depth: int = 8
    #: path guiding (render/guiding.py): "on", "off" or "auto" (on where it pays, judged while it trains)
    guiding: str = "auto"
    #: adaptive sampling (render/adaptive.py): after a pilot, the samples allocated by each pixel's
    #: estimated error, unbiased; a fixed spp of at least adaptive.PILOT_MIN, no time limit, target
    #: error, AOV layer but variance, or guiding "on" (auto is then off)
    adaptive: bool = False
    #: first depth (>= 0) at which Russian roulette may end paths
    rr_depth: int = 5
    #: the measure sampling routines report densities in: a measures.Convention or its name
    pdf_convention: Convention = Convention.PROJECTED
    #: constant radiance (R, G, B) for escaping paths, 4 pi x each within limits.check_power; None: black
    background: tuple | None = None
    #: equirectangular environment map: an EXR path (read at set-up) or an EnvironmentMap; not with background
    environment: str | os.PathLike | EnvironmentMap | None = None
    #: caps on reading the environment file (limits.InputLimits); None: the defaults
    input_limits: InputLimits | None = None
    #: render a scene without any light (else a PathtracerError at set-up: the image would be black)
    allow_dark: bool = True
    #: light a scene that nothing lights (no punctual light, environment or background, and
    #: emitters that light little of the view, or none) by a uniform white background, as glTF
    #: viewers light a model (render/default_light.py); the CLI's default, off here
    default_light: bool = False
    # --- the view: camera, else look_from/look_at, else the scene's camera_index-th (or first), else a framing ---
    #: an explicit camera.Camera
    camera: Camera | None = None
    #: which of the scene's cameras (>= 0; it must exist: checked at set-up)
    camera_index: int | None = None
    #: a look-at camera: its position and target (three finite numbers each, given together) ...
    look_from: tuple | None = None
    look_at: tuple | None = None
    #: ... and its up direction (None: +y)
    up: tuple | None = None
    #: vertical field of view in degrees, in (0, 180): of the look-at or framing camera (DEFAULT_FOV
    #: when None), and it overrides a perspective scene camera's
    fov: float | None = None
    # --- execution (the image does not depend on it) ---
    #: workers, 1 .. MAX_THREADS; None: every core
    threads: int | None = None
    #: "threads", "processes" (forked workers, no shared GIL; needs fork: Linux) or "auto"
    #: (processes for large renders with more than one worker)
    parallel: str = "auto"
    #: paths per batch (>= 1); a pass is cut into batches of at most this many
    batch_size: int = DEFAULT_BATCH
    #: render on a Dask cluster (render/cluster.py; needs the distributed extra): the scheduler's address
    #: ("tcp://host:8786", "tls://..." with Dask's security configuration) or a distributed.Client;
    #: None: on this machine. Not with threads or a parallel mode other than "auto".
    scheduler: object = None
    #: seconds (finite, > 0) to reach the scheduler and for it to have a worker, else a PathtracerError
    scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT

    def __post_init__(self) -> None:
        self._check_image()
        self._check_transport()
        self._check_view()
        self._check_execution()
        self._check_adaptive()

    @property
    def progressive(self) -> bool:
        """Whether a time limit or a target error may end the render before spp."""
        return self.time_limit is not None or self.target_error is not None

    @property
    def paired(self) -> bool:
        """Two independently scrambled Sobol sequences per pixel (even and odd sample numbers): a
        target error is then estimated from the spread of their means, since Sobol samples are not
        independent and their sample variance overstates the error (3-6x on the Cornell box)."""
        return self.sampler == "sobol" and self.target_error is not None

    @property
    def samples_per_pixel(self) -> int:
        """spp, or its default (DEFAULT_SPP; MAX_SPP for a progressive render)."""
        if self.spp is not None:
            return self.spp
        return MAX_SPP if self.progressive else DEFAULT_SPP

    @property
    def background_radiance(self) -> tuple:
        """The background as (R, G, B) floats, black when None."""
        return BLACK if self.background is None else self.background

    def look_at_camera(self) -> Camera | None:
        """The camera of look_from, look_at and up with fov (DEFAULT_FOV if None), or None."""
        if self.look_from is None:
            return None
        return look_at(self.look_from, self.look_at, self.up or (0.0, 1.0, 0.0),
                       DEFAULT_FOV if self.fov is None else self.fov)

    # --- validation, one group of fields at a time ---

    def _set(self, name: str, value) -> None:
        object.__setattr__(self, name, value)  # normalising a frozen instance during __post_init__

    def _check_image(self) -> None:
        for name in ("width", "height"):
            if getattr(self, name) is not None:
                self._set(name, _integer(getattr(self, name), name, 1))
        if self.spp is not None:
            self._set("spp", _integer(self.spp, "spp", 1, MAX_SPP))
        self._set("seed", _integer(self.seed, "seed", 0, MAX_SEED))
        _choice(self.sampler, "sampler", SAMPLERS)
        _choice(self.guiding, "guiding", GUIDING_MODES)
        for name in ("time_limit", "target_error"):
            if getattr(self, name) is not None:
                self._set(name, _real(getattr(self, name), name))
        if not isinstance(self.aovs, (str, tuple, list)):
            raise SettingsError("{0} must be a name or a sequence of names (got {got!r})", "aovs", got=self.aovs)
        aovs = []
        for item in (self.aovs,) if isinstance(self.aovs, str) else self.aovs:
            if not isinstance(item, str):
                raise SettingsError("{0} must be names (got {got!r})", "aovs", got=item)
            aovs += [name.strip() for name in item.split(",") if name.strip()]
        for aov in aovs:
            _choice(aov, "aovs", AOVS)
        self._set("aovs", tuple(dict.fromkeys(aovs)))  # each once, in the order given

    def _check_adaptive(self) -> None:
        if not isinstance(self.adaptive, bool):
            raise SettingsError("{0} must be True or False (got {got!r})", "adaptive", got=self.adaptive)
        if not self.adaptive:
            return
        clash = [name for name in ("time_limit", "target_error") if getattr(self, name) is not None]
        clash += ["aovs"] if any(name != "variance" for name in self.aovs) else []
        clash += ["guiding"] if self.guiding == "on" else []
        if clash:
            raise SettingsError("{0} does not combine with " + ", ".join(clash) + " yet", "adaptive")
        if self.spp is None or self.spp < 8:
            raise SettingsError("{0} needs spp of at least 8 (got {got})", "adaptive", got=self.spp)

    def _check_transport(self) -> None:
        self._set("max_depth", _whole(self.max_depth, "max_depth"))
        if self.max_depth == 0 or self.max_depth < -1:
            raise SettingsError("{0} must be -1 (unlimited) or at least 1 (got {got})", "max_depth", got=self.max_depth)
        self._set("rr_depth", _integer(self.rr_depth, "rr_depth", 0))
        try:
            self._set("pdf_convention", Convention.parse(self.pdf_convention))
        except ValueError:
            _choice(self.pdf_convention, "pdf_convention", [c.value for c in Convention])
        if self.background is not None:
            background = _triple(self.background, "background")
            try:
                check_power([4 * math.pi * c for c in background], "4 pi x radiance")
            except (PathtracerError, TypeError) as exc:
                raise SettingsError("{0}: {problem}", "background", problem=str(exc)) from None
            # black: the same as none (so it may go with an environment)
            self._set("background", background if any(background) else None)
        if not (self.environment is None or isinstance(self.environment, (str, bytes, os.PathLike, EnvironmentMap))):
            raise SettingsError("{0} must be an EXR file's path or an EnvironmentMap (got {got!r})",
                                "environment", got=self.environment)
        if self.environment is not None and self.background is not None:
            raise SettingsError("{0} and {1} cannot be used together", "environment", "background")
        if not (self.input_limits is None or isinstance(self.input_limits, InputLimits)):
            raise SettingsError("{0} must be a files.InputLimits (got {got!r})", "input_limits", got=self.input_limits)
        self._set("allow_dark", bool(self.allow_dark))
        self._set("default_light", bool(self.default_light))

    def _check_view(self) -> None:
        if not (self.camera is None or isinstance(self.camera, Camera)):
            raise SettingsError("{0} must be a scene.Camera (got {got!r})", "camera", got=self.camera)
        if self.camera_index is not None:
            self._set("camera_index", _integer(self.camera_index, "camera_index", 0))
        for name in ("look_from", "look_at", "up"):
            if getattr(self, name) is not None:
                self._set(name, _triple(getattr(self, name), name))
        if (self.look_from is None) != (self.look_at is None):
            raise SettingsError("{0} and {1} must be given together", "look_from", "look_at")
        if self.camera is not None and self.look_from is not None:
            raise SettingsError("{0} and {1} cannot be used together", "camera", "look_from")
        if self.fov is not None:
            self._set("fov", _real(self.fov, "fov", 0.0, 180.0))
        try:
            self.look_at_camera()  # a view direction and an up direction that make a frame
        except PathtracerError as exc:
            raise SettingsError("{0}, {1}, {2}: {problem}", "look_from", "look_at", "up", problem=str(exc)) from None

    def _check_execution(self) -> None:
        if self.threads is not None:
            self._set("threads", _integer(self.threads, "threads", 1, MAX_THREADS))
        _choice(self.parallel, "parallel", PARALLEL_MODES)
        if self.parallel == "processes" and not FORK_OK:
            raise SettingsError("{0} 'processes' needs fork (Linux); use 'threads'", "parallel")
        self._set("batch_size", _integer(self.batch_size, "batch_size", 1))
        self._check_scheduler()

    def _check_scheduler(self) -> None:
        self._set("scheduler_timeout", _real(self.scheduler_timeout, "scheduler_timeout"))
        scheduler = self.scheduler
        if scheduler is None:
            return
        if isinstance(scheduler, str):
            scheme = scheduler.split("://", 1)[0] if "://" in scheduler else "tcp"
            if not scheduler.strip() or scheduler != scheduler.strip() or " " in scheduler:
                raise SettingsError("{0} must be an address such as tcp://host:8786 (got {got!r})", "scheduler",
                                    got=scheduler)
            if scheme not in SCHEDULER_SCHEMES:
                raise SettingsError("{0}: unknown scheme {scheme!r} in {got!r} (Dask's are {schemes})", "scheduler",
                                    scheme=scheme, got=scheduler, schemes=", ".join(SCHEDULER_SCHEMES))
        elif not (hasattr(scheduler, "submit") and hasattr(scheduler, "gather")):
            raise SettingsError("{0} must be an address or a distributed.Client (got {got!r})", "scheduler",
                                got=scheduler)
        if self.threads is not None or self.parallel != "auto":
            raise SettingsError("{0} and {1} cannot be used together (the cluster's workers render)",
                                "scheduler", "threads" if self.threads is not None else "parallel")


def _whole(value, name: str) -> int:
    """value as an int (any integral type but bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise SettingsError("{0} must be an integer (got {got!r})", name, got=value)
    return int(value)


def _integer(value, name: str, low: int, high: int | None = None) -> int:
    """value as an int in [low, high] (no upper bound when high is None)."""
    value = _whole(value, name)
    if value < low or (high is not None and value > high):
        bounds = f"at least {low}" if high is None else f"in [{low}, {high}]"
        raise SettingsError("{0} must be {bounds} (got {got})", name, bounds=bounds, got=value)
    return value


def _real(value, name: str, low: float = 0.0, high: float | None = None) -> float:
    """value as a finite float in the open interval (low, high) (no upper bound when high is None)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SettingsError("{0} must be a number (got {got!r})", name, got=value)
    value = float(value)
    if not math.isfinite(value):
        raise SettingsError("{0} is not a finite number (got {got})", name, got=value)
    if not value > low or (high is not None and not value < high):
        bounds = f"({low:g}, {'inf' if high is None else f'{high:g}'})"
        raise SettingsError("{0} must be in {bounds} (got {got:g})", name, bounds=bounds, got=value)
    return value


def _triple(value, name: str) -> tuple:
    """value as three finite floats."""
    try:
        parts = () if isinstance(value, (str, bytes)) else tuple(float(c) for c in value)
    except (TypeError, ValueError):
        parts = ()
    if len(parts) != 3 or not all(math.isfinite(c) for c in parts):
        raise SettingsError("{0} must be three finite numbers (got {got!r})", name, got=value)
    return parts


def _choice(value, name: str, choices) -> None:
    if value not in choices:
        raise SettingsError("{0} must be one of {choices} (got {got!r})", name, choices=", ".join(choices), got=value)
