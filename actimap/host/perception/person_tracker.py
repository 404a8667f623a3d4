"""Where the person is: one Kalman filter over the camera, the laser and the wearer's IMU.

Each sensor alone is wrong in its own way.  The colour tracker's bearing is good to a
degree or so, but its range comes from the shirt's apparent height, which a table top
hiding the lower half of a seated person's shirt inflates by a metre; the laser ranges legs
to a few centimetres but cannot tell them from a chair's; the wearer's dead reckoning
(:mod:`host.perception.wearer`) carries them on out of view but drifts with every metre.
:class:`PersonTracker` keeps one estimate of the pelvis position and velocity in the map
frame, a constant-velocity Kalman filter (state ``x, y, vx, vy``, covariance per fix):

- **Motion model.**  Constant velocity with white acceleration noise: ``walk_accel_mps2``
  while the waist node's gait detector says the person walks, ``still_accel_mps2`` when it
  says they do not, plus a zero-velocity update then (the ZUPT of pedestrian dead reckoning:
  a person standing at a sink or seated at a table does not drift).
- **Camera bearing.**  The blob's bearing from the robot's map pose, an EKF update with
  ``bearing_sigma_rad`` (plus the map pose's heading uncertainty).
- **Laser range.**  A leg cluster (:func:`~host.perception.legs.leg_clusters`) along the
  camera's bearing is the person's legs: it is taken as a map point with ``leg_sigma_m``.
  Legs show as the near faces of two cylinders, whose mean lies ``leg_offset_m`` closer
  than the legs' axes; that is added back along the ray.  Among candidates, the one the
  filter's prediction finds most likely wins (a chair's legs beside a seated person are
  further from where the person was walking to); with no track yet, the one nearest the
  camera's range.
- **Apparent-size range.**  The fallback when the laser has nothing (a person lying on a
  bed shows no legs): a range update whose sigma is ``size_range_fraction`` of the range,
  grown as the blob's confidence falls (a cut-off or lying shape).
- **Dead reckoning.**  Out of the camera's view for ``wearer_after_s`` while walking, the
  wearer's dead-reckoned position is a position update whose sigma grows with the distance
  walked since the last fix (``wearer_sigma_m + wearer_drift * walked_m``).

A camera fix whose innovation is beyond ``reset_chi2`` (the person is not where the filter
thought: it lost them for a while) restarts the track from that fix alone.

The filter takes each frame's errors as independent, but much of them is not: the robot's
map pose is off by the same few centimetres for a while, legs are not exactly round a
pelvis, and a shirt half hidden by a table looks short in every frame alike.  Averaged
over a minute of a seated person, independent errors would shrink to nothing; these do
not.  So a fix reports the filter's position covariance plus that shared part:
``systematic_m`` in every direction and, when apparent size ranged it,
``size_systematic_fraction`` of the range along the ray.  ``actimap sweep`` reports how
often the true position lies inside each fix's 95 % ellipse (calibration).  Pure: all
times are the messages' own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np

from actimap.host.geometry import to_parent, wrap
from actimap.host.messages import LaserScan, PersonFix
from actimap.host.perception.legs import leg_clusters, scan_points
from actimap.host.perception.wearer import WearerEstimate
from actimap.host.tuning import tunable


class TrackedFix(NamedTuple):
    """The filtered person position at a camera fix: map frame (m), its covariance (m²)
    and what ranged it (``"laser"`` or ``"size"``)."""

    t: float
    x: float
    y: float
    cov_xx: float
    cov_xy: float
    cov_yy: float
    ranged_by: str

    @property
    def covariance(self) -> np.ndarray:
        """The 2×2 position covariance (m²)."""
        return np.array([[self.cov_xx, self.cov_xy], [self.cov_xy, self.cov_yy]])

    @property
    def sigma_m(self) -> float:
        """The larger axis of the 1-sigma ellipse (m)."""
        half_trace = 0.5 * (self.cov_xx + self.cov_yy)
        spread = math.hypot(0.5 * (self.cov_xx - self.cov_yy), self.cov_xy)
        return math.sqrt(max(half_trace + spread, 0.0))


@dataclass(frozen=True)
class TrackerConfig:
    """Tuning of :class:`PersonTracker` (the module docstring says where each enters).

    Sigmas are one standard deviation, in metres, m/s or radians as named; a
    ``_fraction`` is of the range; chi² gates are of a 2-D innovation.  A robot config's
    ``[tracker]`` table may set any field (docs/robot.example.toml).
    """

    walk_accel_mps2: float = tunable(1.5, 0.0, 20.0)
    still_accel_mps2: float = tunable(0.3, 0.0, 20.0)
    still_speed_sigma_mps: float = tunable(0.1, 0.001, 5.0)
    bearing_sigma_rad: float = tunable(0.03, 0.001, 1.0)
    pose_sigma_m: float = tunable(0.05, 0.0, 5.0)
    leg_sigma_m: float = tunable(0.08, 0.001, 5.0)
    leg_offset_m: float = tunable(0.045, 0.0, 0.5)
    leg_bearing_gate_rad: float = tunable(0.12, 0.0, 1.0)
    leg_slack_m: float = tunable(0.5, 0.0, 5.0)
    leg_gate_chi2: float = tunable(13.8, 0.0, 1000.0)
    size_range_fraction: float = tunable(0.12, 0.001, 1.0)
    weak_range_fraction: float = tunable(0.5, 0.0, 10.0)
    initial_speed_sigma_mps: float = tunable(1.0, 0.001, 10.0)
    reset_chi2: float = tunable(40.0, 0.0, 10000.0)
    wearer_after_s: float = tunable(0.5, 0.0, 60.0)
    wearer_sigma_m: float = tunable(0.3, 0.001, 10.0)
    wearer_drift: float = tunable(0.15, 0.0, 1.0)
    max_step_s: float = tunable(5.0, 0.01, 600.0)
    systematic_m: float = tunable(0.06, 0.0, 5.0)
    size_systematic_fraction: float = tunable(0.08, 0.0, 1.0)


class PersonTracker:
    """Constant-velocity Kalman filter of the person's map position; see the module doc."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.state: Optional[np.ndarray] = None  # x, y, vx, vy
        self.cov: Optional[np.ndarray] = None
        self.t: Optional[float] = None
        self.fix_t: Optional[float] = None  # newest camera fix folded in
        self.counts = {"fixes": 0, "laser": 0, "size": 0, "wearer": 0, "resets": 0}

    # ------------------------------------------------------------------ steps

    def predict(self, t: float, walking: Optional[bool]) -> None:
        """Carry the estimate on to ``t``; ``walking`` from the waist node's gait (None:
        unknown, treated as walking)."""
        if self.state is None or self.cov is None or self.t is None:
            return
        dt = min(max(t - self.t, 0.0), self.config.max_step_s)
        self.t = max(self.t, t)
        if dt <= 0.0:
            return
        still = walking is False
        if still:
            # Standing still since the last step: the velocity is zero (before it carries
            # the position anywhere).
            h = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
            self._update(
                np.zeros(2), h @ self.state, h, np.eye(2) * self.config.still_speed_sigma_mps**2
            )
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        q = (self.config.still_accel_mps2 if still else self.config.walk_accel_mps2) ** 2
        block = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
        noise = np.zeros((4, 4))
        noise[0::2, 0::2] = block  # x, vx
        noise[1::2, 1::2] = block  # y, vy
        self.state = f @ self.state
        self.cov = f @ self.cov @ f.T + noise

    def on_camera(
        self,
        fix: PersonFix,
        pose: tuple[float, float, float],
        scan: Optional[LaserScan],
        walking: Optional[bool],
    ) -> TrackedFix:
        """Fold in one colour-tracker fix (robot-frame bearing and apparent-size range)
        seen from the robot's map ``pose``, ranged by ``scan``'s legs where they lie along
        its bearing; returns the filtered position."""
        self.predict(fix.t, walking)
        rx, ry, ryaw = pose
        heading = ryaw + fix.bearing_rad
        legs = self._legs_along(fix, pose, scan)
        if legs is not None:
            mx, my = legs
            ranged_by = "laser"
        else:
            mx, my = rx + fix.range_m * math.cos(heading), ry + fix.range_m * math.sin(heading)
            ranged_by = "size"
        z, r_cov = self._polar_measurement(rx, ry, mx, my, fix.confidence, ranged_by)
        if self.state is None:
            self._start(fix.t, mx, my, rx, ry, r_cov)
        else:
            h, predicted = self._polar_model(rx, ry)
            innovation = z - predicted
            innovation[0] = wrap(innovation[0])
            s = h @ self.cov @ h.T + r_cov
            if float(innovation @ np.linalg.solve(s, innovation)) > self.config.reset_chi2:
                self.counts["resets"] += 1
                self._start(fix.t, mx, my, rx, ry, r_cov)
            else:
                self._update(z, predicted, h, r_cov, angle_row=0)
        self.fix_t = fix.t
        self.counts["fixes"] += 1
        self.counts[ranged_by] += 1
        assert self.state is not None and self.cov is not None  # started or updated above
        reported = self.cov[:2, :2] + np.eye(2) * self.config.systematic_m**2
        if ranged_by == "size":
            ray = np.array([math.cos(heading), math.sin(heading)])
            reported += (
                np.outer(ray, ray) * (self.config.size_systematic_fraction * fix.range_m) ** 2
            )
        return TrackedFix(
            fix.t,
            float(self.state[0]),
            float(self.state[1]),
            float(reported[0, 0]),
            float(reported[0, 1]),
            float(reported[1, 1]),
            ranged_by,
        )

    def on_wearer(
        self, t: float, estimate: Optional[WearerEstimate], walking: Optional[bool]
    ) -> None:
        """Out of view: fold in the wearer's dead-reckoned position
        (:class:`~host.perception.wearer.WearerEstimate`) while they walk on."""
        if self.state is None or estimate is None or self.fix_t is None:
            return
        if (
            t - self.fix_t < self.config.wearer_after_s
            or estimate.fix_t < self.fix_t
            or not estimate.walking
        ):
            return
        self.predict(t, walking)
        sigma = self.config.wearer_sigma_m + self.config.wearer_drift * estimate.walked_m
        h = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
        self._update(np.array([estimate.x, estimate.y]), h @ self.state, h, np.eye(2) * sigma**2)
        self.counts["wearer"] += 1

    # ------------------------------------------------------------------ parts

    def _legs_along(self, fix, pose, scan):
        """The map point of the person's legs along the camera's bearing, or None."""
        if scan is None:
            return None
        x, y = scan_points(scan)
        best, best_score = None, math.inf
        for lx, ly in leg_clusters(x, y):
            r = math.hypot(lx, ly)
            if (
                abs(wrap(math.atan2(ly, lx) - fix.bearing_rad)) > self.config.leg_bearing_gate_rad
                or not 0.3 <= r <= fix.range_m + self.config.leg_slack_m
            ):
                continue
            # The legs' axes lie behind the faces the laser sees.
            scale = (r + self.config.leg_offset_m) / r
            mx, my = to_parent(pose, lx * scale, ly * scale)
            if self.state is None:
                score = abs(r - fix.range_m)
            else:
                d = np.array([mx - self.state[0], my - self.state[1]])
                gate = self.cov[:2, :2] + np.eye(2) * self.config.leg_sigma_m**2
                score = float(d @ np.linalg.solve(gate, d))
                if score > self.config.leg_gate_chi2:
                    continue
            if score < best_score:
                best, best_score = (mx, my), score
        return best

    def _polar_measurement(self, rx, ry, mx, my, confidence, ranged_by):
        """(bearing, range) of the measured point from the robot, and their covariance."""
        dx, dy = mx - rx, my - ry
        range_m = max(math.hypot(dx, dy), 0.1)
        if ranged_by == "laser":
            range_sigma = self.config.leg_sigma_m
        else:
            weak = 1.0 - min(max(confidence, 0.0), 1.0)
            range_sigma = range_m * (
                self.config.size_range_fraction + self.config.weak_range_fraction * weak
            )
        bearing_sigma = math.hypot(
            self.config.bearing_sigma_rad, self.config.pose_sigma_m / range_m
        )
        return (
            np.array([math.atan2(dy, dx), range_m]),
            np.diag([bearing_sigma**2, range_sigma**2 + self.config.pose_sigma_m**2]),
        )

    def _polar_model(self, rx, ry):
        """Predicted (bearing, range) of the estimate from the robot, and its Jacobian."""
        dx, dy = self.state[0] - rx, self.state[1] - ry
        r2 = max(dx * dx + dy * dy, 0.01)
        r = math.sqrt(r2)
        h = np.array([[-dy / r2, dx / r2, 0.0, 0.0], [dx / r, dy / r, 0.0, 0.0]])
        return h, np.array([math.atan2(dy, dx), r])

    def _start(self, t, mx, my, rx, ry, r_cov) -> None:
        """A new track at the measured point: its polar covariance turned to map axes."""
        dx, dy = mx - rx, my - ry
        r = max(math.hypot(dx, dy), 0.1)
        c, s = dx / r, dy / r
        # d(x, y) / d(bearing, range)
        j = np.array([[-r * s, c], [r * c, s]])
        self.state = np.array([mx, my, 0.0, 0.0])
        self.cov = np.zeros((4, 4))
        self.cov[:2, :2] = j @ r_cov @ j.T
        self.cov[2, 2] = self.cov[3, 3] = self.config.initial_speed_sigma_mps**2
        self.t = t

    def _update(self, z, predicted, h, r_cov, angle_row=None) -> None:
        innovation = z - predicted
        if angle_row is not None:
            innovation[angle_row] = wrap(innovation[angle_row])
        s = h @ self.cov @ h.T + r_cov
        gain = np.linalg.solve(s, h @ self.cov).T
        self.state = self.state + gain @ innovation
        # Joseph form: stays symmetric and positive through many small updates.
        a = np.eye(4) - gain @ h
        self.cov = a @ self.cov @ a.T + gain @ r_cov @ gain.T
