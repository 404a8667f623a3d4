"""Camera model, the camera emulator's frames and MJPEG stream, and the OpenCV capture.

The renderer is checked against pinhole geometry worked out here by hand (where a wall
meets the floor, where the shirt's hem and collar land); the stream is opened with
OpenCV's own ``VideoCapture`` over HTTP, as an IP camera would be.
"""

import io
import math
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from actimap.host.cli import main
from actimap.host.errors import DeviceError
from actimap.host.drivers.camera import CameraCapture, parse_source
from actimap.host.perception.camera import CameraModel
from actimap.host.perception.camera_probe import probe
from actimap.host.perception.colour_tracker import ColourTracker
from actimap.tools.emulators.camera import CameraEmulator, SceneRenderer
from actimap.tools.emulators.person import PersonState
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World

CORRIDOR = """
[room]
width = 10.0
depth = 4.0
[[furniture]]
name = "fridge"
type = "refrigerator"
x = 9.6
y = 3.6
yaw = 180
width = 0.7
depth = 0.7
[[script]]
activity = "opening_fridge"
furniture = "fridge"
duration_s = 5
"""


def standing(x, y, yaw=0.0):
    return PersonState(x=x, y=y, yaw=yaw, body_activity="standing", daily_activity=None,
                       furniture_index=None, step_index=None)


def make_sim(speed=1.0, seed=3):
    """The paper's apartment; the robot waits at its start, the person starts within view."""
    return Simulation(World.default(), seed=seed, speed=speed)


# ---------------------------------------------------------------- camera model


def test_intrinsics_from_field_of_view():
    cam = CameraModel(640, 480, math.radians(90.0))
    assert cam.fx == pytest.approx(320.0) and cam.fy == pytest.approx(320.0)
    assert (cam.cx, cam.cy) == (319.5, 239.5)
    assert cam.bearing(cam.cx, cam.cy) == 0.0
    # The outer edges of the image are the field of view's edges; left is positive.
    assert cam.bearing(-0.5, cam.cy) == pytest.approx(math.radians(45.0))
    assert cam.bearing(639.5, cam.cy) == pytest.approx(math.radians(-45.0))
    assert cam.matrix[0, 0] == cam.fx and cam.matrix[1, 2] == cam.cy


def test_pitch_up_puts_the_horizon_below_the_centre():
    cam = CameraModel(pitch_rad=math.radians(10.0), height_m=1.0)
    u, v = cam.project(5.0, 0.0, 1.0)  # straight ahead at the camera's height
    assert u == pytest.approx(cam.cx)
    assert v == pytest.approx(cam.cy + cam.fy * math.tan(math.radians(10.0)))
    assert cam.elevation_tan(cam.cx, cam.cy) == pytest.approx(math.tan(math.radians(10.0)))


@settings(max_examples=60, deadline=None)
@given(st.floats(0.3, 6.0), st.floats(-3.0, 3.0), st.floats(0.0, 2.0), st.floats(-20.0, 20.0),
       st.floats(-0.3, 0.3))
def test_project_and_rays_agree(x, y, z, pitch_deg, mount_x):
    cam = CameraModel(pitch_rad=math.radians(pitch_deg), height_m=0.9, mount_x_m=mount_x)
    u, v = cam.project(x, y, z)
    if not np.isfinite(u):
        return
    forward, left, up = cam.rays(u, v)
    # A ray's component along the optical axis is 1, so the point's depth scales it.
    pitch = math.radians(pitch_deg)
    scale = (x - mount_x) * math.cos(pitch) + (z - 0.9) * math.sin(pitch)
    assert (forward * scale, left * scale, up * scale) == pytest.approx(
        (x - mount_x, y, z - 0.9), abs=1e-6)
    # A point straight below (or above) the camera has no bearing.
    assume(math.hypot(x - mount_x, y) > 1e-6)
    assert float(cam.bearing(u, v)) == pytest.approx(math.atan2(y, x - mount_x), abs=1e-9)


def test_parse_source():
    assert parse_source("0") == 0
    assert parse_source(" 2 ") == 2
    assert parse_source("http://127.0.0.1:8080/stream.mjpg") == "http://127.0.0.1:8080/stream.mjpg"


# ---------------------------------------------------------------- rendering


@pytest.fixture(scope="module")
def corridor():
    return World.loads(CORRIDOR)


def colour_rows(column, reference_bgr, tolerance=40):
    near = np.abs(column.astype(int) - np.array(reference_bgr)).max(axis=1) < tolerance
    return np.nonzero(near)[0]


def test_wall_meets_the_floor_where_the_pinhole_puts_it(corridor):
    cam = CameraModel()
    renderer = SceneRenderer(corridor, cam, noise=0)
    # Facing the east wall (x = 10) from 4 m away: the floor line is at row cy + f h / d.
    frame = renderer.render((6.0, 1.5, 0.0))
    column = frame[:, 320].astype(int)
    expected = cam.cy + cam.fy * cam.height_m / 4.0
    step = np.abs(np.diff(column.sum(axis=1)))
    assert abs(int(np.argmax(step[240:])) + 240 - expected) <= 1.5
    # Ceiling line: the 2.5 m ceiling meets the wall at row cy - f (2.5 - h) / d.
    ceiling = cam.cy - cam.fy * (2.5 - cam.height_m) / 4.0
    assert abs(int(np.argmax(step[:240])) - ceiling) <= 1.5


def test_person_appears_at_the_right_bearing_and_size(corridor):
    cam = CameraModel()
    renderer = SceneRenderer(corridor, cam, noise=0)
    # Facing the robot 2.0 m away, 0.5 m to the robot's left.
    frame = renderer.render((3.0, 2.0, 0.0), standing(5.0, 2.5, math.pi))
    mask = cv2.inRange(cv2.cvtColor(frame, cv2.COLOR_BGR2HSV), (5, 150, 70), (22, 255, 255))
    rows, cols = np.nonzero(mask)
    front = 2.0 - 0.12  # the shirt's front is its half depth nearer than the body's centre
    # Hem (0.85 m) and collar (1.45 m) rows for a 1.0 m high level camera.
    assert rows.max() + 0.5 == pytest.approx(cam.cy + cam.fy * 0.15 / front, abs=1.5)
    assert rows.min() - 0.5 == pytest.approx(cam.cy - cam.fy * 0.45 / front, abs=1.5)
    # Centre column: bearing atan(0.5 / 2) to the left of the optical axis.
    middle = (cols.min() + cols.max()) / 2
    assert middle == pytest.approx(cam.cx - cam.fx * 0.5 / 2.0, abs=2.0)
    width_px = cols.max() - cols.min() + 1
    assert width_px == pytest.approx(cam.fx * 0.42 / 2.0, rel=0.08)


def test_walls_hide_the_person(corridor):
    world = World.loads(CORRIDOR.replace("depth = 4.0", "depth = 4.0\nwalls = [[[5.0, 0.0], [5.0, 4.0]]]")
                        + "[robot]\nstart = { x = 3.0, y = 2.0 }\n[person]\nstart = { x = 7.0, y = 2.0 }\n")
    renderer = SceneRenderer(world, CameraModel(), noise=0)
    frame = renderer.render((3.0, 2.0, 0.0), standing(7.0, 2.0))
    assert ColourTracker().track(frame, 0.0) is None
    open_frame = SceneRenderer(World.loads(CORRIDOR), CameraModel(), noise=0).render(
        (3.0, 2.0, 0.0), standing(7.0, 2.0))
    assert ColourTracker().track(open_frame, 0.0) is not None


def test_furniture_hides_what_is_behind_it(corridor):
    renderer = SceneRenderer(corridor, CameraModel(), noise=0)
    # The refrigerator (1.75 m tall) stands between the robot and a person behind it.
    frame = renderer.render((8.0, 3.6, 0.0), standing(9.95, 3.6))
    assert ColourTracker().track(frame, 0.0) is None


def test_pitched_camera_frames_match_the_model():
    world = World.loads(CORRIDOR)
    cam = CameraModel(pitch_rad=math.radians(-12.0))
    frame = SceneRenderer(world, cam, noise=0).render((3.0, 2.0, 0.0), standing(5.5, 1.6, math.pi))
    fix = ColourTracker(cam).track(frame, 0.0)
    assert fix.bearing_rad == pytest.approx(math.atan2(-0.4, 2.5), abs=math.radians(1.0))
    assert fix.range_m == pytest.approx(math.hypot(2.5, 0.4), rel=0.05)


def test_noise_is_seeded_and_small(corridor):
    clean = SceneRenderer(corridor, CameraModel(), noise=0).render((3.0, 2.0, 0.0))
    a = SceneRenderer(corridor, CameraModel(), noise=2.5, seed=1).render((3.0, 2.0, 0.0))
    b = SceneRenderer(corridor, CameraModel(), noise=2.5, seed=1).render((3.0, 2.0, 0.0))
    assert np.array_equal(a, b)
    diff = a.astype(int) - clean.astype(int)
    assert 1.5 < diff.std() < 3.5


# ---------------------------------------------------------------- emulator and stream


def test_render_sees_the_simulated_person():
    sim = make_sim()
    camera = CameraEmulator(sim)
    state = sim.person.state(0.5)
    frame = camera.render(0.5)
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    fix = ColourTracker(camera.model).track(frame, 0.5)
    x, y, yaw = sim.robot.pose
    dx, dy = state.x - x, state.y - y
    assert fix.bearing_rad == pytest.approx(math.atan2(dy, dx) - yaw, abs=math.radians(2))
    assert fix.range_m == pytest.approx(math.hypot(dx, dy), rel=0.15)


def test_opencv_opens_the_mjpeg_stream_like_an_ip_camera():
    sim = make_sim(speed=4.0)
    with CameraEmulator(sim, port=0) as camera:
        assert camera.endpoint.startswith("127.0.0.1:") and camera.port > 0
        cap = cv2.VideoCapture(camera.url)
        try:
            assert cap.isOpened()
            frames = [cap.read() for _ in range(3)]
        finally:
            cap.release()
        assert all(ok for ok, _ in frames)
        frame = frames[-1][1]
        assert frame.shape == (480, 640, 3)
        fix = ColourTracker(camera.model).track(frame, 0.0)
        assert fix is not None and fix.confidence > 0.5
        with urllib.request.urlopen(f"http://{camera.endpoint}/snapshot.jpg", timeout=5) as reply:
            assert reply.headers["Content-Type"] == "image/jpeg"
            snapshot = cv2.imdecode(np.frombuffer(reply.read(), np.uint8), cv2.IMREAD_COLOR)
        assert snapshot.shape == (480, 640, 3)
        with pytest.raises(urllib.error.HTTPError) as missing:
            urllib.request.urlopen(f"http://{camera.endpoint}/nothing", timeout=5)
        assert missing.value.code == 404


def test_stream_parts_are_multipart_jpeg():
    sim = make_sim(speed=10.0)
    with CameraEmulator(sim) as camera:
        with urllib.request.urlopen(camera.url, timeout=5) as reply:
            content_type = reply.headers["Content-Type"]
            assert content_type.startswith("multipart/x-mixed-replace; boundary=")
            boundary = content_type.split("boundary=")[1].encode()
            head = reply.readline()
            assert head.strip() == b"--" + boundary
            headers = {}
            while (line := reply.readline().strip()):
                key, value = line.decode().split(": ", 1)
                headers[key] = value
            body = reply.read(int(headers["Content-Length"]))
    assert headers["Content-Type"] == "image/jpeg"
    assert body[:2] == b"\xff\xd8" and body[-2:] == b"\xff\xd9"


def test_capture_reconnects_with_backoff_when_the_stream_drops():
    sim = make_sim(speed=5.0)
    camera = CameraEmulator(sim).start()
    port = camera.port
    capture = CameraCapture(camera.url, backoff_s=(0.05, 0.4), timeout_s=2.0).open()
    try:
        assert capture.read() is not None
        camera.stop()
        for _ in range(100):  # frames already in flight still arrive, then the end
            if capture.read() is None:
                break
        assert capture.disconnects == 1 and not capture.connected
        assert all(capture.read() is None for _ in range(3))  # still down: backing off
        assert "lost" in capture.last_error
        camera = CameraEmulator(sim, port=port).start()  # the camera comes back
        got = None
        for _ in range(200):
            got = capture.read()
            if got is not None:
                break
        assert got is not None and got[1].shape == (480, 640, 3)
        assert capture.reconnects == 1
    finally:
        capture.close()
        camera.stop()


def test_capture_of_a_file_ends_and_a_missing_source_is_a_device_error(tmp_path, corridor):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (640, 480))
    renderer = SceneRenderer(corridor, CameraModel())
    for k in range(4):
        writer.write(renderer.render((3.0, 2.0, 0.0), standing(5.0, 2.0 + 0.1 * k), frame_index=k))
    writer.release()
    with CameraCapture(str(path)).open() as capture:
        frames = [capture.read() for _ in range(6)]
    assert sum(got is not None for got in frames) == 4
    assert capture.ended and capture.disconnects == 0
    with pytest.raises(DeviceError) as err:
        CameraCapture(str(tmp_path / "missing.avi")).open()
    assert "missing.avi" in str(err.value) and "check" in str(err.value)


def test_probe_prints_identity_and_tracked_frames():
    sim = make_sim(speed=5.0)
    with CameraEmulator(sim) as camera:
        out = io.StringIO()
        probe(camera.url, out)
    text = out.getvalue()
    assert "opened (FFMPEG), 640x480" in text
    assert text.count("person at bearing") >= 3


def test_probe_of_a_dead_url_is_one_line_and_exit_1(capsys):
    # Port 9 (discard) on loopback: nothing listens there.
    assert main(["probe", "camera", "http://127.0.0.1:9/stream.mjpg"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) >= 1 and "cannot open 'http://127.0.0.1:9/stream.mjpg'" in err[-1]
