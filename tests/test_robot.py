"""The Create's differential drive: distances, turns, slip, contact and bumpers."""

import math
import threading

import pytest

from actimap.tools.emulators.clock import SimClock
from actimap.tools.emulators.robot import MODELS, Robot
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World


def room():
    """A 4 x 3 m room with a table (legs only for the robot) and a solid shelf."""
    return World.from_dict({
        "room": {"width": 4.0, "depth": 3.0},
        "furniture": [
            {"type": "table", "x": 1.0, "y": 2.3, "yaw": 0, "width": 1.2, "depth": 1.0},
            {"type": "shelf", "x": 3.0, "y": 2.8, "yaw": -90, "width": 1.0, "depth": 0.4},
        ],
        "script": [{"activity": "reading", "furniture": 1, "duration_s": 5}],
        "person": {"start": {"x": 3.0, "y": 1.0}}, "robot": {"start": {"x": 1.0, "y": 0.5}},
    })


@pytest.mark.parametrize("model", sorted(MODELS))
def test_straight_line_distance_and_encoder_counts(model):
    robot = Robot(room(), model=model, slip=0.0, start=(0.5, 1.0, 0.0))
    robot.set_wheel_speeds(0.2, 0.2)
    robot.advance(7.5)
    x, y, yaw = robot.pose
    assert (x, y, yaw) == pytest.approx((2.0, 1.0, 0.0), abs=1e-9)
    per_count = MODELS[model].m_per_count
    assert robot.encoder_counts == (round(1.5 / per_count), round(1.5 / per_count))
    assert robot.wheel_travel_m == pytest.approx((1.5, 1.5))
    assert robot.bumps == (False, False)


@pytest.mark.parametrize("model", sorted(MODELS))
def test_turn_in_place_angle(model):
    robot = Robot(room(), model=model, slip=0.0, start=(2.0, 1.0, 0.0))
    base = MODELS[model].wheel_base_m
    robot.set_wheel_speeds(-0.1, 0.1)                   # counter-clockwise
    robot.advance((math.pi / 2) * base / 0.2)           # yaw rate = 0.2 / base
    x, y, yaw = robot.pose
    assert (x, y) == pytest.approx((2.0, 1.0), abs=1e-9)
    assert yaw == pytest.approx(math.pi / 2, abs=1e-9)
    left, right = robot.encoder_counts
    assert left == -right and right > 0


def test_speeds_apply_from_the_time_they_are_set():
    robot = Robot(room(), slip=0.0, start=(0.5, 1.0, 0.0))
    robot.advance(2.0)
    robot.set_wheel_speeds(0.1, 0.1, t=3.0)             # still until 3 s, then moving
    robot.advance(5.0)
    assert robot.pose[0] == pytest.approx(0.7)
    robot.set_wheel_speeds(2.0, 2.0)                    # clipped to the rim limit
    robot.advance(6.0)
    assert robot.pose[0] == pytest.approx(0.7 + MODELS["create2"].max_wheel_mps)
    robot.advance(4.0)                                  # never backwards
    assert robot.t == 6.0


def test_a_moment_ago_is_read_back_from_the_recent_past():
    """The laser asks where the robot was when its rays left, after the base has moved
    on: the answer is where a robot integrated only that far stands."""
    def turning():
        robot = Robot(room(), seed=5, start=(2.0, 1.5, 0.3))
        robot.set_wheel_speeds(0.05, 0.15)               # arcing left, with slip
        return robot

    ahead = turning()
    ahead.advance(1.0)
    for t in (0.1, 0.46, 0.5, 0.9, 0.99):
        behind = turning()
        behind.advance(t)
        assert ahead.pose_at(t) == pytest.approx(behind.pose, abs=2e-4)   # linear within 20 ms
    on_grid = turning()
    on_grid.advance(0.5)
    assert ahead.pose_at(0.5) == pytest.approx(on_grid.pose, abs=1e-12)   # a step's end
    assert ahead.pose_at(1.5) == ahead.pose and ahead.t == 1.5            # ahead: integrated
    assert turning().pose_at(-1.0) == pytest.approx((2.0, 1.5, 0.3))     # before: the start


def test_a_turning_robots_scan_is_cast_along_its_sweep():
    """Ray i leaves at t + i * increment from the pose of that moment (the URG's mirror
    sweeps while the base turns): the first and last rays see the room from poses turned
    apart, so the scan is not one cast from one pose."""
    sim = Simulation(room(), seed=1, slip=0.0)
    sim.robot.set_wheel_speeds(-0.12, 0.12, t=0.0)     # ~1 rad/s on the spot
    sim.robot.advance(2.0)
    angles = [(k - 384) * 2 * math.pi / 1024 for k in range(44, 726)]
    increment = 0.1 / 1024
    ranges = sim.scan(angles, 5.6, t=1.0, time_increment_s=increment)
    legs = sim.person_legs(1.0 + increment * 681 / 2)
    bounds = [682 * g // 8 for g in range(9)]          # 8 runs of rays
    for i in (0, 300, 681):          # first, middle and last run: each from its own pose
        a, b = next((a, b) for a, b in zip(bounds, bounds[1:]) if a <= i < b)
        x, y, yaw = sim.robot_pose(1.0 + increment * (a + b - 1) / 2)
        own = sim.world.raycast(x, y, [yaw + angles[i]], 5.6, circles=legs)[0]
        assert ranges[i] == pytest.approx(own)
    x, y, yaw = sim.robot_pose(1.0)
    single = sim.world.raycast(x, y, [yaw + a for a in angles], 5.6, circles=legs)
    assert abs(sim.robot_pose(1.0 + increment * 681)[2] - yaw) > math.radians(3)
    assert (abs(ranges - single) > 0.01).sum() > 50


def test_head_on_wall_contact_stops_the_robot_and_closes_both_bumpers():
    robot = Robot(room(), slip=0.0, start=(2.0, 1.0, 0.0))
    robot.set_wheel_speeds(0.3, 0.3)
    robot.advance(20.0)
    radius = MODELS["create2"].body_radius_m
    assert robot.pose[0] == pytest.approx(4.0 - radius, abs=1e-3)
    assert robot.bumps == (True, True)
    stalled = robot.encoder_counts
    robot.advance(25.0)
    assert robot.encoder_counts == stalled              # wheels stall against the wall
    robot.set_wheel_speeds(-0.2, -0.2)                  # backing off releases the bumper
    robot.advance(26.0)
    assert robot.pose[0] == pytest.approx(4.0 - radius - 0.2, abs=1e-3)
    assert robot.bumps == (False, False)


@pytest.mark.parametrize("heading_deg, expected", [(-30.0, (True, False)),
                                                   (-150.0, (False, True))])
def test_bumper_side_follows_the_contact(heading_deg, expected):
    """Driving at the south wall at an angle: the wall meets the bumper on that side."""
    # Heading -30 deg (east-south-east): the wall is to the robot's right... of its path,
    # but the contact point is straight south, 60 deg to the right of the heading, so the
    # right bumper closes.  Heading -150 deg: the contact is 60 deg to its left.
    robot = Robot(room(), slip=0.0, start=(2.0, 1.0, math.radians(heading_deg)))
    robot.set_wheel_speeds(0.2, 0.2)
    robot.advance(20.0)
    assert robot.pose[1] == pytest.approx(MODELS["create2"].body_radius_m, abs=1e-3)
    left, right = robot.bumps
    assert (right, left) == expected


def test_turning_in_place_against_a_wall_is_allowed():
    robot = Robot(room(), slip=0.0, start=(2.0, 2.0, math.pi))
    robot.set_wheel_speeds(0.2, 0.2)
    robot.advance(20.0)                                # pressed against the west wall
    assert robot.bumps == (True, True)
    robot.set_wheel_speeds(0.1, -0.1)
    robot.advance(21.0)
    assert robot.pose[2] != pytest.approx(math.pi)     # it turned
    assert robot.pose[0] == pytest.approx(MODELS["create2"].body_radius_m, abs=1e-3)


def test_the_robot_drives_between_table_legs_but_not_through_a_shelf():
    world = room()
    under = Robot(world, slip=0.0, start=(1.0, 0.5, math.pi / 2))
    under.set_wheel_speeds(0.2, 0.2)
    under.advance(15.0)
    # The table spans y 1.7..2.9; with no leg in the way the robot reaches the north wall.
    assert under.pose[1] == pytest.approx(3.0 - MODELS["create2"].body_radius_m, abs=1e-3)
    shelf = Robot(world, slip=0.0, start=(3.0, 0.5, math.pi / 2))
    shelf.set_wheel_speeds(0.2, 0.2)
    shelf.advance(15.0)
    assert shelf.pose[1] == pytest.approx(2.6 - MODELS["create2"].body_radius_m, abs=1e-3)
    assert shelf.bumps == (True, True)


def test_moving_obstacles_stop_the_robot():
    robot = Robot(room(), slip=0.0, start=(0.5, 1.0, 0.0),
                  obstacles=lambda t: [(2.0, 1.0, 0.2)])
    robot.set_wheel_speeds(0.25, 0.25)
    robot.advance(10.0)
    assert robot.pose[0] == pytest.approx(2.0 - 0.2 - MODELS["create2"].body_radius_m, abs=1e-3)
    assert robot.bumps == (True, True)


def test_wheel_slip_makes_odometry_drift_deterministically():
    def run(seed):
        robot = Robot(room(), seed=seed, slip=0.05, start=(0.5, 1.0, 0.0))
        robot.set_wheel_speeds(0.2, 0.2)
        robot.advance(10.0)
        return robot.pose, robot.wheel_travel_m
    pose, travel = run(1)
    assert travel == pytest.approx((2.0, 2.0))          # encoders: what the wheels turned
    ground = math.hypot(pose[0] - 0.5, pose[1] - 1.0)
    assert 0.0 < abs(ground - 2.0) < 0.15                # ~5 % per 0.5 s, averaging out
    assert abs(pose[2]) > 1e-4                           # unequal slip turns it a little
    assert run(1) == (pose, travel)
    assert run(2)[0] != pose


def test_simulation_wires_clock_person_and_robot():
    sim = Simulation(seed=4, speed=50.0)
    try:
        assert sim.world.robot_start[:2] == pytest.approx(sim.robot_pose(0.0)[:2])
        state = sim.person_state(sim.person.steps[0].t_start + 1.0)
        assert state.daily_activity == "lying"
        ranges = sim.scan([0.0, math.pi / 2], 5.6, t=1.0)
        x, y, yaw = sim.robot_pose(1.0)
        assert ranges == pytest.approx(sim.world.raycast(x, y, [yaw, yaw + math.pi / 2], 5.6,
                                                         circles=sim.person_legs(1.0)))
        sim.set_wheel_speeds(0.1, 0.1)
        errors = []

        def poll():
            try:
                for _ in range(50):
                    sim.robot_pose()
            except Exception as err:   # surfaced below
                errors.append(err)
        threads = [threading.Thread(target=poll) for _ in range(3)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert not errors
        assert sim.robot.t <= max(1.0, sim.now())   # never past now (or the scan at t=1)
    finally:
        sim.stop()
    assert sim.clock.stopped


def test_robot_on_a_clock_sets_speeds_at_its_now():
    clock = SimClock(speed=1.0, start_s=50.0)
    robot = Robot(room(), slip=0.0, start=(0.5, 1.0, 0.0), clock=clock)
    assert robot.t >= 50.0
    robot.set_wheel_speeds(0.1, 0.1)
    assert robot.t >= 50.0 and robot.pose[0] == pytest.approx(0.5)
