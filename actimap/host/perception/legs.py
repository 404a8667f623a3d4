"""The person's legs in a laser scan: the 240° sense the camera's narrow view lacks.

:func:`leg_clusters` finds leg-sized runs of consecutive scan points (robot frame) and merges
legs that stand together into one person; the person tracker
(:mod:`host.perception.person_tracker`) ranges the camera's bearing with them, since the
colour tracker's range comes from the shirt's apparent height and overestimates badly when
furniture hides the shirt's lower part (a person seated at a table seen across it), and the
follower looks for them out of the camera's view.  Table and chair legs are leg-sized too,
so the callers leave the choosing to a gate: near where the person is expected, or along
the camera's bearing.

One thing does tell them apart: width.  A leg is 10–15 cm across and the laser sees most
of that chord; a table's, desk's or chair's leg is 3–5 cm.  Runs narrower than
``min_width_m`` (5 cm, first to last point) are not legs: a table leg on the camera's
bearing from a robot looking across the table at the diner otherwise took the track for
the rest of the meal, 1.3 m from them (seed 4 of the default world).
"""

import math
from typing import Any

import numpy as np


def leg_clusters(
    x: np.ndarray,
    y: np.ndarray,
    split_m: float = 0.08,
    min_width_m: float = 0.05,
    max_width_m: float = 0.25,
    pair_m: float = 0.4,
) -> list[tuple[float, float]]:
    """Centres (robot frame) of leg-sized clusters of consecutive scan points, legs closer
    than ``pair_m`` merged into one person.  Furniture legs are narrower than
    ``min_width_m``; other leg-wide things (a bin, a plant pot) pass, and the caller gates
    candidates by where the person can be."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if len(x) < 2:
        return []
    gaps = np.hypot(np.diff(x), np.diff(y)) > split_m
    starts = np.concatenate(([0], np.nonzero(gaps)[0] + 1))
    ends = np.concatenate((starts[1:], [len(x)]))
    # Every run at once (a scan has a hundred or so; this runs for every camera fix).
    count = ends - starts
    width = np.hypot(x[ends - 1] - x[starts], y[ends - 1] - y[starts])
    leg = (count >= 2) & (width >= min_width_m) & (width <= max_width_m)
    mean_x = np.add.reduceat(x, starts)[leg] / count[leg]
    mean_y = np.add.reduceat(y, starts)[leg] / count[leg]
    legs = zip(mean_x.tolist(), mean_y.tolist())
    people: list[tuple[float, float, float]] = []  # (x, y, legs merged)
    for lx, ly in legs:
        for k, (px, py, n) in enumerate(people):
            if math.hypot(px - lx, py - ly) <= pair_m:
                people[k] = ((px * n + lx) / (n + 1), (py * n + ly) / (n + 1), n + 1)
                break
        else:
            people.append((lx, ly, 1))
    return [(px, py) for px, py, _ in people]


def scan_points(scan: Any) -> tuple[np.ndarray, np.ndarray]:
    """Valid returns of a LaserScan as (x, y) arrays in the laser frame, in scan order."""
    ranges = np.asarray(scan.ranges, dtype=float)
    angles = scan.angle_min + scan.angle_increment * np.arange(len(ranges))
    ok = np.isfinite(ranges) & (ranges >= scan.range_min)
    return ranges[ok] * np.cos(angles[ok]), ranges[ok] * np.sin(angles[ok])
