"""``actimap map LOG [--format mines|actimap|ros2] [--out DIR]``: a map from a recorded log.

A ROS 2 bag (``--format ros2``, or guessed from MCAP's magic or a rosbag2 folder) is read
with ``rosbags``: any bag with a LaserScan topic and odometry or tf, topic and frame names
as options, so the SLAM runs on other people's recordings.  A recording of actimap's own
(``--format recording``; JSON Lines or a bag actimap wrote, guessed from its header) gives
its exact scans and odometry, so a recording and its export map alike.

Replays the log's odometry and laser scans through the SLAM as fast as it can and writes,
atomically, ``map.pgm`` + ``map.yaml`` (ROS map_server) and ``map.png`` (the map with the
robot's path: green start, red end) into DIR.  Progress goes to stderr; the summary, with
the scans per second, to stdout.  A missing or garbled log is one line naming the file and
the line (exit 2); so is a log whose odometry jumps so far, or a ``--resolution`` so fine,
that the map would outgrow ``grid.MAX_CELLS``, and one with no laser return to map
(docs/limits.md).
"""

import argparse
import os
import sys
import time

from actimap.host.mapping.logs import RosTopicNames

HELP = "build an occupancy map offline from a recorded laser + odometry log"

_PROGRESS_EVERY_S = 0.5
#: Cell sizes ``--resolution`` accepts (m): the URG-04LX measures to 1 cm.
RESOLUTION_RANGE_M = (0.01, 1.0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="the recorded log (docs/logs.md)")
    parser.add_argument(
        "--format",
        dest="log_format",
        choices=("mines", "actimap", "ros2", "recording"),
        default=None,
        help="log format: ros2 for any ROS 2 bag with a LaserScan and "
        "odometry or tf, recording for `actimap run --record` (default: "
        "guessed from the file)",
    )
    defaults = RosTopicNames()
    ros2 = parser.add_argument_group("ROS 2 bags (--format ros2)")
    ros2.add_argument(
        "--scan-topic",
        default=defaults.scan,
        help="sensor_msgs/msg/LaserScan topic (default: %(default)s)",
    )
    ros2.add_argument(
        "--odom-topic",
        default=defaults.odom,
        help="nav_msgs/msg/Odometry topic; if the bag has none, odometry comes "
        "from --tf-topic (default: %(default)s)",
    )
    ros2.add_argument(
        "--tf-topic",
        default=defaults.tf,
        help="tf2_msgs/msg/TFMessage topic (default: %(default)s)",
    )
    ros2.add_argument(
        "--odom-frame",
        default=defaults.odom_frame,
        help="odometry frame on --tf-topic (default: %(default)s)",
    )
    ros2.add_argument(
        "--base-frame",
        default=defaults.base_frame,
        help="robot frame; the laser's mounting is read from /tf_static (default: %(default)s)",
    )
    parser.add_argument("--out", default="actimap-out", help="output folder (default: %(default)s)")
    parser.add_argument(
        "--resolution",
        type=float,
        default=0.05,
        help=f"map cell size in metres, {RESOLUTION_RANGE_M[0]:g} to "
        f"{RESOLUTION_RANGE_M[1]:g} (default: %(default)s)",
    )


def run(args: argparse.Namespace) -> int:
    from actimap.host.errors import InputError, OutputError
    from actimap.host.mapping.grid import MapTooLarge
    from actimap.host.mapping.logs import RecordingLog, RosBagLog, open_log
    from actimap.host.mapping.slam import Slam, SlamConfig
    from actimap.host.messages import LaserScan
    from actimap.host.validate import output_folder

    low, high = RESOLUTION_RANGE_M
    if not low <= args.resolution <= high:
        raise InputError(
            f"--resolution must be {low:g} to {high:g} metres a cell, got {args.resolution:g}"
        )
    output_folder(args.out, "--out")  # before the mapping, not an internal error after
    log = open_log(
        args.log,
        args.log_format,
        RosTopicNames(
            scan=args.scan_topic,
            odom=args.odom_topic,
            tf=args.tf_topic,
            odom_frame=args.odom_frame,
            base_frame=args.base_frame,
        ),
    )
    # a bag's or a recording's index counts its scans; a laser log is read through once
    total = log.scans if isinstance(log, (RosBagLog, RecordingLog)) else _count_scans(log)
    slam = Slam(SlamConfig(resolution_m=args.resolution, laser_pose=log.laser_pose))
    progress = _Progress(total, sys.stderr)
    started = time.perf_counter()
    started_cpu = time.process_time()
    scans = 0
    try:
        for message in log:
            if isinstance(message, LaserScan):
                slam.add_scan(message)
                scans += 1
                progress.update(scans)
            else:
                slam.add_odometry(message)
    except MapTooLarge as err:
        progress.done()
        raise InputError(
            f"{log.path}: scan {scans + 1}: {err}; the log's odometry jumps "
            f"there, or --resolution {args.resolution:g} is too fine"
        ) from None
    elapsed = time.perf_counter() - started
    cpu = time.process_time() - started_cpu
    progress.done()
    if scans == 0:
        raise InputError(f"{log.path}: no laser scans in the log")
    if slam.grid.log_odds.size == 0:
        raise InputError(
            f"{log.path}: none of the {scans} scans has a valid return, so "
            "there is no map to write; check the log's ranges"
        )

    yaml_path = os.path.join(args.out, "map.yaml")
    png_path = os.path.join(args.out, "map.png")
    try:
        os.makedirs(args.out, exist_ok=True)
        pgm_path = slam.grid.save(yaml_path)
        slam.grid.save_png(png_path, [(pose.x, pose.y) for pose in slam.trajectory])
    except OSError as err:  # a full disk, a folder that cannot be made (/proc)
        reason = err.strerror or str(err)
        raise OutputError(f"cannot write the map to {args.out} ({reason})", reason) from None

    span_s = slam.trajectory[-1].t - slam.trajectory[0].t
    speed = scans / elapsed if elapsed > 0 else float("inf")
    real_time = (
        f", {span_s / elapsed:.1f}x the log's real time" if span_s > 0 and elapsed > 0 else ""
    )
    width_m = slam.grid.width * slam.grid.resolution
    height_m = slam.grid.height * slam.grid.resolution
    print(f"{scans} scans in {elapsed:.2f} s ({cpu:.2f} s CPU): {speed:.0f} scans/s{real_time}")
    print(
        f"map {width_m:.1f} x {height_m:.1f} m at {slam.grid.resolution} m/cell: "
        f"{yaml_path}, {pgm_path}, {png_path}"
    )
    return 0


def _count_scans(log):
    """Scans in the log, for the progress percentage: a cheap pass over its lines (a line
    too long to be a scan is counted in pieces, read no further than the reader reads)."""
    from actimap.host.mapping.logs import MAX_LINE_CHARS

    marker = None if log.format == "mines" else '"type":"scan"'
    count = 0
    with open(log.path, "rb") as handle:
        for line in iter(lambda: handle.readline(MAX_LINE_CHARS), b""):
            if marker is None:
                count += bool(line.strip())
            else:
                count += marker.encode() in line
    return count


class _Progress:
    """``mapping: n/total scans (p %)``: on a terminal one line rewritten at most twice a
    second; in a log file one line per quarter, so captured output stays readable."""

    def __init__(self, total, stream) -> None:
        self._total = total
        self._stream = stream
        self._tty = hasattr(stream, "isatty") and stream.isatty()
        self._last = 0.0
        self._quarter = 0
        self._shown = False

    def update(self, scans) -> None:
        if self._tty:
            now = time.monotonic()
            if now - self._last < _PROGRESS_EVERY_S:
                return
            self._last = now
            self._stream.write("\r" + self._line(scans))
            self._shown = True
        elif self._total and scans * 4 >= (self._quarter + 1) * self._total:
            self._quarter = scans * 4 // self._total
            self._stream.write(self._line(scans) + "\n")
        self._stream.flush()

    def _line(self, scans) -> str:
        percent = f" ({100.0 * scans / self._total:.0f} %)" if self._total else ""
        return f"mapping: {scans}/{self._total} scans{percent}"

    def done(self) -> None:
        if self._shown:
            self._stream.write("\n")
            self._stream.flush()
