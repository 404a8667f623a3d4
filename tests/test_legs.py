"""Legs in a laser scan, and the camera range they correct."""

import math

import numpy as np
import pytest

from actimap.host.messages import LaserScan, PersonFix
from actimap.host.perception.legs import leg_clusters, refine_range

INC = 2 * math.pi / 1024
AMIN = (44 - 384) * INC


def leg_arc(cx, cy, r=0.03, n=5):
    a = np.linspace(-math.pi / 2, math.pi / 2, n)
    return np.c_[cx - r * np.cos(a), cy + r * np.sin(a)]


def test_leg_clusters_find_a_pair_of_legs_and_not_a_wall():
    angles = np.linspace(-1.0, 1.0, 400)
    assert leg_clusters(3.0 * np.ones_like(angles), 3.0 * np.tan(angles)) == []
    pts = np.vstack([leg_arc(2.0, 0.45), leg_arc(2.0, 0.55)])   # 10 cm apart, 2 m ahead
    found = leg_clusters(pts[:, 0], pts[:, 1])
    assert len(found) == 1
    assert found[0][0] == pytest.approx(1.98, abs=0.03)
    assert found[0][1] == pytest.approx(0.5, abs=0.02)


def scan_with_legs(legs_at, wall_m=5.0):
    """A URG-04LX-shaped scan: a far wall, and 6 cm legs at the given (x, y) points."""
    angles = AMIN + INC * np.arange(682)
    ranges = np.full(682, wall_m)
    for cx, cy in legs_at:
        for dy in (-0.05, 0.05):
            d = math.hypot(cx, cy + dy)
            k = int(round((math.atan2(cy + dy, cx) - AMIN) / INC))
            ranges[k - 2:k + 3] = d - 0.02
    return LaserScan(t=0.0, angle_min=AMIN, angle_increment=INC, time_increment=0.0,
                     scan_time=0.1, range_min=0.02, range_max=5.6, ranges=ranges)


def test_a_camera_range_that_overshoots_is_taken_from_the_legs_on_its_bearing():
    """Seated behind a table the shirt looks short, so the camera says 3.3 m; the legs on
    that bearing are at 2.1 m, and a table leg at 1.4 m on another bearing is ignored."""
    bearing = math.radians(10)
    person = (2.1 * math.cos(bearing), 2.1 * math.sin(bearing))
    table_leg = (1.4 * math.cos(math.radians(-25)), 1.4 * math.sin(math.radians(-25)))
    scan = scan_with_legs([person, table_leg])
    fix = PersonFix(t=0.0, bearing_rad=bearing, range_m=3.3, confidence=0.8)
    refined = refine_range(fix, scan)
    assert refined.range_m == pytest.approx(2.1, abs=0.06)
    assert refined.bearing_rad == fix.bearing_rad and refined.confidence == fix.confidence


def test_no_legs_on_the_bearing_leaves_the_fix_alone():
    scan = scan_with_legs([(1.0, -1.0)])
    fix = PersonFix(t=0.0, bearing_rad=0.3, range_m=2.0, confidence=0.8)
    assert refine_range(fix, scan) is fix
    assert refine_range(fix, None) is fix
