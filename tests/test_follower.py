"""The person follower: as a pure state machine fed real host records, and in closed loop.

The closed loop (acceptance, issue 5): a person walks a script through a room; the camera
emulator renders what the robot sees, the colour tracker finds them, the URG-04LX
emulator's measurement model scans, and the follower drives the emulated Create through
the Create driver over a pty.  World time is stepped explicitly, so the run is the same
every time and as fast as the machine allows.
"""

import math

import numpy as np
import pytest

from actimap.host.control.follower import Follower, FollowerConfig, free_travel_m
from actimap.host.drivers.create import CreateDriver
from actimap.host.drivers.scip import ScanGeometry
from actimap.host.geometry import wrap
from actimap.host.messages import LaserScan, PersonFix
from actimap.host.perception.colour_tracker import ColourTracker
from actimap.tools.emulators.camera import CameraEmulator
from actimap.tools.emulators.create import CreateEmulator
from actimap.tools.emulators.hokuyo import UrgSensor
from actimap.tools.emulators.motion import MotionConfig
from actimap.tools.emulators.person import Person
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World
from actimap.tools.simtime import install
from actimap.tools.simtime.kernel import ORDER, Kernel, SimRuntime

URG_STEPS = 683
URG_ANGLE_MIN = -120.0 * math.pi / 180.0
URG_INCREMENT = 2.0 * math.pi / 1024


def scan(t, obstacles=(), range_m=5.0):
    """A URG-04LX-shaped scan: free out to ``range_m`` except the given (x, y) points."""
    angles = URG_ANGLE_MIN + URG_INCREMENT * np.arange(URG_STEPS)
    ranges = np.full(URG_STEPS, range_m)
    for x, y in obstacles:
        k = int(round((math.atan2(y, x) - URG_ANGLE_MIN) / URG_INCREMENT))
        ranges[max(k - 2, 0):k + 3] = math.hypot(x, y)
    return LaserScan(t=t, angle_min=URG_ANGLE_MIN, angle_increment=URG_INCREMENT,
                     time_increment=0.1 / 1024, scan_time=0.1, range_min=0.02, range_max=5.6,
                     ranges=ranges)


def fix(t, bearing_deg, range_m, confidence=0.9):
    return PersonFix(t=t, bearing_rad=math.radians(bearing_deg), range_m=range_m,
                     confidence=confidence)


def run(follower, seconds, bearing_deg=0.0, range_m=2.0, obstacles=(), dt=0.1, t0=0.0,
        see=True):
    """Feed steady observations for ``seconds``; return the commands."""
    out = []
    for k in range(int(round(seconds / dt))):
        t = t0 + (k + 1) * dt
        follower.on_scan(scan(t, obstacles))
        if see:
            follower.on_person(fix(t, bearing_deg, range_m))
        out.append(follower.command(t))
    return out


def test_nothing_seen_is_idle_and_still():
    follower = Follower()
    cmds = run(follower, 1.0, see=False)
    assert all(c.state == "idle" and c.v_mps == 0 and c.w_rps == 0 for c in cmds)


def test_far_person_ahead_drives_forward_within_speed_and_acceleration_bounds():
    follower = Follower(FollowerConfig(v_max_mps=0.4, a_max_mps2=0.5))
    cmds = run(follower, 3.0, range_m=3.0)
    speeds = np.array([c.v_mps for c in cmds])
    assert cmds[-1].state == "following"
    assert speeds[-1] == pytest.approx(0.4)
    assert speeds.max() <= 0.4 + 1e-9
    assert np.all(np.diff(np.r_[0.0, speeds]) <= 0.5 * 0.1 + 1e-9)
    assert all(abs(c.w_rps) < 1e-9 for c in cmds)


def test_turns_counter_clockwise_toward_a_person_on_the_left():
    follower = Follower(FollowerConfig(w_max_rps=1.0))
    left = run(follower, 2.0, bearing_deg=40.0, range_m=1.0)
    assert left[-1].w_rps == pytest.approx(1.0)  # saturated, CCW positive (REP-103)
    right = run(Follower(), 2.0, bearing_deg=-10.0, range_m=1.0)
    assert right[-1].w_rps < 0
    # Off-axis by more than 60 degrees: turn first, do not drive forward.
    wide = run(Follower(), 2.0, bearing_deg=70.0, range_m=3.0)
    assert wide[-1].v_mps == 0.0 and wide[-1].w_rps > 0


def test_holds_at_the_set_distance_and_backs_off_when_crowded():
    at_distance = run(Follower(FollowerConfig(distance_m=1.0)), 2.0, range_m=1.0)
    assert at_distance[-1].v_mps == 0.0
    crowded = run(Follower(FollowerConfig(distance_m=1.0)), 2.0, range_m=0.5)
    assert -0.15 - 1e-9 <= crowded[-1].v_mps < 0.0
    slightly_close = run(Follower(FollowerConfig(distance_m=1.0)), 2.0, range_m=0.85)
    assert slightly_close[-1].v_mps == 0.0


def test_weak_fixes_do_not_count_as_seeing():
    """A weak blob (a person lying down 1.8 m away) is watched, not chased: the robot turns
    to keep it centred and does not drive forward."""
    follower = Follower(FollowerConfig(min_confidence=0.5))
    for k in range(10):
        t = 0.1 * (k + 1)
        follower.on_scan(scan(t))
        follower.on_person(fix(t, 20.0, 1.8, confidence=0.2))
        command = follower.command(t)
        assert command.state == "watching"
        assert command.v_mps == 0.0
    assert command.w_rps > 0  # turning to keep them in view (they are to the left)


def test_a_weak_blob_far_beyond_the_set_distance_is_closed_in_on():
    follower = Follower(FollowerConfig(min_confidence=0.5, watch_chase_m=1.0))
    for k in range(10):
        t = 0.1 * (k + 1)
        follower.on_scan(scan(t))
        follower.on_person(fix(t, 0.0, 3.5, confidence=0.2))
        command = follower.command(t)
    assert command.state == "watching" and command.v_mps > 0


def test_a_lost_person_is_sought_where_last_seen_then_searched_for():
    """With the robot's pose known, the robot drives to the person's last map position,
    then turns in place toward the side they were last seen on, then keeps scanning slower."""
    follower = Follower(FollowerConfig(lost_after_s=1.0))
    t = 0.0
    for k in range(10):   # seen 2 m ahead-left, at map (2, 1); robot at the origin facing +x
        t = 0.1 * (k + 1)
        follower.on_pose(0.0, 0.0, 0.0)
        follower.on_scan(scan(t))
        last = PersonFix(t=t, bearing_rad=math.atan2(1, 2), range_m=math.hypot(2, 1),
                         confidence=0.9, x=2.0, y=1.0)
        follower.on_person(last)
        follower.command(t)
    x, y, yaw = 0.0, 0.0, 0.0
    states = []
    for k in range(400):   # nobody in view any more; integrate the commands
        t += 0.1
        follower.on_pose(x, y, yaw)
        follower.on_scan(scan(t))
        command = follower.command(t)
        states.append(command.state)
        x += command.v_mps * 0.1 * math.cos(yaw)
        y += command.v_mps * 0.1 * math.sin(yaw)
        yaw += command.w_rps * 0.1
    assert "seeking" in states and "searching" in states
    assert states.index("seeking") < states.index("searching")
    assert math.hypot(x - 2.0, y - 1.0) <= 0.6     # got to where the person was
    assert states[-1] == "scanning"                # one turn, then slower round and round
    searching = [s for s in states if s == "searching"]
    assert 0 < len(searching) * 0.1 * follower.config.search_w_rps <= 2 * math.pi + 0.5
    assert command.v_mps == 0.0 and 0 < abs(command.w_rps) < follower.config.search_w_rps


def test_lost_person_ramps_down_to_a_stop():
    follower = Follower(FollowerConfig(lost_after_s=1.0, a_max_mps2=0.5))
    run(follower, 3.0, range_m=3.0)
    cmds = run(follower, 3.0, see=False, t0=3.0)
    assert cmds[5].state == "following"  # the last fix is still fresh
    assert cmds[-1].state == "lost"
    assert cmds[-1].v_mps == 0.0 and cmds[-1].w_rps == 0.0
    speeds = np.array([c.v_mps for c in cmds])
    assert np.all(np.diff(speeds) >= -0.5 * 0.1 - 1e-9)  # ramped, not slammed


def test_obstacle_closer_than_stop_distance_ahead_stops_at_once():
    follower = Follower(FollowerConfig(stop_clearance_m=0.3))
    run(follower, 3.0, range_m=3.0)
    assert follower.command(3.0).v_mps > 0.3
    # A chair leg 0.25 m in front of the bumper (the base's radius is 0.17 m).
    cmds = run(follower, 1.0, range_m=3.0, bearing_deg=20.0, obstacles=[(0.42, 0.0)], t0=3.0)
    assert cmds[0].v_mps == 0.0 and cmds[0].state == "blocked"
    assert all(c.v_mps <= 0.0 for c in cmds)
    assert cmds[-1].w_rps > 0  # still turning toward the person, in place


def test_obstacle_slows_before_the_stop_distance():
    free = run(Follower(), 4.0, range_m=3.0)[-1].v_mps
    near = run(Follower(), 4.0, range_m=3.0, obstacles=[(0.17 + 0.45, 0.0)])[-1].v_mps
    assert 0.0 < near < free


def test_obstacle_beside_the_path_does_not_stop_but_steers_away():
    follower = Follower()
    cmds = run(follower, 3.0, range_m=3.0, obstacles=[(0.25, 0.30)])  # left, outside the path
    assert cmds[-1].v_mps > 0.2
    assert cmds[-1].w_rps < 0  # pushed clockwise, away from the left


def test_blind_without_scans_does_not_drive_forward():
    follower = Follower(FollowerConfig(scan_max_age_s=0.5))
    for k in range(30):
        t = 0.1 * (k + 1)
        follower.on_person(fix(t, 15.0, 3.0))
        command = follower.command(t)
    assert command.v_mps == 0.0 and command.w_rps > 0
    no_laser = Follower(FollowerConfig(require_scan=False))
    for k in range(30):
        t = 0.1 * (k + 1)
        no_laser.on_person(fix(t, 0.0, 3.0))
        command = no_laser.command(t)
    assert command.v_mps > 0.3


def test_free_travel_of_a_round_base():
    assert free_travel_m([1.0], [0.0], 0.17) == pytest.approx(0.83)
    # A point 0.1 m to the side meets the disc's rim sqrt(0.17^2 - 0.1^2) ahead of centre.
    assert free_travel_m([1.0], [0.1], 0.17) == pytest.approx(1.0 - math.sqrt(0.17 ** 2 - 0.01))
    assert free_travel_m([1.0, -0.5], [0.2, 0.0], 0.17) == math.inf
    assert free_travel_m([0.1], [0.0], 0.17) == 0.0


def test_replay_gives_the_same_commands():
    def session():
        follower = Follower()
        rng = np.random.default_rng(4)
        out = []
        for k in range(50):
            t = 0.1 * k
            follower.on_scan(scan(t, [(rng.uniform(0.3, 2), rng.uniform(-1, 1))]))
            follower.on_person(fix(t, rng.uniform(-30, 30), rng.uniform(0.5, 3)))
            out.append(follower.command(t))
        return out

    assert session() == session()


# ---------------------------------------------------------------- closed loop

#: A room with four standing-height places around it, visited in turn, so the person walks
#: away from the robot along every leg (the follower stays behind them).
ROUND_ROOM = """
name = "follow round"
[room]
width = 7.0
depth = 5.0
[person]
start = { x = 1.6, y = 1.2, yaw = 0 }
[robot]
start = { x = 0.6, y = 1.2, yaw = 0 }
[[furniture]]
name = "counter"
type = "kitchen_counter"
x = 5.8
y = 0.3
yaw = 90
width = 1.4
depth = 0.6
[[furniture]]
name = "fridge"
type = "refrigerator"
x = 6.6
y = 3.8
yaw = 180
width = 0.8
depth = 0.7
[[furniture]]
name = "shelf"
type = "shelf"
x = 2.6
y = 4.8
yaw = -90
width = 1.2
depth = 0.4
[[script]]
activity = "cooking"
furniture = "counter"
duration_s = 2
[[script]]
activity = "opening_fridge"
furniture = "fridge"
duration_s = 2
[[script]]
activity = "reading"
furniture = "shelf"
duration_s = 2
"""

URG_PP = {"MODL": "URG-04LX", "DMIN": "20", "DMAX": "5600", "ARES": "1024", "AMIN": "44",
          "AMAX": "725", "AFRT": "384", "SCAN": "600"}
CAMERA_PERIOD_S = 1.0 / 15.0
LASER_PERIOD_S = 0.1
#: Drive Direct (5 bytes) at 115200 baud is 0.43 ms on the wire; 1 ms covers it.
COMMAND_WIRE_S = 0.001


def follow(world, walk_speed_mps, seed=2):
    """Run the loop over the person's whole script in simulated time; per-frame records.

    The Create emulator and the Create driver run as kernel processes over a simulated
    115200-baud line (the bytes of every drive command and stream frame cross it); the
    camera and the laser are rendered and measured at their frame and sweep times.  The
    run is the same on any machine, so the bounds below are exact outcomes of seed 2.
    """
    person = Person(world, seed=seed, config=MotionConfig(walk_speed_mps=walk_speed_mps))
    install()
    kernel = Kernel()
    sim = Simulation(world, seed=seed, person=person, kernel=kernel)
    camera = CameraEmulator(sim, seed=seed)
    tracker = ColourTracker(camera.model)
    laser = UrgSensor(sim, seed=seed)
    geometry = ScanGeometry(URG_PP)
    angles = geometry.angle_rad(np.arange(44, 726))
    follower = Follower()
    records = []
    base = CreateEmulator(sim, model="create2").start()

    def loop():
        driver = CreateDriver(base.endpoint, runtime=SimRuntime(kernel))
        driver.open().start()
        first = int(math.ceil(kernel.now / CAMERA_PERIOD_S))   # the frames after set-up
        next_scan = first * CAMERA_PERIOD_S
        for k in range(first, int(person.duration_s / CAMERA_PERIOD_S) + 1):
            t = k * CAMERA_PERIOD_S
            kernel.sleep_until(t)
            follower.on_person(tracker.track(camera.render(t), t))
            if t >= next_scan:   # the sweep that ended at t, stamped at its first ray
                ranges = geometry.ranges_m(laser.measure(t - LASER_PERIOD_S)[44:726])
                first_ray_t = t - LASER_PERIOD_S + 44 * LASER_PERIOD_S / 1024
                follower.on_scan(LaserScan(t=first_ray_t, angle_min=angles[0],
                                           angle_increment=angles[1] - angles[0],
                                           time_increment=LASER_PERIOD_S / 1024,
                                           scan_time=LASER_PERIOD_S, range_min=0.02,
                                           range_max=5.6, ranges=ranges))
                next_scan += LASER_PERIOD_S
            command = follower.command(t)
            sent = base.oi.commands
            driver.drive(command.v_mps, command.w_rps)
            kernel.sleep(COMMAND_WIRE_S)     # Drive Direct's 5 bytes reach the robot
            assert base.oi.commands > sent, "the Create emulator never got the command"
            x, y, yaw = sim.robot.pose
            state = person.state(t)
            bearing = math.atan2(state.y - y, state.x - x) - yaw
            records.append(dict(t=t, walking=state.body_activity == "walking",
                                distance=math.hypot(state.x - x, state.y - y),
                                bearing=wrap(bearing),
                                bumped=any(sim.robot.bumps), state=command.state))
        driver.close()

    kernel.spawn(loop, "follower-loop", ORDER["agent"])
    try:
        kernel.run(until_s=person.duration_s + 1.0)
    finally:
        kernel.close()
    return records


def in_band_fraction(records):
    walking = [r for r in records if r["walking"]]
    good = [r for r in walking
            if abs(r["distance"] - 1.0) <= 0.4 and abs(r["bearing"]) <= math.radians(15)]
    return len(good) / len(walking), len(walking)


def test_closed_loop_follower_keeps_the_walking_person_in_band():
    # The Create tops out at 0.5 m/s; the person walks at 0.35-0.45 m/s so it can keep up.
    records = follow(World.loads(ROUND_ROOM), walk_speed_mps=(0.35, 0.45))
    fraction, walking_frames = in_band_fraction(records)
    assert walking_frames * CAMERA_PERIOD_S > 15.0, "the script should walk for a while"
    assert fraction >= 0.90, f"in band only {fraction:.1%} of the walking time"
    assert not any(r["bumped"] for r in records), "the robot drove into something"
    assert min(r["distance"] for r in records) > 0.45  # never ran the person over either
    assert any(r["state"] == "following" for r in records)


def test_a_lost_person_is_sought_at_their_legs_in_the_scan():
    """The camera lost them; the laser shows legs 1 m beyond the last sighting: the seek
    goal moves onto the legs, so the robot heads there and not to the stale sighting."""
    follower = Follower(FollowerConfig(lost_after_s=1.0))
    follower.on_pose(0.0, 0.0, 0.0)
    follower.on_scan(scan(0.1))
    follower.on_person(PersonFix(t=0.1, bearing_rad=0.0, range_m=2.0, confidence=0.9,
                                 x=2.0, y=0.0))
    follower.command(0.1)
    t = 1.6   # lost for 1.5 s; legs now at (2.0, 1.0) in the map = robot frame here
    follower.on_pose(0.0, 0.0, 0.0)
    follower.on_scan(scan(t, obstacles=[(2.0, 0.95), (2.0, 1.05)]))
    command = follower.command(t)
    assert command.state == "seeking"
    assert command.w_rps > 0          # turning left, toward the legs at +y
    assert follower._last_seen == pytest.approx((2.0, 1.0), abs=0.1)


def test_never_seen_with_a_pose_turns_round_to_look():
    follower = Follower()
    follower.on_pose(0.0, 0.0, 0.0)
    follower.on_scan(scan(0.1))
    follower.command(0.1)
    command = follower.command(0.6)
    assert command.state == "scanning" and command.v_mps == 0.0 and command.w_rps > 0


def test_never_seen_the_robot_turns_toward_legs_in_the_scan():
    """The person stands 1.2 m away, 60° to the right: out of the camera's view, in the
    laser's.  The robot turns clockwise toward them, not the default way round; a mapped
    wall's leg-sized corner does not count."""
    legs = [(0.6, -1.0 + d) for d in np.linspace(-0.06, 0.06, 9)]
    follower = Follower()
    follower.on_pose(0.0, 0.0, 0.0)
    follower.on_scan(scan(0.1, legs))
    follower.command(0.1)
    command = follower.command(0.6)
    assert command.state == "searching" and command.v_mps == 0.0 and command.w_rps < 0
    walled = Follower(wall_at=lambda x, y: True)
    walled.on_pose(0.0, 0.0, 0.0)
    walled.on_scan(scan(0.1, legs))
    walled.command(0.1)
    assert walled.command(0.6).w_rps > 0


def _seen_walking_along_x(follower):
    """One second of fixes of a person walking along +x from x = 1 to 1.9 (map = robot
    frame, robot at the origin); the last at t = 1.0."""
    for k in range(10):
        t = 0.1 * (k + 1)
        follower.on_pose(0.0, 0.0, 0.0)
        follower.on_scan(scan(t))
        follower.on_person(PersonFix(t=t, bearing_rad=0.0, range_m=1.0 + 0.1 * k,
                                     confidence=0.9, x=1.0 + 0.1 * k, y=0.0))
        follower.command(t)


def test_not_found_where_last_seen_the_robot_presses_on_along_their_way():
    """Seen walking along +x, lost at x = 2: after the search turn the goal moves on 1.5 m
    along +x, and the robot seeks it (through the door they were heading for)."""
    follower = Follower(FollowerConfig(lost_after_s=1.0, press_on_m=1.5))
    _seen_walking_along_x(follower)
    x, yaw, t = 0.0, 0.0, 1.0
    goals = []
    for k in range(600):
        t += 0.1
        follower.on_pose(x, 0.0, yaw)
        follower.on_scan(scan(t))
        command = follower.command(t)
        x += command.v_mps * 0.1 * math.cos(yaw)
        yaw += command.w_rps * 0.1
        goals.append(follower._last_seen[0])
    assert max(goals) >= min(goals) + 1.4    # the goal moved on along +x
    assert x > 2.5                           # and the robot went after it


def test_out_of_view_the_seek_goal_follows_the_wearer_dead_reckoning():
    """Lost at (2, 0) walking along +x; the waist node's dead reckoning says they turned
    left and walked on to (3, 2): the goal goes with it, and stays there once they stop
    (no lead along the stale heading) until a search there has failed."""
    from actimap.host.perception.wearer import WearerEstimate

    follower = Follower(FollowerConfig(lost_after_s=1.0))
    _seen_walking_along_x(follower)
    fix_t = 1.0
    track = [(2.0 + 0.1 * k, 0.2 * k) for k in range(11)]     # to (3, 2)
    x, y, yaw, t, closest = 0.0, 0.0, 0.0, 1.0, math.inf
    for k in range(200):
        t += 0.1
        wx, wy = track[min(k, len(track) - 1)]
        follower.on_pose(x, y, yaw)
        follower.on_wearer(WearerEstimate(t, wx, wy, k < len(track), math.atan2(2, 1),
                                          math.hypot(wx - 2.0, wy), fix_t))
        follower.on_scan(scan(t))
        command = follower.command(t)
        x += command.v_mps * 0.1 * math.cos(yaw)
        y += command.v_mps * 0.1 * math.sin(yaw)
        yaw += command.w_rps * 0.1
        if k == 5:
            assert follower._last_seen == pytest.approx(track[5])
        if k == len(track) + 5:
            assert follower._last_seen == pytest.approx((3.0, 2.0))
        closest = min(closest, math.hypot(x - 3.0, y - 2.0))
    assert closest <= 0.6          # the robot got to where they stopped


def test_a_leg_sized_cluster_on_a_mapped_wall_is_not_the_person():
    """The same legs as above, but the map holds a wall there (a door jamb seen end-on):
    the goal stays at the last sighting."""
    follower = Follower(FollowerConfig(lost_after_s=1.0), wall_at=lambda x, y: y > 0.8)
    follower.on_pose(0.0, 0.0, 0.0)
    follower.on_scan(scan(0.1))
    follower.on_person(PersonFix(t=0.1, bearing_rad=0.0, range_m=2.0, confidence=0.9,
                                 x=2.0, y=0.0))
    follower.command(0.1)
    follower.on_pose(0.0, 0.0, 0.0)
    follower.on_scan(scan(1.6, obstacles=[(2.0, 0.95), (2.0, 1.05)]))
    follower.command(1.6)
    assert follower._last_seen == pytest.approx((2.0, 0.0), abs=0.1)


def _drive_lost(follower, t, seconds, wall_points=(), x=0.0, y=0.0, yaw=0.0):
    """Nobody in view: integrate the commands for ``seconds`` with map-frame obstacle
    points ``wall_points`` in the scans; returns the states and the final pose."""
    states = []
    for _ in range(int(round(seconds / 0.1))):
        t += 0.1
        follower.on_pose(x, y, yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        local = [(c * (px - x) + s * (py - y), -s * (px - x) + c * (py - y))
                 for px, py in wall_points]
        follower.on_scan(scan(t, local))
        command = follower.command(t)
        states.append(command.state)
        x += command.v_mps * 0.1 * math.cos(yaw)
        y += command.v_mps * 0.1 * math.sin(yaw)
        yaw += command.w_rps * 0.1
    return states, (x, y, yaw)


def _seen_standing_at(follower, px, py):
    for k in range(10):
        t = 0.1 * (k + 1)
        follower.on_pose(0.0, 0.0, 0.0)
        follower.on_scan(scan(t))
        follower.on_person(PersonFix(t=t, bearing_rad=math.atan2(py, px),
                                     range_m=math.hypot(px, py), confidence=0.9, x=px, y=py))
        follower.command(t)
    return 1.0


def test_a_goal_behind_an_obstacle_is_given_up_not_waited_on():
    """Lost behind a low cabinet 0.25 m in front of the robot (no planner): nose to it the
    robot turns out rather than stand still, and once the goal has had its time budget it
    is searched for from where the robot got to, not waited on forever (seeds 30, 32, 34,
    44 of the default world stood 'seeking' for minutes)."""
    follower = Follower(FollowerConfig(lost_after_s=1.0, seek_slack_s=5.0))
    t = _seen_standing_at(follower, 2.5, 0.0)
    cabinet = [(0.42, y) for y in np.linspace(-0.6, 0.6, 25)]
    states, _ = _drive_lost(follower, t, 40.0, cabinet)
    assert "searching" in states
    budget_s = 2.5 / (0.5 * follower.config.v_max_mps) + follower.config.seek_slack_s
    assert states.index("searching") * 0.1 <= budget_s + 2.0
    assert states[-1] in ("searching", "scanning")


def test_blocked_with_the_person_far_beyond_the_robot_goes_round_by_the_plan():
    """A table leg 0.25 m ahead, the person 4 m beyond it: the chase only turns the robot
    toward them, which it already faces, so it would stand there; blocked for
    ``detour_after_s`` it takes the planner's path round (here, off to the left)."""
    goals = []

    def planner(start, goal):
        goals.append(goal)
        return [start, (start[0] + 0.3, start[1] + 0.6), (start[0] + 1.0, start[1] + 1.0), goal]

    follower = Follower(FollowerConfig(detour_after_s=2.0), planner=planner)
    follower.on_pose(0.0, 0.0, 0.0)
    cmds = []
    for k in range(40):
        t = (k + 1) * 0.1
        follower.on_scan(scan(t, [(0.42, 0.0)]))
        follower.on_person(PersonFix(t=t, bearing_rad=0.0, range_m=4.0, confidence=0.9,
                                     x=4.0, y=0.0))
        cmds.append(follower.command(t))
    assert all(c.state == "blocked" and abs(c.w_rps) < 1e-9 for c in cmds[:19])
    assert all(c.state == "detouring" for c in cmds[20:]) and cmds[-1].w_rps > 0.5
    assert all(c.v_mps <= 0.0 for c in cmds)       # nose to the leg: it turns out first
    assert goals and goals[0] == (4.0, 0.0)
    # Without a planner there is no way round to take: blocked, facing them, as before.
    plain = Follower(FollowerConfig(detour_after_s=2.0))
    plain.on_pose(0.0, 0.0, 0.0)
    for k in range(40):
        t = (k + 1) * 0.1
        plain.on_scan(scan(t, [(0.42, 0.0)]))
        plain.on_person(PersonFix(t=t, bearing_rad=0.0, range_m=4.0, confidence=0.9,
                                  x=4.0, y=0.0))
        assert plain.command(t).state == "blocked"


def test_a_plan_that_stops_short_of_the_goal_means_search_from_here():
    """The planner's path ends a cell from the robot (the goal lies beyond what it can
    reach): the robot is as close as it gets and searches at once."""
    follower = Follower(FollowerConfig(lost_after_s=1.0), planner=lambda start, goal: [start, (start[0] + 0.1, start[1])])
    t = _seen_standing_at(follower, 2.5, 0.0)
    states, _ = _drive_lost(follower, t, 3.0)
    lost = states[states.index("searching"):]
    assert "following" not in lost and "seeking" not in lost and len(lost) >= 15


def test_when_search_fails_the_robot_goes_where_the_map_gives_a_line_of_sight():
    """Not found where last seen, no way on: the follower asks for a viewpoint of the
    person's last position and drives there to look again; each spot is tried once."""
    asked = []

    def viewpoint(start, person, tried, approach):
        asked.append((person, tried))
        return (0.0, 2.0) if not tried else None

    follower = Follower(FollowerConfig(lost_after_s=1.0), viewpoint=viewpoint)
    t = _seen_standing_at(follower, 1.2, 0.0)
    states, (x, y, _) = _drive_lost(follower, t, 60.0)
    assert asked[0] == ((1.2, 0.0), ()) and asked[-1][1] == ((0.0, 2.0),)
    assert math.hypot(x, y - 2.0) <= follower.config.seek_reach_m + 0.1
    assert states[-1] == "scanning"


def test_stopped_out_of_view_the_robot_faces_them_then_looks_from_elsewhere():
    """The waist node's dead reckoning says the person walked on out of view and stopped at
    (0, -2), behind the robot's right shoulder: it turns to face that point and, still not
    seeing them, goes to a viewpoint away from where it stands (not a full search turn)."""
    from actimap.host.perception.wearer import WearerEstimate

    asked = []

    def viewpoint(start, person, tried, approach):
        asked.append((start, person, tried))
        return (1.0, -1.5)

    follower = Follower(FollowerConfig(lost_after_s=1.0), viewpoint=viewpoint)
    t = _seen_standing_at(follower, 1.2, 0.0)
    follower.on_wearer(WearerEstimate(t=t, x=0.0, y=-2.0, walking=False, heading_rad=0.0,
                                      walked_m=2.5, fix_t=t))
    states, (x, y, _) = _drive_lost(follower, t, 20.0)
    first = states.index("searching")
    assert "seeking" in states[first:]
    turn_s = 0.1 * (states.index("seeking", first) - first)
    assert turn_s < math.pi / follower.config.search_w_rps      # faced them: less than half a turn
    start, person, tried = asked[0]
    assert person == (0.0, -2.0) and tried == (start,)
    assert math.hypot(x - 1.0, y + 1.5) <= follower.config.seek_reach_m + 0.1
