"""The records that flow between host layers (DESIGN §2).

Every message is a small immutable record with a host timestamp ``t`` in seconds
(monotonic clock, or world time on the emulated rig) and SI units in REP-103 conventions:
x forward, y left, z up, yaw counter-clockwise, radians, metres.  Pipelines are pure state
machines fed these records, so a recorded stream of them replays deterministically.
"""

from dataclasses import dataclass, field
from typing import Mapping, Optional, Tuple

import numpy as np

Vector3 = Tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One motion sample of one body-worn node, converted to SI at the driver boundary.

    ``accel_mps2``, ``gyro_rps`` and ``mag_t`` are in the sensor's body frame, REP-103
    (x forward, y left, z up); the VN-100's NED-body values are converted by the driver.
    ``attitude_rad`` is (roll, pitch, yaw) of the sensor, ENU, radians.  ``seq`` is the
    node's 16-bit batch sequence number; ``node_t_ms`` the node's own clock.

    ``accel_only``: the node's low-power accelerometer (ADXL362) measured this sample while
    the VN-100 was off or booting (the motion that woke the node): only ``accel_mps2`` is
    data; ``gyro_rps``, ``mag_t`` and ``attitude_rad`` are zeros that mean "absent" (as
    ``sensor_msgs/Imu`` keeps absent fields zero and flags them with a covariance of -1).
    """

    t: float
    node_id: int
    location: str
    accel_mps2: Vector3
    gyro_rps: Vector3
    mag_t: Vector3
    attitude_rad: Vector3
    seq: int = 0
    node_t_ms: int = 0
    accel_only: bool = False


@dataclass(frozen=True, slots=True)
class NodeStatus:
    """A node's status report: power state, battery and, on sleep, the last attitude."""

    t: float
    node_id: int
    location: str
    power_state: str
    battery_mv: int
    wake_latency_ms: int = 0
    attitude_rad: Optional[Vector3] = None
    gravity_mps2: Optional[Vector3] = None


@dataclass(frozen=True, slots=True)
class BodyActivity:
    """Body activity decision (lying, sitting, standing, walking, sit_to_stand, stand_to_sit)."""

    t: float
    label: str
    posterior: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Gesture:
    """A spotted hand gesture over [t_start, t] with its label and posterior."""

    t: float
    label: str
    t_start: float = 0.0
    posterior: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class DailyActivity:
    """A daily activity (DESIGN §3 vocabulary) performed over [t_start, t].

    ``posterior`` is the recognizer's soft evidence over the whole vocabulary; the semantic
    map can use it instead of the hard ``label``.  ``mode`` names the nodes whose data the
    decision rests on ("waist+thigh+hand" when every node delivered, "waist+thigh" with the
    hand missing, "waist", ...): a degraded decision is weaker evidence, and the semantic map
    weighs it by that mode's own confusion matrix.  Records from before the degraded modes
    had every node, hence the default.
    """

    t: float
    label: str
    t_start: float = 0.0
    posterior: Mapping[str, float] = field(default_factory=dict)
    mode: str = "waist+thigh+hand"


@dataclass(frozen=True, slots=True, eq=False)
class LaserScan:
    """One laser scan, sensor_msgs/LaserScan semantics.

    ``t`` is the time of the first ray; ``ranges`` in metres with REP-117 special values
    (−inf too close, nan invalid, +inf no return).
    """

    t: float
    angle_min: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: np.ndarray

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A planar pose in a named frame (``map`` or ``odom``): metres and radians."""

    t: float
    x: float
    y: float
    yaw: float
    frame: str = "map"


@dataclass(frozen=True, slots=True)
class Odometry:
    """Wheel odometry: pose in ``odom`` plus body velocities (m/s, rad/s)."""

    t: float
    x: float
    y: float
    yaw: float
    v_mps: float = 0.0
    w_rps: float = 0.0
    bumped: bool = False


@dataclass(frozen=True, slots=True)
class PersonFix:
    """Where the tracked person is, relative to the robot and, if known, in the map.

    ``bearing_rad`` is counter-clockwise from the robot's x axis; ``range_m`` an estimate
    from apparent size; ``confidence`` in [0, 1]; ``x``/``y`` map-frame metres or None.
    """

    t: float
    bearing_rad: float
    range_m: float
    confidence: float
    x: Optional[float] = None
    y: Optional[float] = None


@dataclass(frozen=True, slots=True)
class PlaceBelief:
    """The furniture belief of one place after an update (DESIGN §3)."""

    t: float
    place_id: int
    x: float
    y: float
    label: str
    posterior: Mapping[str, float]
    entropy_bits: float
    location_type: Optional[str]  # None: observed with no map to classify the spot on
    observations: int


@dataclass(frozen=True, slots=True, eq=False)
class CameraFrame:
    """One camera image (BGR, uint8, height × width × 3) and its capture time."""

    t: float
    image: np.ndarray


@dataclass(frozen=True, slots=True)
class Tick:
    """The host clock's beat (s): moves time-driven stages on when no sample arrives
    (radio silence) and is recorded like any input, so a replay sees the same beats."""

    t: float


#: every record type, by name — used by recordings to restore what they stored.
MESSAGE_TYPES = {
    cls.__name__: cls
    for cls in (
        ImuSample,
        NodeStatus,
        BodyActivity,
        Gesture,
        DailyActivity,
        LaserScan,
        Pose2D,
        Odometry,
        PersonFix,
        PlaceBelief,
        CameraFrame,
        Tick,
    )
}


#: What the drivers post and a recording holds: the pipeline's inputs.
InputMessage = ImuSample | NodeStatus | LaserScan | Odometry | CameraFrame | Tick
#: What the pipeline makes of them.
Record = BodyActivity | Gesture | DailyActivity | PersonFix | PlaceBelief | Pose2D
