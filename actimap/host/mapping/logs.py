"""Recorded laser + odometry logs: the ``mines`` format of the classic URG-04LX logs,
actimap's own JSON-lines format (docs/logs.md), and any ROS 2 bag (``ros2``) with a
``sensor_msgs/msg/LaserScan`` topic and odometry (``nav_msgs/msg/Odometry``) or ``/tf``.

Both readers stream: a log is read a line at a time and yields host messages
(:class:`~host.messages.Odometry` and :class:`~host.messages.LaserScan`, SI units, REP-103,
REP-117 special ranges) in time order, so a long log never has to fit in memory.  A missing
file or a garbled line is an :class:`~host.errors.InputError` naming the file and the line;
so is a line longer than ``MAX_LINE_CHARS`` (docs/limits.md), which is read no further.
"""

import json
import math
import os
from collections.abc import Iterable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from actimap.host import validate
from actimap.host.atomic import write_text
from actimap.host.errors import InputError
from actimap.host.geometry import wrap
from actimap.host.messages import LaserScan, Odometry

FORMATS = ("mines", "actimap", "ros2", "recording")
#: The longest line either format has a use for: a scan of 683 ranges is ~5 kB.
MAX_LINE_CHARS = 1 << 20

# -- the mines format (../shared/data/README.md) ----------------------------------------
# The MinesRover's published geometry (the BreezySLAM examples for exp1.dat / exp2.dat).
MINES_TICKS_PER_TURN = 2000
MINES_WHEEL_RADIUS_M = 0.077
MINES_HALF_AXLE_M = 0.165
MINES_LASER_AHEAD_M = 0.145
_MINES_FIRST_RANGE = 24
_MINES_TOKENS = _MINES_FIRST_RANGE + 683
_INT64 = 1 << 63
# URG-04LX geometry (SCIP PP: ARES 1024, AMIN 44, AMAX 725, AFRT 384, SCAN 600 rpm,
# DMIN 20 mm, DMAX 5600 mm).  The log holds 683 values from step 44; step 726 lies past
# AMAX, so only the first 682 (steps 44–725) are rays of the device's documented span.
_URG_ARES = 1024
_URG_AFRT = 384
_URG_AMIN = 44
_URG_STEPS = 725 - 44 + 1
_URG_SCAN_S = 0.1
_URG_MIN_MM = 20
_URG_MAX_MM = 5600


@dataclass(frozen=True)
class LaserLog:
    """An opened log: where the laser sits on the robot, and its messages on iteration.

    ``laser_pose``: (x, y, yaw) of the laser in ``base_link`` (metres, radians).
    Iterating yields :class:`Odometry` and :class:`LaserScan` records in time order; the
    file is opened anew for each iteration.
    """

    path: str
    format: str
    laser_pose: tuple

    def __iter__(self):
        reader = _read_mines if self.format == "mines" else _read_actimap_records
        return reader(self.path)


def open_log(
    path: str | os.PathLike, log_format: str | None = None, topics: "RosTopicNames | None" = None
) -> "LaserLog | RosBagLog | RecordingLog":
    """Open a log in ``mines``, ``actimap`` or ``ros2`` format (guessed from its first
    bytes if None: MCAP's magic or a rosbag2 folder is ``ros2``).  ``topics``: the
    :class:`RosTopicNames` a ROS 2 bag is read with (default: the REP-105 names)."""
    path = os.fspath(path)
    if log_format is None:
        log_format = _sniff(path)
    if log_format == "ros2":
        return RosBagLog.open(path, topics or RosTopicNames())
    if log_format == "recording":
        return RecordingLog.open(path)
    if log_format == "mines":
        _must_exist(path)
        return LaserLog(path, "mines", (MINES_LASER_AHEAD_M, 0.0, 0.0))
    if log_format == "actimap":
        return LaserLog(path, "actimap", _read_actimap_header(path))
    raise InputError(f"{path}: unknown log format '{log_format}' (use one of {', '.join(FORMATS)})")


def _must_exist(path) -> None:
    validate.open_regular(path, "log file", "check the LOG path").close()


def _sniff(path):
    """``ros2`` for a bag (``recording`` if actimap wrote it), ``recording`` or
    ``actimap`` for JSON Lines by their headers, else ``mines``."""
    if os.path.isdir(path) and os.path.exists(os.path.join(path, "metadata.yaml")):
        return _bag_kind(path)
    _must_exist(path)
    with open(path, "rb") as handle:
        head = handle.read(64).lstrip()
    if head.startswith(_MCAP_MAGIC):
        return _bag_kind(path)
    if head.startswith(b"{"):
        return "recording" if head.startswith(_RECORDING_HEAD) else "actimap"
    return "mines"


def _bag_kind(path):
    from actimap.host.rosbag import HEADER_TOPIC

    with _bag(path) as reader:
        return "recording" if any(c.topic == HEADER_TOPIC for c in reader.connections) else "ros2"


def mines_scan(t: float, ranges_mm: Sequence[float]) -> LaserScan:
    """A :class:`LaserScan` from one mines-format line's URG-04LX values (millimetres).

    ``t`` is the line's timestamp, taken as the end of the sweep (when the scan was read,
    as the encoders were): the LaserScan stamp is its first ray, one sweep earlier.  The
    maps of exp1/exp2 are straighter under this reading than with the stamp at the first
    ray.  0 is "no return" (+inf, REP-117); 1–19 are URG error codes (NaN, invalid).
    """
    values = np.asarray(ranges_mm[:_URG_STEPS], dtype=np.float64)
    ranges = values / 1000.0
    ranges[values == 0] = math.inf
    ranges[(values > 0) & (values < _URG_MIN_MM)] = math.nan
    step = 2.0 * math.pi / _URG_ARES
    time_increment = _URG_SCAN_S / _URG_ARES
    return LaserScan(
        t=t - (len(values) - 1) * time_increment,
        angle_min=(_URG_AMIN - _URG_AFRT) * step,
        angle_increment=step,
        time_increment=time_increment,
        scan_time=_URG_SCAN_S,
        range_min=_URG_MIN_MM / 1000.0,
        range_max=_URG_MAX_MM / 1000.0,
        ranges=ranges,
    )


class WheelOdometry:
    """Dead reckoning of a differential drive from cumulative wheel encoder counts.

    ``update(t, left_counts, right_counts)`` returns the :class:`Odometry` pose of
    ``base_link`` in ``odom`` (the first call is the origin), integrating each step along
    its mean heading.
    """

    def __init__(self, ticks_per_turn: float, wheel_radius_m: float, half_axle_m: float) -> None:
        self._metres_per_tick = 2.0 * math.pi * wheel_radius_m / ticks_per_turn
        self._axle_m = 2.0 * half_axle_m
        self._last: tuple[float, int, int] | None = None  # (t, left, right) counts
        self.x = self.y = self.yaw = 0.0

    def update(self, t: float, left_counts: int, right_counts: int) -> Odometry:
        v = w = 0.0
        if self._last is not None:
            t0, left0, right0 = self._last
            d_left = (left_counts - left0) * self._metres_per_tick
            d_right = (right_counts - right0) * self._metres_per_tick
            distance = 0.5 * (d_left + d_right)
            turn = (d_right - d_left) / self._axle_m
            heading = self.yaw + 0.5 * turn
            self.x += distance * math.cos(heading)
            self.y += distance * math.sin(heading)
            self.yaw = wrap(self.yaw + turn)
            dt = t - t0
            if dt > 0:
                v, w = distance / dt, turn / dt
        self._last = (t, left_counts, right_counts)
        return Odometry(t=t, x=self.x, y=self.y, yaw=self.yaw, v_mps=v, w_rps=w)


def _read_mines(path):
    odometry = WheelOdometry(MINES_TICKS_PER_TURN, MINES_WHEEL_RADIUS_M, MINES_HALF_AXLE_M)
    with _open_text(path) as handle:
        for number, line in _lines(path, handle):
            tokens = line.split()
            if not tokens:
                continue
            if len(tokens) != _MINES_TOKENS:
                raise InputError(
                    f"{path}:{number}: expected {_MINES_TOKENS} numbers "
                    f"(timestamp, encoders, 683 ranges), found {len(tokens)}"
                )
            try:
                stamp, left, right = int(tokens[0]), int(tokens[2]), int(tokens[3])
                ranges_mm = np.array(tokens[_MINES_FIRST_RANGE:], dtype=np.int64)
                if not all(-_INT64 <= v < _INT64 for v in (stamp, left, right)):
                    raise OverflowError
            except (ValueError, OverflowError):
                raise InputError(
                    f"{path}:{number}: timestamp, encoder counts and ranges must be 64-bit integers"
                ) from None
            t = stamp * 1e-6
            yield odometry.update(t, left, right)
            yield mines_scan(t, ranges_mm)


def _open_text(path):
    try:
        # Undecodable bytes become U+FFFD, which then fails to parse with the line named.
        return open(path, encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise InputError(f"{path}: no such log file") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read the log ({err.strerror})") from None


def _lines(path, handle):
    """(number, line) from 1, each line read no further than ``MAX_LINE_CHARS``."""
    for number, line in enumerate(iter(lambda: handle.readline(MAX_LINE_CHARS + 1), ""), start=1):
        if len(line) > MAX_LINE_CHARS:
            raise InputError(
                f"{path}:{number}: longer than {MAX_LINE_CHARS} characters, "
                "so not a log line (docs/limits.md)"
            )
        yield number, line


# -- the actimap format (docs/logs.md) --------------------------------------------------
ACTIMAP_LOG_VERSION = 1


def _read_actimap_header(path):
    _must_exist(path)
    with _open_text(path) as handle:
        _, first = next(_lines(path, handle), (1, ""))
    header = _json_line(path, 1, first)
    if header.get("type") != "header" or header.get("version") != ACTIMAP_LOG_VERSION:
        raise InputError(
            f"{path}:1: expected the header "
            f'{{"type": "header", "version": {ACTIMAP_LOG_VERSION}, ...}}'
        )
    pose = header.get("laser_pose", [0.0, 0.0, 0.0])
    try:
        if not (isinstance(pose, list) and len(pose) == 3):
            raise validate.Invalid("expected three numbers")
        # The laser sits on the robot: within a few metres of base_link, yaw within a turn.
        return tuple(float(validate.number(v, -10.0, 10.0)) for v in pose)
    except validate.Invalid as err:
        raise InputError(f"{path}:1: laser_pose must be [x_m, y_m, yaw_rad] ({err})") from None


def _json_line(path, number, line):
    try:
        record = json.loads(line)
    except json.JSONDecodeError as err:
        raise InputError(f"{path}:{number}: not a JSON record ({err.msg})") from None
    except (ValueError, RecursionError):  # a 5000-digit number; arrays nested 10^5 deep
        raise InputError(f"{path}:{number}: not a JSON record of a log") from None
    if not isinstance(record, dict):
        raise InputError(f"{path}:{number}: expected a JSON object")
    return record


_SCAN_KEYS = (
    "t",
    "angle_min",
    "angle_increment",
    "time_increment",
    "scan_time",
    "range_min",
    "range_max",
)
_ODOM_KEYS = ("t", "x", "y", "yaw")


def _read_actimap_records(path):
    with _open_text(path) as handle:
        for number, line in _lines(path, handle):
            if number == 1 or not line.strip():
                continue
            record = _json_line(path, number, line)
            kind = record.get("type")
            try:
                if kind == "scan":
                    yield _scan_from_record(record)
                elif kind == "odom":
                    yield Odometry(
                        t=float(record["t"]),
                        x=float(record["x"]),
                        y=float(record["y"]),
                        yaw=float(record["yaw"]),
                        v_mps=float(record.get("v_mps", 0.0)),
                        w_rps=float(record.get("w_rps", 0.0)),
                        bumped=bool(record.get("bumped", False)),
                    )
                else:
                    raise InputError(
                        f"{path}:{number}: unknown record type {kind!r} (expected 'scan' or 'odom')"
                    )
            except KeyError as err:
                raise InputError(f"{path}:{number}: {kind} record lacks {err.args[0]!r}") from None
            except (TypeError, ValueError, OverflowError):
                raise InputError(
                    f"{path}:{number}: {kind} record has a non-numeric field"
                ) from None


def _scan_from_record(record):
    fields = {key: float(record[key]) for key in _SCAN_KEYS}
    ranges = np.array(
        [math.nan if value is None else float(value) for value in record["ranges"]],
        dtype=np.float64,
    )
    return LaserScan(ranges=ranges, **fields)


def record_line(message: LaserScan | Odometry) -> str:
    """One actimap-log line (JSON, no newline) for an Odometry or LaserScan message."""
    record: dict[str, Any]
    if isinstance(message, LaserScan):
        record = {"type": "scan"}
        record.update({key: getattr(message, key) for key in _SCAN_KEYS})
        record["ranges"] = [_range_value(r) for r in message.ranges.tolist()]
    elif isinstance(message, Odometry):
        record = {
            "type": "odom",
            "t": message.t,
            "x": message.x,
            "y": message.y,
            "yaw": message.yaw,
            "v_mps": message.v_mps,
            "w_rps": message.w_rps,
        }
        if message.bumped:
            record["bumped"] = True
    else:
        raise TypeError(
            f"an actimap log holds LaserScan and Odometry, not {type(message).__name__}"
        )
    return json.dumps(record, separators=(",", ":"), allow_nan=False)


def _range_value(metres):
    if math.isnan(metres):
        return None
    if math.isinf(metres):
        return "inf" if metres > 0 else "-inf"
    return round(metres, 4)


def header_line(laser_pose: Sequence[float] = (0.0, 0.0, 0.0), source: str = "") -> str:
    """The first line of an actimap log."""
    header = {
        "type": "header",
        "version": ACTIMAP_LOG_VERSION,
        "laser_pose": [float(v) for v in laser_pose],
    }
    if source:
        header["source"] = source
    return json.dumps(header, separators=(",", ":"))


def write_actimap_log(
    path: str | os.PathLike,
    messages: Iterable[LaserScan | Odometry],
    laser_pose: Sequence[float] = (0.0, 0.0, 0.0),
    source: str = "",
) -> None:
    """Write ``messages`` (Odometry / LaserScan, time order) as an actimap log, atomically."""
    lines = [header_line(laser_pose, source)]
    lines.extend(record_line(message) for message in messages)
    write_text(path, "\n".join(lines) + "\n")


# -- ROS 2 bags (rosbags' AnyReader: MCAP or SQLite rosbag2, and ROS 1 bags too) --------
_MCAP_MAGIC = b"\x89MCAP"
#: How a JSON Lines recording (host/recording.py) begins.
_RECORDING_HEAD = b'{"format": "actimap-recording"'
_SCAN_TYPE = "sensor_msgs/msg/LaserScan"
_ODOM_TYPE = "nav_msgs/msg/Odometry"
_TF_TYPE = "tf2_msgs/msg/TFMessage"


@dataclass(frozen=True)
class RosTopicNames:
    """Where a ROS 2 bag keeps what the SLAM needs: the scan topic; odometry from
    ``odom`` (nav_msgs/Odometry) if the bag has it, else the ``odom_frame → base_frame``
    transforms on ``tf``; the laser's mounting from ``tf_static`` (``base_frame`` → the
    scan's frame), else the laser sits at ``base_frame``."""

    scan: str = "/scan"
    odom: str = "/odom"
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    odom_frame: str = "odom"
    base_frame: str = "base_link"


def _stamp(header):
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _yaw(q):
    """Heading (rad) of a geometry_msgs/Quaternion (REP-103 ZYX)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _frame(name):
    return name.lstrip("/")


@dataclass(frozen=True)
class RosBagLog:
    """A ROS 2 bag opened as a log (the :class:`LaserLog` interface): ``scans`` counts
    the scan topic's messages; iterating yields :class:`Odometry` and :class:`LaserScan`
    in the bag's order, stamped with their headers' times (REP-117 ranges as they are)."""

    path: str
    format: str
    laser_pose: tuple
    topics: RosTopicNames
    odometry_topic: str
    scans: int

    @classmethod
    def open(cls, path: str | os.PathLike, topics: RosTopicNames) -> "RosBagLog":
        with _bag(path) as reader:
            kinds = {c.topic: c.msgtype for c in reader.connections}
            if kinds.get(topics.scan) != _SCAN_TYPE:
                found = sorted(t for t, k in kinds.items() if k == _SCAN_TYPE)
                raise InputError(
                    f"{path}: no {_SCAN_TYPE} topic {topics.scan} (LaserScan "
                    f"topics: {', '.join(found) or 'none'}); choose one with "
                    "--scan-topic"
                )
            if kinds.get(topics.odom) == _ODOM_TYPE:
                odometry_topic = topics.odom
            elif kinds.get(topics.tf) == _TF_TYPE:
                odometry_topic = topics.tf
            else:
                raise InputError(
                    f"{path}: no odometry: neither {_ODOM_TYPE} on "
                    f"{topics.odom} nor {_TF_TYPE} on {topics.tf}; name them "
                    "with --odom-topic or --tf-topic"
                )
            scans = sum(c.msgcount for c in reader.connections if c.topic == topics.scan)
            laser_pose = _laser_pose(reader, topics)
        return cls(os.fspath(path), "ros2", laser_pose, topics, odometry_topic, scans)

    def __iter__(self):
        topics = self.topics
        odom_frame, base_frame = _frame(topics.odom_frame), _frame(topics.base_frame)
        with _bag(self.path) as reader:
            wanted = [
                c for c in reader.connections if c.topic in (topics.scan, self.odometry_topic)
            ]
            last = None
            messages = reader.messages(connections=wanted)
            read = 0
            while True:
                try:
                    connection, _, raw = next(messages)
                    msg = reader.deserialize(raw, connection.msgtype)
                except StopIteration:
                    break
                except Exception as err:  # rosbags' ReaderError, SerdeError: a damaged bag
                    raise InputError(
                        f"{self.path}: damaged after {read} of the messages "
                        f"mapped from it ({err}); the rest cannot be read"
                    ) from None
                read += 1
                if connection.topic == topics.scan:
                    yield LaserScan(
                        t=_stamp(msg.header),
                        angle_min=float(msg.angle_min),
                        angle_increment=float(msg.angle_increment),
                        time_increment=float(msg.time_increment),
                        scan_time=float(msg.scan_time),
                        range_min=float(msg.range_min),
                        range_max=float(msg.range_max),
                        ranges=np.asarray(msg.ranges, dtype=np.float64),
                    )
                elif connection.msgtype == _ODOM_TYPE:
                    pose, twist = msg.pose.pose, msg.twist.twist
                    yield Odometry(
                        t=_stamp(msg.header),
                        x=float(pose.position.x),
                        y=float(pose.position.y),
                        yaw=_yaw(pose.orientation),
                        v_mps=float(twist.linear.x),
                        w_rps=float(twist.angular.z),
                    )
                else:
                    for transform in msg.transforms:
                        if (
                            _frame(transform.header.frame_id) != odom_frame
                            or _frame(transform.child_frame_id) != base_frame
                        ):
                            continue
                        last = _tf_odometry(transform, last)
                        yield last


@contextmanager
def _bag(path):
    """The bag open for reading; one that is missing or unreadable is an InputError."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    if not os.path.exists(path):
        raise InputError(f"{path}: no such bag")
    try:
        reader = AnyReader([Path(path)])
        reader.open()
    except Exception as err:  # rosbags' AnyReaderError and friends: not a readable bag
        raise InputError(f"{path}: not a readable ROS bag ({err})") from None
    try:
        yield reader
    finally:
        reader.close()


def _laser_pose(reader, topics):
    """The scan frame in ``base_frame`` from the first matching static transform."""
    scan = next((c for c in reader.connections if c.topic == topics.scan), None)
    static = [
        c for c in reader.connections if c.topic == topics.tf_static and c.msgtype == _TF_TYPE
    ]
    if scan is None or not static:
        return (0.0, 0.0, 0.0)
    for _, _, raw in reader.messages(connections=[scan]):
        laser_frame = _frame(reader.deserialize(raw, scan.msgtype).header.frame_id)
        break
    else:
        return (0.0, 0.0, 0.0)
    for connection, _, raw in reader.messages(connections=static):
        for transform in reader.deserialize(raw, connection.msgtype).transforms:
            if (
                _frame(transform.header.frame_id) == _frame(topics.base_frame)
                and _frame(transform.child_frame_id) == laser_frame
            ):
                offset = transform.transform.translation
                return (float(offset.x), float(offset.y), _yaw(transform.transform.rotation))
    return (0.0, 0.0, 0.0)


def _tf_odometry(transform, last):
    """Odometry of one ``odom → base_link`` transform, its speeds from the previous one."""
    offset = transform.transform.translation
    odom = Odometry(
        t=_stamp(transform.header),
        x=float(offset.x),
        y=float(offset.y),
        yaw=_yaw(transform.transform.rotation),
    )
    if last is not None and odom.t > last.t:
        dt = odom.t - last.t
        odom = Odometry(
            t=odom.t,
            x=odom.x,
            y=odom.y,
            yaw=odom.yaw,
            v_mps=((odom.x - last.x) * math.cos(last.yaw) + (odom.y - last.y) * math.sin(last.yaw))
            / dt,
            w_rps=wrap(odom.yaw - last.yaw) / dt,
        )
    return odom


# -- actimap recordings (``actimap run --record``: JSON Lines or a bag) --------------------
@dataclass(frozen=True)
class RecordingLog:
    """A recording opened as a log: the odometry and scans exactly as the recording
    pipeline took them (a bag's ``/actimap/input/*``, not its float32 ``/scan``), so
    ``actimap map`` gives one map for a recording and for its export.  The laser sits
    where the pipeline's SLAM puts it (its default mounting)."""

    path: str
    format: str
    laser_pose: tuple
    scans: int

    @classmethod
    def open(cls, path: str | os.PathLike) -> "RecordingLog":
        from actimap.host.mapping.slam import SlamConfig
        from actimap.host.recording import open_recording
        from actimap.host.rosbag import INPUT_TOPICS, BagRecording

        recording = open_recording(path)  # checks the header: one line if it is wrong
        if isinstance(recording, BagRecording):
            topic = INPUT_TOPICS[LaserScan][0]
            with _bag(path) as reader:
                scans = sum(c.msgcount for c in reader.connections if c.topic == topic)
        else:
            with open(path, "rb") as handle:
                scans = sum(
                    line.startswith(b'{"type":"LaserScan"')
                    for line in iter(lambda: handle.readline(MAX_LINE_CHARS), b"")
                )
        return cls(os.fspath(path), "recording", SlamConfig().laser_pose, scans)

    def __iter__(self):
        from actimap.host.recording import open_recording

        for message in open_recording(self.path):
            if isinstance(message, (LaserScan, Odometry)):
                yield message
