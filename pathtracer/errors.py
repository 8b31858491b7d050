"""User-facing errors: the CLI prints their message on one line and exits non-zero."""


class PathtracerError(Exception):
    """An error caused by the input (file, scene or option), not by a bug."""


class SceneError(PathtracerError):
    """The scene file cannot be read or describes nothing renderable."""
