"""The person tracker: one Kalman filter over camera bearing, laser legs, apparent size and
the wearer's gait; and the calibration report that says whether its ellipses mean anything."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from actimap.host.messages import LaserScan, PersonFix
from actimap.host.perception.person_tracker import PersonTracker, TrackedFix, TrackerConfig
from actimap.tools.calibration import CHI2_95_2DOF, merge_calibration, track_calibration

INC = 2 * math.pi / 1024
AMIN = (44 - 384) * INC


def scan_with_legs(legs_at, wall_m=5.0):
    """A URG-04LX-shaped scan: a far wall, and a person's two legs (each 12 cm across,
    10 cm either side of the point) at the given (x, y) points."""
    angles = AMIN + INC * np.arange(682)
    ranges = np.full(682, wall_m)
    for cx, cy in legs_at:
        for dy in (-0.10, 0.10):
            d = math.hypot(cx, cy + dy)
            k = int(round((math.atan2(cy + dy, cx) - AMIN) / INC))
            half = int(math.ceil(math.atan2(0.06, d) / INC))
            ranges[k - half:k + half + 1] = d - 0.06
    assert len(angles) == len(ranges)
    return LaserScan(t=0.0, angle_min=AMIN, angle_increment=INC, time_increment=0.0,
                     scan_time=0.1, range_min=0.02, range_max=5.6, ranges=ranges)


def polar(range_m, bearing_deg):
    b = math.radians(bearing_deg)
    return range_m * math.cos(b), range_m * math.sin(b)


def test_a_seated_person_is_ranged_by_their_legs_not_the_short_shirt():
    """Seated behind a table the shirt looks short, so the camera says 3.3 m; the legs on
    that bearing are at 2.1 m, and a table leg at 1.4 m on another bearing is ignored."""
    scan = scan_with_legs([polar(2.1, 10), polar(1.4, -25)])
    fix = PersonFix(t=0.0, bearing_rad=math.radians(10), range_m=3.3, confidence=0.8)
    tracked = PersonTracker().on_camera(fix, (0.0, 0.0, 0.0), scan, walking=False)
    assert tracked.ranged_by == "laser"
    assert math.hypot(tracked.x, tracked.y) == pytest.approx(2.1, abs=0.06)
    assert math.degrees(math.atan2(tracked.y, tracked.x)) == pytest.approx(10.0, abs=1.0)
    assert tracked.sigma_m < 0.15


def test_apparent_size_is_the_fallback_with_a_grown_ellipse():
    """No legs on the bearing (lying on a bed): range from apparent size, and the less the
    blob looks like a standing shirt, the larger the ellipse."""
    scan = scan_with_legs([(1.0, -1.0)])
    strong = PersonTracker().on_camera(
        PersonFix(t=0.0, bearing_rad=0.3, range_m=2.0, confidence=0.9), (0, 0, 0), scan, None)
    weak = PersonTracker().on_camera(
        PersonFix(t=0.0, bearing_rad=0.3, range_m=2.0, confidence=0.2), (0, 0, 0), None, None)
    assert strong.ranged_by == weak.ranged_by == "size"
    assert math.hypot(strong.x, strong.y) == pytest.approx(2.0)
    laser_sigma = PersonTracker().on_camera(
        PersonFix(t=0.0, bearing_rad=0.0, range_m=2.0, confidence=0.9), (0, 0, 0),
        scan_with_legs([(2.0, 0.0)]), None).sigma_m
    assert laser_sigma < strong.sigma_m < weak.sigma_m


def test_the_filter_averages_a_still_person_and_its_ellipses_hold_the_truth():
    """A person standing still at (2, 1), seen from a robot moving about, 300 fixes with the
    noise the filter assumes, independent from frame to frame (so no shared part is added):
    the estimate converges, and about 95 % of its ellipses hold the truth (seeded: the same
    count every run)."""
    rng = np.random.default_rng(3)
    tracker = PersonTracker(TrackerConfig(systematic_m=0.0, size_systematic_fraction=0.0))
    truth = np.array([2.0, 1.0])
    fixes = []
    for k in range(300):
        t = 0.1 * k
        pose = (0.3 * math.cos(0.05 * k), 0.3 * math.sin(0.05 * k), 0.2)
        dx, dy = truth - pose[:2]
        r = math.hypot(dx, dy)
        bearing = math.atan2(dy, dx) - pose[2] + rng.normal(0.0, tracker.config.bearing_sigma_rad)
        range_m = r * (1.0 + rng.normal(0.0, tracker.config.size_range_fraction))
        fixes.append(tracker.on_camera(PersonFix(t=t, bearing_rad=bearing, range_m=range_m,
                                                 confidence=1.0), pose, None, walking=False))
    assert math.hypot(fixes[-1].x - truth[0], fixes[-1].y - truth[1]) < 0.1
    report = track_calibration(fixes, lambda t: tuple(truth))
    assert report["fixes"] == 300 and report["by_range"] == {"size": {
        "fixes": 300, "inside_95": report["inside_95"]}}
    assert 0.90 <= report["fraction_inside_95"] <= 0.99


def test_still_gait_holds_the_estimate_and_walking_lets_it_go():
    """Out of view the ellipse grows fast while the waist node says they walk, barely while
    it says they stand still (and the velocity is pinned to zero)."""
    def after(walking):
        tracker = PersonTracker()
        tracker.on_camera(PersonFix(t=0.0, bearing_rad=0.0, range_m=2.0, confidence=1.0),
                          (0, 0, 0), scan_with_legs([(2.0, 0.0)]), walking)
        for k in range(30):                      # frames without the person in them
            tracker.predict(0.1 * (k + 1), walking)
        return tracker
    still, walking = after(False), after(True)
    assert np.trace(still.cov[:2, :2]) < 0.05 < np.trace(walking.cov[:2, :2])
    assert np.hypot(*still.state[2:]) < 0.01


def test_a_fix_far_from_the_track_restarts_it():
    tracker = PersonTracker()
    for k in range(10):
        tracker.on_camera(PersonFix(t=0.1 * k, bearing_rad=0.0, range_m=2.0, confidence=1.0),
                          (0, 0, 0), scan_with_legs([(2.0, 0.0)]), False)
    moved = tracker.on_camera(PersonFix(t=1.1, bearing_rad=math.radians(60), range_m=2.0,
                                        confidence=1.0), (0, 0, 0), None, False)
    assert tracker.counts["resets"] == 1
    assert math.degrees(math.atan2(moved.y, moved.x)) == pytest.approx(60.0)


def test_out_of_view_the_wearer_dead_reckoning_moves_the_estimate():
    tracker = PersonTracker()
    tracker.on_camera(PersonFix(t=0.0, bearing_rad=0.0, range_m=2.0, confidence=1.0),
                      (0, 0, 0), scan_with_legs([(2.0, 0.0)]), True)
    walked = SimpleNamespace(x=3.0, y=1.0, walking=True, walked_m=1.4, fix_t=0.0)
    tracker.on_wearer(0.3, walked, True)          # too soon: the camera may see them again
    assert tracker.counts["wearer"] == 0
    for k in range(5):
        tracker.on_wearer(1.0 + 0.2 * k, walked, True)
    assert tracker.counts["wearer"] == 5
    assert tracker.state[0] == pytest.approx(3.0, abs=0.2)
    assert tracker.state[1] == pytest.approx(1.0, abs=0.2)


def test_calibration_counts_truth_inside_the_95_ellipse_exactly():
    """A 0.1 m-sigma circle: 0.2 m off is inside (Mahalanobis² 4 < 5.99), 0.3 m is not
    (9); an elongated ellipse holds a point along its long axis only."""
    near = TrackedFix(0.0, 0.2, 0.0, 0.01, 0.0, 0.01, "laser")
    far = TrackedFix(1.0, 0.3, 0.0, 0.01, 0.0, 0.01, "laser")
    long_x = TrackedFix(2.0, 0.6, 0.0, 0.09, 0.0, 0.0025, "size")
    long_y = TrackedFix(3.0, 0.0, 0.3, 0.09, 0.0, 0.0025, "size")
    report = track_calibration([near, far, long_x, long_y], lambda t: (0.0, 0.0))
    assert (0.2 / 0.1) ** 2 < CHI2_95_2DOF < (0.3 / 0.1) ** 2
    assert report["inside_95"] == 2 and report["fraction_inside_95"] == 0.5
    assert report["by_range"] == {"laser": {"fixes": 2, "inside_95": 1},
                                  "size": {"fixes": 2, "inside_95": 1}}
    merged = merge_calibration([report, report, track_calibration([], lambda t: (0, 0))])
    assert merged == {"fixes": 8, "inside_95": 4, "fraction_inside_95": 0.5,
                      "by_range": {"laser": {"fixes": 4, "inside_95": 2},
                                   "size": {"fixes": 4, "inside_95": 2}}}
    assert near.sigma_m == pytest.approx(0.1) and long_y.sigma_m == pytest.approx(0.3)


def test_a_fix_reports_the_error_that_averaging_cannot_remove():
    """The reported ellipse is the filter's plus the shared part: ``systematic_m`` round,
    and along the ray a fraction of an apparent-size range."""
    tracker = PersonTracker()
    laser = tracker.on_camera(PersonFix(t=0.0, bearing_rad=0.0, range_m=2.0, confidence=1.0),
                              (0, 0, 0), scan_with_legs([(2.0, 0.0)]), False)
    assert laser.covariance == pytest.approx(tracker.cov[:2, :2]
                                             + np.eye(2) * tracker.config.systematic_m ** 2)
    size = PersonTracker().on_camera(
        PersonFix(t=0.0, bearing_rad=0.0, range_m=3.0, confidence=1.0), (0, 0, 0), None, False)
    along = size.cov_xx - PersonTracker().config.systematic_m ** 2
    assert along >= (PersonTracker().config.size_systematic_fraction * 3.0) ** 2


def test_a_place_is_the_bouts_inverse_variance_mean_with_its_sigma_in_semantic_json(tmp_path):
    """Visits weigh the bout's filtered positions by their variance and report the
    harmonic mean of those variances (shared errors do not average away); the semantic map
    combines visits of one place by inverse variance; semantic.json keeps every old key and
    adds position_sigma_m, and reads it back."""
    from actimap.host.mapping.semantic import SemanticMap, SemanticModel
    from actimap.host.mapping.semantic_io import load_semantic_json, save_semantic_json
    from actimap.host.mapping.visits import VisitSegmenter
    from actimap.host.messages import DailyActivity

    visits = VisitSegmenter(min_duration_s=1.0)
    visits.on_daily(DailyActivity(t=1.0, label="eating", t_start=0.0))
    for t, x, sigma in ((1.0, 1.0, 0.1), (2.0, 1.3, 0.2)):
        visits.on_fix(PersonFix(t=t, bearing_rad=0.0, range_m=1.0, confidence=0.9, x=x, y=0.0),
                      sigma)
    visits.on_daily(DailyActivity(t=3.0, label="eating", t_start=0.0))
    visit, = visits.finish(3.0)
    assert visit.x == pytest.approx((1.0 / 0.01 + 1.3 / 0.04) / (1 / 0.01 + 1 / 0.04))
    assert visit.sigma_m == pytest.approx(math.sqrt(2.0 / (1 / 0.01 + 1 / 0.04)))

    semantic = SemanticMap(model=SemanticModel.household())
    semantic.observe(1.0, 1.0, 0.0, "eating", sigma_m=0.1)
    semantic.observe(2.0, 1.3, 0.0, "eating", sigma_m=0.1)
    place, = semantic.places
    assert place.x == pytest.approx(1.15)
    assert place.position_sigma_m == pytest.approx(0.1 / math.sqrt(2.0))
    save_semantic_json(tmp_path / "semantic.json", semantic)
    again = load_semantic_json(tmp_path / "semantic.json",
                               SemanticMap(model=SemanticModel.household()))
    assert again.places[0].position_sigma_m == pytest.approx(place.position_sigma_m)
    semantic.observe(3.0, 1.2, 0.0, "eating")        # no sigma: the plain mean, none known
    assert place.position_sigma_m is None
