"""Punctual lights (KHR_lights_punctual) as data: positions, directions, intensities, cones.
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.errors import SceneError
from pathtracer.core.limits import check_power
from pathtracer.core.vector import LUMINANCE, dot, take

F32_1 = np.float32(1.0)


POINT, SPOT, DIRECTIONAL = 0, 1, 2
PUNCTUAL_NAMES = {POINT: "point", SPOT: "spot", DIRECTIONAL: "directional"}


class PunctualLights:
    """KHR_lights_punctual lights as delta lights, struct of arrays (k lights):

    kind : (k,) int8 POINT / SPOT / DIRECTIONAL
    position : (k, 3) float32 scene coordinates (unused for directional lights)
    direction : (k, 3) float32 unit, the way the light travels (the node's -z axis)
    intensity : (k, 3) float32 colour x intensity: radiant intensity I [W/sr] for point and spot
        lights (glTF candela 1:1), irradiance E [W/m^2] for directional lights (glTF lux 1:1)
    cos_inner, cos_outer : (k,) float32 spot cone; range : (k,) float32 (inf: none)
    """

    def __init__(self, kind, position, direction, intensity, cos_inner, cos_outer, light_range, names=()):
        self.kind = np.asarray(kind, dtype=np.int8)
        self.position = np.asarray(position, dtype=np.float32).reshape(-1, 3)
        d = np.asarray(direction, dtype=np.float64).reshape(-1, 3)
        d[self.kind == POINT] = (0.0, 0.0, -1.0)  # a point light has no direction (its node may be scaled to 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.direction = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
        self.intensity = np.asarray(intensity, dtype=np.float32).reshape(-1, 3)
        self.cos_inner = np.asarray(cos_inner, dtype=np.float32)
        self.cos_outer = np.asarray(cos_outer, dtype=np.float32)
        self.range = np.asarray(light_range, dtype=np.float32)
        self.names = list(names) or [f"light{i}" for i in range(len(self.kind))]
        for i, value in enumerate(np.asarray(intensity, dtype=np.float64).reshape(-1, 3)):
            check_power(4 * np.pi * value, f"light {self.names[i]!r}: power (4 pi x intensity)")
        bad = ~np.all(np.isfinite(self.position), axis=1) | ~np.all(np.isfinite(self.direction), axis=1)
        if bad.any():
            raise SceneError(f"light {self.names[int(np.flatnonzero(bad)[0])]!r}: its node's transform gives no "
                             "finite position or direction")

    def __len__(self) -> int:
        return len(self.kind)

    def power(self, scene_radius: float) -> np.ndarray:
        """(k,) float64 luminance of the emitted power, for choosing among lights:
        point 4 pi I, spot 2 pi (1 - cos_outer) I, directional pi R^2 E over the scene's disc."""
        lum = self.intensity.astype(np.float64) @ LUMINANCE
        solid = np.where(self.kind == POINT, 4 * np.pi, 2 * np.pi * (1 - self.cos_outer.astype(np.float64)))
        return np.where(self.kind == DIRECTIONAL, np.pi * scene_radius ** 2, solid) * lum

    def illuminate(self, index: np.ndarray, p: np.ndarray):
        """Light `index` (m,) seen from points p (3, m).

        Returns (wi (3, m) unit towards the light, dist (m,) float32 (inf for directional lights),
        incident (3, m) float32: the irradiance on a surface facing the light, I att / d^2 or E).
        Spot attenuation and the range window follow the KHR_lights_punctual specification:
        att = clamp((cos - cos_outer) / (cos_inner - cos_outer), 0, 1)^2, window = clamp(1 - (d/range)^4, 0, 1).
        """
        kind = self.kind[index]
        to_light = take(np.ascontiguousarray(self.position.T), index) - p
        dist2 = dot(to_light, to_light)
        dist = np.sqrt(dist2)
        with np.errstate(divide="ignore", invalid="ignore"):
            wi = to_light / dist
        intensity = take(np.ascontiguousarray(self.intensity.T), index)
        direction = take(np.ascontiguousarray(self.direction.T), index)
        with np.errstate(divide="ignore", invalid="ignore"):
            incident = intensity / dist2
        spot = kind == SPOT
        if spot.any():
            cos = -dot(wi, direction)
            ci, co = self.cos_inner[index], self.cos_outer[index]
            att = np.clip((cos - co) / np.maximum(ci - co, np.float32(1e-3)), 0, 1)
            incident *= np.where(spot, att * att, np.float32(1.0))
        window = np.clip(1 - (dist / self.range[index]) ** 4, 0, 1)
        incident *= np.where(np.isfinite(self.range[index]), window, np.float32(1.0))
        directional = kind == DIRECTIONAL
        if directional.any():
            wi[:, directional] = -direction[:, directional]
            dist[directional] = np.inf
            incident[:, directional] = intensity[:, directional]
        good = np.isfinite(incident).all(axis=0) & (dist > 0)
        incident[:, ~good] = 0
        wi[:, ~good] = 0
        return wi.astype(np.float32), dist.astype(np.float32), incident.astype(np.float32)
