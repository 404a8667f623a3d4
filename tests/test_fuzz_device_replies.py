"""Device replies with valid framing and checksums but absurd figures, for every driver
(issue 19): the XBee coordinator's motion and status payloads, the URG's scan blocks, the
Create's sensor stream, the VN-100's YMR readings and the camera's JPEG parts (on the
``sim://`` path and from an OpenCV-opened source).

Each driver's sans-I/O part is fed bytes built as the device frames them — the framing
is right, the numbers are anything the fields can hold — and must keep its output within
what the physical device can produce: no exception, timestamps near the host clock,
odometry that moves no further than the wheels can, readings inside the sensor's ranges,
and no frame decoded at a size no camera has.  Bounded: a few seconds in all.
"""

import math
import struct
from array import array

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from actimap.host.drivers import mjpeg
from actimap.host.drivers.camera import _MjpegPortSource
from actimap.host.drivers.create import MAX_FRAME_TRAVEL_M, MODELS, CreateDriver, Reading
from actimap.host.drivers.port import open_port
from actimap.host.drivers.scip import MAX_CLOCK_JUMP_S, ScanGeometry, ScipDriver
from actimap.host.drivers.xbee import MAX_STATUS_SKEW_S, XBeeCoordinator
from actimap.host.messages import ImuSample, NodeStatus
from actimap.host.runtime import WALL
from actimap.protocol import motion
from actimap.protocol import vn100 as vn100_codec
from actimap.protocol import xbee as xbee_codec
from actimap.protocol.scip import data_lines, encode_int, encode_values, scip_sum, status_line

FUZZ = settings(max_examples=120, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])

# -- XBee coordinator ----------------------------------------------------------------------

_u32 = st.integers(0, 0xFFFFFFFF)
_batch = st.tuples(st.sampled_from([motion.KIND_MOTION, motion.KIND_ACCEL]),
                   st.integers(1, 3), st.integers(0, 2), _u32, st.integers(0, 0xFFFF),
                   st.integers(0, 0xFFFF), st.randoms(use_true_random=False))
_status = st.binary(min_size=motion.STATUS_BYTES - 3, max_size=motion.STATUS_BYTES - 3)


def _batch_payload(kind, count, power_state, node_t_ms, period_ms, seq, rng):
    values = motion.SAMPLE_VALUES if kind == motion.KIND_MOTION else motion.ACCEL_VALUES
    samples = array("h", [rng.randrange(-32768, 32768) for _ in range(count * values)])
    buf = bytearray(motion.MAX_RF_PAYLOAD)
    encode = motion.encode_motion_into if kind == motion.KIND_MOTION else motion.encode_accel_into
    end = encode(buf, 0, 1, 0, power_state, seq, node_t_ms, period_ms, samples, count)
    return bytes(buf[:end])


@FUZZ
@given(st.lists(st.one_of(_batch, _status), min_size=1, max_size=12))
def test_xbee_payloads_with_absurd_figures_stay_on_the_host_clock(payloads):
    """Node clocks that jump anywhere, periods of 0 to 65 s, any sample values, any status
    body: every sample is stamped between its batch's own span before its arrival and a
    moment after it, every status within MAX_STATUS_SKEW_S of it, with finite numbers."""
    coordinator = XBeeCoordinator("loop://", nodes=[1])
    t = 100.0
    for spec in payloads:
        if isinstance(spec, bytes):
            payload, span_s = bytes([motion.VERSION, motion.KIND_STATUS, 1]) + spec, 0.0
        else:
            payload = _batch_payload(*spec)
            span_s = (spec[1] - 1) * spec[4] / 1000.0
        frame = xbee_codec.encode(xbee_codec.rx16(0x0001, -40, payload))
        for record in coordinator.feed(frame, t):
            assert isinstance(record, (ImuSample, NodeStatus))
            if isinstance(record, NodeStatus):
                assert abs(record.t - t) <= MAX_STATUS_SKEW_S
            else:
                assert t - span_s - 1.0 <= record.t <= t + 1.0, (record.t, t, span_s)
            numbers = [v for field in ("accel_mps2", "gyro_rps", "mag_t", "attitude_rad",
                                       "gravity_mps2") for v in getattr(record, field, ())]
            assert all(math.isfinite(v) for v in numbers)
        t += 0.25


# -- URG-04LX (SCIP 2.0) -------------------------------------------------------------------

URG_PP = {"ARES": "1024", "AMIN": "44", "AMAX": "725", "AFRT": "384", "DMIN": "20",
          "DMAX": "5600", "SCAN": "600"}


def _md_block(request, remaining, ts_ms, values):
    echo = request.line()[:-2] + b"%02d" % remaining
    stamp = encode_int(ts_ms, 4)
    return (echo + b"\n" + status_line(b"99") + stamp + scip_sum(stamp) + b"\n"
            + data_lines(encode_values(values, request.chars)) + b"\n")


@FUZZ
@given(st.lists(st.tuples(st.integers(0, (1 << 24) - 1),
                          st.lists(st.integers(0, (1 << 18) - 1), min_size=1, max_size=4)),
                min_size=1, max_size=8))
def test_scip_scans_with_absurd_timestamps_and_ranges_stay_in_bounds(blocks):
    """Any 24-bit timestamp, any 18-bit distance: a scan is stamped within
    MAX_CLOCK_JUMP_S of the host clock, its ranges are metres within the sensor's limits
    or REP-117's inf/NaN."""
    now = [50.0]
    driver = ScipDriver("loop://", clock=lambda: now[0])
    driver.geometry = ScanGeometry(URG_PP)
    driver.request = driver._request("MD")
    points = driver.request.points
    for ts_ms, pattern in blocks:
        values = np.resize(np.array(pattern, np.int64), points)
        (scan,) = driver.decode(_md_block(driver.request, 0, ts_ms, values))
        assert abs(scan.t - now[0]) <= MAX_CLOCK_JUMP_S + 0.2
        finite = scan.ranges[np.isfinite(scan.ranges)]
        assert np.all((finite >= 0.02) & (finite <= 5.6))
        now[0] += 0.1
    assert driver.bad_blocks == 0 and driver.scans == len(blocks)


# -- iRobot Create -------------------------------------------------------------------------

@FUZZ
@given(st.sampled_from(sorted(MODELS)), st.data())
def test_create_frames_with_absurd_figures_move_the_robot_at_most_its_reach(model, data):
    """Any payload in a well-framed stream frame with a right checksum: encoder counts that
    jump anywhere, any distance and angle.  The odometry moves at most MAX_FRAME_TRAVEL_M
    a frame (a frame beyond that is counted, not integrated)."""
    spec = MODELS[model]
    now = [0.0]
    odometry = []
    driver = CreateDriver("loop://", model=model, clock=lambda: now[0],
                          on_odometry=odometry.append)
    payloads = data.draw(st.lists(st.binary(min_size=spec["size"], max_size=spec["size"]),
                                  min_size=2, max_size=20))
    stream = bytearray()
    for payload in payloads:
        frame = bytes([19, spec["size"] + 1, spec["group"]]) + payload
        stream += frame + bytes([-sum(frame) & 0xFF])
    for payload in driver.parser.feed(bytes(stream)):
        driver._frame(Reading.create2(payload) if model == "create2" else
                      Reading.create1(payload))
        now[0] += 0.015
    assert len(odometry) == len(payloads)
    for before, after in zip(odometry, odometry[1:]):
        step_m = math.hypot(after.x - before.x, after.y - before.y)
        assert step_m <= MAX_FRAME_TRAVEL_M + 1e-9
    assert all(math.isfinite(o.v_mps) and math.isfinite(o.w_rps) for o in odometry)


def test_a_create_encoder_glitch_is_counted_and_moves_nothing():
    spec = MODELS["create2"]
    driver = CreateDriver("loop://", model="create2", clock=lambda: 0.0)
    still = bytearray(spec["size"])
    glitch = bytearray(still)
    struct.pack_into(">HH", glitch, _encoder_offset(), 30000, 30000)    # 13 m at once
    for payload in (still, glitch, glitch):
        driver._frame(Reading.create2(bytes(payload)))
    assert driver.implausible_frames == 1 and driver.latest.x == 0.0
    assert driver.stats()["implausible_frames"] == 1


def _encoder_offset():
    """Where group 100 carries the left encoder count (packet 43), found by decoding."""
    for offset in range(MODELS["create2"]["size"] - 1):
        payload = bytearray(MODELS["create2"]["size"])
        payload[offset:offset + 2] = b"\x12\x34"
        if Reading.create2(bytes(payload)).encoders[0] == 0x1234:
            return offset
    raise AssertionError("no encoder count in group 100")


# -- VN-100 --------------------------------------------------------------------------------

_reading = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                     st.floats(-400, 400), st.sampled_from(["nan", "inf", "-inf", "1e999",
                                                             "9" * 300]))


@FUZZ
@given(st.lists(_reading, min_size=12, max_size=12),
       st.sampled_from([vn100_codec.CHECKSUM8, vn100_codec.CRC16]))
def test_vn100_readings_outside_the_sensors_ranges_are_refused(values, mode):
    body = "VNYMR," + ",".join(v if isinstance(v, str) else f"{v:+.6g}" for v in values)
    sentence = vn100_codec.parse(vn100_codec.command(body, mode))
    try:
        groups = vn100_codec.ymr_values(sentence)
    except vn100_codec.Vn100FormatError as err:
        assert "outside what a VN-100 measures" in str(err)
        return
    for group, limit in zip(groups, vn100_codec.YMR_LIMITS):
        assert all(math.isfinite(v) and abs(v) <= limit for v in group)


# -- camera (MJPEG over HTTP) --------------------------------------------------------------

def _jpeg(width=16, height=12):
    ok, data = cv2.imencode(".jpg", np.full((height, width, 3), 90, np.uint8))
    assert ok
    return bytearray(data.tobytes())


def _claiming(width, height):
    """A small JPEG whose frame header claims ``width`` x ``height``."""
    jpeg = _jpeg()
    sof = jpeg.find(b"\xff\xc0")
    struct.pack_into(">HH", jpeg, sof + 5, height, width)
    return bytes(jpeg)


@FUZZ
@given(st.integers(0, 0xFFFF), st.integers(0, 0xFFFF))
def test_jpeg_size_reads_the_frame_header(width, height):
    assert mjpeg.jpeg_size(_claiming(width, height)) == (width, height)


@given(st.binary(max_size=64))
@settings(FUZZ, max_examples=300)
def test_jpeg_size_of_any_bytes_is_a_size_or_none(junk):
    size = mjpeg.jpeg_size(mjpeg.SOI + junk)
    assert size is None or (len(size) == 2 and all(0 <= n <= 0xFFFF for n in size))


def test_a_jpeg_claiming_a_size_no_camera_has_is_a_bad_frame_not_gigabytes():
    """A 16 x 12 JPEG whose header claims 30000 x 30000 made OpenCV allocate 5 GB and take
    56 s; it is refused from its header, and the stream goes on to the next frame."""
    port = open_port("loop://", baudrate=100_000_000, timeout=0.01, device="camera")
    parts = [_claiming(30000, 30000), _claiming(0, 12), bytes(_jpeg())]
    body = b"".join(b"--f\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n%s\r\n"
                    % (len(part), part) for part in parts)
    port.write(b"HTTP/1.0 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=f\r\n"
               b"\r\n" + body)
    source = _MjpegPortSource(port, mjpeg.MjpegParser(), timeout_s=0.5, runtime=WALL)
    frame = source.read()
    source.release()
    assert frame is not None and frame.shape == (12, 16, 3)
    assert source.bad_frames == 2


def _mjpg_video(path, claims):
    """An MJPG AVI of ``len(claims)`` 16 x 12 frames, frame k's JPEG header claiming
    ``claims[k]`` (None: its true size) — what OpenCV opens as it opens an IP camera."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (16, 12))
    for k in range(len(claims)):
        writer.write(np.full((12, 16, 3), 40 * k, np.uint8))
    writer.release()
    video = bytearray(path.read_bytes())
    sofs = [i for i in range(len(video) - 1) if video[i:i + 2] == b"\xff\xc0"]
    assert len(sofs) == len(claims)
    for sof, claim in zip(sofs, claims):
        if claim is not None:
            struct.pack_into(">HH", video, sof + 5, claim[1], claim[0])
    path.write_bytes(bytes(video))
    return path


def test_a_frame_too_large_from_an_opencv_source_is_dropped_and_counted(tmp_path):
    """OpenCV decoded an MJPEG source's frames at whatever size their headers claimed
    (8192 x 8192: a 200 MB frame handed on; 30000 x 30000: FFmpeg refused it, printed a
    line of its own and the read failed, ending a video there); they are read raw and
    refused from their headers, as on the sim:// path."""
    from actimap.host.drivers.camera import CameraCapture

    path = _mjpg_video(tmp_path / "claims.avi", [None, (8192, 8192), None, (30000, 30000),
                                                 (0, 12), None])
    with CameraCapture(str(path)).open() as capture:
        frames = []
        while not capture.ended:
            got = capture.read()
            if got is not None:
                frames.append(got[1])
    assert [frame.shape for frame in frames] == [(12, 16, 3)] * 3
    assert [int(frame[0, 0, 0]) for frame in frames] == [0, 80, 200]
    assert capture.bad_frames == 3 and capture.stats()["bad_frames"] == 3


def test_probe_camera_says_how_many_frames_it_dropped(tmp_path):
    import io

    from actimap.host.perception.camera_probe import probe

    out = io.StringIO()
    probe(str(_mjpg_video(tmp_path / "claims.avi", [None, (30000, 30000), None])), out)
    lines = out.getvalue().splitlines()
    assert sum(line.startswith("  frame ") for line in lines) == 2
    assert lines[-1] == ("  1 frame(s) dropped: would not decode, or stated more than "
                         "4096 x 4096 pixels")


def test_an_opencv_source_declaring_frames_too_large_is_refused(tmp_path):
    """A source whose stream is of frames over the limit (8192 x 2064, 17 megapixels; one
    black frame, 0.5 s to write) is refused on opening, one line saying why."""
    from actimap.host.drivers.camera import CameraCapture
    from actimap.host.errors import DeviceError

    path = tmp_path / "wide.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 1.0, (8192, 2064))
    writer.write(np.zeros((2064, 8192, 3), np.uint8))
    writer.release()
    with pytest.raises(DeviceError, match=r"declares 8192 x 2064 frames, more than the "
                                          r"16777216 pixels \(4096 x 4096\)"):
        CameraCapture(str(path)).open()


def test_a_status_stamped_days_away_is_stamped_with_its_arrival():
    coordinator = XBeeCoordinator("loop://", nodes=[1])
    rng = __import__("random").Random(0)
    for k, t in enumerate((10.0, 10.5, 11.0)):     # the clock alignment learns node 0 ms
        payload = _batch_payload(motion.KIND_MOTION, 1, 0, 500 * k, 50, k, rng)
        coordinator.feed(xbee_codec.encode(xbee_codec.rx16(0x0001, -40, payload)), t)
    status = bytearray(motion.STATUS_BYTES)
    status[:3] = bytes([motion.VERSION, motion.KIND_STATUS, 1])
    struct.pack_into("<I", status, 7, 1 << 31)     # 24.8 days after the last batch
    (record,) = coordinator.feed(xbee_codec.encode(xbee_codec.rx16(0x0001, -40,
                                                                    bytes(status))), 12.0)
    assert record.t == 12.0
