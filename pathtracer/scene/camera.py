"""Pinhole perspective and orthographic cameras: primary rays for pixel samples.

Pixel (0, 0) is the top-left of the image; a sample at continuous image
position (x + u, y + v) with (u, v) uniform in the pixel (box filter) maps to
    dir = forward + ((2 (x+u) / W - 1) tan(fov_y/2) aspect) right
                  + ((1 - 2 (y+v) / H) tan(fov_y/2)) up
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pathtracer.core.errors import PathtracerError

DEFAULT_FOV = 40.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def look_at(position, target, up=(0.0, 1.0, 0.0), fov_y: float = DEFAULT_FOV) -> Camera:
    position = np.asarray(position, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - position
    if not np.linalg.norm(forward) > 0:
        raise PathtracerError("the camera position and the point it looks at are the same point")
    up = np.asarray(up, dtype=np.float64)
    if not np.linalg.norm(np.cross(forward, up)) > 1e-12 * np.linalg.norm(forward) * np.linalg.norm(up):
        raise PathtracerError("the up direction is parallel to the viewing direction (or zero)")
    return Camera(position=position, forward=forward, up=up, fov_y=float(fov_y), name="look-at")


# The view of a scene without a camera: from the front (+z, the glTF convention), turned
# DEFAULT_AZIMUTH degrees towards +x and raised DEFAULT_ELEVATION degrees, so that no face of an
# axis-aligned scene is seen edge-on (a floor in the xz-plane, seen from the front, is a line).
DEFAULT_AZIMUTH, DEFAULT_ELEVATION = 30.0, 25.0
FRAME_MARGIN = 1.05  # the framed box spans 1/1.05 of the view across its wider extent


def view_direction(azimuth: float = DEFAULT_AZIMUTH, elevation: float = DEFAULT_ELEVATION) -> np.ndarray:
    """Unit vector from a scene's centre towards the camera: +z turned `azimuth` degrees about +y
    towards +x, then raised `elevation` degrees towards +y."""
    a, e = np.radians(azimuth), np.radians(elevation)
    return np.array([np.cos(e) * np.sin(a), np.sin(e), np.cos(e) * np.cos(a)])


def frame_bbox(bbox_min, bbox_max, fov_y: float = DEFAULT_FOV, aspect: float = 1.0, direction=None) -> Camera:
    """A perspective camera (up +y) that looks at the box centre from `direction` (from the centre
    towards the camera, not along +y; default view_direction()), at the nearest distance from which
    all eight corners of the box lie in the view, with FRAME_MARGIN to spare."""
    lo, hi = np.asarray(bbox_min, dtype=np.float64), np.asarray(bbox_max, dtype=np.float64)
    center, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    back = _unit(np.asarray(view_direction() if direction is None else direction, dtype=np.float64))
    right = _unit(np.cross(-back, (0.0, 1.0, 0.0)))
    up = np.cross(right, -back)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    corners = signs * half  # relative to the centre
    tan_y = np.tan(np.radians(fov_y) / 2) / FRAME_MARGIN
    # a corner at depth distance - (corner . back) is inside the view when |x| <= depth tan_x, |y| <= depth tan_y
    depth = np.maximum(np.abs(corners @ right) / (tan_y * aspect), np.abs(corners @ up) / tan_y)
    distance = max(float(np.max(corners @ back + depth)), 1e-30)
    return Camera(position=center + distance * back, forward=-back, up=np.array([0.0, 1.0, 0.0]),
                  fov_y=float(fov_y), name="framed")


class RayGenerator:
    """Primary rays of one camera for an image of width x height pixels, in scene coordinates."""

    def __init__(self, camera: Camera, width: int, height: int, center) -> None:
        self.ortho = camera.ortho_height is not None
        if not self.ortho and not 0 < camera.fov_y < 180:
            raise PathtracerError(f"field of view {camera.fov_y} degrees is not in (0, 180)")
        forward = np.asarray(camera.forward, dtype=np.float64)
        right = np.cross(forward, np.asarray(camera.up, dtype=np.float64))
        # a camera node with a zero or singular scale, or up along the view: no frame to render in
        if not (np.all(np.isfinite(right)) and np.linalg.norm(right) > 1e-12 * np.linalg.norm(forward)
                * np.linalg.norm(camera.up) and np.linalg.norm(forward) > 0):
            raise PathtracerError(f"camera {camera.name!r} has no valid orientation (a zero view or up "
                                  "direction, or the two parallel)")
        if self.ortho and not (np.isfinite(camera.ortho_height) and camera.ortho_height > 0):
            raise PathtracerError(f"camera {camera.name!r}: orthographic half-height must be positive")
        if not np.all(np.isfinite(camera.position)):
            raise PathtracerError(f"camera {camera.name!r} has a non-finite position")
        forward, right = _unit(forward), _unit(right)
        up = np.cross(right, forward)
        # perspective: image-plane half-extent at distance 1; orthographic: the view's half-height
        tan_half = camera.ortho_height if self.ortho else np.tan(np.radians(camera.fov_y) / 2)
        aspect = width / height
        self.width, self.height = width, height
        # float64 set-up, float32 per-ray arithmetic
        with np.errstate(over="ignore", invalid="ignore"):
            self.origin = (np.asarray(camera.position, dtype=np.float64) - center).astype(np.float32)
            self.forward = forward.astype(np.float32)
            self.right = (right * tan_half * aspect).astype(np.float32)
            self.up = (up * tan_half).astype(np.float32)
        if not all(np.all(np.isfinite(v)) for v in (self.origin, self.right, self.up)):
            raise PathtracerError(f"camera {camera.name!r} is beyond float32's range: too far from the scene "
                                  "or too wide a view")

    def generate(self, pixel: np.ndarray, u: np.ndarray, v: np.ndarray):
        """pixel : (n,) int64 flat index y * W + x; u, v : (n,) float32 in [0, 1).

        Returns origins (3, n) float32 and unit directions (3, n) float32 (component-major).
        """
        px = (pixel % self.width).astype(np.float32) + u
        py = (pixel // self.width).astype(np.float32) + v
        sx = np.float32(2.0 / self.width) * px - np.float32(1.0)
        sy = np.float32(1.0) - np.float32(2.0 / self.height) * py
        right, up = self.right[:, None], self.up[:, None]
        if self.ortho:  # parallel rays from points of the view rectangle
            origins = self.origin[:, None] + sx * right + sy * up
            return origins.astype(np.float32), np.repeat(self.forward[:, None], len(px), axis=1)
        d = self.forward[:, None] + sx * right + sy * up
        d /= np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        origins = np.broadcast_to(self.origin[:, None], d.shape)
        return origins, d.astype(np.float32, copy=False)


@dataclass
class Camera:
    """A pinhole camera in world coordinates (float64).

    position, forward, up : (3,) float64; forward and up need not be unit or orthogonal.
    fov_y : vertical field of view in degrees (perspective).
    aspect : width / height the camera was authored for, or None (use the image's).
    ortho_height : for an orthographic camera, the half-height of the view (glTF ymag), else None.
    """

    position: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    fov_y: float
    aspect: float | None = None
    name: str = ""
    ortho_height: float | None = None
