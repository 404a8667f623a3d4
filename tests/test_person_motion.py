"""The simulated person: planned day, ground truth, and physically sane sensor readings."""

import math

import numpy as np
import pytest

from actimap.host.errors import InputError
from actimap.tools.emulators.motion import EARTH_FIELD_NED_GAUSS, G_MPS2, MotionConfig
from actimap.tools.emulators.person import BODY_RADIUS_M, TICK_S, Person
from actimap.tools.emulators.world import WORLDS_DIR, World
from actimap.vocabulary import BODY_ACTIVITIES, DAILY_ACTIVITIES

LEVEL = MotionConfig(mount_angle_deg=0.0)   # sensors mounted square: axes = body axes


@pytest.fixture(scope="module")
def apartment():
    return World.default()


@pytest.fixture(scope="module")
def person(apartment):
    return Person(apartment, seed=3)


@pytest.fixture(scope="module")
def level_person(apartment):
    return Person(apartment, seed=5, config=LEVEL)


def step_of(person, activity, nth=0):
    return [s for s in person.steps if s.activity == activity][nth]


def still_window(step, seconds=2.0):
    """Times in the middle of an activity hold."""
    mid = (step.t_start + step.t_end) / 2
    return mid - seconds / 2 + np.arange(int(seconds * 50)) * 0.02


# ------------------------------------------------------------------ plan and ground truth

def test_steps_follow_the_script_with_ordered_times(person, apartment):
    assert [s.activity for s in person.steps] == [s.activity for s in apartment.script]
    previous_leave = 0.0
    for truth, step in zip(person.steps, apartment.script):
        assert truth.furniture_index == step.furniture_index
        assert truth.furniture_type == apartment.furniture[step.furniture_index].type
        assert previous_leave <= truth.t_depart <= truth.t_arrive <= truth.t_start
        assert truth.t_end - truth.t_start == pytest.approx(step.duration_s)
        assert truth.t_end <= truth.t_leave
        previous_leave = truth.t_leave
    assert person.duration_s == pytest.approx(person.steps[-1].t_leave)


def test_state_and_labels_during_each_activity(person):
    posture_label = {"lying": "lying", "using_sink": "standing", "opening_fridge": "standing",
                     "eating": "sitting", "sitting_on_sofa": "sitting"}
    for truth in person.steps:
        mid = (truth.t_start + truth.t_end) / 2
        state = person.state(mid)
        assert state.daily_activity == truth.activity
        assert state.step_index == truth.index and state.furniture_index == truth.furniture_index
        assert state.body_activity == posture_label[truth.activity]
        assert (state.x, state.y) == pytest.approx(truth.place, abs=0.05)
        walking = person.state((truth.t_depart + truth.t_arrive) / 2)
        if truth.t_arrive - truth.t_depart > 3:
            assert walking.daily_activity is None


def test_places_are_on_seats_and_in_front_of_the_rest(person, apartment):
    for truth in person.steps:
        item = apartment.furniture[truth.furniture_index]
        on = bool(item.contains(np.array([truth.place]))[0])
        if truth.activity in ("lying", "sitting_on_sofa"):
            assert on, truth
        else:
            assert not on, truth
            # in front of the front side, close to it
            front = np.array(item.front_point(0.0))
            facing = np.array([math.cos(item.yaw), math.sin(item.yaw)])
            ahead = float((np.array(truth.place) - front) @ facing)
            assert 0.2 < ahead < 0.6, truth


def test_body_segments_cover_the_day_with_transitions(person):
    segs = person.body_segments
    assert segs[0].t0 == 0.0
    for a, b in zip(segs, segs[1:]):
        assert a.t1 == pytest.approx(b.t0) and a.label != b.label
    assert {s.label for s in segs} == set(BODY_ACTIVITIES)
    sit_downs = [s for s in segs if s.label == "stand_to_sit"]
    assert sit_downs and all(1.6 < s.t1 - s.t0 < 2.5 for s in sit_downs)
    # lying needs sitting down first, then lying down; getting up the reverse
    lying = step_of(person, "lying")
    labels = person.body_activities(np.linspace(lying.t_arrive, lying.t_leave, 400, endpoint=False))
    order = [labels[0]] + [b for a, b in zip(labels, labels[1:]) if a != b]
    assert order == ["stand_to_sit", "sitting", "lying", "sitting", "sit_to_stand"]


def test_walking_paths_never_cross_walls_or_furniture():
    for path in sorted(WORLDS_DIR.glob("*.toml")):
        world = World.load(path)
        for seed in (0, 1):
            person = Person(world, seed=seed)
            walks = person.walks()
            assert walks, path
            for t0, t1, walk in walks:
                xy = walk.positions(np.arange(0.0, walk.duration, 0.02))
                clear = world.clearance(xy, body="person")
                assert clear.min() >= BODY_RADIUS_M, (path.name, seed, t0, clear.min())
                # the body channels follow the same path (gait sway of a few cm only)
                body = person.channels(np.arange(t0, t1, 0.05))[:, :2]
                assert np.abs(body - walk.positions(np.arange(t0, t1, 0.05) - t0)).max() < 0.05


def test_unreachable_furniture_is_an_input_error():
    world = World.from_dict({
        "room": {"width": 4.0, "depth": 3.0, "walls": [[[2.0, 0.0], [2.0, 3.0]]]},
        "furniture": [{"name": "sink", "type": "bath_sink", "x": 3.0, "y": 1.5, "yaw": 0,
                       "width": 0.6, "depth": 0.5}],
        "script": [{"activity": "using_sink", "furniture": "sink", "duration_s": 5}],
        "person": {"start": {"x": 1.0, "y": 1.5}}, "robot": {"start": {"x": 1.0, "y": 0.5}},
    }, source="walled.toml")
    with pytest.raises(InputError, match=r"walled.toml: script\[0\]: no walking path to 'sink'"):
        Person(world)


def test_random_subjects_cover_every_daily_activity():
    subject = Person.random_subject(11, steps=10)
    assert {s.activity for s in subject.steps} == set(DAILY_ACTIVITIES)
    other = Person.random_subject(12, steps=10)
    assert [s.activity for s in other.steps] != [s.activity for s in subject.steps]
    assert subject.subject != other.subject


# ------------------------------------------------------------------ sensors at rest

def test_gravity_at_rest_follows_the_posture(level_person):
    p = level_person
    cases = {  # activity -> (location, body axis carrying gravity, its sign in specific force)
        "using_sink": [("waist", 2, -1), ("thigh", 2, -1)],      # standing: along body z
        "eating": [("waist", 2, -1), ("thigh", 0, +1)],          # sitting: thigh horizontal
        "lying": [("waist", 0, +1), ("thigh", 0, +1)],           # lying: a horizontal axis
    }
    for activity, checks in cases.items():
        times = still_window(step_of(p, activity))
        for location, axis, sign in checks:
            accel = p.imu_at(times, location).accel_mps2.mean(axis=0)
            assert np.linalg.norm(accel) == pytest.approx(G_MPS2, abs=0.12), (activity, location)
            assert sign * accel[axis] > 0.97 * G_MPS2, (activity, location, accel)


def test_at_rest_norm_is_g_with_tilted_mounts_too(person):
    for activity in ("using_sink", "lying", "sitting_on_sofa"):
        times = still_window(step_of(person, activity))
        for location in ("waist", "thigh"):
            accel = person.imu_at(times, location).accel_mps2.mean(axis=0)
            assert np.linalg.norm(accel) == pytest.approx(G_MPS2, abs=0.12)


def test_sofa_is_reclined_and_chair_upright(apartment):
    for seed in range(4):
        p = Person(apartment, seed=seed, config=LEVEL)
        sofa = p.imu_at(still_window(step_of(p, "sitting_on_sofa")), "waist").pitch_deg.mean()
        table = p.imu_at(still_window(step_of(p, "eating")), "waist").pitch_deg.mean()
        assert sofa - table > 12.0


def test_attitude_agrees_with_the_accelerometer_at_rest(person):
    for activity in ("using_sink", "eating", "sitting_on_sofa"):
        block = person.imu_at(still_window(step_of(person, activity)), "waist")
        f = block.accel_mps2.mean(axis=0)
        pitch = math.degrees(math.asin(f[0] / np.linalg.norm(f)))
        roll = math.degrees(math.atan2(-f[1], -f[2]))
        assert block.pitch_deg.mean() == pytest.approx(pitch, abs=1.0)
        assert block.roll_deg.mean() == pytest.approx(roll, abs=1.0)
        assert np.abs(block.gyro_rps.mean(axis=0)).max() < 0.1    # postural sway only
        field = np.linalg.norm(block.mag_gauss, axis=1).mean()
        assert field == pytest.approx(np.linalg.norm(EARTH_FIELD_NED_GAUSS), abs=0.01)


def test_yaw_follows_the_heading(level_person):
    """Standing at the sink (facing north) the waist yaw reads ~0; the fridge faces north too."""
    step = step_of(level_person, "using_sink")
    yaw = level_person.imu_at(still_window(step), "waist").yaw_deg.mean()
    assert abs(yaw) < 6.0
    state = level_person.state((step.t_start + step.t_end) / 2)
    assert state.yaw == pytest.approx(math.pi / 2, abs=0.1)   # map: facing +y = north


def test_adxl362_view_is_the_same_force_in_its_own_axes(level_person):
    p = level_person
    times = still_window(step_of(p, "using_sink"))
    g = p.accel_g_at(times, "waist").mean(axis=0)
    assert g == pytest.approx([0.0, 0.0, 1.0], abs=0.08)
    vn = p.imu_at(times, "waist").accel_mps2.mean(axis=0) / G_MPS2
    assert g == pytest.approx(vn * np.array([1, -1, -1]), abs=0.08)
    tick = round(times[0] / TICK_S) * TICK_S
    assert p.accel_g(tick, "waist") == pytest.approx(tuple(p.accel_g_at([tick], "waist")[0]))


# ------------------------------------------------------------------ motion

def longest_walk(person):
    return max(person.walks(), key=lambda w: w[1] - w[0])


def dominant_frequency(signal, rate_hz):
    signal = signal - signal.mean()
    spectrum = np.abs(np.fft.rfft(signal * np.hanning(len(signal))))
    freqs = np.fft.rfftfreq(len(signal), 1.0 / rate_hz)
    band = freqs > 0.5
    return freqs[band][spectrum[band].argmax()]


@pytest.mark.parametrize("band", [(1.6, 2.1), (1.2, 1.3), (2.3, 2.5)])
def test_gait_frequency_is_within_the_configured_range(apartment, band):
    p = Person(apartment, seed=7, config=MotionConfig(step_frequency_hz=band))
    t0, t1, _ = longest_walk(p)
    assert t1 - t0 > 4.0
    rate = 100.0
    times = np.arange(t0 + 1.0, t1 - 1.0, 1.0 / rate)
    vertical = p.imu_at(times, "waist").accel_mps2[:, 2]
    found = dominant_frequency(vertical, rate)
    assert band[0] - 0.15 <= found <= band[1] + 0.15
    assert found == pytest.approx(p.subject.step_hz, abs=0.15)
    assert vertical.std() > 0.8                # a real bounce, not noise


def test_no_spikes_anywhere_in_the_day(person):
    """Every movement joins the next smoothly: no impossible accelerations or rates."""
    for location, accel_limit, gyro_limit in (("waist", 2.5, 4.0), ("thigh", 2.5, 5.0),
                                              ("hand", 4.0, 12.0)):
        block = person.imu_block(0.0, int(person.duration_s * 25), 0.04, location)
        assert np.linalg.norm(block.accel_mps2, axis=1).max() < accel_limit * G_MPS2
        assert np.linalg.norm(block.gyro_rps, axis=1).max() < gyro_limit


def test_hand_gestures_move_more_than_resting(person):
    def hand_activity(activity):
        block = person.imu_at(still_window(step_of(person, activity), 10.0), "hand")
        return np.linalg.norm(block.gyro_rps, axis=1).std()
    resting = hand_activity("sitting_on_sofa")
    for activity in ("eating", "using_sink", "opening_fridge"):
        assert hand_activity(activity) > 3 * resting, activity


def test_transitions_show_on_the_thigh(level_person):
    """Sitting down tips the thigh from vertical (gravity on z) to horizontal (on x)."""
    segment = [s for s in level_person.body_segments if s.label == "stand_to_sit"][0]
    before = level_person.imu_at(np.array([segment.t0 - 0.3]), "thigh").accel_mps2[0]
    after = level_person.imu_at(np.array([segment.t1 + 0.3]), "thigh").accel_mps2[0]
    assert before[2] < -0.9 * G_MPS2 and after[0] > 0.9 * G_MPS2


# ------------------------------------------------------------------ determinism

def test_same_seed_same_readings_and_independent_of_blocking(apartment):
    a, b = Person(apartment, seed=21), Person(apartment, seed=21)
    one = a.imu_block(100.0, 200, 0.05, "hand")
    two = b.imu_block(100.0, 200, 0.05, "hand")
    np.testing.assert_array_equal(one.accel_mps2, two.accel_mps2)
    first, second = a.imu_block(100.0, 120, 0.05, "hand"), a.imu_block(106.0, 80, 0.05, "hand")
    np.testing.assert_allclose(np.concatenate([first.accel_mps2, second.accel_mps2]),
                               one.accel_mps2, atol=1e-9)
    other = Person(apartment, seed=22).imu_block(100.0, 200, 0.05, "hand")
    assert np.abs(other.accel_mps2 - one.accel_mps2).max() > 0.1


def test_single_sample_reads_the_tick_grid(person):
    t = 123.455
    reading = person.imu(t, "thigh")
    tick = round(t / TICK_S) * TICK_S
    exact = person.imu_at(np.array([tick]), "thigh")
    assert reading.accel_mps2 == pytest.approx(tuple(exact.accel_mps2[0]), abs=1e-9)
    assert reading.yaw_deg == pytest.approx(float(exact.yaw_deg[0]), abs=1e-9)
    assert len(reading.mag_gauss) == 3 and isinstance(reading.gyro_rps[0], float)


def test_floor_position_is_the_pelvis_channels(person):
    """The robot's bumpers ask the person's place without the body channels: the shortcut
    must be the very PX, PY of those channels at every kind of movement of the day."""
    from actimap.tools.emulators.motion import PX, PY

    end = person.steps[-1].t_leave
    times = np.concatenate([np.linspace(0.0, end, 3001), [s.t_depart + 0.37 for s in person.steps]])
    kinds = set()
    for t in times:
        row = person.channels(np.array([t]))[0]
        assert person.floor_xy(t) == (float(row[PX]), float(row[PY]))
        kinds.add(type(person._phases[np.searchsorted(person._starts, t, side="right") - 1]
                       .movement).__name__)
    assert {"Hold", "Walk", "Turn", "Transition"} <= kinds


# ------------------------------------------------------------------ real bodies (issue 15)

REAL = MotionConfig.real_bodies()


@pytest.fixture(scope="module")
def real_people(apartment):
    return [Person(apartment, seed=s, config=REAL) for s in range(6)]


def transitions(person):
    from actimap.tools.emulators.motion import Transition
    return [p.movement for p in person._phases if isinstance(p.movement, Transition)]


def test_the_tidy_defaults_draw_none_of_the_real_spread(person):
    sub = person.subject
    assert sub.accel_gain is None and sub.lying_side == 0.0 and sub.breathing[0] == 0.0
    for move in transitions(person):
        assert move.duration in (sub.transition_s, sub.lie_transition_s) and move.twist == 0.0


def test_real_bodies_vary_every_transition_and_lie_on_either_side(real_people):
    durations = [m.duration for p in real_people for m in transitions(p)]
    assert min(durations) < 1.5 and max(durations) > 3.5        # quick ones and slow ones
    assert len(set(np.round(durations, 6))) == len(durations)   # no two alike
    assert all(0 < abs(m.twist) <= math.radians(12) for p in real_people for m in transitions(p))
    sides = {np.sign(p.subject.lying_side) for p in real_people}
    assert sides == {-1.0, 0.0, 1.0}


def test_real_bodies_read_like_the_real_recordings_at_rest(real_people):
    """The still floor (Daphnet's quiet standing: 1 s spread 0.19-0.21 m/s², 4x the tidy
    body's) and |a| at rest off 1 g by the gain and offset errors (1.02-1.05 g)."""
    from actimap.host.recognition.features import sliding_windows
    spreads, norms = [], []
    for person in real_people:
        step = step_of(person, "lying")
        times = step.t_start + 15.0 + np.arange(200) * 0.05
        accel = person.imu_at(times, "waist").accel_mps2
        spreads.append(np.median(np.sqrt(sliding_windows(accel, 20, 5).var(axis=1).sum(axis=1))))
        norms.append(np.linalg.norm(accel, axis=1).mean() / G_MPS2)
        # In the trunk's own axes (the mounting undone): on the back its x axis points
        # up, on a side its y axis does.
        up = person.subject.mounts["waist"] @ accel.mean(axis=0)
        axis = 1 if person.subject.lying_side else 0
        assert abs(up[axis]) / np.linalg.norm(up) > 0.9, (person.seed, up)
    assert 0.17 < min(spreads) and max(spreads) < 0.23
    assert max(abs(n - 1.0) for n in norms) > 0.015 and 0.96 < min(norms) and max(norms) < 1.07
