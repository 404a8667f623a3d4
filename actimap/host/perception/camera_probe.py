"""``actimap probe camera SOURCE``: open a camera and track the person in a few frames.

Here in perception, not beside the capture in ``drivers/camera.py``, because it tracks the
person with the colour tracker, and drivers sit below perception.
"""

import math
import time
from typing import TextIO

from actimap.host.drivers.camera import CameraCapture
from actimap.host.errors import DeviceError
from actimap.host.perception.camera import CameraModel
from actimap.host.perception.colour_tracker import ColourTracker

#: How many frames ``actimap probe camera`` reads, and how long it waits for them (s).
PROBE_FRAMES = 8
PROBE_WAIT_S = 5.0


def probe(port_url: str, out: TextIO, baudrate: int | None = None) -> None:
    """``actimap probe camera SOURCE``: open it, print what it is and a few tracked frames.

    ``baudrate`` is accepted for the probe table's common signature and ignored (a camera
    has none).  A source that cannot be opened, or opens but sends nothing, raises
    :class:`DeviceError` with one line saying which and what to check.
    """
    capture = CameraCapture(port_url, timeout_s=PROBE_WAIT_S)
    with capture.open():
        backend, width, height, fps = capture.properties()
        print(
            f"camera: {port_url}: opened ({backend}), {width}x{height}, reports {fps:.1f} frames/s",
            file=out,
        )
        tracker = None
        wall0 = time.monotonic()
        times: list[float] = []
        while len(times) < PROBE_FRAMES and time.monotonic() - wall0 < PROBE_WAIT_S:
            got = capture.read()
            if got is None:
                if capture.ended:
                    break
                continue
            t, frame = got
            times.append(t)
            if tracker is None:
                tracker = ColourTracker(CameraModel().resized(frame.shape[1], frame.shape[0]))
            fix = tracker.track(frame, t)
            seen = (
                "no person-coloured blob"
                if fix is None
                else f"person at bearing {math.degrees(fix.bearing_rad):+.1f} deg, "
                f"range {fix.range_m:.2f} m, confidence {fix.confidence:.2f}"
            )
            print(
                f"  frame {len(times)}: {frame.shape[1]}x{frame.shape[0]}, "
                f"mean level {float(frame.mean()):.0f}/255, {seen}",
                file=out,
            )
        if not times:
            raise DeviceError(
                f"camera: {port_url}: opened but no frame arrived within "
                f"{PROBE_WAIT_S:.0f} s; check the camera is streaming "
                "(power, cable, URL path)"
            )
        if len(times) > 1 and times[-1] > times[0]:
            print(f"  measured {(len(times) - 1) / (times[-1] - times[0]):.1f} frames/s", file=out)
        if capture.bad_frames:
            print(
                f"  {capture.bad_frames} frame(s) dropped: would not decode, or stated more "
                "than 4096 x 4096 pixels",
                file=out,
            )
