"""Dead reckoning of the wearer: where the person has walked since the camera last saw them.

The robot loses the person whenever they walk through a door faster than the base can
follow (a Create drives at most 0.5 m/s; people walk at about 1 m/s), and a person at a
sink in a small bathroom is out of sight from the hall.  The waist node keeps streaming
all the while: its VN-100 attitude gives the pelvis heading — the direction a person walks
in — and the gait shows in its accelerometer.  So from the last camera fix the wearer is
carried on along that heading at their walking pace for as long as the gait lasts:
pedestrian dead reckoning, calibrated while the camera sees them walk.

- **Heading offset**: between the walking direction of the tracked fixes (map frame) and
  the node's yaw (ENU, magnetic).  One offset absorbs the node's mounting on the belt, the
  map's rotation from east and a steady local disturbance of the field; it is a circular
  running mean over the tracked walks.
- **Pace**: metres per second over the same tracked walks, a running mean
  (``default_pace_mps`` until the first).  A tracked walk starts no earlier than the gait
  did: a span reaching back into the standing before it counted the standing time as
  walking (a pace of 0.75 m/s for a person walking 1.2: seed 3 of the default world
  carried them 1.5 m short, into the bathroom's wall, as they left it for the kitchen),
  and its mean yaw the way they stood facing.
- **Gait**: the standard deviation of ``|a|`` at the waist over the last ``gait_window_s``
  above ``gait_threshold_mps2``.  On the synthetic subjects walking has a median of 2.0 and
  a 5th percentile of 0.14 m/s², standing or sitting still a median of 0.02 and a 99th
  percentile of 1.0 (sit-to-stand); a direct gait test reacts in 0.3 s where the body
  activity decision may take up to 1 s, and every 1 s at walking pace is a metre.

- **Walls**: people do not walk through them.  The estimate is a cloud of
  ``particles`` that share the measured heading and pace, each with its own heading error
  (``heading_spread_rad``) and pace error (``pace_spread``); with ``walls_at(xs, ys)``
  (the map holds a wall there) a particle that walks into a wall is replaced by a copy of
  one that did not.  A heading a few degrees off then still finds the door the person
  took, where a single track would stop at the wall beside it.  The estimate is the
  cloud's mean (or, should that fall in a wall, the particle nearest it).

The estimate is given only once the heading offset has been calibrated on
``min_calibrations`` walks, and for ``max_age_s`` after the last fix (drift grows with the
distance walked).  Pure: all times are the messages' own.
"""

import math
from collections import deque
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from actimap.host.geometry import wrap


class WearerEstimate(NamedTuple):
    """The wearer's dead-reckoned map position ``x``, ``y`` (m) at ``t`` (s).

    ``walking``: the gait is on now; ``heading_rad``: their way (map frame, from +x
    counter-clockwise) when last walking; ``walked_m``: distance carried on since the fix.
    """

    t: float
    x: float
    y: float
    walking: bool
    heading_rad: float
    walked_m: float
    fix_t: float


class WearerDeadReckoning:
    """Carries the wearer on from the last camera fix; see the module docstring."""

    def __init__(
        self,
        location: str = "waist",
        min_confidence: float = 0.3,
        default_pace_mps: float = 1.0,
        gait_window_s: float = 0.6,
        gait_threshold_mps2: float = 0.5,
        calibration_span_s: tuple[float, float] = (0.8, 2.0),
        calibration_min_m: float = 0.5,
        calibration_blend: float = 0.3,
        min_calibrations: int = 2,
        max_age_s: float = 30.0,
        max_step_s: float = 0.2,
        walls_at: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        particles: int = 100,
        heading_spread_rad: float = math.radians(10.0),
        pace_spread: float = 0.2,
        seed: int = 0,
    ) -> None:
        self.location = location
        self.min_confidence = min_confidence
        self.pace_mps = default_pace_mps
        self.gait_window_s = gait_window_s
        self.gait_threshold_mps2 = gait_threshold_mps2
        self.calibration_span_s = calibration_span_s
        self.calibration_min_m = calibration_min_m
        self.calibration_blend = calibration_blend
        self.min_calibrations = min_calibrations
        self.max_age_s = max_age_s
        self.max_step_s = max_step_s
        self.walls_at = walls_at
        self.heading_spread_rad, self.pace_spread = heading_spread_rad, pace_spread
        self._rng = np.random.default_rng(seed)  # seeded: a replay gives the same cloud
        self._n = particles
        # the particle cloud: positions (m), heading biases (rad), pace factors; None: no fix yet
        self._px: np.ndarray | None = None
        self._py: np.ndarray | None = None
        self._bias: np.ndarray | None = None
        self._pace: np.ndarray | None = None
        self.calibrations = 0
        self._offset = (0.0, 0.0)  # running mean of the offset as a unit vector
        self._accel: deque[tuple[float, float]] = deque()  # (t, |a|) over the gait window
        self._yaws: deque[tuple[float, float]] = deque()  # (t, yaw) over the calibration span
        # (t, x, y) over the calibration span
        self._fixes: deque[tuple[float, float, float]] = deque()
        self._walking = False
        self._walk_since: float | None = None  # when the gait last came on (None: still)
        self._imu_t = None
        self._yaw = None
        self._origin: tuple[float, float, float] | None = None  # (t, x, y) of the newest fix
        self._x: float | None = None
        self._y: float | None = None
        self._walked_m = 0.0
        self._heading = 0.0

    @property
    def offset_rad(self) -> float:
        """Map heading minus node yaw, as calibrated so far (rad)."""
        return math.atan2(self._offset[1], self._offset[0])

    # ------------------------------------------------------------------ inputs

    def on_imu(self, sample: Any) -> None:
        """A motion sample; only the waist node's counts, and only with an attitude."""
        if sample.location != self.location:
            return
        t = sample.t
        ax, ay, az = sample.accel_mps2
        self._push_gait(t, math.sqrt(ax * ax + ay * ay + az * az))
        if sample.accel_only:
            self._imu_t = t  # the ADXL362 alone (the VN-100 is booting): no heading
            return
        yaw = sample.attitude_rad[2]
        self._yaws.append((t, yaw))
        while self._yaws and t - self._yaws[0][0] > self.calibration_span_s[1] + 0.5:
            self._yaws.popleft()
        if (
            self._origin is not None
            and self._walking
            and self.calibrated
            and self._imu_t is not None
        ):
            dt = min(max(t - self._imu_t, 0.0), self.max_step_s)
            heading = yaw + self.offset_rad
            step = self.pace_mps * dt
            self._step(heading, step)
            self._walked_m += step
            self._heading = wrap(heading)
        self._imu_t = t
        self._yaw = yaw

    def on_fix(self, fix: Any) -> None:
        """A camera fix placed in the map: the new origin, and a calibration sample."""
        if fix.x is None or fix.confidence < self.min_confidence:
            return
        self._origin = (fix.t, fix.x, fix.y)
        self._x, self._y, self._walked_m = fix.x, fix.y, 0.0
        n = self._n
        self._px, self._py = np.full(n, float(fix.x)), np.full(n, float(fix.y))
        self._bias = self._rng.normal(0.0, self.heading_spread_rad, n)
        self._pace = np.clip(self._rng.normal(1.0, self.pace_spread, n), 0.3, 2.0)
        self._fixes.append((fix.t, fix.x, fix.y))
        low, high = self.calibration_span_s
        while self._fixes and fix.t - self._fixes[0][0] > high:
            self._fixes.popleft()
        if not self._walking:
            return
        for t0, x0, y0 in self._fixes:
            # walking, so _walk_since is set
            if low <= fix.t - t0 and self._walk_since is not None and t0 >= self._walk_since:
                self._calibrate(t0, x0, y0, fix)
                break

    # ------------------------------------------------------------------ output

    @property
    def calibrated(self) -> bool:
        return self.calibrations >= self.min_calibrations

    @property
    def walking(self) -> bool | None:
        """The gait test on the newest samples: True walking, False still, None before
        the waist node has sent anything (the person tracker's motion model needs it
        before dead reckoning is calibrated)."""
        return None if self._imu_t is None else self._walking

    def estimate(self, t: float) -> WearerEstimate | None:
        """Where the wearer is now, or None (never seen, not calibrated, or too long ago)."""
        if self._origin is None or not self.calibrated or t - self._origin[0] > self.max_age_s:
            return None
        assert self._x is not None and self._y is not None  # set with the origin
        return WearerEstimate(
            t, self._x, self._y, self._walking, self._heading, self._walked_m, self._origin[0]
        )

    # ------------------------------------------------------------------ steps

    def _push_gait(self, t, norm) -> None:
        window = self._accel
        window.append((t, norm))
        while window and t - window[0][0] > self.gait_window_s:
            window.popleft()
        n = len(window)
        if n < 4:
            walking = False
        else:
            mean = sum(v for _, v in window) / n
            var = sum((v - mean) ** 2 for _, v in window) / n
            walking = var > self.gait_threshold_mps2**2
        if walking and not self._walking:
            self._walk_since = t
        self._walking = walking

    def _step(self, heading, step_m) -> None:
        assert (
            self._px is not None
            and self._py is not None
            and self._bias is not None
            and self._pace is not None
        )  # the cloud exists from the first fix on
        x = self._px + step_m * self._pace * np.cos(heading + self._bias)
        y = self._py + step_m * self._pace * np.sin(heading + self._bias)
        if self.walls_at is not None:
            stopped = self.walls_at(x, y) & ~self.walls_at(self._px, self._py)
            if stopped.all():
                return  # every way is a wall: the person stands still
            if stopped.any():
                free = np.flatnonzero(~stopped)
                take = free[self._rng.integers(0, len(free), int(stopped.sum()))]
                dead = np.flatnonzero(stopped)
                x[dead], y[dead] = x[take], y[take]
                self._bias[dead], self._pace[dead] = self._bias[take], self._pace[take]
        self._px, self._py = x, y
        mx, my = float(x.mean()), float(y.mean())
        if self.walls_at is not None and self.walls_at(np.array([mx]), np.array([my]))[0]:
            k = int(np.argmin((x - mx) ** 2 + (y - my) ** 2))
            mx, my = float(x[k]), float(y[k])
        self._x, self._y = mx, my

    def _calibrate(self, t0, x0, y0, fix) -> None:
        dx, dy = fix.x - x0, fix.y - y0
        distance = math.hypot(dx, dy)
        if distance < self.calibration_min_m:
            return
        yaws = [yaw for t, yaw in self._yaws if t0 <= t <= fix.t]
        if not yaws:
            return
        yaw = math.atan2(sum(math.sin(a) for a in yaws), sum(math.cos(a) for a in yaws))
        offset = math.atan2(dy, dx) - yaw
        blend = 1.0 if self.calibrations == 0 else self.calibration_blend
        cx = self._offset[0] + blend * (math.cos(offset) - self._offset[0])
        cy = self._offset[1] + blend * (math.sin(offset) - self._offset[1])
        norm = math.hypot(cx, cy) or 1.0
        self._offset = (cx / norm, cy / norm)
        pace = distance / (fix.t - t0)
        self.pace_mps = (
            pace if self.calibrations == 0 else self.pace_mps + blend * (pace - self.pace_mps)
        )
        self.calibrations += 1
