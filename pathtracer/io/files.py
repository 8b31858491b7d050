"""Files in and out, safely.

In: every file a scene names (MTL libraries, textures, glTF buffers and images) is opened through a
``SceneFiles``: it must be a regular file found under the scene file's folder once ``..``,
percent-encoding and symlinks are resolved (unless ``allow_outside``), and no larger than
``max_file_bytes``; images are also capped in pixels before they are decoded. A scene from the
internet therefore cannot read the user's files, and a FIFO or /dev/zero cannot exhaust memory.

Out: outputs only ever replace regular files; they are checked before rendering and written to a
temporary sibling that is renamed into place, so a failed write leaves nothing half-written.
"""
from __future__ import annotations

import os
import stat
import tempfile
import urllib.parse

from pathtracer.core.errors import PathtracerError, SceneError
from pathtracer.core.limits import InputLimits


def _describe_kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _regular_info(path: str, what: str) -> os.stat_result:
    """os.stat of `path`, which must be a regular file (looked at before anything opens it: opening
    a device can have side effects, and a FIFO blocks)."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise SceneError(f"{what}: no such file") from None
    except OSError as exc:
        raise SceneError(f"{what}: cannot be read ({exc.strerror or exc})") from None
    if stat.S_ISDIR(info.st_mode):
        raise SceneError(f"{what}: is a directory, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise SceneError(f"{what}: is {_describe_kind(info.st_mode)}, not a regular file")
    return info


def read_regular(path: str, what: str, limits: InputLimits = InputLimits()) -> bytes:
    """The bytes of `path`, which must be a regular file of at most limits.max_file_bytes: its kind
    and size are checked before it is opened, the file opened must be the one checked (same device
    and inode), and the read is bounded in case the file grows. `what` names the file in errors,
    e.g. "scene.scene.gltf: image 3 'wood.png'"."""
    info = _regular_info(path, what)
    if info.st_size > limits.max_file_bytes:
        raise SceneError(f"{what}: {info.st_size:,} bytes, more than the limit of "
                         f"{limits.max_file_bytes:,} (--max-file-bytes)")
    try:
        # O_NONBLOCK: should the path have been replaced by a FIFO since, do not wait for a writer
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as handle:
            opened = os.fstat(handle.fileno())
            if (opened.st_dev, opened.st_ino) != (info.st_dev, info.st_ino) or not stat.S_ISREG(opened.st_mode):
                raise SceneError(f"{what}: the file changed while it was being opened")
            # st_size bytes, then whatever a growing (or /proc) file adds, never more than the cap + 1
            chunks = [handle.read(min(info.st_size, limits.max_file_bytes) + 1)]
            total = len(chunks[0])
            while total <= limits.max_file_bytes and len(chunks[-1]):
                chunks.append(handle.read(min(1 << 24, limits.max_file_bytes + 1 - total)))
                total += len(chunks[-1])
            data = chunks[0] if len(chunks) == 1 else b"".join(chunks)
    except OSError as exc:
        raise SceneError(f"{what}: cannot be read ({exc.strerror or exc})") from None
    if len(data) > limits.max_file_bytes:
        raise SceneError(f"{what}: larger than the limit of {limits.max_file_bytes:,} bytes (--max-file-bytes)")
    return data


def check_regular_input(path: str, what: str = "") -> None:
    """A path given on the command line must exist and be a readable regular file (not a directory,
    FIFO or device); the error names it."""
    _regular_info(path, what or path)
    if not os.access(path, os.R_OK):
        raise SceneError(f"{what or path}: cannot be read (permission denied)")


class SceneFiles:
    """The files a scene file refers to, resolved and checked (see the module docstring).

    scene_path : the scene file as given. Its real path (symlinks resolved) is where the files it
        names are looked up, and its folder the root that they must lie under unless
        limits.allow_outside: a symlink to a scene does not widen what the scene may read.
    """

    def __init__(self, scene_path: str, limits: InputLimits | None = None) -> None:
        self.scene_path = os.fspath(scene_path)
        self.limits = limits or InputLimits()
        self.root = self.folder = os.path.dirname(os.path.realpath(self.scene_path))

    def resolve(self, name: str, what: str, base: str | None = None, uri: bool = False) -> str:
        """The real path of `name` (relative to `base`, default the scene's folder; a URI
        reference is percent-decoded first), checked to lie under the scene's folder."""
        if uri:
            parsed = urllib.parse.urlsplit(name)
            if parsed.scheme and parsed.scheme != "file" and len(parsed.scheme) > 1:
                raise SceneError(f"{self.scene_path}: {what} {name!r} is a {parsed.scheme}: URI; only files "
                                 "beside the scene and data: URIs are read")
            name = urllib.parse.unquote(parsed.path if parsed.scheme == "file" else name)
        if "\x00" in name:
            raise SceneError(f"{self.scene_path}: {what} {name!r} is not a valid file name")
        real = os.path.realpath(os.path.join(base or self.folder, name))
        if not self.limits.allow_outside and os.path.commonpath([real, self.root]) != self.root:
            raise SceneError(f"{self.scene_path}: {what} {name!r} lies outside the scene's folder "
                             f"{self.root} (pass --allow-outside-files to read it)")
        return real

    def read(self, name: str, what: str, base: str | None = None, uri: bool = False) -> bytes:
        """The bytes of a file the scene names (resolve(), then read_regular())."""
        return read_regular(self.resolve(name, what, base, uri), f"{self.scene_path}: {what} {name!r}", self.limits)


def check_writable(path: str) -> None:
    """Fail early (before rendering) if ``path`` cannot be created, or exists and is anything but a
    regular file (a directory, a device, a FIFO or a symlink is never replaced)."""
    directory = os.path.dirname(os.path.abspath(path)) or "."
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise PathtracerError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    if info is not None:
        if stat.S_ISLNK(info.st_mode):
            raise PathtracerError(f"{path}: is a symbolic link; refusing to replace it (name the file itself)")
        if stat.S_ISDIR(info.st_mode):
            raise PathtracerError(f"{path}: is a directory")
        if not stat.S_ISREG(info.st_mode):
            raise PathtracerError(f"{path}: is {_describe_kind(info.st_mode)}; refusing to replace it")
    if not os.path.isdir(directory):
        raise PathtracerError(f"{path}: the output directory {directory} does not exist")
    try:  # a real probe: os.access says yes to root even on read-only mounts
        fd, probe = tempfile.mkstemp(prefix=".pathtracer-probe-", dir=directory)
    except OSError as exc:
        raise PathtracerError(f"{path}: the output directory {directory} is not writable "
                              f"({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)


def same_file(a: str, b: str) -> bool:
    """Whether two paths name the same file (existing or not), after resolving symlinks."""
    try:
        if os.path.samefile(a, b):
            return True
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def atomic_write(path: str, write) -> None:
    """Call write(tmp_path) on a temporary sibling of ``path``, then rename it into place."""
    check_writable(path)
    directory = os.path.dirname(os.path.abspath(path))
    suffix = os.path.splitext(path)[1]
    fd, tmp = tempfile.mkstemp(prefix=".pathtracer-", suffix=suffix, dir=directory)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, (OSError, RuntimeError)):  # RuntimeError: OpenEXR's write failures (disk full, ...)
            detail = exc.strerror if isinstance(exc, OSError) and exc.strerror else " ".join(str(exc).split())
            raise PathtracerError(f"{path}: cannot be written ({detail})") from None
        raise
