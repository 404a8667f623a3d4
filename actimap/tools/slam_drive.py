"""Emulated drives through a world and how well a SLAM map matches the world's truth.

Shared by ``actimap bench slam`` (``tools/bench/slam.py``) and ``tests/test_slam.py``,
which measure against the same drive: here, in a tools module, so the tests need not
import a benchmark.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.drivers.scip import ScanGeometry
from actimap.host.geometry import Pose, between, compose, to_parent, wrap
from actimap.host.mapping.grid import OccupancyGrid
from actimap.host.mapping.logs import WheelOdometry
from actimap.host.mapping.slam import Slam, SlamConfig
from actimap.host.messages import LaserScan, Odometry, Pose2D
from actimap.tools.emulators.hokuyo import Urg04lx, UrgSensor
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World

#: One step of a drive: (true pose in the world, wheel odometry, laser scan).
DriveStep = tuple[Pose, Odometry, LaserScan]

#: ``../shared/data`` seen from the repository root: the recorded logs ship beside it.
DATA_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data"

#: A tour of the paper's apartment (tools/emulators/worlds/apartment.toml) that visits the
#: living room, bedroom, bathroom and kitchen through their doors, and comes back.
APARTMENT_TOUR = (
    (3.8, 3.0),
    (2.75, 3.0),
    (2.75, 4.6),
    (2.75, 3.0),
    (4.85, 3.2),
    (4.85, 4.9),
    (4.85, 3.2),
    (6.8, 3.5),
    (6.8, 4.6),
    (7.2, 0.8),
    (3.8, 0.8),
    (3.8, 1.2),
)


class TourDriver:
    """Steers a differential drive around a closed tour of waypoints, forever.

    ``wheel_speeds(pose)`` gives (left, right) rim speeds in m/s for the robot's true pose:
    turn toward the next waypoint, drive when roughly facing it.
    """

    def __init__(
        self,
        tour: Iterable[tuple[float, float]],
        half_axle_m: float,
        speed_mps: float = 0.3,
        turn_rps: float = 0.8,
        reached_m: float = 0.1,
    ) -> None:
        self._tour = tuple(tour)
        self._target = 0
        self._half_axle = half_axle_m
        self._speed = speed_mps
        self._turn = turn_rps
        self._reached = reached_m

    def wheel_speeds(self, pose: Sequence[float]) -> tuple[float, float]:
        """(left, right) rim speeds (m/s) toward the next waypoint from true ``pose``."""
        x, y, yaw = pose
        goal_x, goal_y = self._tour[self._target % len(self._tour)]
        if math.hypot(goal_x - x, goal_y - y) < self._reached:
            self._target += 1
            goal_x, goal_y = self._tour[self._target % len(self._tour)]
        heading_error = wrap(math.atan2(goal_y - y, goal_x - x) - yaw)
        w = max(-self._turn, min(self._turn, 2.0 * heading_error))
        v = self._speed * max(0.0, math.cos(heading_error)) ** 4
        return v - w * self._half_axle, v + w * self._half_axle


def emulated_drive(
    world: World,
    seconds: float,
    seed: int = 7,
    slip: float = 0.05,
    tour: Iterable[tuple[float, float]] = APARTMENT_TOUR,
) -> Iterator[DriveStep]:
    """Yield (true pose, Odometry, LaserScan) every 100 ms of a drive through ``world``.

    The emulated rig's own parts do the physics: ``tools.emulators.sim.Simulation`` (a
    Create 2 whose wheels slip by ``slip``, the person walking through their day, their
    legs in the laser's view), the URG-04LX emulator's sensor model (ray casting,
    range-dependent noise, error codes, dropouts; laser at the robot's centre), the SCIP
    driver's conversion to metres, and wheel odometry from the encoder counts.
    """
    sim = Simulation(world, seed=seed, slip=slip)
    robot = sim.robot
    model = robot.model
    odometry = WheelOdometry(
        model.counts_per_rev, model.wheel_diameter_m / 2.0, model.wheel_base_m / 2.0
    )
    driver = TourDriver(tour, model.wheel_base_m / 2.0)
    sensor = UrgSensor(sim, seed=seed)
    spec = sensor.spec
    geometry = ScanGeometry(
        {
            "DMIN": spec.dmin_mm,
            "DMAX": spec.dmax_mm,
            "ARES": spec.ares,
            "AMIN": spec.amin,
            "AMAX": spec.amax,
            "AFRT": spec.afrt,
            "SCAN": spec.scan_rpm,
        }
    )
    period = geometry.scan_time_s
    t0 = robot.t
    for k in range(1, int(round(seconds / period)) + 1):
        t = t0 + k * period
        state = robot.snapshot(t)
        # The sweep that ended at ``t``: step k passed k/ARES of a revolution after its
        # start, each ray cast from the robot's pose of that moment (UrgSensor.measure), so
        # the scan carries the real sensor's skew and timing for the SLAM de-skew to undo.
        values = sensor.measure(t - period)[spec.amin : spec.amax + 1]
        step_s = period / spec.ares
        scan = LaserScan(
            t=t - period + spec.amin * step_s,
            angle_min=geometry.angle_rad(spec.amin),
            angle_increment=2.0 * math.pi / spec.ares,
            time_increment=step_s,
            scan_time=period,
            range_min=spec.dmin_mm / 1000.0,
            range_max=spec.dmax_mm / 1000.0,
            ranges=geometry.ranges_m(values),
        )
        pose = (state.x, state.y, state.yaw)
        yield pose, odometry.update(t, state.left_counts, state.right_counts), scan
        left_mps, right_mps = driver.wheel_speeds(pose)
        robot.set_wheel_speeds(left_mps, right_mps, t=t)


def run_emulated(
    world: World,
    seconds: float,
    seed: int = 7,
    slip: float = 0.05,
    config: SlamConfig | None = None,
    drive: Iterable[DriveStep] | None = None,
) -> tuple[Slam, list[Pose]]:
    """SLAM over an emulated drive; returns (slam, true poses relative to the start).

    ``drive``: the :func:`emulated_drive` of these arguments when the caller already has
    it (a test that also wants its odometry), so it is not driven twice."""
    slam = Slam(config or SlamConfig())
    start = world.robot_start
    truths: list[Pose] = []
    if drive is None:
        drive = emulated_drive(world, seconds, seed, slip)
    for truth, odometry, scan in drive:
        slam.add_odometry(odometry)
        slam.add_scan(scan)
        truths.append(between(start, truth))
    return slam, truths


def trajectory_errors(
    estimates: Sequence[Pose2D], truths: Sequence[Sequence[float]]
) -> tuple[float, float]:
    """(ATE RMS in metres, heading RMS in radians) of estimated vs true poses.

    Both in the same frame — SLAM's ``map`` starts at the robot's first pose — so there is
    no alignment step that could hide a rotated or shifted map.
    """
    est = np.array([(p.x, p.y, p.yaw) for p in estimates])
    true = np.asarray(truths, dtype=np.float64)
    position = np.hypot(est[:, 0] - true[:, 0], est[:, 1] - true[:, 1])
    heading = np.arctan2(np.sin(est[:, 2] - true[:, 2]), np.cos(est[:, 2] - true[:, 2]))
    return float(np.sqrt(np.mean(position**2))), float(np.sqrt(np.mean(heading**2)))


def _wall_cells_in_world(grid: OccupancyGrid, start: Pose) -> np.ndarray:
    """World (x, y) of the centres of the grid's wall cells, (N, 2); ``start`` is the robot's
    start pose in the world, i.e. where SLAM's ``map`` frame sits."""
    ix, iy = grid.occupied_cells()
    mx, my = grid.cell_to_world(ix, iy)
    return np.stack(to_parent(start, mx, my), axis=1)


def wall_offsets(grid: OccupancyGrid, world: World, start: Pose) -> np.ndarray:
    """Distance (m) from each occupied cell's centre to the nearest true obstacle edge.

    ``start`` is the robot's start pose in the world, i.e. where SLAM's ``map`` frame sits.
    """
    points = _wall_cells_in_world(grid, start)
    segments = world.segments()
    a, b = segments[:, 0], segments[:, 1]
    ab = b - a
    rel = points[:, None, :] - a[None]
    along = np.clip((rel * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    closest = a[None] + along[..., None] * ab[None]
    return np.sqrt(((points[:, None, :] - closest) ** 2).sum(-1)).min(axis=1)


def wall_samples(world: World, per_wall: int = 50) -> np.ndarray:
    """(N, 2) points spread along every true wall (outline and interior), 2 % in from each
    end, so a sample is on its own wall and not in the corner it shares with another."""
    fractions = np.linspace(0.02, 0.98, per_wall)[:, None]
    return np.concatenate(
        [np.asarray(a) + fractions * (np.asarray(b) - np.asarray(a)) for a, b in world.walls]
    )


def laser_sightings(
    world: World,
    poses: Iterable[Sequence[float]],
    points: ArrayLike,
    radius_m: float,
    max_range_m: float,
    spec: Urg04lx | None = None,
) -> np.ndarray:
    """For each of ``points`` (N, 2): how many rays of the laser (``spec``: the emulator's
    URG-04LX, steps AMIN..AMAX) at the world-frame ``poses`` end within ``radius_m`` of it,
    on the static world (walls, furniture; not the person) and no farther than
    ``max_range_m`` — i.e. whether the laser could have put that point in the map at all.
    """
    spec = spec or Urg04lx()
    angles = (np.arange(spec.amin, spec.amax + 1) - spec.afrt) * 2.0 * math.pi / spec.ares
    ray_ends: list[np.ndarray] = []
    for x, y, yaw in poses:
        bearings = yaw + angles
        ranges = world.raycast(x, y, bearings, max_range_m)
        seen = np.isfinite(ranges)
        ray_ends.append(
            np.stack(
                [
                    x + ranges[seen] * np.cos(bearings[seen]),
                    y + ranges[seen] * np.sin(bearings[seen]),
                ],
                axis=1,
            )
        )
    ends = np.concatenate(ray_ends) if ray_ends else np.zeros((0, 2))
    # Ray ends binned in squares of radius_m, sorted by square: a point's neighbours lie in
    # its 3 x 3 squares, three runs of consecutive keys.
    points = np.asarray(points, dtype=np.float64)
    row = 1 << 32
    bins = np.floor(ends / radius_m).astype(np.int64)
    keys = bins[:, 0] * row + bins[:, 1]
    order = np.argsort(keys, kind="stable")
    ends, keys = ends[order], keys[order]
    counts = np.zeros(len(points), np.int64)
    for i, point in enumerate(points):
        bx, by = np.floor(point / radius_m).astype(np.int64)
        for column in (bx - 1, bx, bx + 1):
            lo = np.searchsorted(keys, column * row + by - 1, side="left")
            hi = np.searchsorted(keys, column * row + by + 1, side="right")
            near = ends[lo:hi] - point
            counts[i] += int(np.count_nonzero((near * near).sum(axis=1) <= radius_m**2))
    return counts


def wall_gaps(grid: OccupancyGrid, start: Pose, points: ArrayLike) -> np.ndarray:
    """Distance (m) from each world point to the centre of the nearest wall cell of the map
    (``start``: where the map frame sits in the world); inf for a map with no walls."""
    cells = _wall_cells_in_world(grid, start)
    points = np.asarray(points, dtype=np.float64)
    if len(cells) == 0:
        return np.full(len(points), np.inf)
    return np.sqrt(((points[:, None, :] - cells[None]) ** 2).sum(-1)).min(axis=1)


#: Rays that must end on a true wall point during a drive for it to count as seen.  On the
#: 5-minute apartment drive the counts are bimodal — at most 1 ray, or at least 160 — so
#: this only drops a stray ray.
SEEN_RAYS = 10


def seen_walls_in_map(slam: Slam, world: World, truths: Iterable[Pose]) -> tuple[int, int, float]:
    """(wall points seen, wall points, share of the seen ones in the map) after a drive.

    Seen: at least ``SEEN_RAYS`` rays cast from the drive's true poses (``truths``, relative
    to the start as :func:`run_emulated` gives them) into the static world end within half a
    cell of the point, within the range the map takes hits from — a wall behind the sofa or
    the bed, which no ray reaches, cannot be in the map and is not judged.  In the map:
    within one cell of a wall cell, i.e. the nearest wall cell's centre at most 1.5 cells
    away, so its near edge is within one cell of the point.
    """
    grid, start = slam.grid, world.robot_start
    samples = wall_samples(world)
    sightings = laser_sightings(
        world,
        [compose(start, truth) for truth in truths],
        samples,
        grid.resolution / 2,
        slam.config.map_hit_range_m,
    )
    seen = sightings >= SEEN_RAYS
    gaps = wall_gaps(grid, start, samples[seen])
    share = float(np.mean(gaps <= 1.5 * grid.resolution)) if seen.any() else 0.0
    return int(seen.sum()), len(samples), share
