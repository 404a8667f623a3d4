"""Recorded laser + odometry logs: the ``mines`` format of the classic URG-04LX logs, and
actimap's own JSON-lines format (docs/logs.md).

Both readers stream: a log is read a line at a time and yields host messages
(:class:`~host.messages.Odometry` and :class:`~host.messages.LaserScan`, SI units, REP-103,
REP-117 special ranges) in time order, so a long log never has to fit in memory.  A missing
file or a garbled line is an :class:`~host.errors.InputError` naming the file and the line;
so is a line longer than ``MAX_LINE_CHARS`` (docs/limits.md), which is read no further.
"""

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from actimap.host import validate
from actimap.host.atomic import write_text
from actimap.host.errors import InputError
from actimap.host.geometry import wrap
from actimap.host.messages import LaserScan, Odometry

FORMATS = ("mines", "actimap")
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


def open_log(path, log_format=None):
    """Open a log in ``mines`` or ``actimap`` format (guessed from its first byte if None)."""
    path = os.fspath(path)
    if log_format is None:
        log_format = _sniff(path)
    if log_format == "mines":
        _must_exist(path)
        return LaserLog(path, "mines", (MINES_LASER_AHEAD_M, 0.0, 0.0))
    if log_format == "actimap":
        return LaserLog(path, "actimap", _read_actimap_header(path))
    raise InputError(f"{path}: unknown log format '{log_format}' (use one of {', '.join(FORMATS)})")


def _must_exist(path):
    validate.open_regular(path, "log file", "check the LOG path").close()


def _sniff(path):
    _must_exist(path)
    with open(path, "rb") as handle:
        head = handle.read(64).lstrip()
    return "actimap" if head.startswith(b"{") else "mines"


def mines_scan(t, ranges_mm):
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
    return LaserScan(t=t - (len(values) - 1) * time_increment,
                     angle_min=(_URG_AMIN - _URG_AFRT) * step, angle_increment=step,
                     time_increment=time_increment, scan_time=_URG_SCAN_S,
                     range_min=_URG_MIN_MM / 1000.0, range_max=_URG_MAX_MM / 1000.0,
                     ranges=ranges)


class WheelOdometry:
    """Dead reckoning of a differential drive from cumulative wheel encoder counts.

    ``update(t, left_counts, right_counts)`` returns the :class:`Odometry` pose of
    ``base_link`` in ``odom`` (the first call is the origin), integrating each step along
    its mean heading.
    """

    def __init__(self, ticks_per_turn, wheel_radius_m, half_axle_m):
        self._metres_per_tick = 2.0 * math.pi * wheel_radius_m / ticks_per_turn
        self._axle_m = 2.0 * half_axle_m
        self._last = None
        self.x = self.y = self.yaw = 0.0

    def update(self, t, left_counts, right_counts):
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
                raise InputError(f"{path}:{number}: expected {_MINES_TOKENS} numbers "
                                 f"(timestamp, encoders, 683 ranges), found {len(tokens)}")
            try:
                stamp, left, right = int(tokens[0]), int(tokens[2]), int(tokens[3])
                ranges_mm = np.array(tokens[_MINES_FIRST_RANGE:], dtype=np.int64)
                if not all(-_INT64 <= v < _INT64 for v in (stamp, left, right)):
                    raise OverflowError
            except (ValueError, OverflowError):
                raise InputError(f"{path}:{number}: timestamp, encoder counts and ranges "
                                 f"must be 64-bit integers") from None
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
    for number, line in enumerate(iter(lambda: handle.readline(MAX_LINE_CHARS + 1), ""),
                                  start=1):
        if len(line) > MAX_LINE_CHARS:
            raise InputError(f"{path}:{number}: longer than {MAX_LINE_CHARS} characters, "
                             "so not a log line (docs/limits.md)")
        yield number, line


# -- the actimap format (docs/logs.md) --------------------------------------------------
ACTIMAP_LOG_VERSION = 1


def _read_actimap_header(path):
    _must_exist(path)
    with _open_text(path) as handle:
        _, first = next(_lines(path, handle), (1, ""))
    header = _json_line(path, 1, first)
    if header.get("type") != "header" or header.get("version") != ACTIMAP_LOG_VERSION:
        raise InputError(f"{path}:1: expected the header "
                         f'{{"type": "header", "version": {ACTIMAP_LOG_VERSION}, ...}}')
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
    except (ValueError, RecursionError):   # a 5000-digit number; arrays nested 10^5 deep
        raise InputError(f"{path}:{number}: not a JSON record of a log") from None
    if not isinstance(record, dict):
        raise InputError(f"{path}:{number}: expected a JSON object")
    return record


_SCAN_KEYS = ("t", "angle_min", "angle_increment", "time_increment", "scan_time",
              "range_min", "range_max")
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
                    yield Odometry(t=float(record["t"]), x=float(record["x"]),
                                   y=float(record["y"]), yaw=float(record["yaw"]),
                                   v_mps=float(record.get("v_mps", 0.0)),
                                   w_rps=float(record.get("w_rps", 0.0)),
                                   bumped=bool(record.get("bumped", False)))
                else:
                    raise InputError(f"{path}:{number}: unknown record type {kind!r} "
                                     f"(expected 'scan' or 'odom')")
            except KeyError as err:
                raise InputError(f"{path}:{number}: {kind} record lacks {err.args[0]!r}") from None
            except (TypeError, ValueError, OverflowError):
                raise InputError(f"{path}:{number}: {kind} record has a non-numeric field") from None


def _scan_from_record(record):
    fields = {key: float(record[key]) for key in _SCAN_KEYS}
    ranges = np.array([math.nan if value is None else float(value)
                       for value in record["ranges"]], dtype=np.float64)
    return LaserScan(ranges=ranges, **fields)


def record_line(message):
    """One actimap-log line (JSON, no newline) for an Odometry or LaserScan message."""
    if isinstance(message, LaserScan):
        record = {"type": "scan"}
        record.update({key: getattr(message, key) for key in _SCAN_KEYS})
        record["ranges"] = [_range_value(r) for r in message.ranges.tolist()]
    elif isinstance(message, Odometry):
        record = {"type": "odom", "t": message.t, "x": message.x, "y": message.y,
                  "yaw": message.yaw, "v_mps": message.v_mps, "w_rps": message.w_rps}
        if message.bumped:
            record["bumped"] = True
    else:
        raise TypeError(f"an actimap log holds LaserScan and Odometry, not {type(message).__name__}")
    return json.dumps(record, separators=(",", ":"), allow_nan=False)


def _range_value(metres):
    if math.isnan(metres):
        return None
    if math.isinf(metres):
        return "inf" if metres > 0 else "-inf"
    return round(metres, 4)


def header_line(laser_pose=(0.0, 0.0, 0.0), source=""):
    """The first line of an actimap log."""
    header = {"type": "header", "version": ACTIMAP_LOG_VERSION,
              "laser_pose": [float(v) for v in laser_pose]}
    if source:
        header["source"] = source
    return json.dumps(header, separators=(",", ":"))


def write_actimap_log(path, messages, laser_pose=(0.0, 0.0, 0.0), source=""):
    """Write ``messages`` (Odometry / LaserScan, time order) as an actimap log, atomically."""
    lines = [header_line(laser_pose, source)]
    lines.extend(record_line(message) for message in messages)
    write_text(path, "\n".join(lines) + "\n")
