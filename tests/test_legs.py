"""Legs in a laser scan."""

import math

import numpy as np
import pytest

from actimap.host.perception.legs import leg_clusters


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


def test_a_table_leg_is_too_narrow_to_be_a_persons():
    # A 4 cm square table leg 2 m ahead, its face sampled every 0.36 degrees as the
    # URG-04LX does (12 mm at 2 m), beside a person's 12 cm leg at the same range.
    face = np.arange(-0.02, 0.0201, 0.0125)
    table_leg = np.c_[2.0 * np.ones_like(face), 0.8 + face]
    found = leg_clusters(table_leg[:, 0], table_leg[:, 1])
    assert found == []
    person = leg_arc(2.0, -0.5, r=0.06, n=9)
    pts = np.vstack([person, table_leg])
    found = leg_clusters(pts[:, 0], pts[:, 1])
    assert len(found) == 1 and found[0][1] == pytest.approx(-0.5, abs=0.02)
