"""The simulated robot base: an iRobot Create's differential drive in the world.

``Robot(world, seed, model)`` integrates commanded wheel speeds (m/s at the wheel rim, as
the Open Interface's Drive Direct gives them) into a true pose in the map frame, with two
things a real base does that odometry cannot see: the wheels slip on the floor (each
wheel's ground travel differs from its rotation by a seeded random fraction, redrawn every
``SLIP_PERIOD_S``), and the body stops at walls and furniture.  On contact the bumper on
that side closes (both for a head-on hit) and stays closed while the robot touches.
Encoder counts report wheel rotation, so they keep the robot's own — slightly wrong —
idea of how far it went.

Thread-safe: the Create emulator sets speeds while the laser and camera emulators advance
it to their own scan times.  Speeds set with :meth:`set_wheel_speeds` apply from the time
of the last :meth:`advance`; callers advance to "now" first (or pass ``t``).
"""

from __future__ import annotations

import bisect
import math
import threading
from collections import deque, namedtuple
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from actimap.host.geometry import Pose, wrap
from actimap.tools.emulators.clock import WorldClock
from actimap.tools.emulators.motion import hashed_normals, noise_key
from actimap.tools.emulators.world import World

#: Moving bodies the robot may meet at world time t: discs (cx, cy, radius), m.
Obstacles = Callable[[float], Sequence[tuple[float, float, float]]]


@dataclass(frozen=True)
class RobotModel:
    """Geometry of one base.  Speeds in m/s, lengths in metres."""

    name: str
    wheel_base_m: float
    wheel_diameter_m: float
    counts_per_rev: float
    body_radius_m: float
    max_wheel_mps: float = 0.5

    @property
    def m_per_count(self) -> float:
        return math.pi * self.wheel_diameter_m / self.counts_per_rev


#: libcreate's RobotModel CREATE_1 (0.258 m axle) and CREATE_2 (0.235 m, 72 mm wheel);
#: 508.8 counts per wheel turn is the Create 2 OI figure (pycreate2 OI.ROBOT).  The Create 1
#: OI reports no encoder counts; the same count resolution is kept internally for it so
#: both models share one odometry path.
MODELS = {
    "create1": RobotModel(
        "create1",
        wheel_base_m=0.258,
        wheel_diameter_m=0.072,
        counts_per_rev=508.8,
        body_radius_m=0.165,
    ),
    "create2": RobotModel(
        "create2",
        wheel_base_m=0.235,
        wheel_diameter_m=0.072,
        counts_per_rev=508.8,
        body_radius_m=0.17,
    ),
}

SUBSTEP_S = 0.02  # integration step (world seconds), on a fixed grid
#: Far from everything, steps skip the exact clearance query: the gap can shrink at most
#: by the robot's own travel plus a moving obstacle's (a walking person's) speed.
OBSTACLE_SPEED_MPS = 1.6
SAFE_GAP_M = 0.05
SLIP_PERIOD_S = 0.5  # each wheel's slip factor is redrawn this often
CONTACT_TOLERANCE_M = 0.003
BOTH_BUMPERS_RAD = math.radians(15)  # a contact this close to dead ahead closes both
#: Poses kept for :meth:`Robot.pose_at` (one per integration step or advance): at the
#: Create's 15 ms ticks, a second or more of world time, enough for a laser sweep that
#: ended a little before the base last moved on.
POSE_HISTORY = 160

RobotState = namedtuple(
    "RobotState",
    "t x y yaw left_counts right_counts left_travel_m right_travel_m bump_left bump_right",
)


class Robot:
    """A Create base in a world; see the module docstring."""

    def __init__(
        self,
        world: World,
        seed: int = 0,
        model: str = "create2",
        slip: float = 0.05,
        start: Sequence[float] | None = None,
        clock: WorldClock | None = None,
        obstacles: Obstacles | None = None,
    ) -> None:
        if model not in MODELS:
            raise ValueError(f"robot model must be one of {sorted(MODELS)}, got {model!r}")
        self.world = world
        self.model = MODELS[model]
        self.seed = int(seed)
        self.slip = float(slip)
        self.clock = clock
        #: ``obstacles(t) -> [(cx, cy, radius), ...]``: moving bodies (the person).
        self.obstacles = obstacles
        x, y, yaw = start if start is not None else world.robot_start
        self._pose = [float(x), float(y), float(yaw)]
        self._t = clock.now() if clock is not None else 0.0
        self._wheels = (0.0, 0.0)
        self._travel = [0.0, 0.0]
        self._bumps = (False, False)
        self._gap_bound: float | None = (
            None  # a lower bound of the current gap, or None: compute it
        )
        self._slip_key = noise_key(self.seed, "robot", "slip")
        self._slip_cache = (None, None)
        self._lock = threading.RLock()
        #: (t, x, y, yaw unwrapped) after each step: the recent past, for pose_at
        self._history = deque([(self._t, *self._pose)], maxlen=POSE_HISTORY)

    # ----------------------------------------------------------------- commands

    def set_wheel_speeds(self, left_mps: float, right_mps: float, t: float | None = None) -> None:
        """Command rim speeds (m/s, clipped to the model's ±max) from time ``t``.

        Without ``t``: from the robot's clock's now if it has one, else from the last
        :meth:`advance`.
        """
        with self._lock:
            if t is None and self.clock is not None:
                t = self.clock.now()
            if t is not None:
                self.advance(t)
            limit = self.model.max_wheel_mps
            self._wheels = (
                max(-limit, min(limit, float(left_mps))),
                max(-limit, min(limit, float(right_mps))),
            )

    def advance(self, t: float) -> None:
        """Integrate motion up to world time ``t`` (never backwards)."""
        with self._lock:
            t = float(t)
            if t <= self._t:
                return
            if self._wheels == (0.0, 0.0):
                self._t = t
                gap, point = self._clearance(self._pose[0], self._pose[1])
                self._gap_bound = gap
                self._bumps = self._bumpers(gap, point)
                self._history.append((t, *self._pose))
                return
            while self._t < t - 1e-12:
                boundary = (math.floor(self._t / SUBSTEP_S + 1e-9) + 1) * SUBSTEP_S
                dt = min(boundary, t) - self._t
                self._step(dt)
                self._t += dt
                self._history.append((self._t, *self._pose))
            self._t = t

    def pose_at(self, t: float) -> Pose:
        """True (x, y, yaw) at world time ``t``: integrated up to it if it is ahead of the
        robot, else read back from the recent past (linear between integration steps).

        The laser's rays left at times a little before the base last moved on (the Create
        emulator advances it every 15 ms); asked with :meth:`advance` it would see the robot
        where it is now, not where it was when each ray left.
        """
        with self._lock:
            t = float(t)
            if t >= self._t:
                self.advance(t)
                return self.pose
            history = self._history
            k = bisect.bisect_left(history, (t,))
            if k == 0:
                x, y, yaw = history[0][1:]
            else:
                t0, x0, y0, a0 = history[k - 1]
                t1, x1, y1, a1 = history[k] if k < len(history) else (self._t, *self._pose)
                u = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
                x, y, yaw = x0 + u * (x1 - x0), y0 + u * (y1 - y0), a0 + u * (a1 - a0)
            return (x, y, wrap(yaw))

    # ----------------------------------------------------------------- state

    @property
    def t(self) -> float:
        return self._t

    @property
    def pose(self) -> Pose:
        """True (x, y, yaw) in the map frame (m, m, rad in (-pi, pi])."""
        with self._lock:
            x, y, yaw = self._pose
            return (x, y, wrap(yaw))

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """Commanded (left, right) rim speeds, m/s."""
        return self._wheels

    @property
    def wheel_travel_m(self) -> tuple[float, ...]:
        """Cumulative (left, right) wheel rotation as rim distance (m), what encoders see."""
        with self._lock:
            return tuple(self._travel)

    @property
    def encoder_counts(self) -> tuple[int, ...]:
        """Cumulative (left, right) encoder counts (unbounded ints; the OI wraps them)."""
        with self._lock:
            return tuple(int(math.floor(d / self.model.m_per_count + 0.5)) for d in self._travel)

    @property
    def bumps(self) -> tuple[bool, bool]:
        """(left, right) bumper closed."""
        return self._bumps

    def snapshot(self, t: float | None = None) -> RobotState:
        """Everything at once, consistently, after advancing to ``t`` if given."""
        with self._lock:
            if t is not None:
                self.advance(t)
            x, y, yaw = self.pose
            left, right = self.encoder_counts
            return RobotState(
                self._t,
                x,
                y,
                yaw,
                left,
                right,
                self._travel[0],
                self._travel[1],
                self._bumps[0],
                self._bumps[1],
            )

    # ----------------------------------------------------------------- physics

    def _slip_factors(self, t):
        """(left, right) ground-travel / wheel-travel for the slip period holding ``t``."""
        period = int(math.floor(t / SLIP_PERIOD_S))
        if self._slip_cache[0] != period:
            noise = hashed_normals(self._slip_key, np.array([period * 1e-3]), 2)[0]
            factors = 1.0 + self.slip * np.clip(noise, -3.0, 3.0)
            self._slip_cache = (period, (float(factors[0]), float(factors[1])))
        return self._slip_cache[1]

    def _clearance(self, x, y):
        """(gap to the nearest obstacle beyond the body's radius, obstacle point)."""
        dist, point = self.world.nearest((x, y), body="robot")
        gap, where = float(dist) - self.model.body_radius_m, (float(point[0]), float(point[1]))
        if self.obstacles is not None:
            for cx, cy, radius in self.obstacles(self._t):
                d = math.hypot(cx - x, cy - y) - radius
                if d - self.model.body_radius_m < gap:
                    gap = d - self.model.body_radius_m
                    scale = radius / max(d + radius, 1e-9)
                    where = (cx + (x - cx) * scale, cy + (y - cy) * scale)
        return gap, where

    def _moved(self, fraction, d_left, d_right, slip):
        """Pose after ``fraction`` of a substep's wheel travel (midpoint arc)."""
        x, y, yaw = self._pose
        g_left, g_right = d_left * slip[0] * fraction, d_right * slip[1] * fraction
        d = (g_left + g_right) / 2
        dyaw = (g_right - g_left) / self.model.wheel_base_m
        mid = yaw + dyaw / 2
        return [x + d * math.cos(mid), y + d * math.sin(mid), yaw + dyaw]

    def _step(self, dt):
        d_left, d_right = self._wheels[0] * dt, self._wheels[1] * dt
        slip = self._slip_factors(self._t)
        target = self._moved(1.0, d_left, d_right, slip)
        shrink = max(abs(d_left), abs(d_right)) * max(slip) + OBSTACLE_SPEED_MPS * dt
        if self._gap_bound is not None and self._gap_bound - shrink > SAFE_GAP_M:
            self._pose = target
            self._travel[0] += d_left
            self._travel[1] += d_right
            self._gap_bound -= shrink
            self._bumps = (False, False)
            return
        gap, point = self._clearance(target[0], target[1])
        fraction = 1.0
        # (the gap where the robot stands matters only when the target overlaps something:
        # one world query fewer per substep near obstacles, the same answer)
        if gap < 0 and gap < self._clearance(self._pose[0], self._pose[1])[0] - 1e-9:
            # Moving into something: go as far as contact (bisection), then the wheels stall.
            low, high = 0.0, 1.0
            first = self._moved(1.0 / 256, d_left, d_right, slip)
            if self._clearance(first[0], first[1])[0] < 0:
                high = 0.0  # already pressed against it: the wheels stall at once
            for _ in range(8 if high else 0):
                mid = (low + high) / 2
                probe = self._moved(mid, d_left, d_right, slip)
                if self._clearance(probe[0], probe[1])[0] < 0:
                    high = mid
                else:
                    low = mid
            fraction = low
            target = self._moved(fraction, d_left, d_right, slip)
            gap, point = self._clearance(target[0], target[1])
        self._pose = target
        self._travel[0] += d_left * fraction
        self._travel[1] += d_right * fraction
        self._gap_bound = gap
        self._bumps = self._bumpers(gap, point)

    def _contact(self):
        return self._bumpers(*self._clearance(self._pose[0], self._pose[1]))

    def _bumpers(self, gap, point):
        """Which bumpers an obstacle at ``point`` presses, if the body touches it."""
        if gap > CONTACT_TOLERANCE_M:
            return (False, False)
        x, y, yaw = self._pose
        ahead = math.atan2(point[1] - y, point[0] - x) - yaw
        bearing = wrap(ahead)
        if abs(bearing) > math.pi / 2:
            return (False, False)  # the bumper covers the front half only
        return (bearing > -BOTH_BUMPERS_RAD, bearing < BOTH_BUMPERS_RAD)
