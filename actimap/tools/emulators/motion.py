"""Body kinematics of the simulated person, and what the worn sensors read from it.

The person's body is reduced to a handful of *channels* — pelvis position and heading on
the floor, pelvis height, trunk pitch and roll, right-thigh pitch, and the right hand's
position and orientation relative to the shoulder — each a smooth function of world time.
Movements (:class:`Hold`, :class:`Turn`, :class:`Transition`, :class:`Walk`) produce those
channels for one stretch of the timeline; :mod:`tools.emulators.person` strings them
together.  :func:`sensor_readings` turns channels into VN-100 readings at the waist, the
thigh and the right hand by differentiating each sensor's position and orientation
numerically, so the accelerometer, the gyro, the magnetometer and the attitude always agree
with one body motion.

VN-100 conventions: NED body frame (worn upright, a sensor's x points forward, y to the
wearer's right, z down), yaw/pitch/roll in degrees (3-2-1, yaw from magnetic north),
specific force in m/s² (at rest upright: z = -9.81), rates in rad/s, field in gauss.
Angles inside this module are radians.
"""

from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.geometry import wrap_degrees, wrap_mod
from actimap.vocabulary import LOCATIONS

G_MPS2 = 9.80665
#: Earth's field in NED near the paper's lab (Stillwater, Oklahoma: about 0.24 G horizontal,
#: 0.43 G down); declination is taken as zero, so magnetic and map north agree.
EARTH_FIELD_NED_GAUSS = np.array([0.24, 0.0, 0.43])

# Channel columns of a (n, 13) channel array.
PX, PY, YAW, HIP_Z, TRUNK_PITCH, TRUNK_ROLL, THIGH_PITCH = range(7)
HAND = slice(7, 13)  # hand x, y, z (m, trunk frame, from the right shoulder), yaw, pitch, roll
N_CHANNELS = 13

#: Step used to differentiate sensor positions and orientations (s); small against the
#: fastest motion (typing at ~8 Hz) and large against float round-off.
DIFF_STEP_S = 0.004

ImuReading = namedtuple("ImuReading", "yaw_deg pitch_deg roll_deg mag_gauss accel_mps2 gyro_rps")
ImuBlock = namedtuple("ImuBlock", "t yaw_deg pitch_deg roll_deg mag_gauss accel_mps2 gyro_rps")


@dataclass(frozen=True)
class MotionConfig:
    """Ranges per-subject parameters are drawn from, and the sensors' noise levels.

    The defaults are the paper's tidy body (smooth 2 s transitions, sensors worn square,
    a quiet still posture); the emulated rig's person uses them.  ``real_bodies()`` is the
    spread real wearers show, fitted to real recordings (docs/recognition-data.md): the
    recogniser is trained and checked on it.  The fields after ``adxl_offset_g`` are
    neutral by default (no draw changes what the defaults give).
    """

    step_frequency_hz: tuple[float, float] = (1.6, 2.1)
    walk_speed_mps: tuple[float, float] = (0.9, 1.35)
    body_height_m: tuple[float, float] = (1.55, 1.90)
    vertical_bob_m: tuple[float, float] = (0.015, 0.025)  # pelvis amplitude at the step frequency
    mount_angle_deg: float = 15.0  # each axis, uniform ±
    transition_s: tuple[float, float] = (1.7, 2.4)  # stand-to-sit, sit-to-stand
    lie_transition_s: tuple[float, float] = (2.5, 3.5)  # sitting <-> lying
    sofa_recline_deg: tuple[float, float] = (20.0, 35.0)  # trunk leaning back on a sofa
    chair_lean_deg: tuple[float, float] = (-8.0, 4.0)  # trunk on an upright chair (+ = back)
    gesture_speed: tuple[float, float] = (0.8, 1.25)  # multiplies every gesture's tempo
    accel_noise_mps2: float = 0.02
    gyro_noise_rps: float = 0.002
    mag_noise_gauss: float = 0.002
    attitude_noise_deg: float = 0.05
    accel_bias_mps2: float = 0.05
    gyro_bias_rps: float = 0.003
    adxl_noise_g: float = 0.001
    adxl_offset_g: float = 0.03
    accel_scale_error: tuple[float, float] = (0.0, 0.0)  # per sensor and axis: gain 1 + error
    mount_yaw_deg: float = 0.0  # extra turn about the sensor's z (on a belt)
    lying_side_deg: float = 0.0  # lying turned onto a side by up to this
    transition_spread: tuple[float, float] = (1.0, 1.0)  # each transition's duration x this
    transition_vigour: tuple[float, float] = (1.0, 1.0)  # each transition's trunk lean x this
    transition_twist_deg: float = 0.0  # trunk roll at mid-transition, ±
    breathing_deg: tuple[float, float] = (0.0, 0.0)  # trunk pitch amplitude of breathing
    breathing_hz: tuple[float, float] = (0.2, 0.33)

    @classmethod
    def real_bodies(cls) -> "MotionConfig":
        """The spread of real wearers (issue 15), each range from a real recording or the
        issue's held-back figures (docs/recognition-data.md says which):

        - still noise floor about 4x the defaults' (Daphnet quiet standing: 1 s windows'
          acceleration spread 0.19-0.21 m/s², synthetic 0.045-0.05): white accelerometer
          noise 0.11 m/s² per axis plus breathing (0.2-0.33 Hz, 0.3-1° of trunk pitch);
        - gain errors of -2..+5 % per axis and offsets up to 0.3 m/s² (|a| at rest reads
          1.02-1.05 g; Daphnet's trunk 1.010 g, thigh 0.993 g);
        - sensors tilted on the body by up to 25° per axis (Daphnet: 17-18° from vertical)
          and turned on the belt by up to 60° about the vertical;
        - transitions from 0.8 s to 5 s (quick and vigorous ones, slow 3-5 s ones), trunk
          lean 0.6-1.8x, twisting up to 12°; lying on the back or turned onto a side.
        """
        return cls(
            transition_s=(1.0, 3.0),
            lie_transition_s=(1.5, 3.5),
            mount_angle_deg=25.0,
            mount_yaw_deg=60.0,
            accel_noise_mps2=0.11,
            accel_bias_mps2=0.3,
            accel_scale_error=(-0.02, 0.05),
            lying_side_deg=90.0,
            transition_spread=(0.8, 1.6),
            transition_vigour=(0.6, 1.8),
            transition_twist_deg=12.0,
            breathing_deg=(0.3, 1.0),
        )


def _uniform(rng, bounds):
    return float(rng.uniform(bounds[0], bounds[1]))


@dataclass(frozen=True)
class Subject:
    """One person's body and sensor set: everything the seed varies between subjects."""

    height_m: float
    step_hz: float
    speed_mps: float
    bob_m: float
    transition_s: float
    lie_transition_s: float
    sofa_recline: float
    chair_lean: float
    lying_roll: float
    gesture_speed: float
    mounts: dict  # location -> (3, 3) sensor-to-segment rotation
    accel_bias: dict  # location -> (3,) m/s²
    gyro_bias: dict  # location -> (3,) rad/s
    adxl_offset: dict  # location -> (3,) g
    config: MotionConfig
    accel_gain: dict | None = None  # location -> (3,) gain per axis (None: exact)
    lying_side: float = 0.0  # rad, turn about the spine when lying (0: on the back)
    breathing: tuple[float, float, float] = (
        0.0,
        0.0,
        0.0,
    )  # trunk pitch amplitude (rad), frequency (Hz), phase

    @classmethod
    def draw(cls, seed: int, config: MotionConfig | None = None) -> Subject:
        """The subject of ``seed``: body, sensor mounts and biases drawn from ``config``."""
        config = config or MotionConfig()
        rng = np.random.default_rng([int(seed), 0x5B1EC7])
        mount = math.radians(config.mount_angle_deg)
        mounts, accel_bias, gyro_bias, adxl = {}, {}, {}, {}
        for loc in LOCATIONS:
            mounts[loc] = euler_matrix(*rng.uniform(-mount, mount, 3))
            accel_bias[loc] = rng.uniform(-1, 1, 3) * config.accel_bias_mps2
            gyro_bias[loc] = rng.uniform(-1, 1, 3) * config.gyro_bias_rps
            adxl[loc] = rng.uniform(-1, 1, 3) * config.adxl_offset_g
        # The real-body spread draws from its own stream, so the defaults stay as they were.
        extra = np.random.default_rng([int(seed), 0x5B1EC7, 2])
        gain, yaw = {}, math.radians(config.mount_yaw_deg)
        for loc in LOCATIONS:
            gain[loc] = 1.0 + extra.uniform(*config.accel_scale_error, 3)
            turn = extra.uniform(-yaw, yaw)
            if yaw > 0:
                mounts[loc] = mounts[loc] @ euler_matrix(0.0, 0.0, turn)
        side = math.radians(config.lying_side_deg) * float(extra.choice([-1.0, 0.0, 1.0]))
        breathing = (
            math.radians(_uniform(extra, config.breathing_deg)),
            _uniform(extra, config.breathing_hz),
            float(extra.uniform(0, 2 * np.pi)),
        )
        return cls(
            height_m=_uniform(rng, config.body_height_m),
            step_hz=_uniform(rng, config.step_frequency_hz),
            speed_mps=_uniform(rng, config.walk_speed_mps),
            bob_m=_uniform(rng, config.vertical_bob_m),
            transition_s=_uniform(rng, config.transition_s),
            lie_transition_s=_uniform(rng, config.lie_transition_s),
            sofa_recline=math.radians(_uniform(rng, config.sofa_recline_deg)),
            chair_lean=math.radians(_uniform(rng, config.chair_lean_deg)),
            lying_roll=math.radians(float(rng.uniform(-12, 12))),
            gesture_speed=_uniform(rng, config.gesture_speed),
            mounts=mounts,
            accel_bias=accel_bias,
            gyro_bias=gyro_bias,
            adxl_offset=adxl,
            config=config,
            accel_gain=gain if config.accel_scale_error != (0.0, 0.0) else None,
            lying_side=side * (1.0 + 0.15 * float(extra.uniform(-1, 1))),
            breathing=breathing,
        )

    # Body proportions (fractions of height, after anthropometric tables).
    @property
    def hip_height_m(self) -> float:
        return 0.53 * self.height_m

    @property
    def shoulder_above_pelvis_m(self) -> float:
        return 0.29 * self.height_m

    @property
    def arm_length_m(self) -> float:
        return 0.34 * self.height_m


# ----------------------------------------------------------------------- rotations


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack(
        [np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2
    )


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack(
        [np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2
    )


def euler_matrix(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> np.ndarray:
    """Body-to-NED rotation of 3-2-1 Euler angles (rad): Rz(yaw) Ry(pitch) Rx(roll)."""
    return (
        _rz(np.asarray(yaw, float)) @ _ry(np.asarray(pitch, float)) @ _rx(np.asarray(roll, float))
    )


def euler_angles(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(yaw, pitch, roll) in rad of body-to-NED rotations (..., 3, 3), the VN-100's YPR."""
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    pitch = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return yaw, pitch, roll


# ----------------------------------------------------------------------- profiles


def _unit(u):
    """``u`` clipped to [0, 1]: ``np.clip``'s result without its per-call overhead, which
    dominates on the one-sample arrays the emulators evaluate at every output."""
    return np.minimum(np.maximum(u, 0.0), 1.0)


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend 0 -> 1 on u in [0, 1]: zero velocity and acceleration at both ends."""
    u = _unit(u)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def bump(u: np.ndarray) -> np.ndarray:
    """0 -> 1 -> 0 on u in [0, 1] with zero slope at both ends (sin²)."""
    return np.sin(np.pi * _unit(u)) ** 2


def envelope(tau: np.ndarray, duration: float, ramp_s: float) -> np.ndarray:
    """1 inside [0, duration], easing in and out over ``ramp_s`` with zero slope."""
    ramp = min(ramp_s, duration / 2)
    if ramp <= 0:
        return np.ones_like(tau)
    return min_jerk(tau / ramp) * min_jerk((duration - tau) / ramp)


# ----------------------------------------------------------------------- postures

POSTURES = ("standing", "sitting", "sitting_reclined", "lying")


def hand_rest(subject: Subject, posture: str) -> np.ndarray:
    """Right-hand pose at rest (6,): hanging when standing, on the thigh when sitting."""
    arm = subject.arm_length_m
    if posture == "standing":
        return np.array([0.0, 0.0, arm, 0.0, 0.0, 0.0])
    if posture == "lying":
        return np.array([0.03, 0.02, arm, 0.0, math.radians(8), 0.0])
    return np.array([0.32, -0.02, 0.62 * arm, 0.0, math.radians(60), math.radians(-60)])


def posture_pose(
    subject: Subject, posture: str, x: float = 0.0, y: float = 0.0, yaw: float = 0.0
) -> np.ndarray:
    """The channel vector (13,) of a posture held still at (x, y) facing ``yaw`` (map)."""
    pose = np.zeros(N_CHANNELS)
    pose[PX], pose[PY], pose[YAW] = x, y, yaw
    if posture == "standing":
        pose[HIP_Z] = subject.hip_height_m
    elif posture == "sitting":
        pose[HIP_Z] = 0.56
        pose[TRUNK_PITCH] = subject.chair_lean
        pose[THIGH_PITCH] = math.radians(84)
    elif posture == "sitting_reclined":
        pose[HIP_Z] = 0.50
        pose[TRUNK_PITCH] = subject.sofa_recline
        pose[THIGH_PITCH] = math.radians(72)
    elif posture == "lying":
        pose[HIP_Z] = 0.62
        pose[TRUNK_PITCH] = math.radians(84)
        pose[TRUNK_ROLL] = subject.lying_roll
        pose[THIGH_PITCH] = math.radians(86)
    else:
        raise ValueError(f"unknown posture {posture!r}")
    pose[HAND] = hand_rest(subject, posture)
    return pose


# ----------------------------------------------------------------------- movements


class Movement:
    """A stretch of the timeline: ``channels(tau)`` for tau in [0, duration] seconds."""

    duration = 0.0

    def channels(self, tau: np.ndarray) -> np.ndarray:
        """Body channels (n, 13) at times ``tau`` (s) into the movement."""
        raise NotImplementedError

    def floor_xy(self, tau: float) -> tuple[float, float]:
        """Pelvis (x, y) on the floor (m, map) at one instant ``tau``: ``channels``' PX, PY.

        The robot asks for the person's position at every Create tick (its bumpers); a
        movement that can answer without the hand's and trunk's channels says so here.
        """
        row = self.channels(np.array([float(tau)]))[0]
        return float(row[PX]), float(row[PY])

    @property
    def end_pose(self) -> np.ndarray:
        """The channel vector (13,) the movement ends in."""
        return self.channels(np.array([self.duration]))[0]


class Sway:
    """Slow postural sway: a few seeded sinusoids per channel, eased in and out."""

    TERMS_PER_CHANNEL = 3

    def __init__(
        self, rng: np.random.Generator, duration: float, amplitudes: Mapping[int, float]
    ) -> None:
        self.duration = duration
        self.terms: list[tuple[int, float, float, float]] = []
        for column, amp in amplitudes.items():
            for _ in range(self.TERMS_PER_CHANNEL):
                self.terms.append(
                    (
                        column,
                        amp * rng.uniform(0.3, 1.0),
                        rng.uniform(0.05, 0.5),
                        rng.uniform(0, 2 * np.pi),
                    )
                )
        # The terms as arrays, so one call evaluates them all: the emulators ask for one
        # sample at a time, where a numpy call per term would cost more than the maths.
        self._columns = np.array([term[0] for term in self.terms], dtype=int)
        self.columns = frozenset(amplitudes)
        self._amps, freqs, self._phases = (
            np.array([term[1:] for term in self.terms]).reshape(-1, 3).T
        )
        self._omegas = 2 * np.pi * freqs

    def add_to(self, out: np.ndarray, tau: np.ndarray) -> None:
        """Add the sway at times ``tau`` (s) to the channel rows ``out`` (n, 13)."""
        env = envelope(tau, self.duration, 1.0)
        waves = (env[:, None] * self._amps) * np.sin(self._omegas * tau[:, None] + self._phases)
        # Term k of each channel is added in round k, in the order the terms were drawn.
        for k in range(self.TERMS_PER_CHANNEL):
            out[:, self._columns[k :: self.TERMS_PER_CHANNEL]] += waves[
                :, k :: self.TERMS_PER_CHANNEL
            ]


class Hold(Movement):
    """A posture held for ``duration`` while the hand plays a gesture (keyframes + tremor).

    ``keys`` is (times (k,), hand poses (k, 6)) blended by minimum jerk; ``oscillations``
    are windows ``(t0, t1, freq_hz, amplitude (6,), phase (6,))`` added on top — stirring
    circles, rubbing hands, typing.
    """

    def __init__(
        self,
        pose: ArrayLike,
        duration: float,
        keys: tuple[ArrayLike, ArrayLike] | None = None,
        oscillations: Sequence[tuple[float, ...]] = (),
        sway: Sway | None = None,
    ) -> None:
        self.pose = np.asarray(pose, float)
        self.duration = float(duration)
        if keys is None:
            keys = (np.array([0.0, self.duration]), np.stack([self.pose[HAND]] * 2))
        self.key_t, self.key_hand = np.asarray(keys[0], float), np.asarray(keys[1], float)
        self.oscillations = list(oscillations)
        self._windows = np.array([(w[0], w[1]) for w in self.oscillations]).reshape(-1, 2)
        self.sway = sway

    def channels(self, tau: np.ndarray) -> np.ndarray:
        out = np.repeat(self.pose[None], len(tau), axis=0)
        j = np.minimum(
            np.maximum(np.searchsorted(self.key_t, tau, side="right") - 1, 0), len(self.key_t) - 2
        )
        span = np.maximum(self.key_t[j + 1] - self.key_t[j], 1e-9)
        s = min_jerk((tau - self.key_t[j]) / span)[:, None]
        out[:, HAND] = self.key_hand[j] + (self.key_hand[j + 1] - self.key_hand[j]) * s
        # Only windows some tau falls in (one test for all of them: a long gesture has many).
        t0s, t1s = self._windows[:, 0], self._windows[:, 1]
        active = ((tau[:, None] > t0s) & (tau[:, None] < t1s)).any(axis=0)
        for index in np.flatnonzero(active):
            t0, t1, freq, amp, phase = self.oscillations[index]
            inside = (tau > t0) & (tau < t1)
            local = tau[inside] - t0
            env = envelope(local, t1 - t0, min(0.4, (t1 - t0) / 3))[:, None]
            out[inside, HAND] += env * amp * np.sin(2 * np.pi * freq * local[:, None] + phase)
        if self.sway is not None:
            self.sway.add_to(out, tau)
        return out

    def floor_xy(self, tau: float) -> tuple[float, float]:
        # Gestures move the hand, sway the trunk: the pelvis stays where the pose put it.
        if self.sway is not None and self.sway.columns & {PX, PY}:
            return super().floor_xy(tau)
        return float(self.pose[PX]), float(self.pose[PY])


class Turn(Movement):
    """Turning on the spot, standing, from the pose's yaw to ``yaw_to`` (map, rad)."""

    RATE_RPS = math.radians(100)

    def __init__(self, pose: ArrayLike, yaw_to: float) -> None:
        self.pose = np.asarray(pose, float)
        self.delta = float(wrap_mod(yaw_to - self.pose[YAW]))
        self.duration = max(0.6, abs(self.delta) / self.RATE_RPS)

    def channels(self, tau: np.ndarray) -> np.ndarray:
        out = np.repeat(self.pose[None], len(tau), axis=0)
        s = min_jerk(tau / self.duration)
        out[:, YAW] += self.delta * s
        out[:, HIP_Z] -= 0.005 * bump(tau / self.duration)
        return out

    def floor_xy(self, tau: float) -> tuple[float, float]:
        return float(self.pose[PX]), float(self.pose[PY])  # turning on the spot


class Transition(Movement):
    """From one posture to another (stand-to-sit, sit-to-stand, lying down, getting up).

    Every channel blends by minimum jerk, the yaw the short way round; rising from or
    lowering onto a seat adds the forward trunk lean people use to move their weight over
    their feet (``lean`` rad at mid-transition) and, in real people, a sideways twist of
    the trunk (``twist`` rad of roll at mid-transition): real transitions are
    three-dimensional.
    """

    def __init__(
        self,
        start: ArrayLike,
        end: ArrayLike,
        duration: float,
        lean: float = 0.0,
        twist: float = 0.0,
    ) -> None:
        self.start = np.asarray(start, float)
        self.end = np.asarray(end, float)
        self.delta = self.end - self.start
        self.delta[YAW] = wrap_mod(self.delta[YAW])
        self.duration = float(duration)
        self.lean = lean
        self.twist = twist

    def channels(self, tau: np.ndarray) -> np.ndarray:
        u = tau / self.duration
        out = self.start[None] + self.delta[None] * min_jerk(u)[:, None]
        out[:, TRUNK_PITCH] -= self.lean * bump(u)
        if self.twist:
            out[:, TRUNK_ROLL] += self.twist * bump(u)
        return out


class Walk(Movement):
    """Walking a planned polyline with a human gait.

    The polyline is resampled by arc length and smoothed (corners become curves of about
    ``SMOOTH_M``; both ends and their directions are kept), and is traversed at the
    subject's speed, slowing in tight turns, with eased start and stop.  Position and heading are read back by cubic
    Hermite interpolation, so they have continuous derivatives and the sensors see no
    spurious spikes.  The gait rides on top at the subject's step frequency: vertical pelvis
    bob, forward surge, lateral sway at half the step frequency, trunk rock, thigh swing
    and counter-phase arm swing.
    """

    SAMPLE_M = 0.02
    SMOOTH_M = 0.25
    TIME_STEP_S = 0.02
    ACCEL_MPS2 = 1.2  # starting and stopping
    TURN_RATE_RPS = 2.0  # people slow down rather than spin faster in tight turns

    def __init__(
        self, subject: Subject, path_xy: ArrayLike, start_pose: ArrayLike, ramp_s: float = 0.6
    ) -> None:
        path = np.asarray(path_xy, float)
        if len(path) < 2 or not np.hypot(*(np.diff(path, axis=0).T)).sum() > 0:
            raise ValueError("a walk needs a path of non-zero length")
        self.subject = subject
        self.base = np.asarray(start_pose, float).copy()
        self.base[HIP_Z] = subject.hip_height_m
        self.base[TRUNK_PITCH] = self.base[TRUNK_ROLL] = self.base[THIGH_PITCH] = 0.0
        self.base[HAND] = hand_rest(subject, "standing")
        seg = np.diff(path, axis=0)
        keep = np.hypot(seg[:, 0], seg[:, 1]) > 1e-9
        verts = path[np.concatenate([[True], keep])]
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*(np.diff(verts, axis=0).T)))])
        self.length = float(cum[-1])
        n = max(int(math.ceil(self.length / self.SAMPLE_M)) + 1, 3)
        self.grid = np.linspace(0.0, self.length, n)  # arc length of the planned path
        self.step = self.grid[1] - self.grid[0]
        sigma = self.SMOOTH_M / self.step
        xy = np.column_stack(
            [_smooth(np.interp(self.grid, cum, verts[:, k]), sigma) for k in (0, 1)]
        )
        tangent = np.gradient(xy, self.step, axis=0)
        yaw = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
        self.samples = np.column_stack([xy, yaw])
        self.slopes = np.gradient(self.samples, self.step, axis=0)
        self._time_law(np.abs(self.slopes[:, 2]))
        self.ramp = min(ramp_s, self.duration / 2)

    def _time_law(self, curvature):
        """Distance along the path as a smooth function of time.

        Speed is the subject's, capped in tight turns to ``TURN_RATE_RPS`` of heading
        change and by ``ACCEL_MPS2`` when starting and stopping; the distance curve is
        sampled every ``TIME_STEP_S`` and smoothed so that velocity and acceleration are
        continuous.
        """
        du = self.step
        speed = np.minimum(
            self.subject.speed_mps, self.TURN_RATE_RPS / np.maximum(_smooth(curvature, 5.0), 1e-6)
        )
        speed[0] = speed[-1] = 0.0
        for k in range(1, len(speed)):
            speed[k] = min(speed[k], math.sqrt(speed[k - 1] ** 2 + 2 * self.ACCEL_MPS2 * du))
        for k in range(len(speed) - 2, -1, -1):
            speed[k] = min(speed[k], math.sqrt(speed[k + 1] ** 2 + 2 * self.ACCEL_MPS2 * du))
        times = np.concatenate([[0.0], np.cumsum(2 * du / (speed[1:] + speed[:-1]))])
        n = max(int(math.ceil(times[-1] / self.TIME_STEP_S)) + 1, 3)
        self.tgrid = np.linspace(0.0, times[-1], n)
        self.tstep = self.tgrid[1] - self.tgrid[0]
        along = np.interp(self.tgrid, times, self.grid)
        sigma = 0.1 / self.tstep
        half = int(math.ceil(4 * sigma))
        kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
        along = np.convolve(np.pad(along, half, mode="edge"), kernel / kernel.sum(), "valid")
        along = (along - along[0]) / (along[-1] - along[0]) * self.length
        self.duration = float(self.tgrid[-1])
        self.along = along[:, None]
        self.along_slope = np.gradient(along, self.tstep)[:, None]
        self.along_slope[0] = self.along_slope[-1] = 0.0

    def _distance(self, tau):
        return _hermite(self.tgrid, self.along, self.along_slope, self.tstep, tau)[:, 0]

    @property
    def start_yaw(self) -> float:
        return float(self.samples[0, 2])

    def gait_envelope(self, tau: np.ndarray) -> np.ndarray:
        """The gait's amplitude (0..1) at times ``tau`` (s): it eases in and out."""
        return envelope(tau, self.duration, self.ramp)

    def channels(self, tau: np.ndarray) -> np.ndarray:
        tau = np.minimum(np.maximum(tau, 0.0), self.duration)
        along = self._distance(tau)
        x, y, yaw = _hermite(self.grid, self.samples, self.slopes, self.step, along).T
        sub = self.subject
        e = self.gait_envelope(tau)
        phase = 2 * np.pi * sub.step_hz * tau
        stride = phase / 2
        surge = e * 0.4 * sub.bob_m * np.sin(phase - 0.6)
        sway = e * 0.02 * np.sin(stride)
        out = np.repeat(self.base[None], len(tau), axis=0)
        c, s = np.cos(yaw), np.sin(yaw)
        out[:, PX] = x + c * surge + s * sway  # sway is to the right: (sin, -cos)
        out[:, PY] = y + s * surge - c * sway
        out[:, YAW] = yaw + e * math.radians(3) * np.sin(stride)
        out[:, HIP_Z] = sub.hip_height_m - e * sub.bob_m * np.cos(phase)
        out[:, TRUNK_PITCH] = e * np.radians(-3 + 1.5 * np.sin(phase))
        out[:, TRUNK_ROLL] = e * math.radians(2.5) * np.sin(stride)
        out[:, THIGH_PITCH] = e * np.radians(4 + 22 * np.sin(stride))
        swing = e * np.radians(4 - 16 * np.sin(stride))
        arm = sub.arm_length_m
        out[:, HAND.start] = arm * np.sin(swing)
        out[:, HAND.start + 2] = arm * np.cos(swing)
        out[:, HAND.start + 4] = swing
        return out

    def positions(self, tau: np.ndarray) -> np.ndarray:
        """Pelvis (x, y) along the walk, without the gait's sway (for path checks)."""
        along = self._distance(np.clip(tau, 0.0, self.duration))
        return _hermite(self.grid, self.samples, self.slopes, self.step, along)[:, :2]


def _smooth(values, sigma_samples):
    """Gaussian smoothing that keeps both end values and end slopes (odd reflection)."""
    if sigma_samples < 0.5 or len(values) < 3:
        return values.copy()
    half = int(math.ceil(4 * sigma_samples))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_samples) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(values, half, mode="reflect", reflect_type="odd")
    return np.convolve(padded, kernel, mode="valid")


def _hermite(grid, values, slopes, step, tau):
    """Cubic Hermite interpolation of uniformly sampled ``values`` (n, k) at ``tau``."""
    j = np.minimum(np.maximum(((tau - grid[0]) / step).astype(int), 0), len(grid) - 2)
    u = ((tau - grid[j]) / step)[:, None]
    h00 = 2 * u**3 - 3 * u**2 + 1
    h10 = u**3 - 2 * u**2 + u
    h01 = -2 * u**3 + 3 * u**2
    h11 = u**3 - u**2
    return (
        h00 * values[j] + h10 * step * slopes[j] + h01 * values[j + 1] + h11 * step * slopes[j + 1]
    )


# ----------------------------------------------------------------------- sensors

#: A body's channels over time: ``channel_fn(times) -> (n, 13)`` (``Person.channels``).
ChannelFn = Callable[[np.ndarray], np.ndarray]


def segment_frames(
    channels: np.ndarray, subject: Subject, location: str
) -> tuple[np.ndarray, np.ndarray]:
    """Each sensor's body-to-NED rotation (n, 3, 3) and NED position (n, 3) in metres.

    Map (x east, y north, z up) to NED: north = y, east = x, down = -z.  The mounting
    rotation of the subject's sensor is applied last.
    """
    ch = channels
    psi = np.pi / 2 - ch[:, YAW]
    pelvis = np.column_stack([ch[:, PY], ch[:, PX], -ch[:, HIP_Z]])
    heading = _rz(psi)
    trunk = heading @ _ry(ch[:, TRUNK_PITCH]) @ _rx(ch[:, TRUNK_ROLL])
    if subject.lying_side:
        # Lying on a side: the body turns about its long axis (the segments' z) as the
        # trunk goes down, none of it while upright.
        side = _rz(subject.lying_side * min_jerk((ch[:, TRUNK_PITCH] - 0.8) / 0.6))
        trunk = trunk @ side
    if location == "waist":
        seg = trunk
        pos = pelvis + seg @ np.array([0.12, 0.0, 0.0])
    elif location == "thigh":
        seg = heading @ _ry(ch[:, THIGH_PITCH])
        if subject.lying_side:
            seg = seg @ side
        hip_joint = pelvis + heading @ np.array([0.0, 0.09, 0.0])
        pos = hip_joint + seg @ np.array([0.07, 0.0, 0.21])
    elif location == "hand":
        shoulder = pelvis + trunk @ np.array([0.0, 0.18, -subject.shoulder_above_pelvis_m])
        hand = ch[:, HAND]
        pos = shoulder + np.einsum("nij,nj->ni", trunk, hand[:, :3])
        seg = trunk @ _rz(hand[:, 3]) @ _ry(hand[:, 4]) @ _rz(hand[:, 5])
    else:
        raise ValueError(f"location must be one of {LOCATIONS}, got {location!r}")
    return seg @ subject.mounts[location], pos


def true_motion(
    channel_fn: ChannelFn, times: ArrayLike, subject: Subject, location: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free (R (n,3,3), specific force (n,3) m/s², body rate (n,3) rad/s) at ``times``.

    ``channel_fn(times) -> (n, 13)``.  Derivatives are central differences over
    ±``DIFF_STEP_S``, computed in one batched call.
    """
    t = np.asarray(times, float)
    h = DIFF_STEP_S
    n = len(t)
    rot, pos = segment_frames(channel_fn(np.concatenate([t - h, t, t + h])), subject, location)
    r_prev, r_now, r_next = rot[:n], rot[n : 2 * n], rot[2 * n :]
    accel_ned = (pos[2 * n :] - 2 * pos[n : 2 * n] + pos[:n]) / (h * h)
    specific_ned = accel_ned - np.array([0.0, 0.0, G_MPS2])
    specific_body = np.einsum("nji,nj->ni", r_now, specific_ned)
    delta = np.einsum("nji,njk->nik", r_prev, r_next)  # R(t-h)^T R(t+h) = exp(2h [w]x)
    skew = delta - np.swapaxes(delta, 1, 2)
    rate = np.column_stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]]) / (4 * h)
    return r_now, specific_body, rate


def hashed_normals(key: int, times: ArrayLike, count: int) -> np.ndarray:
    """Standard normals (n, count), a pure function of (key, time to the microsecond)."""
    k = np.round(np.asarray(times, float) * 1e6).astype(np.int64).view(np.uint64)
    lanes = np.arange(2 * count, dtype=np.uint64) * np.uint64(0xD1B54A32D192ED03)
    z = k[:, None] * np.uint64(0x9E3779B97F4A7C15) + lanes[None] + np.uint64(key)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    u = ((z >> np.uint64(11)).astype(np.float64) + 0.5) / float(1 << 53)
    u1, u2 = u[:, :count], u[:, count:]
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2 * np.pi * u2)


def noise_key(seed: int, location: str, stream: str) -> int:
    """A 64-bit key per (seed, location, stream) for :func:`hashed_normals`."""
    text = f"{int(seed)}/{location}/{stream}".encode()
    key = 0xCBF29CE484222325
    for byte in text:  # FNV-1a: stable across runs, unlike hash()
        key = ((key ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return key


def sensor_readings(
    channel_fn: ChannelFn, times: ArrayLike, subject: Subject, seed: int, location: str
) -> ImuBlock:
    """VN-100 readings (an :class:`ImuBlock` of arrays) at ``times`` for one location."""
    cfg = subject.config
    t = np.asarray(times, float)
    rot, specific, rate = true_motion(channel_fn, t, subject, location)
    noise = hashed_normals(noise_key(seed, location, "vn100"), t, 12)
    if subject.accel_gain is not None:
        specific = specific * subject.accel_gain[location]
    accel = specific + subject.accel_bias[location] + cfg.accel_noise_mps2 * noise[:, 0:3]
    gyro = rate + subject.gyro_bias[location] + cfg.gyro_noise_rps * noise[:, 3:6]
    mag = np.einsum("nji,j->ni", rot, EARTH_FIELD_NED_GAUSS) + cfg.mag_noise_gauss * noise[:, 6:9]
    yaw, pitch, roll = (np.degrees(a) for a in euler_angles(rot))
    att = cfg.attitude_noise_deg * noise[:, 9:12]
    return ImuBlock(
        t=t,
        yaw_deg=wrap_degrees(yaw + 6 * att[:, 0]),
        pitch_deg=pitch + att[:, 1],
        roll_deg=wrap_degrees(roll + att[:, 2]),
        mag_gauss=mag,
        accel_mps2=accel,
        gyro_rps=gyro,
    )


def adxl_readings(
    channel_fn: ChannelFn, times: ArrayLike, subject: Subject, seed: int, location: str
) -> np.ndarray:
    """The node's ADXL362 at ``times``: (n, 3) in g, in the ADXL362's own axes.

    The ADXL362 sits on the node board turned 180° about x from the VN-100, so its axes are
    x forward, y left, z up when worn upright: at rest it reads about +1 g on z, as an
    ADXL362 lying flat does.
    """
    t = np.asarray(times, float)
    _, specific, _ = true_motion(channel_fn, t, subject, location)
    cfg = subject.config
    g = specific / G_MPS2 * np.array([1.0, -1.0, -1.0])
    noise = hashed_normals(noise_key(seed, location, "adxl362"), t, 3)
    return g + subject.adxl_offset[location] + cfg.adxl_noise_g * noise
