"""``actimap bench slam``: how fast and how well the SLAM maps.

Speed: scans per second on the real URG-04LX log ``../shared/data/exp2.dat`` (beside the
repository) on one core — the log's real rate is 10 Hz, and a C tinySLAM-style matcher does
about 190 scans/s on this machine class.  Quality: the absolute trajectory error against
ground truth on an emulated drive through the paper's apartment, with the URG-04LX model of
``tools.emulators.hokuyo`` and 5 % wheel-slip noise on the odometry, and how much of the
true walls are in the map both ways: mapped walls near a true wall, and of the true walls the
laser hit during the drive (walls hidden behind furniture excluded), those near a mapped wall.

The emulated drive and the map measures are ``tools.slam_drive``'s (the tests use them too).
"""

import math

import cv2
import numpy as np

from actimap.host.mapping.logs import open_log
from actimap.host.mapping.slam import Slam, SlamConfig
from actimap.host.messages import LaserScan
from actimap.tools.bench import Figure, Stopwatch, rate
from actimap.tools.slam_drive import (
    DATA_DIR,
    run_emulated,
    seen_walls_in_map,
    trajectory_errors,
    wall_offsets,
)

LOG_RATE_HZ = 10.0


def _log_figures(quick):
    path = DATA_DIR / "exp2.dat"
    if not path.is_file():
        return [
            Figure(
                "slam exp2.dat",
                math.nan,
                "scans/s",
                f"skipped: {path} not found (the recorded logs ship beside the repository)",
            )
        ]
    log = open_log(path, "mines")
    with Stopwatch() as parse:
        messages = list(log)
    if quick:
        messages = messages[:300]
    slam = Slam(SlamConfig(laser_pose=log.laser_pose))
    scans = 0
    with Stopwatch() as run:
        for message in messages:
            if isinstance(message, LaserScan):
                slam.add_scan(message)
                scans += 1
            else:
                slam.add_odometry(message)
    speed = rate(scans, run.cpu)
    return [
        Figure(
            "slam exp2.dat, one core",
            speed,
            "scans/s",
            f"{scans} scans, CPU time; goal >= 200, C tinySLAM ~190",
        ),
        Figure("slam exp2.dat incl. reading the log", rate(scans, run.cpu + parse.cpu), "scans/s"),
        Figure("slam exp2.dat vs the log's real time", speed / LOG_RATE_HZ, "x"),
    ]


def _quality_figures(quick):
    from actimap.tools.emulators.world import World

    world = World.default()
    seconds = 60.0 if quick else 300.0
    slam, truths = run_emulated(world, seconds)
    ate, heading = trajectory_errors(slam.trajectory, truths)
    offsets = wall_offsets(slam.grid, world, world.robot_start)
    seen, samples, in_map = seen_walls_in_map(slam, world, truths)
    note = f"emulated apartment, {seconds:.0f} s drive, 5 % wheel slip"
    return [
        Figure("slam ATE RMS", ate, "m", note + "; goal <= 0.05"),
        Figure("slam heading RMS", math.degrees(heading), "deg", "goal <= 2"),
        Figure(
            "slam occupied cells within one cell of a wall",
            100.0 * float(np.mean(offsets <= slam.grid.resolution)),
            "%",
        ),
        Figure(
            "slam true walls in view, in the map",
            100.0 * in_map,
            "%",
            f"{seen} of {samples} wall points hit by the laser; goal >= 90",
        ),
    ]


def measure(quick: bool = False) -> list[Figure]:
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # one core, as the goal is stated
    try:
        return _log_figures(quick) + _quality_figures(quick)
    finally:
        cv2.setNumThreads(threads)
