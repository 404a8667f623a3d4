"""The actimap application payload: what a sensor node and the host say inside XBee frames.

Version 1, little-endian, at most ``MAX_RF_PAYLOAD`` bytes (802.15.4 XBee RF payload; the
firmware reads ``NP`` and may send fewer samples per batch).  Four kinds share a 3-byte
prefix (version, kind, node id):

* ``KIND_MOTION`` node -> host: a batch of VN-100 samples as scaled int16 (``MotionBatch``),
* ``KIND_STATUS`` node -> host: battery, power-state change, counters (``NodeStatus``),
* ``KIND_CONFIG`` host -> node: sample rate, inactivity time, thresholds (``NodeConfig``),
* ``KIND_ACCEL`` node -> host: accelerometer-only samples, milli-g (``AccelBatch``): what
  the ADXL362's FIFO saw around a wake, while the VN-100 was still off or booting.

Kind 4 was added to version 1 without changing a byte of kinds 1-3, so the version stays 1:
a decoder that predates it rejects a kind-4 payload as an unknown kind (one counted bad
payload) and loses nothing else.

Byte tables and units: ``docs/protocol.md``.  The ``*_into`` encoders write into a
caller-supplied bytearray and allocate nothing (the node runs them under
``micropython.heap_lock()``); ``decode`` and ``motion_to_si`` are for the host.
"""

try:
    from micropython import const
except ImportError:  # CPython
    def const(value):
        return value

import struct
from array import array

VERSION = const(1)
KIND_MOTION = const(1)
KIND_STATUS = const(2)
KIND_CONFIG = const(3)
KIND_ACCEL = const(4)

#: Body locations by code (``LOCATIONS[code]`` is the name used in configs and messages).
LOCATIONS = ("waist", "thigh", "hand")
LOCATION_WAIST = const(0)
LOCATION_THIGH = const(1)
LOCATION_HAND = const(2)

#: Node power states by code.
POWER_STATES = ("active", "sleep", "waking")
POWER_ACTIVE = const(0)
POWER_SLEEP = const(1)
POWER_WAKING = const(2)

#: Largest RF payload of an 802.15.4 XBee (bytes); a frame's payload never exceeds it.
MAX_RF_PAYLOAD = const(100)

#: Address of every node, for a config all nodes should apply.
BROADCAST_NODE = const(0xFF)

#: int16 values per sample, in this order (VN-100 body frame, NED: x forward, y right, z down).
SAMPLE_FIELDS = ("yaw", "pitch", "roll", "accel_x", "accel_y", "accel_z",
                 "gyro_x", "gyro_y", "gyro_z", "mag_x", "mag_y", "mag_z")
SAMPLE_VALUES = const(12)
SAMPLE_BYTES = const(24)

# Scales: one least significant bit, in millionths of the VN-100's own unit.  Integers, so
# the node can scale ASCII digits without floats (floats allocate under heap_lock).
ATTITUDE_LSB_UDEG = const(10000)   # 0.01 deg      -> +-327.67 deg covers +-180
ACCEL_LSB_UMPS2 = const(5000)      # 0.005 m/s^2   -> +-163.8 m/s^2 covers +-16 g (156.9)
GYRO_LSB_URPS = const(2000)        # 0.002 rad/s   -> +-65.5 rad/s covers +-2000 deg/s (34.9)
MAG_LSB_UGAUSS = const(100)        # 0.0001 gauss  -> +-3.2767 gauss covers +-2.5 gauss
#: The LSB of each of the 12 sample values, in millionths of its VN-100 unit.
SAMPLE_LSB_MICRO = (ATTITUDE_LSB_UDEG, ATTITUDE_LSB_UDEG, ATTITUDE_LSB_UDEG,
                    ACCEL_LSB_UMPS2, ACCEL_LSB_UMPS2, ACCEL_LSB_UMPS2,
                    GYRO_LSB_URPS, GYRO_LSB_URPS, GYRO_LSB_URPS,
                    MAG_LSB_UGAUSS, MAG_LSB_UGAUSS, MAG_LSB_UGAUSS)

MOTION_HEADER_BYTES = const(14)
#: Samples in one full batch: as many as fit in MAX_RF_PAYLOAD with the header (3).
SAMPLES_PER_BATCH = (MAX_RF_PAYLOAD - MOTION_HEADER_BYTES) // SAMPLE_BYTES
#: Accelerometer-only samples (kind 4): x, y, z in milli-g, VN-100 body axes (NED).
ACCEL_VALUES = const(3)
ACCEL_BYTES = const(6)
#: Accelerometer samples in one full kind-4 batch (same 14-byte header): 14.
ACCEL_PER_BATCH = (MAX_RF_PAYLOAD - MOTION_HEADER_BYTES) // ACCEL_BYTES
STATUS_BYTES = const(44)
CONFIG_BYTES = const(16)

_MOTION_HEADER = "<BBBBBHIBH"
_STATUS = "<BBBBBHIBHIHhhhhhhIHHHH"
_CONFIG = "<BBBBHHHHHH"


class MotionPayloadError(ValueError):
    """A payload that is not a valid actimap v1 message (says what is wrong)."""


def samples_for_payload(max_payload, sample_bytes=SAMPLE_BYTES):
    """Samples per batch for a radio whose RF payload limit (``NP``) is ``max_payload`` bytes
    (``sample_bytes``: ``SAMPLE_BYTES`` for motion batches, ``ACCEL_BYTES`` for kind 4)."""
    n = (min(max_payload, MAX_RF_PAYLOAD) - MOTION_HEADER_BYTES) // sample_bytes
    return n if n > 0 else 0


def _put_u16(buf, offset, value):
    buf[offset] = value & 0xFF
    buf[offset + 1] = (value >> 8) & 0xFF


def _put_u32(buf, offset, value):
    buf[offset] = value & 0xFF
    buf[offset + 1] = (value >> 8) & 0xFF
    buf[offset + 2] = (value >> 16) & 0xFF
    buf[offset + 3] = (value >> 24) & 0xFF


def _put_i16(buf, offset, value):
    """Write a signed 16-bit value, saturating instead of wrapping out-of-range values."""
    if value > 32767:
        value = 32767
    elif value < -32768:
        value = -32768
    buf[offset] = value & 0xFF
    buf[offset + 1] = (value >> 8) & 0xFF


def _put_prefix(buf, offset, kind, node_id, location, power_state, seq, node_t_ms):
    buf[offset] = VERSION
    buf[offset + 1] = kind
    buf[offset + 2] = node_id & 0xFF
    buf[offset + 3] = location & 0xFF
    buf[offset + 4] = power_state & 0xFF
    _put_u16(buf, offset + 5, seq)
    _put_u32(buf, offset + 7, node_t_ms)


def _encode_batch_into(buf, offset, kind, values, node_id, location, power_state, seq,
                       node_t_ms, period_ms, samples, n):
    _put_prefix(buf, offset, kind, node_id, location, power_state, seq, node_t_ms)
    buf[offset + 11] = n
    _put_u16(buf, offset + 12, period_ms)
    pos = offset + MOTION_HEADER_BYTES
    for i in range(n * values):
        _put_i16(buf, pos, samples[i])
        pos += 2
    return pos


def encode_motion_into(buf, offset, node_id, location, power_state, seq, node_t_ms,
                       period_ms, samples, n):
    """Write a motion batch of ``n`` samples at ``buf[offset:]``; return the end offset.

    ``samples`` holds ``n * 12`` ints in ``SAMPLE_FIELDS`` order and scaled units (an
    ``array('h')`` filled by ``vn100.parse_ymr_into``); ``node_t_ms`` is the node clock at
    the first sample and ``period_ms`` the spacing of samples.  Allocates nothing.
    """
    return _encode_batch_into(buf, offset, KIND_MOTION, SAMPLE_VALUES, node_id, location,
                              power_state, seq, node_t_ms, period_ms, samples, n)


def encode_accel_into(buf, offset, node_id, location, power_state, seq, node_t_ms,
                      period_ms, samples, n):
    """Write an accelerometer-only batch (kind 4) of ``n`` samples; return the end offset.

    ``samples`` holds ``n * 3`` ints: x, y, z in milli-g in the VN-100 body axes (NED, as
    ``NodeStatus.gravity_mg``).  Same header as a motion batch, and the same ``seq``
    counter, so the host sees a lost batch of either kind as a gap.  Allocates nothing.
    """
    return _encode_batch_into(buf, offset, KIND_ACCEL, ACCEL_VALUES, node_id, location,
                              power_state, seq, node_t_ms, period_ms, samples, n)


class _Batch:
    """A decoded batch; ``samples`` is an ``array('h')`` of ``count * values`` ints."""

    values = SAMPLE_VALUES

    def __init__(self, node_id, location, power_state, seq, node_t_ms, period_ms, samples):
        self.node_id = node_id
        self.location = location
        self.power_state = power_state
        self.seq = seq
        self.node_t_ms = node_t_ms
        self.period_ms = period_ms
        self.samples = samples

    @property
    def count(self):
        return len(self.samples) // self.values

    def sample(self, i):
        """The ``i``-th sample as a tuple of ints."""
        return tuple(self.samples[i * self.values:(i + 1) * self.values])

    def encode(self):
        buf = bytearray(MOTION_HEADER_BYTES + 2 * self.values * self.count)
        _encode_batch_into(buf, 0, self.kind, self.values, self.node_id, self.location,
                           self.power_state, self.seq, self.node_t_ms, self.period_ms,
                           self.samples, self.count)
        return bytes(buf)

    def _key(self):
        return (self.node_id, self.location, self.power_state, self.seq, self.node_t_ms,
                self.period_ms, tuple(self.samples))

    def __eq__(self, other):
        return type(other) is type(self) and self._key() == other._key()

    def __repr__(self):
        return "%s(node_id=%d, location=%d, power_state=%d, seq=%d, node_t_ms=%d, " \
               "period_ms=%d, count=%d)" % (type(self).__name__, self.node_id, self.location,
                                            self.power_state, self.seq, self.node_t_ms,
                                            self.period_ms, self.count)


class MotionBatch(_Batch):
    """A decoded motion batch (kind 1): ``count * 12`` scaled values (``SAMPLE_FIELDS``)."""

    kind = KIND_MOTION
    values = SAMPLE_VALUES


class AccelBatch(_Batch):
    """A decoded accelerometer-only batch (kind 4): ``count * 3`` values, x, y, z in milli-g,
    VN-100 body axes (NED).  No attitude, gyro or magnetometer: the VN-100 was off."""

    kind = KIND_ACCEL
    values = ACCEL_VALUES


class NodeStatus:
    """A node's status report (kind 2).  Mutable, so the firmware keeps one and updates it.

    ``last_attitude`` (yaw, pitch, roll; 0.01 deg, like samples) is the attitude just before
    the node last went to sleep; ``gravity_mg`` (x, y, z in the VN-100 body frame, milli-g)
    is the low-power accelerometer's reading, so heartbeats sent while asleep still say how
    the wearer lies.  ``state_change_t_ms`` is the node clock when ``power_state`` was entered
    (from ``prev_power_state``); ``wake_latency_ms`` the last wake's motion-interrupt to
    first-sample time.  Counters wrap at their field width.
    """

    kind = KIND_STATUS
    _FIELDS = ("node_id", "location", "power_state", "seq", "node_t_ms", "prev_power_state",
               "battery_mv", "state_change_t_ms", "wake_latency_ms", "last_attitude",
               "gravity_mg", "vn100_garbage", "vn100_bad", "tx_failures", "tx_retries",
               "config_seq")

    def __init__(self, node_id=0, location=0, power_state=POWER_ACTIVE, seq=0, node_t_ms=0,
                 prev_power_state=POWER_ACTIVE, battery_mv=0, state_change_t_ms=0,
                 wake_latency_ms=0, last_attitude=(0, 0, 0), gravity_mg=(0, 0, 0),
                 vn100_garbage=0, vn100_bad=0, tx_failures=0, tx_retries=0, config_seq=0):
        self.node_id = node_id
        self.location = location
        self.power_state = power_state
        self.seq = seq
        self.node_t_ms = node_t_ms
        self.prev_power_state = prev_power_state
        self.battery_mv = battery_mv
        self.state_change_t_ms = state_change_t_ms
        self.wake_latency_ms = wake_latency_ms
        self.last_attitude = array("h", last_attitude)
        self.gravity_mg = array("h", gravity_mg)
        self.vn100_garbage = vn100_garbage
        self.vn100_bad = vn100_bad
        self.tx_failures = tx_failures
        self.tx_retries = tx_retries
        self.config_seq = config_seq

    def encode(self):
        buf = bytearray(STATUS_BYTES)
        encode_status_into(buf, 0, self)
        return bytes(buf)

    def _key(self):
        return tuple(tuple(v) if isinstance(v, array) else v
                     for v in (getattr(self, name) for name in self._FIELDS))

    def __eq__(self, other):
        return isinstance(other, NodeStatus) and self._key() == other._key()

    def __repr__(self):
        return "NodeStatus(%s)" % ", ".join(
            "%s=%r" % (name, value) for name, value in zip(self._FIELDS, self._key()))


def encode_status_into(buf, offset, status):
    """Write ``status`` (a ``NodeStatus``) at ``buf[offset:]``; return the end offset.

    Allocates nothing, so the node can report while its heap is locked.
    """
    _put_prefix(buf, offset, KIND_STATUS, status.node_id, status.location,
                status.power_state, status.seq, status.node_t_ms)
    buf[offset + 11] = status.prev_power_state & 0xFF
    _put_u16(buf, offset + 12, status.battery_mv)
    _put_u32(buf, offset + 14, status.state_change_t_ms)
    _put_u16(buf, offset + 18, status.wake_latency_ms)
    attitude = status.last_attitude
    gravity = status.gravity_mg
    for i in range(3):
        _put_i16(buf, offset + 20 + 2 * i, attitude[i])
        _put_i16(buf, offset + 26 + 2 * i, gravity[i])
    _put_u32(buf, offset + 32, status.vn100_garbage)
    _put_u16(buf, offset + 36, status.vn100_bad)
    _put_u16(buf, offset + 38, status.tx_failures)
    _put_u16(buf, offset + 40, status.tx_retries)
    _put_u16(buf, offset + 42, status.config_seq)
    return offset + STATUS_BYTES


class NodeConfig:
    """Host -> node settings (kind 3); the node echoes ``seq`` as ``NodeStatus.config_seq``.

    ``sample_rate_hz``: VN-100 output rate (register 7; 1, 2, 4, 5, 10, 20, 25, 40, 50, 100
    or 200).  ``inactivity_s``: stillness before the node sleeps.  Thresholds are for the
    ADXL362 motion switch in milli-g (11 bits, 0..2047).  ``heartbeat_s``: status period.
    ``node_id`` ``BROADCAST_NODE`` addresses every node.
    """

    kind = KIND_CONFIG
    _FIELDS = ("node_id", "seq", "sample_rate_hz", "inactivity_s", "activity_threshold_mg",
               "inactivity_threshold_mg", "heartbeat_s")

    def __init__(self, node_id=BROADCAST_NODE, seq=0, sample_rate_hz=40, inactivity_s=60,
                 activity_threshold_mg=250, inactivity_threshold_mg=150, heartbeat_s=30):
        self.node_id = node_id
        self.seq = seq
        self.sample_rate_hz = sample_rate_hz
        self.inactivity_s = inactivity_s
        self.activity_threshold_mg = activity_threshold_mg
        self.inactivity_threshold_mg = inactivity_threshold_mg
        self.heartbeat_s = heartbeat_s

    def _key(self):
        return tuple(getattr(self, name) for name in self._FIELDS)

    def __eq__(self, other):
        return isinstance(other, NodeConfig) and self._key() == other._key()

    def __repr__(self):
        return "NodeConfig(%s)" % ", ".join(
            "%s=%r" % (name, value) for name, value in zip(self._FIELDS, self._key()))


def encode_config_into(buf, offset, config):
    """Write ``config`` (a ``NodeConfig``) at ``buf[offset:]``; return the end offset."""
    buf[offset] = VERSION
    buf[offset + 1] = KIND_CONFIG
    buf[offset + 2] = config.node_id & 0xFF
    buf[offset + 3] = 0  # reserved flags, must be zero in version 1
    _put_u16(buf, offset + 4, config.seq)
    _put_u16(buf, offset + 6, config.sample_rate_hz)
    _put_u16(buf, offset + 8, config.inactivity_s)
    _put_u16(buf, offset + 10, config.activity_threshold_mg)
    _put_u16(buf, offset + 12, config.inactivity_threshold_mg)
    _put_u16(buf, offset + 14, config.heartbeat_s)
    return offset + CONFIG_BYTES


def encode_config(config):
    """The payload bytes of ``config`` (host side)."""
    buf = bytearray(CONFIG_BYTES)
    encode_config_into(buf, 0, config)
    return bytes(buf)


def decode_config(payload):
    """Decode a config payload to ``NodeConfig``; ``MotionPayloadError`` if it is not one."""
    message = decode(payload)
    if not isinstance(message, NodeConfig):
        raise MotionPayloadError("expected a config payload (kind %d), got kind %d"
                                 % (KIND_CONFIG, message.kind))
    return message


_KIND_NAMES = {KIND_MOTION: "motion", KIND_ACCEL: "accel"}


def _check_code(value, names, what):
    if value >= len(names):
        raise MotionPayloadError("unknown %s code %d (known: %s)" % (what, value, ", ".join(
            "%d=%s" % (i, name) for i, name in enumerate(names))))


def decode(payload):
    """Decode one payload to ``MotionBatch``, ``NodeStatus``, ``NodeConfig`` or ``AccelBatch``.

    Raises ``MotionPayloadError`` naming the problem: wrong version, unknown kind, a length
    that does not match the kind, or an unknown location / power-state code.
    """
    size = len(payload)
    if size < 3:
        raise MotionPayloadError("payload of %d bytes is shorter than the 3-byte prefix" % size)
    version = payload[0]
    kind = payload[1]
    if version != VERSION:
        raise MotionPayloadError("payload version %d, this decoder speaks version %d"
                                 % (version, VERSION))
    if kind == KIND_MOTION or kind == KIND_ACCEL:
        if size < MOTION_HEADER_BYTES:
            raise MotionPayloadError("%s payload of %d bytes is shorter than its %d-byte "
                                     "header" % (_KIND_NAMES[kind], size, MOTION_HEADER_BYTES))
        (_, _, node_id, location, power_state, seq, node_t_ms, count,
         period_ms) = struct.unpack_from(_MOTION_HEADER, payload, 0)
        cls = MotionBatch if kind == KIND_MOTION else AccelBatch
        expected = MOTION_HEADER_BYTES + 2 * cls.values * count
        if size != expected:
            raise MotionPayloadError("%s payload says %d samples (%d bytes) but has %d "
                                     "bytes" % (_KIND_NAMES[kind], count, expected, size))
        _check_code(location, LOCATIONS, "location")
        _check_code(power_state, POWER_STATES, "power state")
        samples = array("h", struct.unpack_from("<%dh" % (count * cls.values), payload,
                                                MOTION_HEADER_BYTES))
        return cls(node_id, location, power_state, seq, node_t_ms, period_ms, samples)
    if kind == KIND_STATUS:
        if size != STATUS_BYTES:
            raise MotionPayloadError("status payload has %d bytes, expected %d"
                                     % (size, STATUS_BYTES))
        v = struct.unpack_from(_STATUS, payload, 0)
        _check_code(v[3], LOCATIONS, "location")
        _check_code(v[4], POWER_STATES, "power state")
        _check_code(v[7], POWER_STATES, "previous power state")
        return NodeStatus(node_id=v[2], location=v[3], power_state=v[4], seq=v[5],
                          node_t_ms=v[6], prev_power_state=v[7], battery_mv=v[8],
                          state_change_t_ms=v[9], wake_latency_ms=v[10],
                          last_attitude=v[11:14], gravity_mg=v[14:17], vn100_garbage=v[17],
                          vn100_bad=v[18], tx_failures=v[19], tx_retries=v[20],
                          config_seq=v[21])
    if kind == KIND_CONFIG:
        if size != CONFIG_BYTES:
            raise MotionPayloadError("config payload has %d bytes, expected %d"
                                     % (size, CONFIG_BYTES))
        v = struct.unpack_from(_CONFIG, payload, 0)
        if v[3] != 0:
            raise MotionPayloadError("config flags byte is 0x%02X; version 1 requires 0" % v[3])
        return NodeConfig(node_id=v[2], seq=v[4], sample_rate_hz=v[5], inactivity_s=v[6],
                          activity_threshold_mg=v[7], inactivity_threshold_mg=v[8],
                          heartbeat_s=v[9])
    raise MotionPayloadError("unknown payload kind %d (motion=%d, status=%d, config=%d, "
                             "accel=%d)" % (kind, KIND_MOTION, KIND_STATUS, KIND_CONFIG,
                                            KIND_ACCEL))


def scaled_to_vn100_units(samples):
    """Host side: an (n, 12) float64 array of samples in VN-100 units (deg, m/s², rad/s, G)."""
    import numpy as np
    raw = np.asarray(samples, dtype=np.float64).reshape(-1, SAMPLE_VALUES)
    return raw * (np.asarray(SAMPLE_LSB_MICRO, dtype=np.float64) * 1e-6)


class SiSamples:
    """A batch in SI units and REP-103 axes (numpy arrays, one row per sample).

    ``t_node_s`` (n,): node clock of each sample; ``attitude_rad`` (n, 3): roll, pitch, yaw of
    the sensor's FLU body in ENU; ``accel_mps2``, ``gyro_rps``, ``mag_t`` (n, 3): FLU body.
    """

    def __init__(self, t_node_s, attitude_rad, accel_mps2, gyro_rps, mag_t):
        self.t_node_s = t_node_s
        self.attitude_rad = attitude_rad
        self.accel_mps2 = accel_mps2
        self.gyro_rps = gyro_rps
        self.mag_t = mag_t


def motion_to_si(batch):
    """Convert a ``MotionBatch`` to SI, REP-103 (host only; imports numpy here).

    The VN-100 reports in its NED body frame (x forward, y right, z down) with yaw measured
    clockwise from north.  REP-103 wants FLU body axes (x forward, y left, z up) in ENU:
    vectors become (x, -y, -z); roll is unchanged, pitch changes sign, and yaw becomes
    pi/2 - yaw (north, yaw 0 in NED, is +pi/2 in ENU), wrapped to [-pi, pi).
    Units: degrees -> radians, gauss -> tesla (1 G = 1e-4 T); accelerations stay m/s²
    (a level sensor at rest reads +9.81 on z, as ROS ``sensor_msgs/Imu`` expects).
    """
    import numpy as np
    values = scaled_to_vn100_units(batch.samples)
    flip = np.array([1.0, -1.0, -1.0])
    yaw_ned = np.radians(values[:, 0])
    pitch_ned = np.radians(values[:, 1])
    roll_ned = np.radians(values[:, 2])
    yaw_enu = np.mod(np.pi / 2 - yaw_ned + np.pi, 2 * np.pi) - np.pi
    attitude = np.stack([roll_ned, -pitch_ned, yaw_enu], axis=1)
    t = (batch.node_t_ms + batch.period_ms * np.arange(len(values))) * 1e-3
    return SiSamples(t_node_s=t, attitude_rad=attitude, accel_mps2=values[:, 3:6] * flip,
                     gyro_rps=values[:, 6:9] * flip, mag_t=values[:, 9:12] * flip * 1e-4)


#: m/s² per milli-g (standard gravity).
MPS2_PER_MG = 9.80665e-3


def accel_to_si(batch):
    """An ``AccelBatch`` in SI, REP-103 (host only): ``(t_node_s (n,), accel_mps2 (n, 3))``.

    Milli-g in the VN-100's NED body axes -> m/s² in FLU body axes, ``(x, -y, -z)`` as in
    ``motion_to_si``, so a level node at rest reads about +9.81 on z from either kind.
    """
    import numpy as np
    raw = np.asarray(batch.samples, dtype=np.float64).reshape(-1, ACCEL_VALUES)
    accel = raw * MPS2_PER_MG * np.array([1.0, -1.0, -1.0])
    t = (batch.node_t_ms + batch.period_ms * np.arange(len(raw))) * 1e-3
    return t, accel
