"""User-facing errors: the CLI prints their message on one line and exits non-zero."""
from __future__ import annotations


class PathtracerError(Exception):
    """An error caused by the input (file, scene or option), not by a bug."""


class SceneError(PathtracerError):
    """The scene file cannot be read or describes nothing renderable."""


class SettingsError(PathtracerError):
    """A render setting out of its range, or settings that conflict (settings.RenderSettings).

    The message is a template: {0}, {1}, ... are the settings at fault, `fields` (RenderSettings
    field names), and the other {name}s are `values`. str() names the fields as they are spelt in
    Python; named(rename) lets a caller use its own names (the CLI: its options)."""

    def __init__(self, template: str, *fields: str, **values) -> None:
        self.template, self.fields, self.values = template, fields, values
        super().__init__(self.named(str))

    def named(self, rename) -> str:
        """The message with each field called rename(field)."""
        return self.template.format(*map(rename, self.fields), **self.values)


class NoMeaningHere(UserWarning):
    """A field of a scene file that has no meaning in a path tracer, read and left out: an
    ambient colour (MTL Ka, map_Ka) or baked ambient occlusion (glTF occlusionTexture); a path
    tracer computes the occlusion they stand in for. load_scene keeps these in Scene.notes
    (`pathtracer info` lists them) instead of showing them: they do not change the image."""
