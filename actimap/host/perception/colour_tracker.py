"""Find the person by the colour of their shirt, and say where they are (paper §3.3, §6.1).

The paper simplifies person detection to colour segmentation: the subject wears an orange
T-shirt, and the angle and size of the detected region go to the follower.  Here a frame
is thresholded in HSV (hue, saturation, value ranges, configurable; a hue range whose low
end is above its high end wraps around red), cleaned with a morphological opening (drops
specks) and closing (fills holes), and the largest connected blob is the shirt.

- **Bearing** is the middle of the blob's angular extent, through the camera model (not
  the centroid: the nearer side of a body turned to the camera looks taller and would
  pull a centroid toward it).
- **Range** comes from the blob's apparent height: the camera model turns the rows of the
  shirt's top and bottom edges into the tangents of their elevations, and a vertical shirt
  of known height ``S`` at horizontal distance ``d`` spans ``tan(top) - tan(bottom) = S / d``
  (exact for any camera height and pitch).  That is the distance to the front of the
  shirt; half the body's depth is added to reach the body's centre, where the map wants
  the person.  When the blob touches the top or bottom of the image that edge is not the
  shirt's, so the other edge and its known height above the floor (standing) give ``d``;
  a blob wider than tall is a person lying down, whose shirt length spans the width.
- **Confidence** in [0, 1] falls for ragged blobs (low fill of the bounding box), lying
  shapes, edges cut off by the image border, and tiny blobs.
- **Map position** (paper §3.3): ``x_h = x_r + d cos(theta_r + alpha)``,
  ``y_h = y_r + d sin(theta_r + alpha)`` from the robot's pose.
"""

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from actimap.host.messages import PersonFix
from actimap.host.perception.camera import CameraModel


@dataclass(frozen=True)
class ShirtModel:
    """The tracked shirt's size (m): what turns apparent size into distance.

    ``height_m`` hem to collar, ``width_m`` shoulder to shoulder, ``half_depth_m`` from
    the shirt's front to the body's centre line, ``hem_m`` the hem's height above the
    floor when the person stands.
    """

    height_m: float = 0.60
    width_m: float = 0.42
    half_depth_m: float = 0.12
    hem_m: float = 0.85


@dataclass(frozen=True)
class Blob:
    """The largest colour blob: area (px), centre (u, v) and inclusive bounding box (px)."""

    area_px: int
    u: float
    v: float
    left: int
    top: int
    right: int
    bottom: int

    @property
    def fill(self) -> float:
        """Fraction of the bounding box the blob covers (a shirt is nearly solid)."""
        return self.area_px / float((self.right - self.left + 1) * (self.bottom - self.top + 1))


#: Orange (OpenCV hue is 0-179, i.e. degrees / 2): hue 10-44 degrees, vivid and not dark.
ORANGE_HSV_LOW = (5, 150, 70)
ORANGE_HSV_HIGH = (22, 255, 255)


class ColourTracker:
    """HSV colour-blob tracker: frame -> :class:`PersonFix` (or None when nothing is seen)."""

    def __init__(
        self,
        camera: CameraModel | None = None,
        hsv_low: tuple[int, int, int] = ORANGE_HSV_LOW,
        hsv_high: tuple[int, int, int] = ORANGE_HSV_HIGH,
        shirt: ShirtModel = ShirtModel(),
        open_px: int = 3,
        close_px: int = 7,
        min_area_px: int = 80,
    ) -> None:
        self.camera = camera or CameraModel()
        self.hsv_low = tuple(int(c) for c in hsv_low)
        self.hsv_high = tuple(int(c) for c in hsv_high)
        self.shirt = shirt
        self.min_area_px = int(min_area_px)
        self._open = (
            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (open_px, open_px))
            if open_px > 1
            else None
        )
        self._close = (
            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_px, close_px))
            if close_px > 1
            else None
        )
        # Round the coarse box: the sampling gap, then room for the opening and closing.
        self._margin_px = 2 + 2 * (max(open_px, 1) + max(close_px, 1))

    # ------------------------------------------------------------------ segmentation

    def mask(self, frame: np.ndarray) -> np.ndarray:
        """The cleaned binary mask (uint8, 255 = shirt colour) of a BGR frame.

        Coarse to fine: the colour test runs first on every other pixel of every other row,
        and the full-resolution mask is made only inside the box round what that found
        (plus a margin wider than the sampling gap and the morphology), a few times less
        work for a shirt that fills a small part of the view — the robot computer is slow.
        Outside the box the mask is empty: a patch of the colour small enough to slip
        between the samples is far below ``min_area_px`` anyway.
        """
        height, width = frame.shape[:2]
        full = np.zeros((height, width), np.uint8)
        coarse = cv2.resize(
            frame, (max(width // 2, 1), max(height // 2, 1)), interpolation=cv2.INTER_NEAREST
        )
        left, top, box_w, box_h = cv2.boundingRect(self._in_range(coarse))
        if box_w == 0 or box_h == 0:
            return full
        margin = self._margin_px
        x0, y0 = max(2 * left - margin, 0), max(2 * top - margin, 0)
        x1 = min(2 * (left + box_w) + margin, width)
        y1 = min(2 * (top + box_h) + margin, height)
        full[y0:y1, x0:x1] = self._clean(self._in_range(frame[y0:y1, x0:x1]))
        return full

    def _in_range(self, frame):
        hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
        low, high = self.hsv_low, self.hsv_high
        if low[0] <= high[0]:
            return cv2.inRange(hsv, low, high)
        # hue range wraps past 179 (reds)
        return cv2.inRange(hsv, low, (179,) + high[1:]) | cv2.inRange(hsv, (0,) + low[1:], high)

    def _clean(self, mask):
        if self._open is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open)
        if self._close is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._close)
        return mask

    def blob(self, frame: np.ndarray) -> Blob | None:
        """The largest blob of the shirt's colour, or None if none reaches ``min_area_px``.

        Blobs are outer contours (far cheaper than labelling every pixel); a contour runs
        through its boundary pixels' centres, so the pixel count is its area plus half its
        perimeter plus one (exact for a rectangle).
        """
        contours, _ = cv2.findContours(self.mask(frame), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return None
        areas = [cv2.contourArea(c) + 0.5 * cv2.arcLength(c, True) + 1.0 for c in contours]
        best = int(np.argmax(areas))
        if areas[best] < self.min_area_px:
            return None
        left, top, width, height = cv2.boundingRect(contours[best])
        right, bottom = left + width - 1, top + height - 1
        return Blob(
            int(round(areas[best])),
            (left + right) / 2.0,
            (top + bottom) / 2.0,
            left,
            top,
            right,
            bottom,
        )

    # ------------------------------------------------------------------ geometry

    def _camera_for(self, frame):
        cam = self.camera
        if frame.shape[1] != cam.width or frame.shape[0] != cam.height:
            self.camera = cam = cam.resized(frame.shape[1], frame.shape[0])
        return cam

    def locate(self, blob: Blob, camera: CameraModel | None = None) -> tuple[float, float, float]:
        """(bearing rad, range m, confidence) of a blob, relative to the robot's centre."""
        cam = camera or self.camera
        shirt = self.shirt
        bearing = 0.5 * float(
            cam.bearing(blob.left - 0.5, blob.v) + cam.bearing(blob.right + 0.5, blob.v)
        )
        # Pixel edges, not pixel centres: the shirt spans from the top of its first row to
        # the bottom of its last.
        tan_top = float(cam.elevation_tan(blob.u, blob.top - 0.5))
        tan_bottom = float(cam.elevation_tan(blob.u, blob.bottom + 0.5))
        cut_top = blob.top <= 0
        cut_bottom = blob.bottom >= cam.height - 1
        cut_side = blob.left <= 0 or blob.right >= cam.width - 1
        angular_width = abs(
            float(cam.bearing(blob.left - 0.5, blob.v) - cam.bearing(blob.right + 0.5, blob.v))
        )
        angular_height = math.atan(tan_top) - math.atan(tan_bottom)
        confidence = min(1.0, max(0.0, (blob.fill - 0.3) / 0.5))
        confidence *= min(1.0, blob.area_px / (4.0 * self.min_area_px))
        front_m = None
        upright = True
        if not (cut_top or cut_bottom) and angular_height >= angular_width:
            front_m = shirt.height_m / (tan_top - tan_bottom)
        elif not (cut_top or cut_bottom):
            # Wider than tall: lying down, the shirt's length lies across the image.
            front_m = shirt.height_m / (2.0 * math.tan(angular_width / 2.0))
            upright = False
            confidence *= 0.5
        elif cut_top and not cut_bottom:
            front_m = _from_one_edge(shirt.hem_m - cam.height_m, tan_bottom)
            confidence *= 0.7
        elif cut_bottom and not cut_top:
            front_m = _from_one_edge(shirt.hem_m + shirt.height_m - cam.height_m, tan_top)
            confidence *= 0.7
        if front_m is None:
            # Both ends cut off: only the width is left, and it depends on how the person
            # stands; a rough figure, flagged by a low confidence.
            front_m = shirt.width_m / (2.0 * math.tan(max(angular_width, 1e-6) / 2.0))
            upright = False
            confidence *= 0.3
        if cut_side:
            confidence *= 0.7
        camera_range = front_m + self._centre_behind_front(
            front_m, angular_width, reliable=upright and not cut_side
        )
        x = cam.mount_x_m + camera_range * math.cos(bearing)
        y = camera_range * math.sin(bearing)
        return math.atan2(y, x), math.hypot(x, y), confidence

    def _centre_behind_front(self, front_m, angular_width, reliable):
        """How far (m) the body's centre lies behind the nearest point of the shirt.

        The shirt's cross-section is an ellipse of half width ``b`` and half depth ``a``.
        Seen from any side, half its apparent width ``w`` and the depth ``h`` from its
        nearest point to its centre satisfy ``w**2 + h**2 = a**2 + b**2``, so the apparent
        width says how the person stands: ``h = a`` facing the camera, ``b`` side-on.
        """
        a, b = self.shirt.half_depth_m, self.shirt.width_m / 2.0
        if not reliable:
            return (a + b) / 2.0
        h = a
        for _ in range(3):  # w depends on the distance to the widest points, which is front + h
            w = (front_m + h) * math.tan(angular_width / 2.0)
            h = math.sqrt(min(max(a * a + b * b - w * w, a * a), b * b))
        return h

    def track(self, frame: np.ndarray, t: float, pose: Any = None) -> PersonFix | None:
        """The person in ``frame`` (taken at ``t`` s) as a PersonFix, or None if not seen.

        With ``pose`` (anything with ``x``, ``y``, ``yaw``: the robot's map pose at ``t``)
        the fix carries the person's map position too.
        """
        camera = self._camera_for(frame)
        found = self.blob(frame)
        if found is None:
            return None
        bearing, range_m, confidence = self.locate(found, camera)
        fix = PersonFix(t=t, bearing_rad=bearing, range_m=range_m, confidence=confidence)
        return person_in_map(fix, pose) if pose is not None else fix


def _from_one_edge(edge_above_camera_m, tan_edge):
    """Horizontal distance to an edge of known height (relative to the camera) and elevation."""
    if (
        abs(edge_above_camera_m) < 0.05
        or abs(tan_edge) < 1e-3
        or (edge_above_camera_m > 0) != (tan_edge > 0)
    ):
        return None
    return edge_above_camera_m / tan_edge


def person_in_map(fix: PersonFix, pose: Any) -> PersonFix:
    """``fix`` with the person's map position from the robot's pose (paper §3.3)."""
    heading = pose.yaw + fix.bearing_rad
    return dataclasses.replace(
        fix, x=pose.x + fix.range_m * math.cos(heading), y=pose.y + fix.range_m * math.sin(heading)
    )
