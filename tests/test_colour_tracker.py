"""The colour tracker on emulated frames: bearing, range, confidence and map position.

Frames come from the camera emulator's renderer (through a JPEG round trip, as from the
MJPEG stream) with the person placed at a known bearing and range; the acceptance figures
(bearing <= 2 deg RMS, range error <= 15 % at 0.5-3 m) are checked here.
"""

import math

import cv2
import numpy as np
import pytest

from actimap.host.messages import Pose2D
from actimap.host.perception.camera import CameraModel
from actimap.host.perception.colour_tracker import ColourTracker, ShirtModel, person_in_map
from actimap.tools.emulators.camera import SceneRenderer
from actimap.tools.emulators.person import PersonState
from actimap.tools.emulators.world import World

OPEN_ROOM = """
[room]
width = 12.0
depth = 12.0
[[furniture]]
type = "sofa"
x = 1.0
y = 11.0
width = 1.5
depth = 0.8
[[script]]
activity = "sitting_on_sofa"
furniture = 0
duration_s = 10
"""


def person(x, y, yaw, posture="standing"):
    return PersonState(x=x, y=y, yaw=yaw, body_activity=posture, daily_activity=None,
                       furniture_index=None, step_index=0)


def jpeg_round_trip(frame):
    ok, data = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 85])
    assert ok
    return cv2.imdecode(data, cv2.IMREAD_COLOR)


@pytest.fixture(scope="module")
def world():
    return World.loads(OPEN_ROOM)


def scene(world, pitch_deg=0.0):
    camera = CameraModel(pitch_rad=math.radians(pitch_deg))
    return camera, SceneRenderer(world, camera, seed=3)


def sample_fixes(world, pitch_deg, count, seed, posture="standing"):
    """(true bearing, true range, fix) for persons at random bearing/range/orientation."""
    camera, renderer = scene(world, pitch_deg)
    tracker = ColourTracker(camera)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        rng_m = rng.uniform(0.5, 3.0)
        bearing = rng.uniform(-0.4, 0.4)
        robot = (6.0, 6.0, rng.uniform(-math.pi, math.pi))
        heading = robot[2] + bearing
        who = person(robot[0] + rng_m * math.cos(heading), robot[1] + rng_m * math.sin(heading),
                     rng.uniform(-math.pi, math.pi), posture)
        frame = jpeg_round_trip(renderer.render(robot, who, frame_index=i))
        out.append((bearing, rng_m, tracker.track(frame, float(i))))
    return out


@pytest.mark.parametrize("pitch_deg", [0.0, 10.0])
def test_bearing_and_range_accuracy_on_emulated_frames(world, pitch_deg):
    results = sample_fixes(world, pitch_deg, count=60, seed=11)
    assert all(fix is not None for _, _, fix in results), "person not found in some frames"
    bearing_err = np.array([fix.bearing_rad - b for b, _, fix in results])
    range_err = np.array([(fix.range_m - r) / r for _, r, fix in results])
    rms_deg = math.degrees(math.sqrt(np.mean(bearing_err ** 2)))
    assert rms_deg <= 2.0, f"bearing RMS {rms_deg:.2f} deg"
    assert np.max(np.abs(range_err)) <= 0.15, f"worst range error {np.max(np.abs(range_err)):.1%}"
    # Not merely within the bounds: unbiased and mostly much better.
    assert abs(np.mean(range_err)) < 0.03
    assert np.median(np.abs(range_err)) < 0.04


def test_sitting_person_range_from_shirt_height(world):
    results = sample_fixes(world, 0.0, count=20, seed=5, posture="sitting")
    range_err = np.array([(fix.range_m - r) / r for _, r, fix in results if fix is not None])
    assert len(range_err) >= 18
    assert np.max(np.abs(range_err[np.array([r for _, r, f in results if f is not None]) > 0.8]))\
        <= 0.15


def test_map_position_from_robot_pose(world):
    camera, renderer = scene(world)
    tracker = ColourTracker(camera)
    robot = Pose2D(t=2.0, x=4.0, y=7.0, yaw=math.radians(-120.0))
    truth = (robot.x + 1.8 * math.cos(robot.yaw + 0.2), robot.y + 1.8 * math.sin(robot.yaw + 0.2))
    frame = renderer.render((robot.x, robot.y, robot.yaw), person(*truth, yaw=0.3))
    fix = tracker.track(frame, 2.0, pose=robot)
    assert fix.t == 2.0
    assert math.dist((fix.x, fix.y), truth) < 0.08
    assert fix.confidence > 0.8


def test_person_in_map_is_trigonometry():
    from actimap.host.messages import PersonFix

    fix = PersonFix(t=0.0, bearing_rad=math.pi / 2, range_m=2.0, confidence=1.0)
    placed = person_in_map(fix, Pose2D(t=0.0, x=1.0, y=1.0, yaw=math.pi / 2))
    assert placed.x == pytest.approx(-1.0) and placed.y == pytest.approx(1.0)


def test_nothing_orange_is_no_fix(world):
    camera, renderer = scene(world)
    tracker = ColourTracker(camera)
    # The person stands behind the robot: furniture, walls and floor only.
    frame = renderer.render((6.0, 6.0, 0.0), person(4.5, 6.0, 0.0))
    assert tracker.track(frame, 0.0) is None


def test_specks_are_cleaned_away(world):
    camera, renderer = scene(world)
    tracker = ColourTracker(camera)
    frame = renderer.render((6.0, 6.0, 0.0), None)
    rng = np.random.default_rng(2)
    for u, v in rng.integers((0, 0), (640, 480), size=(300, 2)):
        frame[v, u] = (20, 110, 245)  # isolated orange pixels: sensor noise, not a shirt
    assert tracker.track(frame, 0.0) is None


def test_largest_blob_wins_and_far_small_one_is_ignored(world):
    camera, renderer = scene(world)
    tracker = ColourTracker(camera)
    frame = renderer.render((6.0, 6.0, 0.0), person(7.5, 6.3, 0.0))
    cv2.rectangle(frame, (600, 20), (612, 34), (20, 110, 245), -1)  # a small orange thing
    fix = tracker.track(frame, 0.0)
    assert fix.bearing_rad == pytest.approx(math.atan2(0.3, 1.5), abs=math.radians(1.5))


def test_colour_range_is_configurable(world):
    camera, renderer = scene(world)
    frame = renderer.render((6.0, 6.0, 0.0), person(8.0, 6.0, 0.0))
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    # Recolour the shirt: rotate its hue to green.
    orange = cv2.inRange(hsv, (5, 150, 70), (22, 255, 255)) > 0
    hsv[orange, 0] = 60
    green_shirt = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
    assert ColourTracker(camera).track(green_shirt, 0.0) is None
    fix = ColourTracker(camera, hsv_low=(50, 150, 70), hsv_high=(70, 255, 255)).track(green_shirt, 0.0)
    assert fix.range_m == pytest.approx(2.0, rel=0.05)
    # A range that wraps past hue 179 (reds) is two bands.
    hsv[orange, 0] = 178
    red_shirt = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
    assert ColourTracker(camera, hsv_low=(170, 150, 70), hsv_high=(8, 255, 255)).track(red_shirt, 0.0)


def test_known_shirt_size_scales_range(world):
    camera, renderer = scene(world)
    frame = renderer.render((6.0, 6.0, 0.0), person(8.0, 6.0, 0.0))
    normal = ColourTracker(camera).track(frame, 0.0)
    taller = ColourTracker(camera, shirt=ShirtModel(height_m=0.72)).track(frame, 0.0)
    # A bigger real shirt at the same apparent size is further away: 1.2x the front distance.
    assert taller.range_m - 0.12 == pytest.approx(1.2 * (normal.range_m - 0.12), rel=0.02)


def test_cut_off_and_lying_person_are_less_confident(world):
    camera, renderer = scene(world)
    tracker = ColourTracker(camera)
    clear = tracker.track(renderer.render((6.0, 6.0, 0.0), person(8.0, 6.0, 0.0)), 0.0)
    close = tracker.track(renderer.render((6.0, 6.0, 0.0), person(6.45, 6.0, 0.0)), 0.0)
    lying = tracker.track(renderer.render((6.0, 6.0, 0.0), person(8.5, 6.0, math.pi / 2, "lying")), 0.0)
    assert clear.confidence > 0.9
    assert close.confidence < clear.confidence
    assert close.range_m == pytest.approx(0.45, rel=0.15)
    assert lying is not None and lying.confidence < clear.confidence
    assert lying.range_m == pytest.approx(2.5, rel=0.25)


def test_frame_of_another_size_uses_the_same_lens(world):
    camera, renderer = scene(world)
    frame = renderer.render((6.0, 6.0, 0.0), person(8.0, 6.5, 0.0))
    small = cv2.resize(frame, (320, 240), interpolation=cv2.INTER_AREA)
    tracker = ColourTracker(camera, min_area_px=20)
    fix = tracker.track(small, 0.0)
    assert fix.bearing_rad == pytest.approx(math.atan2(0.5, 2.0), abs=math.radians(2.0))
    assert fix.range_m == pytest.approx(math.hypot(2.0, 0.5), rel=0.08)


def test_coarse_to_fine_mask_is_the_full_frame_mask(world):
    """The mask made only round what every other pixel found equals the mask of the whole
    frame: persons near and far, cut by the frame's edges, and two shirts at once."""
    camera, renderer = scene(world)
    tracker = ColourTracker(camera)

    def full_frame_mask(frame):
        hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
        mask = cv2.inRange(hsv, tracker.hsv_low, tracker.hsv_high)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, tracker._open)
        return cv2.morphologyEx(mask, cv2.MORPH_CLOSE, tracker._close)

    rng = np.random.default_rng(5)
    frames = []
    for i in range(40):
        rng_m, bearing = rng.uniform(0.4, 4.0), rng.uniform(-0.9, 0.9)   # some cut by an edge
        heading = bearing
        who = person(6.0 + rng_m * math.cos(heading), 6.0 + rng_m * math.sin(heading),
                     rng.uniform(-math.pi, math.pi), "standing" if i % 3 else "sitting")
        frames.append(jpeg_round_trip(renderer.render((6.0, 6.0, 0.0), who, frame_index=i)))
    left = frames[1][:, :camera.width // 2]
    frames.append(np.concatenate([left, left[:, ::-1]], axis=1))            # two shirts
    frames.append(np.zeros_like(frames[0]))                                  # none
    found = 0
    for frame in frames:
        reference = full_frame_mask(frame)
        assert np.array_equal(tracker.mask(frame), reference)
        found += bool(reference.any())
    assert found >= 35
