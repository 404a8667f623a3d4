"""Camera emulator: what the robot's camera sees, rendered from the simulated world.

Frames are drawn from the robot's viewpoint (``sim.robot.pose``) with the camera model of
:class:`host.perception.camera.CameraModel` (docs/camera.md): walls floor-to-ceiling, the
floor and ceiling shaded by distance, furniture as blocks (tables, desks and chairs as a
top on four legs, sofas and chairs with a backrest), and the person (``sim.person.state``)
as a figure in an orange T-shirt, standing, sitting or lying as the script has them.
Everything is hidden behind whatever is nearer (a depth buffer), so walls occlude.

Rendering casts one ray per image column into the floor plan.  For a level camera that is
exact for a pinhole: every vertical edge is an image column and a surface at forward depth
``z`` and height ``h`` lands on row ``cy - f (h - h_cam) / z``.  A pitched camera is a pure
rotation of a level one, so its frame is a level frame (of a larger canvas) warped by the
homography ``K R K^-1``.  A little fixed-pattern sensor noise, then JPEG, as an IP camera.

Served in-process (:meth:`CameraEmulator.render`) and as an MJPEG stream over HTTP on
127.0.0.1 (``multipart/x-mixed-replace``, like an IP camera: ``/stream.mjpg``, plus
``/snapshot.jpg``), at ``rate_hz`` frames per world second; a client too slow for the
stream gets the newest frame, as from a real camera.

In simulated time (``sim.kernel`` set) the same HTTP exchange crosses a simulated link
instead of a socket (docs/camera.md, "Simulated time"): a device process reads the client's
request off the link and answers it with the same routing, rendering, JPEG encoding and
multipart framing (:meth:`CameraEmulator.serve`), each part leaving ``latency_s`` after its
exposure, the link's rate modelling the camera's Ethernet.

``set_drop(fraction, seed)`` makes the camera drop that share of its frames, never sending
them (a fault file's ``camera_drop``: a camera whose encoder or network cannot keep up);
``frames_dropped`` counts them.
"""

from __future__ import annotations

import math
import random
import socket
import threading
from collections import deque
from collections.abc import Sequence
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Callable, Iterable

import cv2
import numpy as np

from actimap.host.drivers.camera import ETHERNET_BAUD
from actimap.host.geometry import to_parent
from actimap.host.perception.camera import CameraModel
from actimap.tools.emulators.person import PersonState
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import Furniture, World

CEILING_M = 2.5

#: BGR colours.  Nothing but the shirt is a vivid orange (the tracker's hue 10-44 degrees
#: with saturation >= 150/255): furniture browns are kept greyish.
SHIRT = (20, 110, 245)
JEANS = (110, 62, 40)
SKIN = (150, 175, 210)
HAIR = (35, 40, 50)
WALL = (205, 214, 222)
FLOOR = (118, 124, 130)
CEILING = (228, 230, 232)

#: Furniture looks: (colour, height m) of the body; legged pieces are a top on legs.
FURNITURE_LOOK = {
    "bed": ((185, 150, 120), 0.50),
    "bath_sink": ((236, 236, 232), 0.85),
    "refrigerator": ((206, 210, 212), 1.75),
    "table": ((78, 96, 112), 0.75),
    "sofa": ((70, 125, 70), 0.42),
    "chair": ((84, 84, 118), 0.45),
    "shelf": ((96, 104, 118), 1.80),
    "desk": ((104, 112, 120), 0.75),
    "kitchen_counter": ((184, 182, 172), 0.90),
}
#: Backrests (height m, thickness m) of seats, along the back edge.
BACKREST = {"sofa": (0.85, 0.22), "chair": (0.90, 0.05)}
TOP_THICKNESS_M = 0.04
LEG_M = 0.04

BED_TOP_M = FURNITURE_LOOK["bed"][1]
#: The figure's proportions are for a person this tall; others are scaled to their height.
NOMINAL_HEIGHT_M = 1.75


class _Box:
    """A furniture or body block: footprint rectangle (centre, yaw, half sizes), heights."""

    def __init__(self, x, y, yaw, half_x, half_y, z_low, z_high, colour):
        self.centre = (x, y)
        self.cos, self.sin = math.cos(yaw), math.sin(yaw)
        self.half = (half_x, half_y)
        self.radius = math.hypot(half_x, half_y)
        self.z = (z_low, z_high)
        self.colour = np.array(colour, dtype=np.float32)

    def hit(self, ox, oy, dx, dy):
        """Per column: entry depth, exit depth and |cos| of the incidence on the entry face."""
        rx, ry = ox - self.centre[0], oy - self.centre[1]
        lx, ly = self.cos * rx + self.sin * ry, -self.sin * rx + self.cos * ry
        ldx, ldy = self.cos * dx + self.sin * dy, -self.sin * dx + self.cos * dy
        with np.errstate(divide="ignore", invalid="ignore"):
            tx1, tx2 = (-self.half[0] - lx) / ldx, (self.half[0] - lx) / ldx
            ty1, ty2 = (-self.half[1] - ly) / ldy, (self.half[1] - ly) / ldy
        tx_in, tx_out = np.minimum(tx1, tx2), np.maximum(tx1, tx2)
        ty_in, ty_out = np.minimum(ty1, ty2), np.maximum(ty1, ty2)
        # Rays parallel to a slab: inside it for all t, or never.
        tx_in = np.where(ldx == 0, np.where(abs(lx) <= self.half[0], -np.inf, np.inf), tx_in)
        tx_out = np.where(ldx == 0, np.where(abs(lx) <= self.half[0], np.inf, -np.inf), tx_out)
        ty_in = np.where(ldy == 0, np.where(abs(ly) <= self.half[1], -np.inf, np.inf), ty_in)
        ty_out = np.where(ldy == 0, np.where(abs(ly) <= self.half[1], np.inf, -np.inf), ty_out)
        t_in, t_out = np.maximum(tx_in, ty_in), np.minimum(tx_out, ty_out)
        ok = (t_in < t_out) & (t_in > 0)
        norm = np.hypot(ldx, ldy)
        incidence = np.where(tx_in > ty_in, np.abs(ldx), np.abs(ldy)) / norm
        return np.where(ok, t_in, np.inf), np.where(ok, t_out, np.inf), incidence


class _Cylinder:
    """An upright elliptic cylinder (a body part): centre, yaw, semi-axes, heights."""

    def __init__(self, x, y, yaw, semi_x, semi_y, z_low, z_high, colour):
        self.centre = (x, y)
        self.cos, self.sin = math.cos(yaw), math.sin(yaw)
        self.semi = (semi_x, semi_y)
        self.radius = max(semi_x, semi_y)
        self.z = (z_low, z_high)
        self.colour = np.array(colour, dtype=np.float32)

    def hit(self, ox, oy, dx, dy):
        rx, ry = ox - self.centre[0], oy - self.centre[1]
        px = (self.cos * rx + self.sin * ry) / self.semi[0]
        py = (-self.sin * rx + self.cos * ry) / self.semi[1]
        qx = (self.cos * dx + self.sin * dy) / self.semi[0]
        qy = (-self.sin * dx + self.cos * dy) / self.semi[1]
        a = qx * qx + qy * qy
        b = 2.0 * (px * qx + py * qy)
        c = px * px + py * py - 1.0
        disc = b * b - 4.0 * a * c
        with np.errstate(invalid="ignore"):
            t_in = (-b - np.sqrt(disc)) / (2.0 * a)
        ok = (disc > 0) & (c > 0) & (t_in > 0)
        hx, hy = px + t_in * qx, py + t_in * qy
        # Normal of the ellipse at the hit (in the scaled frame it is the radius vector).
        nx, ny = hx / self.semi[0], hy / self.semi[1]
        with np.errstate(invalid="ignore"):
            incidence = np.abs(nx * qx * self.semi[0] + ny * qy * self.semi[1]) / (
                np.hypot(nx, ny) * np.hypot(qx * self.semi[0], qy * self.semi[1])
            )
        t_in = np.where(ok, t_in, np.inf)
        return t_in, t_in, np.where(ok, incidence, 0.0)


def furniture_blocks(item: Furniture) -> list[_Box]:
    """The blocks one piece of furniture is drawn with."""
    colour, height = FURNITURE_LOOK.get(item.type, ((150, 150, 150), 0.8))
    half_d, half_w = item.depth / 2.0, item.width / 2.0
    blocks = []
    if item.legged:
        top_low = height - TOP_THICKNESS_M
        blocks.append(_Box(item.x, item.y, item.yaw, half_d, half_w, top_low, height, colour))
        for sx in (1, -1):
            for sy in (1, -1):
                lx, ly = item.to_map((sx * (half_d - LEG_M), sy * (half_w - LEG_M)))
                blocks.append(_Box(lx, ly, item.yaw, LEG_M / 2, LEG_M / 2, 0.0, top_low, colour))
    else:
        blocks.append(_Box(item.x, item.y, item.yaw, half_d, half_w, 0.0, height, colour))
    if item.type in BACKREST:
        back_h, thick = BACKREST[item.type]
        bx, by = item.to_map((-half_d + thick / 2.0, 0.0))
        blocks.append(_Box(bx, by, item.yaw, thick / 2.0, half_w, height, back_h, colour))
    return blocks


def person_parts(state: PersonState, scale: float = 1.0) -> list[_Box | _Cylinder]:
    """The person's figure (blocks and cylinders) for a :class:`PersonState`.

    Sizes match the tracker's default shirt (host.perception.colour_tracker.ShirtModel):
    a 0.60 m tall, 0.42 m wide shirt whose hem is 0.85 m up when standing.  ``scale`` is
    the person's height relative to ``NOMINAL_HEIGHT_M``.
    """
    x, y, yaw = state.x, state.y, state.yaw

    def at(forward, left):
        return to_parent((x, y, yaw), forward, left)

    k = scale
    posture = state.body_activity
    if posture == "lying":
        z0 = BED_TOP_M
        # tools.emulators.person: lying, the feet point along yaw and the head the other way.
        hx, hy = at(-0.42 * k, 0.0)
        lx, ly = at(0.75 * k, 0.0)
        return [
            _Box(x, y, yaw, 0.30 * k, 0.21 * k, z0, z0 + 0.24 * k, SHIRT),
            _Box(lx, ly, yaw, 0.45 * k, 0.16 * k, z0, z0 + 0.20 * k, JEANS),
            _Box(hx, hy, yaw, 0.11 * k, 0.09 * k, z0, z0 + 0.20 * k, SKIN),
        ]
    hem = {"sitting": 0.50, "sit_to_stand": 0.68, "stand_to_sit": 0.68}.get(posture, 0.85)
    hem *= k
    top = hem + 0.60 * k
    parts: list[_Box | _Cylinder] = [_Cylinder(x, y, yaw, 0.12 * k, 0.21 * k, hem, top, SHIRT)]
    for side in (1, -1):
        ax, ay = at(0.0, side * 0.255 * k)
        parts.append(
            _Cylinder(ax, ay, yaw, 0.045 * k, 0.045 * k, top - 0.55 * k, top - 0.03 * k, SKIN)
        )
    if hem < 0.8 * k:  # seated: thighs forward at seat height, shins down
        tx, ty = at(0.27 * k, 0.0)
        sx, sy = at(0.46 * k, 0.0)
        parts.append(_Box(tx, ty, yaw, 0.27 * k, 0.17 * k, hem - 0.12 * k, hem + 0.04 * k, JEANS))
        parts.append(_Cylinder(sx, sy, yaw, 0.07 * k, 0.16 * k, 0.0, hem - 0.12 * k, JEANS))
    else:
        parts.append(_Cylinder(x, y, yaw, 0.10 * k, 0.17 * k, 0.0, hem + 0.01 * k, JEANS))
    parts.append(_Cylinder(x, y, yaw, 0.05 * k, 0.05 * k, top - 0.01 * k, top + 0.08 * k, SKIN))
    parts.append(_Cylinder(x, y, yaw, 0.10 * k, 0.08 * k, top + 0.07 * k, top + 0.29 * k, SKIN))
    parts.append(_Cylinder(x, y, yaw, 0.105 * k, 0.085 * k, top + 0.23 * k, top + 0.31 * k, HAIR))
    return parts


class SceneRenderer:
    """Draws frames of a world through a :class:`CameraModel` (see the module docstring)."""

    def __init__(
        self, world: World, camera: CameraModel, noise: float = 2.5, seed: int = 0
    ) -> None:
        self.world = world
        self.camera = camera
        self._walls = np.array(world.walls, dtype=float).reshape(-1, 2, 2)
        self._furniture = [block for item in world.furniture for block in furniture_blocks(item)]
        self._static_cache = None  # (pose, image, depth) of the walls and furniture
        self._setup_canvas()
        rng = np.random.default_rng(seed)
        self._noise = []
        for _ in range(4 if noise > 0 else 0):
            n = np.rint(rng.normal(0.0, noise, (camera.height, camera.width, 3)))
            self._noise.append(
                (np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8))
            )

    def _setup_canvas(self):
        cam = self.camera
        f = cam.fx
        p = cam.pitch_rad
        if p == 0.0:
            self._w, self._h, self._cx, self._cy = cam.width, cam.height, cam.cx, cam.cy
            self._warp = None
        else:
            cp, sp = math.cos(p), math.sin(p)
            us, vs = [], []
            for u in (-0.5, cam.width - 0.5):
                for v in (-0.5, cam.height - 0.5):
                    a, b = (u - cam.cx) / f, (v - cam.cy) / f
                    depth = cp + b * sp
                    if depth <= 0:
                        raise ValueError(f"camera pitch {p!r} rad too steep for its field of view")
                    us.append(f * a / depth)
                    vs.append(f * (b * cp - sp) / depth)
            self._cx, self._cy = -min(us) + 1.0, -min(vs) + 1.0
            self._w = int(math.ceil(max(us) + self._cx + 1.0))
            self._h = int(math.ceil(max(vs) + self._cy + 1.0))
            row_w = np.array([0.0, sp / f, cp - cam.cy * sp / f])
            self._warp = np.vstack(
                [
                    self._cx * row_w + [1.0, 0.0, -cam.cx],
                    self._cy * row_w + [0.0, cp, -cam.cy * cp - f * sp],
                    row_w,
                ]
            )
        f, hc = cam.fx, cam.height_m
        rows = np.arange(self._h, dtype=np.float64)
        below = rows - self._cy
        with np.errstate(divide="ignore"):
            depth = np.where(
                below > 0,
                f * hc / below,
                np.where(below < 0, f * (CEILING_M - hc) / -below, np.inf),
            )
        shade = 1.0 / (1.0 + 0.06 * np.minimum(depth, 40.0))
        floor = np.array(FLOOR, float)[None] * (0.55 + 0.6 * shade[:, None])
        ceiling = np.array(CEILING, float)[None] * (0.65 + 0.4 * shade[:, None])
        colour = np.where((below > 0)[:, None], floor, ceiling)
        self._background = np.ascontiguousarray(
            np.broadcast_to(
                np.clip(colour, 0, 255).astype(np.uint8)[:, None, :], (self._h, self._w, 3)
            )
        )
        self._background_depth = np.ascontiguousarray(
            np.broadcast_to(depth.astype(np.float32)[:, None], (self._h, self._w))
        )
        self._rows = rows
        a = (np.arange(self._w, dtype=np.float64) - self._cx) / f
        self._a = a

    def _rays(self, pose):
        """Camera origin and per-column direction (forward component 1) in the map frame."""
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy = x + self.camera.mount_x_m * c, y + self.camera.mount_x_m * s
        dx = c + self._a * s
        dy = s - self._a * c
        return ox, oy, dx, dy

    def _row(self, height_m, depth):
        """Image row (canvas) of a point at ``height_m`` and forward ``depth``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self._cy - self.camera.fx * (height_m - self.camera.height_m) / depth

    def _walls_hit(self, ox, oy, dx, dy):
        seg = self._walls
        ax, ay = seg[:, 0, 0] - ox, seg[:, 0, 1] - oy
        ex, ey = seg[:, 1, 0] - seg[:, 0, 0], seg[:, 1, 1] - seg[:, 0, 1]
        ddx, ddy = dx[:, None], dy[:, None]
        denom = ddx * ey - ddy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ax * ey - ay * ex) / denom
            s = (ax * ddy - ay * ddx) / denom
        hit = (np.abs(denom) > 1e-12) & (t > 1e-6) & (s >= 0) & (s <= 1)
        t = np.where(hit, t, np.inf)
        nearest = np.argmin(t, axis=1)
        depth = t[np.arange(len(dx)), nearest]
        length = np.hypot(ex, ey)[nearest]
        incidence = np.abs(dx * ey[nearest] - dy * ex[nearest]) / (np.hypot(dx, dy) * length)
        return depth, incidence

    def _columns(self, shape, ox, oy, yaw):
        """The canvas columns ``shape``'s bounding circle can cover, or None if out of view."""
        rx, ry = shape.centre[0] - ox, shape.centre[1] - oy
        forward = rx * math.cos(yaw) + ry * math.sin(yaw)
        left = -rx * math.sin(yaw) + ry * math.cos(yaw)
        dist = math.hypot(forward, left)
        if dist <= shape.radius:
            return 0, self._w
        if forward + shape.radius <= 0:
            return None
        half = math.asin(shape.radius / dist)
        angle = math.atan2(left, forward)
        lo = max(angle - half, -math.pi / 2 + 1e-6)
        hi = min(angle + half, math.pi / 2 - 1e-6)
        if lo >= hi:
            return None
        f = self.camera.fx
        c0 = max(0, int(math.floor(self._cx - f * math.tan(hi))))
        c1 = min(self._w, int(math.ceil(self._cx - f * math.tan(lo))) + 1)
        return (c0, c1) if c0 < c1 else None

    def _draw(self, image, zbuf, shape, ox, oy, dx, dy, yaw):
        window = self._columns(shape, ox, oy, yaw)
        if window is None:
            return
        w0, w1 = window
        t_in, t_out, incidence = shape.hit(ox, oy, dx[w0:w1], dy[w0:w1])
        cols = np.nonzero(np.isfinite(t_in))[0]
        if not len(cols):
            return
        c0, c1 = cols[0], cols[-1] + 1
        t_in, t_out, incidence = t_in[c0:c1], t_out[c0:c1], incidence[c0:c1]
        c0, c1 = c0 + w0, c1 + w0
        z_low, z_high = shape.z
        hc = self.camera.height_m
        top = np.ceil(self._row(z_high, t_in))
        bottom = np.ceil(self._row(z_low, t_in))
        lid = z_high < hc and isinstance(shape, _Box)
        lid_top = np.ceil(self._row(z_high, t_out)) if lid else top
        finite = np.isfinite(t_in)
        r0 = int(max(0, np.min(np.where(finite, lid_top, self._h))))
        r1 = int(min(self._h, np.max(np.where(finite, bottom, 0))))
        if r1 <= r0:
            return
        rows = self._rows[r0:r1, None]
        face = (rows >= top) & (rows < bottom)
        depth = np.where(face, t_in.astype(np.float32), np.float32(np.inf))
        if lid:
            lid_rows = (rows >= lid_top) & (rows < top)
            with np.errstate(divide="ignore"):
                plane = (self.camera.fx * (hc - z_high) / (rows - self._cy)).astype(np.float32)
            depth = np.where(lid_rows, plane, depth)
        zb = zbuf[r0:r1, c0:c1]
        nearer = depth < zb
        if not nearer.any():
            return
        np.copyto(zb, depth, where=nearer)
        lit = (0.55 + 0.45 * incidence) / (1.0 + 0.04 * np.minimum(t_in, 40.0))
        colour = np.minimum(shape.colour[None, :] * lit[:, None], 255.0).astype(np.uint8)
        block = image[r0:r1, c0:c1]
        np.copyto(block, colour[None], where=nearer[..., None])
        if lid:
            lid_colour = np.minimum(shape.colour * 1.08, 255.0).astype(np.uint8)
            np.copyto(block, lid_colour, where=(nearer & lid_rows)[..., None])

    def _static(self, pose, ox, oy, dx, dy):
        """Walls and furniture from ``pose`` (image, depth buffer), kept while the robot stands."""
        cached = self._static_cache
        if cached is not None and cached[0] == pose:
            return cached[1].copy(), cached[2].copy()
        image = self._background.copy()
        wall_depth, incidence = self._walls_hit(ox, oy, dx, dy)
        wall_depth32 = wall_depth.astype(np.float32)[None, :]
        depth_rows = cv2.repeat(wall_depth32, self._h, 1)
        covered = cv2.compare(self._background_depth, depth_rows, cv2.CMP_GT)
        lit = (0.6 + 0.4 * incidence) / (1.0 + 0.05 * np.minimum(wall_depth, 40.0))
        wall = np.clip(np.array(WALL, float)[None] * (0.35 + 0.75 * lit[:, None]), 0, 255)
        cv2.copyTo(cv2.repeat(wall.astype(np.uint8)[None], self._h, 1), covered, image)
        zbuf = cv2.min(self._background_depth, depth_rows)
        for shape in self._furniture:
            self._draw(image, zbuf, shape, ox, oy, dx, dy, pose[2])
        self._static_cache = (pose, image, zbuf)
        return image.copy(), zbuf.copy()

    def render(
        self,
        pose: Sequence[float],
        person: PersonState | None = None,
        person_scale: float = 1.0,
        frame_index: int = 0,
    ) -> np.ndarray:
        """A BGR frame from robot ``pose`` (x, y, yaw) with ``person`` (a PersonState) in it."""
        pose = tuple(float(v) for v in pose[:3])
        ox, oy, dx, dy = self._rays(pose)
        image, zbuf = self._static(pose, ox, oy, dx, dy)
        if person is not None:
            for shape in person_parts(person, person_scale):
                self._draw(image, zbuf, shape, ox, oy, dx, dy, pose[2])
        if self._warp is not None:
            image = cv2.warpPerspective(
                image,
                self._warp,
                (self.camera.width, self.camera.height),
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_REPLICATE,
            )
        if self._noise:
            up, down = self._noise[frame_index % len(self._noise)]
            cv2.add(image, up, dst=image)
            cv2.subtract(image, down, dst=image)
        return image


#: Exposure to the frame's first byte on the wire, world seconds (the simulated link; live,
#: the latency is what rendering and encoding really take).  A chosen model value: sensor
#: readout, image processing and JPEG encoding in an IP camera at a few tens of ms each.
LATENCY_S = 0.08
#: How long the simulated camera's device process waits on the link for a request
#: before it looks again whether it is stopping (world s).
IDLE_POLL_S = 0.5
#: A request head longer than this without its blank line is junk and dropped.
MAX_REQUEST_BYTES = 8192

BOUNDARY = b"actimapframe"
STREAM_PATHS = ("/", "/stream.mjpg", "/video", "/mjpg/video.mjpg")
STREAM_HEADERS = (
    ("Content-Type", "multipart/x-mixed-replace; boundary=" + BOUNDARY.decode()),
    ("Cache-Control", "no-cache"),
    ("Connection", "close"),
)
SERVER = "actimap-camera/1"


def mjpeg_part(data: bytes) -> bytes:
    """One part of the multipart stream: boundary, headers, the JPEG ``data``, CRLF."""
    return (
        b"--"
        + BOUNDARY
        + b"\r\nContent-Type: image/jpeg\r\nContent-Length: "
        + str(len(data)).encode()
        + b"\r\n\r\n"
        + data
        + b"\r\n"
    )


class CameraEmulator:
    """The robot's camera over HTTP (MJPEG), rendering ``sim``'s world.

    ``CameraEmulator(sim, port=0)``: live, it listens on 127.0.0.1 (``port=0`` picks a
    free port); ``endpoint`` is ``"127.0.0.1:N"`` and ``url`` the stream a capture opens.
    In simulated time (``sim.kernel`` set; ``port`` unused) it serves on a simulated link
    of ``link_baud`` (default :data:`ETHERNET_BAUD`, 100 Mbit/s Ethernet), and ``endpoint``
    and ``url`` are its ``sim://camera-N`` URL; each frame's part leaves ``latency_s``
    after the frame's exposure.  Camera geometry defaults to :class:`CameraModel`'s
    (docs/camera.md); ``rate_hz`` frames per world second.
    """

    def __init__(
        self,
        sim: Simulation,
        port: int = 0,
        width: int = 640,
        height: int = 480,
        hfov_deg: float = 90.0,
        height_m: float = 1.0,
        pitch_deg: float = 0.0,
        mount_x_m: float = 0.0,
        rate_hz: float = 15.0,
        jpeg_quality: int = 85,
        noise: float = 2.5,
        seed: int = 0,
        latency_s: float = LATENCY_S,
        link_baud: int = ETHERNET_BAUD,
    ) -> None:
        self.sim = sim
        self.port = int(port)
        self.model = CameraModel(
            width, height, math.radians(hfov_deg), height_m, math.radians(pitch_deg), mount_x_m
        )
        self.rate_hz = float(rate_hz)
        self.latency_s = float(latency_s)
        if self.latency_s < 0.0:
            raise ValueError(f"latency must be >= 0 s, got {latency_s!r}")
        self.jpeg_quality = int(jpeg_quality)
        self.renderer = SceneRenderer(sim.world, self.model, noise=noise, seed=seed)
        subject = getattr(sim.person, "subject", None)
        self.person_scale = getattr(subject, "height_m", NOMINAL_HEIGHT_M) / NOMINAL_HEIGHT_M
        self.frames_served = 0
        self.frames_dropped = 0
        self._drop_fraction = 0.0
        self._drop_rng = random.Random(0)
        self._cache_lock = threading.Lock()
        self._cached: tuple[int | None, bytes | None] = (None, None)
        self._server: ThreadingHTTPServer | None = None
        self._thread: Any = None  # the server thread, or the link's kernel process
        self._stopping = sim.event()
        self._clients: set[socket.socket] = set()
        self._clients_lock = threading.Lock()
        self.simulated = sim.kernel is not None
        #: The simulated link's device end (None live), and what the client has sent on it.
        self.link = sim.serial_link(None, "camera", baud=link_baud) if self.simulated else None
        self._request = bytearray()

    # ------------------------------------------------------------------ rendering

    def render(self, t: float) -> np.ndarray:
        """The BGR frame the camera takes at world time ``t`` (s)."""
        person = self.sim.person_state(t)  # first: the robot's bumpers then reuse it
        # The robot as it stands when the frame is rendered (the base may have moved on
        # since ``t``): a frame that is late is exposed late, and the host stamps frames as
        # they arrive, so this is the pose its stamp refers to.
        robot = self.sim.robot
        robot.advance(t)
        return self.renderer.render(
            robot.pose, person, self.person_scale, frame_index=int(t * self.rate_hz)
        )

    def jpeg(self, frame_index: int) -> bytes:
        """JPEG bytes of frame ``frame_index`` (taken at ``frame_index / rate_hz``), cached."""
        with self._cache_lock:
            index, data = self._cached
            if index == frame_index and data is not None:
                return data
            frame = self.render(frame_index / self.rate_hz)
            ok, encoded = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            data = encoded.tobytes()
            self._cached = (frame_index, data)
            return data

    def set_drop(self, fraction: float, seed: int = 0) -> None:
        """Drop about ``fraction`` of the frames from now on (0: none), each drawn from a
        generator seeded with ``seed``, so a simulated run drops the same frames."""
        self._drop_fraction = float(fraction)
        self._drop_rng = random.Random(seed)

    def _drops(self):
        """Whether the frame being exposed now is dropped (counted in ``frames_dropped``)."""
        if not self._drop_fraction or self._drop_rng.random() >= self._drop_fraction:
            return False
        self.frames_dropped += 1
        return True

    def _index_now(self):
        """The newest frame exposed by now."""
        return int(math.floor(self.sim.clock.now() * self.rate_hz))

    # ------------------------------------------------------------------ serving

    @property
    def endpoint(self) -> str:
        return self.link.name if self.link is not None else f"127.0.0.1:{self.port}"

    @property
    def url(self) -> str:
        return self.link.name if self.link is not None else f"http://{self.endpoint}/stream.mjpg"

    def start(self) -> CameraEmulator:
        self._stopping.clear()
        if self.simulated:
            self._thread = self.sim.spawn(self._serve_link, "camera-emulator")
            return self
        emulator = self

        class Handler(_MjpegHandler):
            camera = emulator

        self._server = ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        self._server.daemon_threads = True
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(
            target=self._server.serve_forever, name="camera-http", daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving; connected clients see their stream end, as when a camera drops."""
        self._stopping.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None
        with self._clients_lock:
            for conn in list(self._clients):
                try:
                    conn.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def __enter__(self) -> CameraEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def serve(
        self,
        path: str,
        start: Callable[[HTTPStatus, Iterable[tuple[str, str]]], None],
        write: Callable[[bytes], object],
        wait_until: Callable[[float], bool] | None = None,
        latency_s: float = 0.0,
    ) -> None:
        """Answer ``GET path`` — the one routing for the HTTP server and the simulated link.

        ``start(status, headers)`` sends the response head, ``write(data)`` body bytes;
        the stream runs until ``wait_until`` (see :meth:`stream`) says to stop.
        """
        path = path.split("?", 1)[0]
        if path in STREAM_PATHS:
            start(HTTPStatus.OK, STREAM_HEADERS)
            self.stream(write, wait_until, latency_s)
        elif path == "/snapshot.jpg":
            data = self.jpeg(self._index_now())
            start(
                HTTPStatus.OK, (("Content-Type", "image/jpeg"), ("Content-Length", str(len(data))))
            )
            write(data)
        else:
            body = b"no such stream; try /stream.mjpg or /snapshot.jpg\n"
            start(
                HTTPStatus.NOT_FOUND,
                (("Content-Type", "text/plain"), ("Content-Length", str(len(body)))),
            )
            write(body)

    def _wait_until(self, world_t):
        """Sleep until world time ``world_t``; False once stopping."""
        clock = self.sim.clock
        while not self._stopping.is_set():
            left = world_t - clock.now()
            if left <= 0:
                return True
            self._stopping.wait(min(clock.wall_seconds(left), 0.2))
        return False

    def stream(
        self,
        write: Callable[[bytes], object],
        wait_until: Callable[[float], bool] | None = None,
        latency_s: float = 0.0,
    ) -> None:
        """Write the MJPEG parts of the stream through ``write`` until stopped or it fails.

        Frame ``k`` is rendered at its exposure time ``k / rate_hz`` and written
        ``latency_s`` later (frames in flight meanwhile are queued, as in a camera's
        pipeline); ``wait_until(t)`` waits for world time ``t`` and returns False to end
        the stream (default: :meth:`_wait_until`, ending when stopped).
        """
        wait_until = wait_until or self._wait_until
        next_index = self._index_now()
        # (send time, JPEG) of frames exposed and not yet sent
        in_flight: deque[tuple[float, bytes]] = deque()
        while True:
            exposure = next_index / self.rate_hz
            if in_flight and in_flight[0][0] <= exposure:
                due, data = in_flight[0]
                if not wait_until(due):
                    return
                write(mjpeg_part(data))
                in_flight.popleft()
                self.frames_served += 1
            else:
                if not wait_until(exposure):
                    return
                index = max(next_index, self._index_now())
                next_index = index + 1
                if not self._drops():
                    in_flight.append((index / self.rate_hz + latency_s, self.jpeg(index)))

    # ------------------------------------------------------------------ simulated link

    def _serve_link(self):
        """Device process: answer each request the client sends on the link, in turn.

        A link has no connections, so a new request is what a reconnecting client does:
        it ends the stream being served (:meth:`_link_wait_until`) and is answered next.
        """
        while not self._stopping.is_set() and not self.sim.clock.stopped:
            head, blank, rest = bytes(self._request).partition(b"\r\n\r\n")
            if not blank:
                if len(self._request) > MAX_REQUEST_BYTES:
                    self._request.clear()
                self._request += self.link.read(4096, timeout=IDLE_POLL_S)
                continue
            self._request[:] = rest
            words = head.split(b"\r\n", 1)[0].split()
            if len(words) == 3 and words[0] == b"GET":
                self.serve(
                    words[1].decode("latin-1"),
                    self._link_start,
                    self.link.write,
                    self._link_wait_until,
                    self.latency_s,
                )
            else:
                self._link_start(HTTPStatus.NOT_IMPLEMENTED, (("Content-Length", "0"),))

    def _link_start(self, status, headers):
        """The response head on the link (no Date header: nothing here reads the wall clock)."""
        lines = [f"HTTP/1.0 {status.value} {status.phrase}", f"Server: {SERVER}"]
        lines += [f"{name}: {value}" for name, value in headers]
        self.link.write(("\r\n".join(lines) + "\r\n\r\n").encode("latin-1"))

    def _link_wait_until(self, world_t):
        """Wait on the link until ``world_t``; False once stopping or a new request starts."""
        clock = self.sim.clock
        while not self._stopping.is_set() and not clock.stopped:
            left = world_t - clock.now()
            if left <= 0:
                return True
            data = self.link.read(4096, timeout=left)
            if data:
                self._request += data
                return False
        return False


class _MjpegHandler(BaseHTTPRequestHandler):
    """``/stream.mjpg`` (or ``/``): the MJPEG stream; ``/snapshot.jpg``: one frame."""

    camera: CameraEmulator | None = None  # set by each server's subclass
    protocol_version = "HTTP/1.0"
    server_version = SERVER

    def do_GET(self):
        cam = self.camera
        with cam._clients_lock:
            cam._clients.add(self.connection)
        try:
            cam.serve(self.path, self._start, self.wfile.write)
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass
        finally:
            with cam._clients_lock:
                cam._clients.discard(self.connection)

    def _start(self, status, headers):
        self.send_response(status)
        for name, value in headers:
            self.send_header(name, value)
        self.end_headers()

    def log_message(self, format, *args):
        """Quiet: an emulated camera does not log every request to stderr."""
