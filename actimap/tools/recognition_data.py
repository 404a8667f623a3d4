"""Synthetic subjects for the recogniser: recordings, window tables and sample streams.

Training and evaluation both draw subjects from the emulator's motion synthesis
(``Person.random_subject``: random scripts in the household world, per-seed body size,
gait, mounting angles and sensor biases), convert the VN-100 readings to REP-103 SI with
the recogniser's own conversion, and either cut them into the windows the models learn
from (``window_table``) or replay them sample by sample as the radio would deliver them
(``sample_stream``).
"""

from collections.abc import Collection, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from actimap.host.messages import ImuSample
from actimap.host.recognition.features import (
    body_features,
    hand_features,
    hand_frame_vectors,
    sliding_windows,
)
from actimap.host.recognition.frames import vn100_to_rep103
from actimap.host.recognition.recognizer import SAMPLE_PERIOD_S
from actimap.host.recognition.vocabulary import DEFAULT_NODE_LOCATIONS
from actimap.tools.emulators.motion import MotionConfig
from actimap.tools.emulators.person import Person
from actimap.vocabulary import LOCATIONS

WINDOW = 20  # samples: 1 s at 20 Hz
HOP = 5  # samples: 0.25 s
NODE_IDS = {loc: node for node, loc in DEFAULT_NODE_LOCATIONS.items()}


@dataclass
class Recording:
    """One synthetic subject at 20 Hz: times (n,), REP-103 accel/gyro per location, truth."""

    seed: int
    t: np.ndarray
    accel: dict
    gyro: dict
    body: np.ndarray
    daily: np.ndarray


#: The bodies a subject can be drawn with: the paper's tidy ones (the emulated rig's
#: person) or the spread of real wearers (``MotionConfig.real_bodies``).
BODIES = {"tidy": MotionConfig(), "real": MotionConfig.real_bodies()}


def record_subject(
    seed: int, steps: int = 12, duration_s: tuple[float, float] = (20.0, 90.0), bodies: str = "tidy"
) -> Recording:
    """Synthesise one random subject's day (see ``Person.random_subject``) with
    ``bodies`` (a ``BODIES`` key)."""
    return record_person(
        Person.random_subject(seed, steps=steps, duration_s=duration_s, config=BODIES[bodies])
    )


def record_person(person: Person, tail_s: float = 0.0) -> Recording:
    """A ``Person``'s whole day (plus ``tail_s`` of standing after it) at 20 Hz."""
    n = int((person.duration_s + tail_s) / SAMPLE_PERIOD_S)
    accel, gyro = {}, {}
    for loc in LOCATIONS:
        block = person.imu_block(0.0, n, SAMPLE_PERIOD_S, loc)
        accel[loc], gyro[loc], _ = vn100_to_rep103(block.accel_mps2, block.gyro_rps)
    t = np.arange(n) * SAMPLE_PERIOD_S
    return Recording(
        person.seed, t, accel, gyro, person.body_activities(t), person.daily_activities(t)
    )


def rotate_recording(rec: Recording, rng: np.random.Generator, max_deg: float = 15.0) -> Recording:
    """A copy of ``rec`` with every sensor turned by its own random small rotation.

    A rigid turn of a sensor on the body rotates its accelerometer and gyro readings alike,
    so this is the same recording from a differently mounted node: training copies that
    cover the mounting angles (±15° per axis) more densely than a few subjects do.
    """
    accel, gyro = {}, {}
    for loc in LOCATIONS:
        r = rotation_matrix(*np.radians(rng.uniform(-max_deg, max_deg, 3)))
        accel[loc] = rec.accel[loc] @ r.T
        gyro[loc] = rec.gyro[loc] @ r.T
    return Recording(rec.seed, rec.t, accel, gyro, rec.body, rec.daily)


def rotation_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (3, 3), radians."""
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def node_asleep(
    accel: np.ndarray,
    inactivity_s: float = 10.0,
    inactivity_mps2: float = 1.47,
    activity_mps2: float = 2.45,
) -> np.ndarray:
    """Which samples (n,) a power-managed node does not send: it sleeps once its
    acceleration has stayed within ``inactivity_mps2`` of a reference for ``inactivity_s``
    and wakes when it leaves the reference by ``activity_mps2`` (the ADXL362's referenced
    inactivity/activity detection; defaults 150 mg and 250 mg as ``NodeConfig``).
    """
    a = np.asarray(accel, float)
    asleep = np.zeros(len(a), bool)
    need = int(round(inactivity_s / SAMPLE_PERIOD_S))
    ref, still, sleeping = a[0], 0, False
    for k in range(len(a)):
        dev = np.abs(a[k] - ref).max()
        if sleeping:
            if dev > activity_mps2:
                sleeping, ref, still = False, a[k], 0
            else:
                asleep[k] = True
                continue
        if dev > inactivity_mps2:
            ref, still = a[k], 0
        else:
            still += 1
            if still >= need:
                sleeping = True
    return asleep


def window_table(rec: Recording) -> dict[str, Any]:
    """Per-window arrays of a recording, windows of WINDOW samples every HOP.

    ``end`` is each window's end time (the time of its last sample plus one period, as the
    online recogniser's grid), labels are the truth at the window's centre.
    """
    n_win = (len(rec.t) - WINDOW) // HOP + 1
    first = np.arange(n_win) * HOP
    centre = first + WINDOW // 2
    out = {
        "end": rec.t[first + WINDOW - 1] + SAMPLE_PERIOD_S,
        "body": rec.body[centre],
        "daily": rec.daily[centre],
    }
    for loc in ("waist", "thigh"):
        out[loc] = body_features(sliding_windows(rec.accel[loc], WINDOW, HOP))
    a = sliding_windows(rec.accel["hand"], WINDOW, HOP)
    g = sliding_windows(rec.gyro["hand"], WINDOW, HOP)
    out["hand"] = hand_features(a, g)
    out["hand_vectors"] = hand_frame_vectors(a, g)
    return out


def samples_at(rec: Recording, k: int, locations: Collection[str] = LOCATIONS) -> list[ImuSample]:
    """The nodes' ImuSample records of sample index ``k``."""
    t = float(rec.t[k])
    return [
        ImuSample(
            t=t,
            node_id=NODE_IDS[loc],
            location=loc,
            accel_mps2=tuple(rec.accel[loc][k]),
            gyro_rps=tuple(rec.gyro[loc][k]),
            mag_t=(0.0, 0.0, 0.0),
            attitude_rad=(0.0, 0.0, 0.0),
            seq=k & 0xFFFF,
            node_t_ms=int(round(t * 1000)),
        )
        for loc in locations
    ]


def sample_stream(rec: Recording) -> Iterator[ImuSample]:
    """ImuSample records in arrival order (the three nodes interleaved), as the driver gives."""
    for k in range(len(rec.t)):
        yield from samples_at(rec, k)
