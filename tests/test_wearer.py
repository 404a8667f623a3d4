"""Dead reckoning of the wearer from the waist node, on the synthetic person's real signals.

The person walks the apartment script; the camera "sees" them (fixes at their true map
position, with tracker-sized noise) until a moment they walk out of view; from then on only
the waist node's samples — VN-100 readings converted as the XBee driver converts them —
carry the estimate on.  The checks compare it with where the person really is.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from actimap.host.drivers.vn100 import ymr_to_si
from actimap.host.messages import ImuSample, PersonFix
from actimap.host.perception.wearer import WearerDeadReckoning
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World


def _waist(sim, t, k):
    """The waist node's sample at ``t`` as the host gets it (the XBee driver's conversion)."""
    r = sim.person.imu(t, "waist")
    attitude, accel, gyro, mag = ymr_to_si((r.yaw_deg, r.pitch_deg, r.roll_deg), r.mag_gauss,
                                           r.accel_mps2, r.gyro_rps)
    return ImuSample(t=t, node_id=1, location="waist", accel_mps2=accel, gyro_rps=gyro,
                     mag_t=mag, attitude_rad=attitude, seq=k & 0xFFFF)


def _session(seed, t0, t1, seen_until, noise_m=0.08, max_age_s=30.0):
    """Feed [t0, t1) of seed's person to a fresh dead reckoner; fixes every 0.2 s until
    ``seen_until``.  Returns (reckoner, sim, estimates {t: WearerEstimate})."""
    sim = Simulation(World.default(), seed=seed)
    rng = np.random.default_rng(seed)
    wearer = WearerDeadReckoning(max_age_s=max_age_s)
    estimates = {}
    for k in range(int(t0 / 0.05), int(t1 / 0.05)):
        t = k * 0.05
        wearer.on_imu(_waist(sim, t, k))
        if t < seen_until and k % 4 == 0:
            state = sim.person_state(t)
            dx, dy = rng.normal(0.0, noise_m, 2)
            wearer.on_fix(PersonFix(t=t, bearing_rad=0.0, range_m=1.5, confidence=0.9,
                                    x=state.x + dx, y=state.y + dy))
        estimates[round(t, 2)] = wearer.estimate(t)
    return wearer, sim, estimates


@pytest.mark.parametrize("seed", [0, 3, 7])
def test_out_of_view_the_wearer_is_carried_to_the_sink(seed):
    """Seen from the start until they leave the bed; walked to the sink unseen (about 5 m
    round two corners): the estimate ends within 0.6 m of where they stand."""
    sim = Simulation(World.default(), seed=seed)
    bed, sink = sim.person.steps[0], sim.person.steps[1]
    lost_at = bed.t_leave + 1.0
    wearer, sim, estimates = _session(seed, 0.0, sink.t_start + 3.0, seen_until=lost_at)
    assert wearer.calibrated
    end = estimates[max(estimates)]
    truth = sim.person_state(max(estimates))
    assert end is not None and end.walked_m > 2.0
    assert math.hypot(end.x - truth.x, end.y - truth.y) <= 0.6, (end, truth)
    # Not walking any more once at the sink.
    assert not end.walking


def test_standing_still_out_of_view_the_estimate_stays_put():
    """Lost while lying in bed: nothing walks, so the estimate does not wander."""
    sim = Simulation(World.default(), seed=1)
    bed = sim.person.steps[0]
    wearer, _, estimates = _session(1, 0.0, bed.t_end - 5.0, seen_until=bed.t_start + 5.0,
                                    max_age_s=120.0)
    end = estimates[max(estimates)]
    assert end is not None and end.walked_m < 0.3


def test_uncalibrated_gives_no_estimate_and_stale_ones_expire():
    wearer = WearerDeadReckoning(max_age_s=10.0)
    wearer.on_fix(PersonFix(t=0.0, bearing_rad=0.0, range_m=1.0, confidence=0.9, x=1.0, y=1.0))
    assert wearer.estimate(0.5) is None            # never saw them walk: no heading offset
    reckoner, _, estimates = _session(0, 0.0, 40.0, seen_until=30.0)
    assert estimates[35.0] is not None
    assert reckoner.estimate(30.0 + reckoner.max_age_s + 1.0) is None


def test_samples_without_attitude_do_not_move_the_estimate():
    """Samples with no attitude (``accel_only``: the VN-100 is booting, only the ADXL362
    speaks) keep the gait detector fed but cannot steer."""
    wearer, sim, _ = _session(0, 0.0, 20.0, seen_until=20.0, max_age_s=1e6)
    assert wearer.calibrated
    before = wearer.estimate(20.0)
    walk_t = next(t0 for t0, t1, _ in sim.person.walks() if t1 - t0 > 3.0 and t0 > 20.0)
    k0 = int(walk_t / 0.05) + 10
    for k in range(k0, k0 + 40):
        wearer.on_imu(replace(_waist(sim, k * 0.05, k), attitude_rad=(0.0, 0.0, 0.0),
                              gyro_rps=(0.0, 0.0, 0.0), accel_only=True))
    after = wearer.estimate(k0 * 0.05 + 2.0)
    assert (after.x, after.y) == (before.x, before.y)
    assert after.walking   # the gait is seen all the same


def _gait_sample(t, yaw_rad, walking=True):
    """A waist sample: level, yaw as given, the vertical bounce of a 1.8 Hz gait."""
    bounce = 2.5 * math.sin(2 * math.pi * 1.8 * t) if walking else 0.0
    return ImuSample(t=t, node_id=1, location="waist", accel_mps2=(0.0, 0.0, 9.81 + bounce),
                     gyro_rps=(0.0, 0.0, 0.0), mag_t=(0.0, 0.0, 0.0),
                     attitude_rad=(0.0, 0.0, yaw_rad))


def _through_the_door(walls_at):
    """Calibrated walking east (yaw 0 = map +x), then out of view walking north 2 m from
    (2.55, 1.0) through a 0.5 m door in a wall at y = 2 — with the yaw reading 20° off
    (a steel door frame bends the field).  Returns the final estimate."""
    wearer = WearerDeadReckoning(walls_at=walls_at)
    t = 0.0
    for k in range(60):                              # 3 s east at 1 m/s, seen
        t = k * 0.05
        wearer.on_imu(_gait_sample(t, 0.0))
        if k % 4 == 0:
            wearer.on_fix(PersonFix(t=t, bearing_rad=0.0, range_m=1.0, confidence=0.9,
                                    x=-0.45 + t, y=1.0))
    wearer.on_fix(PersonFix(t=t, bearing_rad=0.0, range_m=1.0, confidence=0.9, x=2.55, y=1.0))
    for k in range(1, 41):                           # 2 s north, unseen
        wearer.on_imu(_gait_sample(t + 0.05 * k, math.radians(90 + 20)))
    return wearer.estimate(t + 2.0)


def test_the_estimate_finds_the_door_instead_of_walking_through_the_wall():
    from test_planner import _room_with_door
    from actimap.host.mapping.walls import near_walls

    grid = _room_with_door(door=(2.3, 2.8))
    with_walls = _through_the_door(lambda xs, ys: near_walls(grid, xs, ys))
    blind = _through_the_door(None)
    assert blind.x < 2.0                 # the bent heading alone passes west of the door
    assert with_walls.y > 2.3            # through the door and on, not stuck at the wall
    assert with_walls.x > 2.15           # the cloud kept to the door's column
