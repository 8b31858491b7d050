"""Safe output files: checked before rendering, written whole or not at all."""
from __future__ import annotations

import os
import tempfile

from .errors import PathtracerError


def check_writable(path: str) -> None:
    """Fail early (before rendering) if ``path`` cannot be created."""
    directory = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(directory):
        raise PathtracerError(f"{path}: the output directory {directory} does not exist")
    if os.path.isdir(path):
        raise PathtracerError(f"{path}: is a directory")
    try:  # a real probe: os.access says yes to root even on read-only mounts
        fd, probe = tempfile.mkstemp(prefix=".pathtracer-probe-", dir=directory)
    except OSError as exc:
        raise PathtracerError(f"{path}: the output directory {directory} is not writable "
                              f"({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)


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
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
