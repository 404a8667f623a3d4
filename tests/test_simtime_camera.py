"""The camera in simulated time: MJPEG over HTTP on a simulated link, and its parser.

The camera emulator serves the rig's camera (``tools.emulators.rig.CAMERA``) on a
``sim://`` link of a discrete-event kernel; the host's :class:`CameraCapture` reads it in
a kernel process, as a driver would.  World time is exact here, so frame arrival times
are checked to the link's byte time, and two runs must give the same bytes at the same
instants.  The sans-I/O parser is property-tested on streams cut into any chunks, with
junk between the parts.
"""

import math

import cv2
import numpy as np
import pytest
import serial
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from actimap.host.drivers.mjpeg import MjpegError, MjpegParser, request
from actimap.host.errors import DeviceError
from actimap.host.drivers.camera import ETHERNET_BAUD, CameraCapture
from actimap.host.perception.colour_tracker import ColourTracker
from actimap.tools import simtime
from actimap.tools.emulators.camera import BOUNDARY, LATENCY_S, CameraEmulator, mjpeg_part
from actimap.tools.emulators.rig import CAMERA
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World
from actimap.tools.simtime.kernel import ORDER, Kernel, SimRuntime
from actimap.tools.simtime.line import BITS_PER_BYTE

RATE = CAMERA["rate_hz"]
SECONDS = 10.0

simtime.install()


def run_camera(reader, schedule=None):
    """Kernel + the default world + the rig's camera; ``reader(kernel, camera)`` runs as a
    driver process for ``SECONDS`` world seconds.  ``schedule(kernel, camera)`` may queue
    events first.  The camera, once done."""
    kernel = Kernel()
    sim = Simulation(World.default(), seed=0, kernel=kernel)
    camera = CameraEmulator(sim, seed=0, **CAMERA).start()
    if schedule is not None:
        schedule(kernel, camera)
    kernel.spawn(lambda: reader(kernel, camera), "camera-reader", ORDER["driver"])
    try:
        kernel.run(until_s=SECONDS + 1.0)
    finally:
        kernel.close()
    return camera


def capture_frames(schedule=None, **capture_kwargs):
    """Frames ``(t, image)`` the host capture read for ``SECONDS``, the capture, the camera."""
    frames, holder = [], {}

    def reader(kernel, camera):
        capture = CameraCapture(camera.url, runtime=SimRuntime(kernel), **capture_kwargs)
        holder["capture"] = capture.open()
        while kernel.now < SECONDS:
            got = capture.read()
            if got is not None:
                frames.append(got)

    camera = run_camera(reader, schedule)
    return frames, holder["capture"], camera


def record_wire(path="/stream.mjpg"):
    """What arrives on the host end of the link for ``SECONDS``: ``(t, bytes)`` per delivery."""
    chunks = []

    def reader(kernel, camera):
        port = serial.serial_for_url(camera.url, baudrate=ETHERNET_BAUD, timeout=1.0)
        port.write(request(path))
        while kernel.now < SECONDS:
            data = port.read(1)
            if data:
                chunks.append((kernel.now, data + port.read(port.in_waiting)))

    run_camera(reader)
    return chunks


def exposure_index(t):
    """The frame a part arriving at ``t`` carries (exposure ``k / RATE``, then the latency)."""
    return round((t - LATENCY_S) * RATE)


# ---------------------------------------------------------------- the camera on a link


def test_frames_arrive_at_the_camera_rate_with_its_latency_and_show_the_person():
    frames, capture, camera = capture_frames()
    assert camera.url.startswith("sim://camera-") and camera.endpoint == camera.url
    indices = [exposure_index(t) for t, _ in frames]
    # every frame, none twice (the last read, begun before 10 s, returns frame 50)
    assert indices == list(range(int(SECONDS * RATE) + 1))
    for (t, _), k in zip(frames, indices):
        # exposure, the modelled latency, then a few kB at 10 MB/s: under 2 ms
        assert 0.0 < t - k / RATE - LATENCY_S < 0.002
    assert capture.frames == len(frames) and capture.disconnects == capture.reconnects == 0
    assert capture.bytes_skipped == 0 and capture.bad_frames == 0

    sim = camera.sim
    tracker = ColourTracker(camera.model)
    in_view = 0
    for (t, image), k in zip(frames, indices):
        assert image.shape == (CAMERA["height"], CAMERA["width"], 3) and image.dtype == np.uint8
        person = sim.person_state(k / RATE)
        x, y, yaw = sim.robot_pose(k / RATE)
        bearing = math.atan2(person.y - y, person.x - x) - yaw
        distance = math.hypot(person.y - y, person.x - x)
        if abs(bearing) > math.radians(CAMERA["hfov_deg"] / 2 - 5):
            continue
        in_view += 1
        fix = tracker.track(image, t)
        assert fix is not None, f"no person in frame {k}"
        assert fix.bearing_rad == pytest.approx(bearing, abs=math.radians(1.5))
        assert fix.range_m == pytest.approx(distance, rel=0.15)
    assert in_view >= 40


def test_the_wire_carries_an_http_response_and_multipart_parts_at_the_link_rate():
    chunks = record_wire()
    head_t, head = chunks[0]
    assert head.startswith(b"HTTP/1.0 200 OK\r\nServer: actimap-camera/1\r\n")
    assert b"Content-Type: multipart/x-mixed-replace; boundary=actimapframe\r\n" in head
    assert b"Date:" not in head                   # nothing in simulated time reads the wall clock
    assert head_t < 1e-3
    parser = MjpegParser()
    assert parser.feed(head) == [] and parser.boundary == BOUNDARY
    for k, (t, part) in enumerate(chunks[1:]):
        # One write per part: it arrives once its last byte is clocked out at 10 bits a byte.
        assert t == pytest.approx(k / RATE + LATENCY_S + len(part) * BITS_PER_BYTE / ETHERNET_BAUD,
                                  abs=1e-9)
        (jpeg,) = parser.feed(part)
        assert part == mjpeg_part(jpeg)           # the live HTTP handler's framing, byte for byte
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert image.shape == (CAMERA["height"], CAMERA["width"], 3)
    assert len(chunks) - 1 == int(SECONDS * RATE) + 1     # frame 50 arrives just after 10 s
    assert parser.skipped == 0


def test_two_runs_give_byte_identical_streams_at_identical_times():
    first, second = record_wire(), record_wire()
    assert len(first) > 50
    assert first == second


def test_a_missing_path_is_a_404_over_the_link_too():
    reply = b"".join(data for _, data in record_wire("/nothing"))
    assert reply.endswith(b"\r\n\r\nno such stream; try /stream.mjpg or /snapshot.jpg\n")
    with pytest.raises(MjpegError, match="HTTP 404 Not Found"):
        MjpegParser().feed(reply)


def test_capture_reconnects_with_backoff_when_the_link_is_pulled():
    def pull(kernel, camera):
        kernel.call_at(3.0, camera.link.unplug)
        kernel.call_at(6.0, camera.link.replug)

    frames, capture, _ = capture_frames(schedule=pull, backoff_s=(0.5, 8.0))
    assert capture.disconnects == 1 and capture.reconnects == 1
    assert "cannot reopen" in capture.last_error
    times = [t for t, _ in frames]
    assert not [t for t in times if 3.0 < t < 7.0]
    # Lost at 3.0; reopen tries at 3.5, 4.0, 5.0 fail (the link is out), 7.0 succeeds:
    # the replug at 6.0 waits for the backoff.  The first frame is then the one exposed
    # at 7.0, a latency later, and the rest follow at the camera's rate.
    after = [t for t in times if t > 7.0]
    assert 7.0 + LATENCY_S < after[0] < 7.0 + LATENCY_S + 0.03
    assert [exposure_index(t) for t in after] == list(range(35, int(SECONDS * RATE) + 1))
    assert capture.bytes_skipped == 0


def test_opening_a_missing_link_is_a_device_error():
    with pytest.raises(DeviceError, match="sim://nowhere.*camera emulator"):
        CameraCapture("sim://nowhere").open()


# ---------------------------------------------------------------- the parser

MARKER = b"--" + BOUNDARY
HEAD = (b"HTTP/1.0 200 OK\r\nServer: test\r\n"
        b"Content-Type: multipart/x-mixed-replace; boundary=" + BOUNDARY + b"\r\n\r\n")

#: A JPEG for the parser: the markers round bytes that hold no 0xFF (so no marker inside).
jpegs = st.binary(min_size=0, max_size=300).map(
    lambda body: b"\xff\xd8" + body.replace(b"\xff", b"\x00") + b"\xff\xd9")
junk = st.binary(max_size=40)


def feed_in_chunks(parser, stream, cuts):
    """Feed ``stream`` cut at ``cuts`` (chunk sizes, repeated); every JPEG that came out."""
    out, i, n = [], 0, 0
    while i < len(stream):
        size = cuts[n % len(cuts)]
        out += parser.feed(stream[i:i + size])
        i += size
        n += 1
    return out


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(junk, jpegs), max_size=8), junk, junk,
       st.lists(st.integers(1, 64), min_size=1, max_size=10))
def test_parser_finds_every_part_in_any_chunking_with_junk_between(parts, before, after, cuts):
    assume(b"HTTP/" not in before)
    gaps = [gap for gap, _ in parts] + [after]
    assume(not any(MARKER in gap for gap in gaps))
    stream = before + HEAD + b"".join(gap + mjpeg_part(jpeg) for gap, jpeg in parts) + after
    parser = MjpegParser()
    assert feed_in_chunks(parser, stream, cuts) == [jpeg for _, jpeg in parts]
    assert parser.parts == len(parts) and parser.rejected == 0 and parser.status == 200
    # Every junk byte is skipped, except the tail still held in case a boundary begins there.
    assert parser.skipped + parser.pending == len(before) + sum(map(len, gaps))
    assert parser.pending < len(MARKER)


@settings(max_examples=200, deadline=None)
@given(st.lists(jpegs, min_size=2, max_size=6), st.data(),
       st.lists(st.integers(1, 64), min_size=1, max_size=10))
def test_parser_resynchronises_after_a_wrong_content_length(parts, data, cuts):
    bad = data.draw(st.integers(0, len(parts) - 1), label="bad part")
    wrong = data.draw(st.integers(1, 2000).filter(lambda n: n != len(parts[bad])), label="length")
    framed = [mjpeg_part(jpeg) for jpeg in parts]
    framed[bad] = framed[bad].replace(b"Content-Length: %d" % len(parts[bad]),
                                      b"Content-Length: %d" % wrong)
    parser = MjpegParser(boundary=BOUNDARY)
    out = feed_in_chunks(parser, b"".join(framed) + MARKER + b"--", cuts)
    # The bad part is lost (a length that runs past the next delimiter is distrusted, one
    # that ends short misses the end-of-image marker), and only that one.
    assert out == parts[:bad] + parts[bad + 1:]
    assert parser.rejected >= 1 and parser.skipped == len(framed[bad]) and parser.ended


@settings(max_examples=100, deadline=None)
@given(st.lists(jpegs, min_size=1, max_size=5), st.lists(st.integers(1, 64), min_size=1, max_size=10))
def test_parser_delimits_parts_without_a_length_by_the_next_boundary(parts, cuts):
    stream = b"".join(MARKER + b"\r\nContent-Type: image/jpeg\r\n\r\n" + jpeg + b"\r\n"
                      for jpeg in parts) + MARKER + b"--\r\n"
    parser = MjpegParser(boundary=BOUNDARY)
    assert feed_in_chunks(parser, stream, cuts) == parts
    assert parser.ended and parser.skipped == 0


def test_parser_rejects_what_is_not_a_stream():
    with pytest.raises(MjpegError, match="HTTP 503 Service Unavailable"):
        MjpegParser().feed(b"HTTP/1.0 503 Service Unavailable\r\n\r\n")
    with pytest.raises(MjpegError, match="not an MJPEG stream"):
        MjpegParser().feed(b"HTTP/1.1 200 OK\r\nContent-Type: image/jpeg\r\n\r\n")
    quoted = MjpegParser()
    quoted.feed(b"HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace;"
                b' boundary="frame"\r\n\r\n')
    assert quoted.boundary == b"frame"
