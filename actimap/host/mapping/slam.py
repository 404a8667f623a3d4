"""2D SLAM: laser scans + wheel odometry in, the robot's pose in ``map`` and the grid out.

Per scan (``Slam.add_scan``):

1. **Predict** the pose from the last SLAM pose and the odometry increment since the last
   scan (REP-105: odometry owns ``odom → base_link``, SLAM owns ``map → odom``); with no
   odometry, from the last motion (constant velocity).
2. **Match** the scan against the map built so far: a Gauss–Newton fit of the scan points to
   a *distance field* of the map's occupied cells (cv2.distanceTransform over the window the
   scan covers, bilinear interpolation, robust Cauchy weights, truncation so points in
   not-yet-mapped space carry no weight), with the odometry prediction as a Gaussian prior —
   which is what holds the pose in a featureless corridor.  The fit anneals from a wide
   truncation (large basin) to a tight one (precise), and is preceded by a coarse
   correlative search over headings when the odometry is doubtful, so a bad heading
   prediction does not trap it in a wrong minimum.
3. **Update** the occupancy grid with all valid rays at the matched pose.

A scan whose rays say when they were measured (``time_increment``: the URG-04LX's mirror
takes 67 ms over its 240 degrees) is first **de-skewed** into the base frame of the pose's
instant, with the base's velocity over the sweep from the odometry since the last scan
(else the last matched velocity).

Matching uses a thinned point set (one point per ``match_cell_m`` cell of the scan), the map
update every valid ray.  Everything is deterministic: the same messages give the same poses
and the same grid bytes.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike

from actimap.host.geometry import between, compose, inverse, wrap
from actimap.host.mapping.grid import OccupancyGrid
from actimap.host.messages import LaserScan, Odometry, Pose2D
from actimap.host.tuning import tunable

# -- configuration ----------------------------------------------------------------------


@dataclass(frozen=True)
class SlamConfig:
    """Tuning of :class:`Slam`; the defaults suit a URG-04LX at 10 Hz indoors.

    Distances in metres, angles in radians.  ``laser_pose`` is the laser in ``base_link``
    (x_m, y_m, yaw_rad); ``truncation_m`` the annealing stages, widest first.  A robot
    config's ``[slam]`` table may set any field (docs/robot.example.toml).
    """

    resolution_m: float = tunable(0.05, 0.01, 1.0)
    laser_pose: tuple[float, float, float] = tunable((0.0, 0.0, 0.0), -math.pi, math.pi)
    min_range_m: float = tunable(0.1, 0.0, 5.0)
    # Correct each ray for the robot's motion during the sweep (LaserScan.time_increment).
    deskew: bool = True
    max_range_m: float = tunable(5.6, 0.5, 100.0)
    # Returns beyond this clear free space but mark no obstacle: far returns are noisier
    # (URG-04LX: 1 % of range) and would smear walls over several cells.
    map_hit_range_m: float = tunable(5.6, 0.5, 100.0)
    match_cell_m: float = tunable(0.1, 0.01, 1.0)
    # Annealed truncation of the distance field, and the Cauchy scale of the residuals.
    truncation_m: tuple[float, ...] = tunable((0.5, 0.15), 0.01, 5.0)
    residual_scale_m: float = tunable(0.03, 0.001, 1.0)
    range_noise_fraction: float = tunable(0.01, 0.0, 0.5)
    # Weight of point-to-point next to point-to-line for points on a straight surface.
    along_wall_weight: float = tunable(0.05, 0.0, 1.0)
    iterations_per_stage: int = tunable(4, 1, 100)
    converged_m: float = tunable(3e-4, 0.0, 0.1)
    converged_rad: float = tunable(3e-4, 0.0, 0.1)
    # The wall field spans the scan plus this margin, and is rebuilt after this many scans.
    field_margin_m: float = tunable(1.0, 0.0, 10.0)
    field_rebuild_scans: int = tunable(5, 1, 1000)
    # Odometry prior: sigma = base + rate * motion since the last scan.  Loose, because
    # encoder readings and scans are not taken at the same instant (exp1/exp2: per-scan
    # turn errors of several degrees), while the laser constrains the pose well.
    prior_xy_base_m: float = tunable(0.03, 0.001, 10.0)
    prior_xy_per_m: float = tunable(0.5, 0.0, 10.0)
    prior_yaw_base_rad: float = tunable(0.02, 0.001, math.pi)
    prior_yaw_per_rad: float = tunable(1.0, 0.0, 10.0)
    prior_yaw_per_m: float = tunable(0.05, 0.0, 10.0)
    # Coarse heading search: +/- span in steps, run when the predicted motion turns much.
    search_yaw_span_rad: float = tunable(math.radians(8.0), 0.0, math.pi)
    search_yaw_step_rad: float = tunable(math.radians(1.0), 0.001, math.pi)
    search_when_turn_rad: float = tunable(math.radians(2.0), 0.0, math.pi)
    # Cells with log-odds above this count as obstacles for matching.
    occupied_log_odds: float = tunable(0.0, -10.0, 10.0)


@dataclass(frozen=True)
class MatchResult:
    """Outcome of one scan match: the pose, the points that fit, and the mean residual."""

    pose: tuple[float, float, float]
    inliers: int
    points: int
    rms_m: float


class Slam:
    """Online 2D SLAM over :class:`LaserScan` and :class:`Odometry` messages.

    Feed odometry with :meth:`add_odometry` as it comes and scans with :meth:`add_scan`
    (which returns the matched :class:`Pose2D` of ``base_link`` in ``map``).  The map is
    ``slam.grid``; the path so far ``slam.trajectory``.
    """

    def __init__(self, config: SlamConfig | None = None, grid: OccupancyGrid | None = None) -> None:
        self.config = config or SlamConfig()
        self.grid = grid or OccupancyGrid(self.config.resolution_m)
        self.trajectory: list[Pose2D] = []
        self.last_match: MatchResult | None = None
        self._pose = (0.0, 0.0, 0.0)
        self._odom: tuple[float, float, float] | None = None  # latest odometry pose in odom
        self._odom_t: float | None = None
        self._odom_at_scan: tuple[float, float, float] | None = None  # odometry at the last scan
        self._last_motion = (0.0, 0.0, 0.0)
        # of base_link at the last scan, m/s and rad/s
        self._velocity: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._geometry_key = None
        self._cos = self._sin = None
        self._laser = self.config.laser_pose
        self._field = None
        self._field_age = 0

    @property
    def pose(self) -> tuple[float, float, float]:
        """Latest pose of ``base_link`` in ``map`` as (x, y, yaw)."""
        return self._pose

    @property
    def map_to_odom(self) -> tuple[float, float, float]:
        """The ``map → odom`` transform (x, y, yaw) SLAM publishes (REP-105)."""
        if self._odom_at_scan is None:
            return self._pose
        return compose(self._pose, inverse(self._odom_at_scan))

    def add_odometry(self, odometry: Odometry) -> None:
        self._odom = (odometry.x, odometry.y, odometry.yaw)
        self._odom_t = odometry.t

    def add_scan(self, scan: LaserScan) -> Pose2D:
        reference_t = self._reference_time(scan)
        motion = self._predicted_motion()
        ends, valid, ranges = self._scan_points(
            scan, reference_t, self._sweep_velocity(motion, reference_t)
        )
        points = ends[valid]
        predicted = compose(self._pose, motion)
        if self.trajectory and len(points) >= 10:
            match = self.match(points, predicted, motion)
            self.last_match = match
            pose = match.pose
        else:
            pose = predicted
        self._last_motion = between(self._pose, pose) if self.trajectory else (0.0, 0.0, 0.0)
        dt = reference_t - self.trajectory[-1].t if self.trajectory else 0.0
        self._velocity = tuple(v / dt for v in self._last_motion) if dt > 0 else (0.0, 0.0, 0.0)
        self._pose = pose
        self._odom_at_scan = self._odom
        self._integrate(ends, valid, ranges, pose)
        stamped = Pose2D(t=reference_t, x=pose[0], y=pose[1], yaw=pose[2], frame="map")
        self.trajectory.append(stamped)
        return stamped

    # -- steps ----------------------------------------------------------------------------

    def _reference_time(self, scan):
        """The instant the scan's pose is estimated for: that of the latest odometry when
        it falls within the sweep (give or take one), else the scan's stamp (first ray) —
        so the odometry prediction and the pose refer to the same moment."""
        sweep_s = max(scan.scan_time, scan.time_increment * len(scan.ranges))
        if self._odom_t is not None and abs(self._odom_t - scan.t) <= 2.0 * sweep_s:
            return self._odom_t
        return scan.t

    def _predicted_motion(self):
        """Motion of ``base_link`` since the last scan; before the first scan, the odometry
        pose itself, so ``map`` starts out coinciding with ``odom`` (REP-105)."""
        if self._odom is None:
            return self._last_motion
        if self._odom_at_scan is None:
            return self._odom
        return between(self._odom_at_scan, self._odom)

    def _sweep_velocity(self, motion, reference_t):
        """Velocity of ``base_link`` (m/s, m/s, rad/s) during the sweep, for the de-skew:
        the odometry's motion since the last scan when odometry brackets it (what the base
        did while the mirror turned), else the last matched velocity."""
        if self._odom is None or self._odom_at_scan is None or not self.trajectory:
            return self._velocity
        dt = reference_t - self.trajectory[-1].t
        if not 0 < dt <= 1.0:
            return self._velocity
        return tuple(v / dt for v in motion)

    def _scan_points(self, scan, reference_t, velocity):
        """Every ray's end as (N, 2) points in ``base_link``, in scan order (de-skewed with
        ``velocity``), and which are valid returns; invalid rays end at the laser so they
        clear no free space."""
        n = len(scan.ranges)
        key = (scan.angle_min, scan.angle_increment, n)
        if key != self._geometry_key:
            angles = scan.angle_min + scan.angle_increment * np.arange(n)
            self._cos, self._sin = np.cos(angles + self._laser[2]), np.sin(angles + self._laser[2])
            self._geometry_key = key
        ranges = np.asarray(scan.ranges, dtype=np.float64)
        lo = max(self.config.min_range_m, scan.range_min)
        hi = min(self.config.max_range_m, scan.range_max)
        with np.errstate(invalid="ignore"):
            valid = (ranges >= lo) & (ranges <= hi)
        r = np.where(valid, ranges, 0.0)
        ends = np.stack([self._laser[0] + r * self._cos, self._laser[1] + r * self._sin], axis=1)
        if self.config.deskew and scan.time_increment > 0 and any(velocity):
            ends = self._deskew(ends, scan.t - reference_t, scan.time_increment, velocity)
        return ends, valid, r

    @staticmethod
    def _deskew(ends, first_ray_s, time_increment, velocity):
        """Undo the robot's motion during the sweep: ray i was measured at
        ``first_ray_s + i·time_increment`` relative to the reference time, from a base moving
        at ``velocity``; move it into the base frame at the reference time."""
        vx, vy, w = velocity
        tau = first_ray_s + time_increment * np.arange(len(ends))
        c, s = np.cos(w * tau), np.sin(w * tau)
        return np.stack(
            [
                c * ends[:, 0] - s * ends[:, 1] + vx * tau,
                s * ends[:, 0] + c * ends[:, 1] + vy * tau,
            ],
            axis=1,
        )

    def _integrate(self, ends, valid, ranges, pose) -> None:
        if not valid.any():
            return
        sensor = compose(pose, self._laser)
        hit = valid & (ranges <= self.config.map_hit_range_m)
        self.grid.integrate_scan(sensor[:2], transform(ends, pose), hit)

    # -- matching -------------------------------------------------------------------------

    def match(
        self,
        points: np.ndarray,
        predicted: tuple[float, float, float],
        motion: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> MatchResult:
        """Fit base-frame ``points`` to the map near ``predicted``; returns a MatchResult."""
        cfg = self.config
        sparse = thin(points, cfg.match_cell_m)
        field = self._field_for(transform(points, predicted))
        if field.empty:
            return MatchResult(predicted, 0, len(sparse), float("inf"))
        normals, planar = scan_normals(sparse)
        travelled = math.hypot(motion[0], motion[1])
        sigma_xy = cfg.prior_xy_base_m + cfg.prior_xy_per_m * travelled
        sigma_yaw = (
            cfg.prior_yaw_base_rad
            + cfg.prior_yaw_per_rad * abs(motion[2])
            + cfg.prior_yaw_per_m * travelled
        )
        prior_info = np.array([1.0 / sigma_xy**2, 1.0 / sigma_xy**2, 1.0 / sigma_yaw**2])
        start = predicted
        if abs(motion[2]) > cfg.search_when_turn_rad:
            start = self._search_heading(field, sparse, predicted)
        pose = np.array(start, dtype=np.float64)
        prior = np.array(predicted, dtype=np.float64)
        # Per-point residual variance: the map's own blur plus the laser's range noise.
        ranges = np.hypot(sparse[:, 0] - self._laser[0], sparse[:, 1] - self._laser[1])
        variance = cfg.residual_scale_m**2 + (cfg.range_noise_fraction * ranges) ** 2
        # Each point is a point-to-line residual along its surface normal plus a weak
        # point-to-point pair; corners and lone points are point-to-point only.
        point_share = np.where(planar, cfg.along_wall_weight, 1.0)
        # Gauss-Newton on stacked rows: per point one point-to-line row (along the rotated
        # normal) then its two point-to-point rows.  A scan has ~65 thinned points, so the
        # cost is numpy's per-call overhead, not arithmetic: the rows live in preallocated
        # arrays and each iteration is a few whole-array calls.
        n = len(sparse)
        rows = np.zeros((3 * n, 3))  # d(residual)/d(x, y, yaw)
        rows[n : 2 * n, 0] = 1.0
        rows[2 * n :, 1] = 1.0
        row_yaw = rows[n:, 2].reshape(2, n)  # views: the point rows' yaw column, x then y
        residual = np.empty(3 * n)
        point_residual = residual[n:].reshape(2, n)
        weights = np.empty(3 * n)
        point_weights = weights[n:].reshape(2, n)
        swap = np.array([[0.0, 1.0], [-1.0, 0.0]])  # (dx, dy) -> (-dy, dx): d(point)/d(yaw)
        for truncation in cfg.truncation_m:
            c, s = math.cos(pose[2]), math.sin(pose[2])
            normal = normals @ np.array([[c, s], [-s, c]]) * planar[:, None]
            rows[:n, :2] = normal
            limit2 = truncation * truncation
            for _ in range(cfg.iterations_per_stage):
                c, s = math.cos(pose[2]), math.sin(pose[2])
                arm = sparse @ np.array([[c, s], [-s, c]])  # rotated points, base at origin
                moved = arm + pose[:2]
                wall, known = field.nearest_xy(moved)
                error_xy = moved - wall
                d_yaw = arm @ swap
                along = np.einsum("ij,ij->i", normal, error_xy)  # point-to-line error
                square = np.einsum("ij,ij->i", error_xy, error_xy)
                weight = np.where(
                    known & (square < limit2),
                    1.0 / (variance + along * along + point_share * square),
                    0.0,
                )  # Cauchy IRLS
                rows[:n, 2] = np.einsum("ij,ij->i", normal, d_yaw)
                row_yaw[...] = d_yaw.T
                residual[:n] = along
                point_residual[...] = error_xy.T
                weights[:n] = weight
                point_weights[...] = weight * point_share
                weighted = rows * weights[:, None]
                hessian = rows.T @ weighted
                gradient = residual @ weighted
                error = pose - prior
                error[2] = wrap(error[2])
                hessian[np.diag_indices(3)] += prior_info
                gradient += prior_info * error
                step = solve3(hessian.tolist(), gradient.tolist())
                pose[0] -= step[0]
                pose[1] -= step[1]
                pose[2] -= step[2]
                if (
                    abs(step[0]) + abs(step[1]) < cfg.converged_m
                    and abs(step[2]) < cfg.converged_rad
                ):
                    break
        pose[2] = wrap(pose[2])
        result = (float(pose[0]), float(pose[1]), float(pose[2]))
        residual = field.distance(*transform(sparse, result).T)
        inlier = residual < cfg.truncation_m[-1]
        rms = float(np.sqrt(np.mean(residual[inlier] ** 2))) if inlier.any() else float("inf")
        return MatchResult(result, int(inlier.sum()), len(sparse), rms)

    def _field_for(self, scan_xy):
        """The wall field covering ``scan_xy``, rebuilt every few scans or when the scan
        leaves it: the map barely changes between consecutive scans."""
        cfg = self.config
        field = self._field
        lo, hi = scan_xy.min(axis=0), scan_xy.max(axis=0)
        if (
            field is None
            or self._field_age >= cfg.field_rebuild_scans
            or not field.covers(lo, hi, max(cfg.truncation_m))
        ):
            field = WallField(
                self.grid,
                lo,
                hi,
                margin_m=cfg.field_margin_m,
                occupied_log_odds=cfg.occupied_log_odds,
            )
            self._field = field
            self._field_age = 0
        self._field_age += 1
        return field

    def _search_heading(self, field, sparse, predicted):
        """Best heading near the prediction by the correlative score of the thinned scan."""
        cfg = self.config
        offsets = np.arange(
            -cfg.search_yaw_span_rad, cfg.search_yaw_span_rad + 1e-12, cfg.search_yaw_step_rad
        )
        yaws = predicted[2] + offsets
        c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
        wx = c * sparse[None, :, 0] - s * sparse[None, :, 1] + predicted[0]
        wy = s * sparse[None, :, 0] + c * sparse[None, :, 1] + predicted[1]
        d = field.distance(wx.ravel(), wy.ravel()).reshape(wx.shape)
        score = np.exp(-((d / cfg.truncation_m[-1]) ** 2)).sum(axis=1)
        best = int(np.argmax(score))
        return (predicted[0], predicted[1], wrap(float(yaws[best])))


def solve3(a: Sequence[Sequence[float]], b: Sequence[float]) -> tuple[float, float, float]:
    """``x`` with ``a x = b`` for a 3×3 (nested lists) by Cramer's rule: the matcher solves
    one per iteration, where ``numpy.linalg.solve``'s call costs more than the arithmetic."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0:
        raise np.linalg.LinAlgError("singular 3x3 system")
    b0, b1, b2 = b
    x0 = (b0 * c00 + b1 * (a02 * a21 - a01 * a22) + b2 * (a01 * a12 - a02 * a11)) / det
    x1 = (b0 * c01 + b1 * (a00 * a22 - a02 * a20) + b2 * (a02 * a10 - a00 * a12)) / det
    x2 = (b0 * c02 + b1 * (a01 * a20 - a00 * a21) + b2 * (a00 * a11 - a01 * a10)) / det
    return x0, x1, x2


def transform(points: np.ndarray, pose: Sequence[float]) -> np.ndarray:
    """Points (N, 2) in a frame at ``pose`` → the parent frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.stack(
        [
            c * points[:, 0] - s * points[:, 1] + pose[0],
            s * points[:, 0] + c * points[:, 1] + pose[1],
        ],
        axis=1,
    )


def thin(points: np.ndarray, cell_m: float) -> np.ndarray:
    """One point per ``cell_m`` square (the first in scan order), keeping scan order.

    Dense near returns would otherwise outvote the few far ones that fix the pose.
    """
    if len(points) == 0:
        return points
    keys = np.floor(points / cell_m).astype(np.int64)
    packed = keys[:, 0] * 1_000_003 + keys[:, 1]
    _, first = np.unique(packed, return_index=True)
    return points[np.sort(first)]


def scan_normals(
    points: np.ndarray, max_gap_m: float = 0.3, max_bend: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """Unit surface normals of a thinned scan (N, 2) from each point's scan neighbours.

    A point has a normal (``planar`` True) when both neighbours are within ``max_gap_m``
    and the surface bends by less than ``max_bend`` (sine of the angle) there.
    """
    n = len(points)
    normals = np.zeros((n, 2))
    planar = np.zeros(n, bool)
    if n < 3:
        return normals, planar
    back = points[1:-1] - points[:-2]
    ahead = points[2:] - points[1:-1]
    len_back = np.hypot(back[:, 0], back[:, 1])
    len_ahead = np.hypot(ahead[:, 0], ahead[:, 1])
    bend = np.abs(back[:, 0] * ahead[:, 1] - back[:, 1] * ahead[:, 0]) / np.maximum(
        len_back * len_ahead, 1e-12
    )
    chord = points[2:] - points[:-2]
    length = np.maximum(np.hypot(chord[:, 0], chord[:, 1]), 1e-12)
    normals[1:-1, 0] = -chord[:, 1] / length
    normals[1:-1, 1] = chord[:, 0] / length
    planar[1:-1] = (len_back < max_gap_m) & (len_ahead < max_gap_m) & (bend < max_bend)
    return normals, planar


class WallField:
    """For any point near a scan: the nearest mapped wall point, at sub-cell precision.

    Built over the window [lo, hi] of the grid (plus ``margin_m``):
    cv2.distanceTransformWithLabels finds for every cell its nearest occupied cell, and the
    grid's hit statistics say where inside that cell the wall lies.  Points outside the
    window, or in a window with no walls, are ``known = False``.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        lo: ArrayLike,
        hi: ArrayLike,
        margin_m: float,
        occupied_log_odds: float = 0.0,
    ) -> None:
        res = grid.resolution
        lo = np.asarray(lo) - margin_m
        hi = np.asarray(hi) + margin_m
        (x0, x1), (y0, y1) = grid.world_to_cell(np.array([lo[0], hi[0]]), np.array([lo[1], hi[1]]))
        x0, y0 = max(int(x0), 0), max(int(y0), 0)
        x1, y1 = max(min(int(x1) + 1, grid.width), x0), max(min(int(y1) + 1, grid.height), y0)
        self.res = res
        self.far = float(margin_m)
        self.left = grid.origin[0] + x0 * res
        self.bottom = grid.origin[1] + y0 * res
        occupied = grid.log_odds[y0:y1, x0:x1] > occupied_log_odds
        self.empty = not occupied.any()
        self.height, self.width = occupied.shape
        if self.empty:
            return
        free = (~occupied).astype(np.uint8)
        cell_distance, labels = cv2.distanceTransformWithLabels(
            free, cv2.DIST_L2, cv2.DIST_MASK_5, labelType=cv2.DIST_LABEL_PIXEL
        )
        # Labels number the occupied cells 1, 2, ... in raster order, as np.nonzero lists them.
        wall_x, wall_y = grid.wall_points(x0, y0, x1, y1)
        self._wall_xy = np.concatenate(
            [[[np.nan, np.nan]], np.stack([wall_x[occupied], wall_y[occupied]], axis=1)]
        )
        self._corner = np.array([self.left, self.bottom])
        self._per_cell = 1.0 / res
        self._size = np.array([self.width, self.height])
        self._stride = np.array([1, self.width])
        self._labels = labels.ravel()
        self._distance = np.minimum(cell_distance.ravel() * res, self.far)

    def covers(self, lo: Sequence[float], hi: Sequence[float], margin_m: float) -> bool:
        """Whether the box [lo, hi] plus ``margin_m`` lies inside the window."""
        return (
            lo[0] - margin_m >= self.left
            and lo[1] - margin_m >= self.bottom
            and hi[0] + margin_m <= self.left + self.width * self.res
            and hi[1] + margin_m <= self.bottom + self.height * self.res
        )

    def _cells(self, x, y):
        u = np.floor((x - self.left) / self.res).astype(np.int64)
        v = np.floor((y - self.bottom) / self.res).astype(np.int64)
        inside = (u >= 0) & (v >= 0) & (u < self.width) & (v < self.height)
        return np.where(inside, v * self.width + u, 0), inside

    def nearest_xy(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(walls, known): the nearest wall point (N, 2) to each world point of ``points``
        (N, 2), and whether the point lies in the window."""
        uv = np.floor((points - self._corner) * self._per_cell).astype(np.int64)
        inside = ((uv >= 0) & (uv < self._size)).all(axis=1)
        cell = np.where(inside, uv @ self._stride, 0)
        return self._wall_xy[self._labels[cell]], inside

    def distance(self, x: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Cell-level distance (metres) to the nearest wall; ``far`` outside the window."""
        cell, inside = self._cells(x, y)
        return np.where(inside, self._distance[cell], self.far)
