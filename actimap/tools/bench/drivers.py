"""``actimap bench drivers``: how fast the host drivers turn device bytes into records.

Each entry of :data:`MEASUREMENTS` is a small function ``(quick) -> list[Figure]`` measuring
one driver on real bytes; add a function and list it to add a figure.
"""

import math
from array import array

import numpy as np

from actimap.host.drivers.scip import ScanGeometry, ScipDriver
from actimap.host.drivers.xbee import XBeeCoordinator
from actimap.protocol import motion, xbee
from actimap.protocol.scip import (
    LF,
    ScanRequest,
    data_lines,
    encode_int,
    encode_values,
    scip_sum,
    status_line,
)
from actimap.tools.bench import Figure, Stopwatch, rate
from actimap.tools.emulators.world import World

URG_PP = {
    "MODL": "URG-04LX",
    "DMIN": "20",
    "DMAX": "5600",
    "ARES": "1024",
    "AMIN": "44",
    "AMAX": "725",
    "AFRT": "384",
    "SCAN": "600",
}


def _md_stream(request, count):
    """``count`` MD scan replies as the URG-04LX sends them, ranges cast in the apartment."""
    world = World.default()
    x, y, yaw = world.robot_start
    angles = yaw + (np.arange(request.start, request.end + 1) - 384) * 2 * math.pi / 1024
    ranges_mm = np.nan_to_num(world.raycast(x, y, angles, 5.6) * 1000, posinf=1).astype(int)
    data = data_lines(encode_values(ranges_mm, request.chars))
    echo = request.echo_prefix() + b"00"
    out = bytearray()
    for k in range(count):
        stamp = encode_int((k * 100) & 0xFFFFFF, 4)
        out += echo + LF + status_line(b"99") + stamp + scip_sum(stamp) + LF + data + LF
    return bytes(out)


def scip_scans(quick: bool) -> list[Figure]:
    """SCIP MD scans decoded per second: block split, line sums, 3-char decode, LaserScan."""
    count = 200 if quick else 2000
    driver = ScipDriver("loop://")
    driver.geometry = ScanGeometry(URG_PP)
    driver.request = ScanRequest(44, 725, 1, "MD")
    stream = _md_stream(driver.request, count)
    scans = []
    with Stopwatch() as watch:
        for i in range(0, len(stream), 4096):  # as a port delivers it
            scans += driver.decode(stream[i : i + 4096])
    assert len(scans) == count and len(scans[0].ranges) == 682
    return [
        Figure(
            "SCIP scans decoded per second (682 points, MD)",
            rate(count, watch.cpu),
            "scans/s",
            f"{rate(count, watch.cpu) / 10:.0f}x the URG-04LX's 10 scans/s, one core",
        )
    ]


CAMERA_RATE_HZ = 15.0  # the camera emulator's (and a typical IP camera's) frame rate


def colour_tracking(quick: bool) -> list[Figure]:
    """Colour-tracker frames per second at 640x480 on one core (OpenCV held to one thread).

    The frames are the camera emulator's, through a JPEG round trip as off the MJPEG
    stream, of a person walking across the apartment, so every frame is different work.
    """
    import cv2

    from actimap.host.perception.colour_tracker import ColourTracker
    from actimap.tools.emulators.camera import SceneRenderer
    from actimap.tools.emulators.person import Person

    world = World.default()
    renderer = SceneRenderer(world, ColourTracker().camera, seed=1)
    person = Person(world, seed=1)
    x, y, yaw = world.robot_start
    frames: list[np.ndarray] = []
    for k in range(16):
        state = person.state(4.0 + 0.5 * k)
        facing = math.atan2(state.y - y, state.x - x)
        image = renderer.render((x, y, facing + 0.3 * math.sin(k)), state, frame_index=k)
        frame = cv2.imdecode(cv2.imencode(".jpg", image)[1], cv2.IMREAD_COLOR)
        assert frame is not None, "OpenCV decodes the JPEG it just encoded"
        frames.append(frame)
    tracker = ColourTracker()
    count = 160 if quick else 1600
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with Stopwatch() as watch:
            seen = sum(
                tracker.track(frames[k % len(frames)], 0.0) is not None for k in range(count)
            )
    finally:
        cv2.setNumThreads(threads)
    assert seen > count // 2, "the person should be in most bench frames"
    fps = rate(count, watch.cpu)
    return [
        Figure(
            "colour tracking frames per second (640x480)",
            fps,
            "frames/s",
            f"{fps / CAMERA_RATE_HZ:.0f}x the camera's {CAMERA_RATE_HZ:.0f} frames/s, "
            "one core; goal >= 10x",
        )
    ]


def _coordinator_stream(batches_per_node, nodes=(1, 2, 3)):
    """What a coordinator sends the host: escaped RX16 frames of 3-sample motion batches."""
    sample = (3000, 150, -200, 12, -40, -1961, 10, -20, 30, 2100, 500, 4200)
    out = bytearray()
    for k in range(batches_per_node):
        for node_id in nodes:
            batch = motion.MotionBatch(
                node_id, node_id - 1, 0, k & 0xFFFF, 50 * 3 * k, 50, array("h", sample * 3)
            )
            out += xbee.encode(xbee.rx16(node_id, -45, batch.encode()))
    return bytes(out)


def xbee_samples(quick: bool) -> list[Figure]:
    """XBee samples decoded per second: API-2 frames → payload → ImuSample in SI, clock map."""
    batches = 300 if quick else 3000
    stream = _coordinator_stream(batches)
    driver = XBeeCoordinator(
        "loop://", nodes={1: "waist", 2: "thigh", 3: "hand"}, clock=lambda: 0.0
    )
    count = 0
    with Stopwatch() as watch:
        for i in range(0, len(stream), 4096):  # as a port delivers it
            count += len(driver.feed(stream[i : i + 4096], t=i * 1e-6))
    assert count == 3 * 3 * batches
    samples_per_s = rate(count, watch.cpu)
    return [
        Figure(
            "XBee samples decoded per second (3 nodes, AP=2)",
            samples_per_s,
            "samples/s",
            f"{samples_per_s / 60:.0f}x three nodes at 20 Hz, one core",
        )
    ]


#: Measuring functions, in the order their figures print.
MEASUREMENTS = [scip_scans, colour_tracking, xbee_samples]


def measure(quick: bool = False) -> list[Figure]:
    figures = []
    for measurement in MEASUREMENTS:
        figures.extend(measurement(quick))
    return figures
