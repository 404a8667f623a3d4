"""SLAM: pose algebra, scan matching, and maps against ground truth and real logs."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from actimap.host.mapping.grid import OccupancyGrid
from actimap.host.mapping.logs import open_log
from actimap.host.geometry import between, compose, inverse, wrap
from actimap.host.mapping.slam import Slam, SlamConfig, thin
from actimap.host.messages import LaserScan, Odometry
from actimap.tools.emulators.world import World, segment_distances
from actimap.tools.slam_drive import (DATA_DIR, emulated_drive, laser_sightings, run_emulated,
                                      seen_walls_in_map, trajectory_errors, wall_offsets)

poses = st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(-math.pi, math.pi))


@settings(max_examples=60, deadline=None)
@given(poses, poses)
def test_between_undoes_compose(a, b):
    back = between(a, compose(a, b))
    assert back[:2] == pytest.approx(b[:2], abs=1e-9)
    assert wrap(back[2] - b[2]) == pytest.approx(0.0, abs=1e-9)
    identity = compose(a, inverse(a))
    assert identity == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def box_room_scan(pose, walls, n=682, fov=math.radians(239.8), noise=0.0, rng=None):
    """A LaserScan from ``pose`` in a world of segments ``walls`` (first hit per ray)."""
    angles = -fov / 2 + fov * np.arange(n) / (n - 1)
    ranges = segment_distances(walls, pose[0], pose[1], pose[2] + angles)
    if noise:
        ranges = ranges + rng.normal(0.0, noise, ranges.shape)
    ranges = np.where(ranges <= 5.6, ranges, np.inf)
    return LaserScan(t=0.0, angle_min=float(angles[0]), angle_increment=float(angles[1] - angles[0]),
                     time_increment=0.0, scan_time=0.1, range_min=0.02, range_max=5.6,
                     ranges=ranges)


L_ROOM = [((0, 0), (6, 0)), ((6, 0), (6, 3)), ((6, 3), (3, 3)), ((3, 3), (3, 5)),
          ((3, 5), (0, 5)), ((0, 5), (0, 0)), ((1.5, 1.2), (1.9, 1.2)), ((1.9, 1.2), (1.9, 1.5))]


def test_a_scan_matches_back_to_where_it_was_taken():
    slam = Slam()
    slam.add_odometry(Odometry(t=0.0, x=0.0, y=0.0, yaw=0.0))
    slam.add_scan(box_room_scan((2.5, 2.0, 0.3), L_ROOM))
    # The map frame is the first pose; a second scan from 0.3 m, 4 degrees away.
    truth = between((2.5, 2.0, 0.3), (2.7, 1.8, 0.3 + math.radians(4)))
    scan = box_room_scan((2.7, 1.8, 0.3 + math.radians(4)), L_ROOM)
    valid = np.isfinite(scan.ranges)
    points = np.stack([scan.ranges[valid] * np.cos(scan.angles[valid]),
                       scan.ranges[valid] * np.sin(scan.angles[valid])], axis=1)
    guess = (truth[0] - 0.06, truth[1] + 0.05, truth[2] - math.radians(2.5))
    match = slam.match(points, guess, motion=(0.3, 0.0, math.radians(4)))
    assert match.pose[:2] == pytest.approx(truth[:2], abs=0.01)
    assert wrap(match.pose[2] - truth[2]) == pytest.approx(0.0, abs=math.radians(0.3))
    assert match.inliers > 0.9 * match.points


def test_in_a_featureless_corridor_the_odometry_holds_the_pose_along_it():
    corridor = [((-20, -1), (20, -1)), ((-20, 1), (20, 1))]
    slam = Slam()
    for k in range(30):
        x = 0.05 * k
        slam.add_odometry(Odometry(t=0.1 * k, x=x, y=0.0, yaw=0.0))
        pose = slam.add_scan(dataclasses.replace(box_room_scan((x, 0.2, 0.0), corridor),
                                                 t=0.1 * k))
    assert pose.x == pytest.approx(1.45, abs=0.04)   # measured 1.42: the prior holds it to ~2 %
    assert pose.y == pytest.approx(0.0, abs=0.01)


def test_thinning_keeps_one_point_per_cell_in_scan_order():
    points = np.array([[0.01, 0.01], [0.02, 0.03], [0.5, 0.5], [0.04, 0.02], [0.51, 0.52]])
    assert thin(points, 0.1).tolist() == [[0.01, 0.01], [0.5, 0.5]]


@pytest.fixture(scope="module")
def apartment_drive():
    """Five minutes through the paper's apartment, 5 % wheel slip, the person walking: the
    world, SLAM, the true poses and the drive's own odometry (driven once for both)."""
    world = World.default()
    drive = list(emulated_drive(world, 300.0, seed=7, slip=0.05))
    slam, truths = run_emulated(world, 300.0, seed=7, slip=0.05, drive=drive)
    return world, slam, truths, [odometry for _, odometry, _ in drive]


def test_five_minute_drive_tracks_the_true_path(apartment_drive):
    world, slam, truths, _ = apartment_drive
    ate, heading = trajectory_errors(slam.trajectory, truths)
    assert len(truths) == 3000
    assert ate <= 0.05
    assert math.degrees(heading) <= 2.0


def test_the_drive_needed_the_laser(apartment_drive):
    # Dead reckoning alone over the same drive is far off: the test can tell a SLAM that
    # only echoes odometry from one that corrects it.
    _, _, truths, odometry = apartment_drive
    ate, _ = trajectory_errors(odometry, truths)
    assert ate > 0.2


def test_mapped_walls_lie_within_one_cell_of_the_true_walls(apartment_drive):
    world, slam, _, _ = apartment_drive
    offsets = wall_offsets(slam.grid, world, world.robot_start)
    # Exceptions: the person's legs where they stood a while (not part of the world's
    # geometry) — a few cells.
    assert np.mean(offsets <= slam.grid.resolution) >= 0.95   # measured 0.984


def test_the_true_walls_the_laser_saw_are_in_the_map(apartment_drive):
    # Judged only where the laser could have mapped the wall (seen_walls_in_map): walls
    # behind the sofa, the bed, the sink and the refrigerator get no ray from any pose of
    # the drive — 58 of the 400 points, more than half of what the map missed when every
    # point was judged.  Still missed in view: the last cell or two at door jambs and inside
    # corners, where the wall mask leaves out cells whose returns all lie to one side.
    world, slam, truths, _ = apartment_drive
    seen, samples, in_map = seen_walls_in_map(slam, world, truths)
    assert seen >= 0.8 * samples       # most of the apartment was in view (measured 342)
    assert in_map >= 0.9               # measured 0.968


def test_a_point_hidden_behind_the_sofa_is_never_seen():
    # The sighting count that selects the walls above, on one pose in the living room
    # facing west: the wall behind the sofa gets no ray, the open wall north of it does.
    world = World.default()
    hidden, open_wall = (0.0, 1.6), (0.0, 3.2)
    sightings = laser_sightings(world, [(3.0, 1.6, math.pi)], [hidden, open_wall],
                                radius_m=0.025, max_range_m=5.6)
    assert sightings[0] == 0 and sightings[1] >= 1


def _messages(path, limit=None):
    log = open_log(path, "mines")
    out = []
    for message in log:
        out.append(message)
        if limit and len(out) >= 2 * limit:
            break
    return log, out


def _slam_over(log, messages):
    slam = Slam(SlamConfig(laser_pose=log.laser_pose))
    for message in messages:
        if isinstance(message, LaserScan):
            slam.add_scan(message)
        else:
            slam.add_odometry(message)
    return slam


needs_logs = pytest.mark.skipif(not (DATA_DIR / "exp2.dat").is_file(),
                                reason=f"recorded logs not found in {DATA_DIR}")


@needs_logs
@pytest.mark.parametrize("name", ["exp1", "exp2"])
def test_real_logs_match_well_all_along(name):
    log, messages = _messages(DATA_DIR / f"{name}.dat")
    slam = Slam(SlamConfig(laser_pose=log.laser_pose))
    inlier_share = []
    for message in messages:
        if isinstance(message, LaserScan):
            slam.add_scan(message)
            if slam.last_match is not None and slam.last_match.points:
                inlier_share.append(slam.last_match.inliers / slam.last_match.points)
        else:
            slam.add_odometry(message)
    # A scan that lost track would fit its own map badly: nearly every scan fits well.
    assert np.mean(inlier_share) > 0.9
    assert np.percentile(inlier_share, 2) > 0.6
    assert len(slam.trajectory) == sum(isinstance(m, LaserScan) for m in messages)


@needs_logs
def test_the_same_log_gives_the_same_map_bytes():
    log, messages = _messages(DATA_DIR / "exp2.dat", limit=150)
    first, second = _slam_over(log, messages), _slam_over(log, messages)
    assert first.grid.log_odds.tobytes() == second.grid.log_odds.tobytes()
    assert [(p.x, p.y, p.yaw) for p in first.trajectory] == [(p.x, p.y, p.yaw) for p in second.trajectory]


SPIN_ROOM = [((-3, -2), (3, -2)), ((3, -2), (3, 2)), ((3, 2), (-3, 2)), ((-3, 2), (-3, -2))]


def turning_sweep(heading, t0, n=682, dt=0.1 / 1024):
    """A URG-04LX scan from the middle of a 6 x 4 m room by a robot spinning on the spot
    with ``heading(t)``: ray i leaves at ``t0 + i dt``, from the heading of that moment."""
    angle_min = -math.radians(119.9)
    i = np.arange(n)
    yaws = np.array([heading(t0 + k * dt) for k in i])
    ranges = segment_distances(SPIN_ROOM, 0.0, 0.0, yaws + angle_min + i * 2 * math.pi / 1024)
    return LaserScan(t=t0, angle_min=angle_min, angle_increment=2 * math.pi / 1024,
                     time_increment=dt, scan_time=0.1, range_min=0.02, range_max=5.6,
                     ranges=ranges)


def test_a_sweep_taken_while_turning_is_straightened():
    # The robot stands for three scans (the map starts straight), then spins at 1 rad/s
    # while the laser sweeps for 67 ms: without correcting each ray for the motion every
    # scan looks bent by ~4 degrees and the matched heading lags by about half of that.
    def heading(t):
        return 1.0 * max(0.0, t - 0.25)

    def sweep(t0):
        return turning_sweep(heading, t0)
    results = {}
    for deskew in (True, False):
        slam = Slam(SlamConfig(deskew=deskew))
        for k in range(15):
            t = 0.1 * k
            slam.add_odometry(Odometry(t=t, x=0.0, y=0.0, yaw=wrap(heading(t))))
            pose = slam.add_scan(sweep(t))
        results[deskew] = abs(wrap(pose.yaw - heading(1.4)))
    assert results[True] < math.radians(0.5) < results[False], results


def test_the_de_skew_follows_a_turn_that_starts_and_reverses():
    """The velocity that straightens a sweep is the base's during that sweep (odometry
    since the last scan), not the last matched one: that lags by a scan, so the first scan
    of a turn and the first after it reverses would be bent the wrong way (5.9 degrees off
    here with the matched velocity)."""
    def heading(t):   # still, then 1 rad/s left from 0.25 s, then 1 rad/s right from 0.85 s
        return 0.0 if t < 0.25 else (t - 0.25 if t < 0.85 else 0.6 - (t - 0.85))

    slam = Slam(SlamConfig())
    errors = []
    for k in range(15):
        t = 0.1 * k
        slam.add_odometry(Odometry(t=t + 0.1, x=0.0, y=0.0, yaw=wrap(heading(t + 0.1))))
        pose = slam.add_scan(turning_sweep(heading, t))   # the sweep that ended as that odometry came
        errors.append(abs(wrap(pose.yaw - heading(pose.t))))
    assert max(errors) < math.radians(2.0), np.degrees(errors)
    assert np.median(errors) < math.radians(0.2), np.degrees(errors)
