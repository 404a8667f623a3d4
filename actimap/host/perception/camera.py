"""The robot's camera geometry: a pinhole model in the robot's REP-103 axes (docs/camera.md).

An ideal pinhole with square pixels and the principal
point at the image centre: ``fx = fy = (width / 2) / tan(hfov / 2)``, ``cx = (width - 1) / 2``,
``cy = (height - 1) / 2`` (pixel centres at integer coordinates, so the middle of the image
is bearing 0 exactly).  The camera sits ``height_m`` above the floor and ``mount_x_m``
ahead of the robot's centre, looking along the robot's x axis, tilted up by ``pitch_rad``.
Directions come out in the robot's REP-103 axes (x forward, y left, z up), so a bearing is
counter-clockwise positive like every other angle on the host.

Reading the camera is a driver's work: :mod:`actimap.host.drivers.camera`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


class CameraModel:
    """Pinhole intrinsics plus the mount (height, pitch, offset) of the robot's camera."""

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        hfov_rad: float = math.radians(90.0),
        height_m: float = 1.0,
        pitch_rad: float = 0.0,
        mount_x_m: float = 0.0,
    ) -> None:
        if not 0 < hfov_rad < math.pi:
            raise ValueError(f"horizontal field of view must be in (0, pi) rad, got {hfov_rad!r}")
        self.width = int(width)
        self.height = int(height)
        self.hfov_rad = float(hfov_rad)
        self.height_m = float(height_m)
        self.pitch_rad = float(pitch_rad)
        self.mount_x_m = float(mount_x_m)
        self.fx = self.fy = (self.width / 2.0) / math.tan(self.hfov_rad / 2.0)
        self.cx = (self.width - 1) / 2.0
        self.cy = (self.height - 1) / 2.0

    def __repr__(self) -> str:
        return (
            f"CameraModel({self.width}x{self.height}, hfov {math.degrees(self.hfov_rad):.1f} deg,"
            f" f {self.fx:.1f} px, height {self.height_m} m,"
            f" pitch {math.degrees(self.pitch_rad):.1f} deg)"
        )

    def resized(self, width: int, height: int) -> "CameraModel":
        """The same lens and mount at another image size (same horizontal field of view)."""
        return CameraModel(
            width, height, self.hfov_rad, self.height_m, self.pitch_rad, self.mount_x_m
        )

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 intrinsic matrix K (OpenCV convention: x right, y down, z forward)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def rays(self, u: ArrayLike, v: ArrayLike) -> tuple[Any, Any, Any]:
        """Viewing directions of pixels (u, v) as (forward, left, up) arrays, robot axes.

        Not normalised: the component along the optical axis is 1.
        """
        a = (np.asarray(u, dtype=float) - self.cx) / self.fx
        b = (np.asarray(v, dtype=float) - self.cy) / self.fy
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        return cp + b * sp, -a, sp - b * cp

    def bearing(self, u: ArrayLike, v: ArrayLike) -> Any:
        """Bearing (rad, counter-clockwise from the robot's x axis) of pixels (u, v)."""
        forward, left, _ = self.rays(u, v)
        return np.arctan2(left, forward)

    def elevation_tan(self, u: ArrayLike, v: ArrayLike) -> Any:
        """tan(elevation above the horizontal) of the rays through pixels (u, v)."""
        forward, left, up = self.rays(u, v)
        return up / np.hypot(forward, left)

    def project(self, x: ArrayLike, y: ArrayLike, z: ArrayLike) -> tuple[Any, Any]:
        """Pixel (u, v) of robot-frame points (x forward, y left, z up from the floor), metres.

        Points behind the camera give ``nan``.
        """
        dx = np.asarray(x, dtype=float) - self.mount_x_m
        dy = np.asarray(y, dtype=float)
        dz = np.asarray(z, dtype=float) - self.height_m
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        depth = dx * cp + dz * sp
        right = -dy
        down = dx * sp - dz * cp
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(depth > 0, self.cx + self.fx * right / depth, np.nan)
            v = np.where(depth > 0, self.cy + self.fy * down / depth, np.nan)
        return u, v
