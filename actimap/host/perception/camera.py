"""The robot's camera: its geometry (pinhole model) and the OpenCV capture that reads it.

**Camera model** (docs/camera.md).  An ideal pinhole with square pixels and the principal
point at the image centre: ``fx = fy = (width / 2) / tan(hfov / 2)``, ``cx = (width - 1) / 2``,
``cy = (height - 1) / 2`` (pixel centres at integer coordinates, so the middle of the image
is bearing 0 exactly).  The camera sits ``height_m`` above the floor and ``mount_x_m``
ahead of the robot's centre, looking along the robot's x axis, tilted up by ``pitch_rad``.
Directions come out in the robot's REP-103 axes (x forward, y left, z up), so a bearing is
counter-clockwise positive like every other angle on the host.

**Capture.**  :class:`CameraCapture` opens a device index (``0``), a video file, or a URL
such as an IP camera's MJPEG stream (``http://host:port/stream.mjpg``, what the emulator
serves) with OpenCV.  A live source that stops delivering (stream dropped, camera
unplugged) is released and reopened with exponential backoff; a file simply ends.

A ``sim://NAME`` source is the camera emulator in simulated time (docs/camera.md,
"Simulated time"): the same MJPEG-over-HTTP bytes on a simulated link, which OpenCV cannot
open, so the capture opens it with pyserial (``open_port``), sends the GET itself and parses
the stream with :class:`actimap.host.drivers.mjpeg.MjpegParser`.  Every wait and backoff is
on the capture's :class:`~actimap.host.runtime.Runtime`, so in simulated time it blocks in
world time and never reads the wall clock.
"""

from __future__ import annotations

import math
import os
import urllib.parse
from collections import deque
from typing import Callable

import numpy as np
import serial

from actimap.host.drivers.mjpeg import MjpegError, MjpegParser, request
from actimap.host.drivers.port import open_port
from actimap.host.errors import DeviceError
from actimap.host.runtime import WALL, Runtime

#: The rate of a simulated camera link (the port's "baud"; 10 bits a byte, so 10 MB/s):
#: 100 Mbit/s Ethernet, whose TCP payload rate is about 11.7 MB/s.
ETHERNET_BAUD = 100_000_000
#: How long ``read()`` pauses while a lost source waits for its next reopen (s).
RETRY_POLL_S = 0.02


class CameraModel:
    """Pinhole intrinsics plus the mount (height, pitch, offset) of the robot's camera."""

    def __init__(self, width=640, height=480, hfov_rad=math.radians(90.0), height_m=1.0,
                 pitch_rad=0.0, mount_x_m=0.0):
        if not 0 < hfov_rad < math.pi:
            raise ValueError(f"horizontal field of view must be in (0, pi) rad, got {hfov_rad!r}")
        self.width = int(width)
        self.height = int(height)
        self.hfov_rad = float(hfov_rad)
        self.height_m = float(height_m)
        self.pitch_rad = float(pitch_rad)
        self.mount_x_m = float(mount_x_m)
        self.fx = self.fy = (self.width / 2.0) / math.tan(self.hfov_rad / 2.0)
        self.cx = (self.width - 1) / 2.0
        self.cy = (self.height - 1) / 2.0

    def __repr__(self):
        return (f"CameraModel({self.width}x{self.height}, hfov {math.degrees(self.hfov_rad):.1f} deg,"
                f" f {self.fx:.1f} px, height {self.height_m} m,"
                f" pitch {math.degrees(self.pitch_rad):.1f} deg)")

    def resized(self, width, height):
        """The same lens and mount at another image size (same horizontal field of view)."""
        return CameraModel(width, height, self.hfov_rad, self.height_m, self.pitch_rad,
                           self.mount_x_m)

    @property
    def matrix(self):
        """The 3x3 intrinsic matrix K (OpenCV convention: x right, y down, z forward)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def rays(self, u, v):
        """Viewing directions of pixels (u, v) as (forward, left, up) arrays, robot axes.

        Not normalised: the component along the optical axis is 1.
        """
        a = (np.asarray(u, dtype=float) - self.cx) / self.fx
        b = (np.asarray(v, dtype=float) - self.cy) / self.fy
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        return cp + b * sp, -a, sp - b * cp

    def bearing(self, u, v):
        """Bearing (rad, counter-clockwise from the robot's x axis) of pixels (u, v)."""
        forward, left, _ = self.rays(u, v)
        return np.arctan2(left, forward)

    def elevation_tan(self, u, v):
        """tan(elevation above the horizontal) of the rays through pixels (u, v)."""
        forward, left, up = self.rays(u, v)
        return up / np.hypot(forward, left)

    def project(self, x, y, z):
        """Pixel (u, v) of robot-frame points (x forward, y left, z up from the floor), metres.

        Points behind the camera give ``nan``.
        """
        dx = np.asarray(x, dtype=float) - self.mount_x_m
        dy = np.asarray(y, dtype=float)
        dz = np.asarray(z, dtype=float) - self.height_m
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        depth = dx * cp + dz * sp
        right = -dy
        down = dx * sp - dz * cp
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(depth > 0, self.cx + self.fx * right / depth, np.nan)
            v = np.where(depth > 0, self.cy + self.fy * down / depth, np.nan)
        return u, v


def parse_source(text):
    """A capture source from the command line: digits are a device index, else a path/URL."""
    if isinstance(text, int):
        return text
    text = str(text).strip()
    return int(text) if text.isdigit() else text


def _is_url(source):
    return isinstance(source, str) and "://" in source


def _is_simulated(source):
    return isinstance(source, str) and source.startswith("sim://")


class _OpenCvSource:
    """A ``cv2.VideoCapture`` (device, file or URL) behind the capture's source interface."""

    #: OpenCV parses and decodes out of sight: nothing to count.
    bytes_skipped = 0
    bad_frames = 0

    def __init__(self, cap) -> None:
        self._cap = cap

    @classmethod
    def open(cls, source, timeout_s: float) -> _OpenCvSource | None:
        import cv2

        if _is_url(source):
            timeout_ms = int(timeout_s * 1000)
            cap = cv2.VideoCapture(source, cv2.CAP_FFMPEG,
                                   [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, timeout_ms,
                                    cv2.CAP_PROP_READ_TIMEOUT_MSEC, timeout_ms])
        else:
            cap = cv2.VideoCapture(source)
        if not cap.isOpened():
            cap.release()
            return None
        return cls(cap)

    def read(self) -> np.ndarray | None:
        ok, frame = self._cap.read()
        return frame if ok else None

    def properties(self) -> tuple[str, int, int, float]:
        import cv2

        return (self._cap.getBackendName(), int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
                int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), float(self._cap.get(cv2.CAP_PROP_FPS)))

    def release(self) -> None:
        self._cap.release()


class _MjpegPortSource:
    """An MJPEG-over-HTTP stream on a pyserial port (``sim://``), parsed and decoded here.

    ``read()`` gives the next decoded frame, or None when none came within ``timeout_s``
    (or the link failed, or the stream ended): what OpenCV's read does for a dropped
    stream, so :class:`CameraCapture` reconnects the same way.  Parts that do not decode
    are counted in ``bad_frames``; the parser counts the bytes it skipped.
    """

    def __init__(self, port, parser, timeout_s: float, runtime: Runtime) -> None:
        self._port = port
        self.parser = parser
        self._timeout_s = timeout_s
        self._runtime = runtime
        self._jpegs: deque[bytes] = deque()
        self._shape = (0, 0)
        self.bad_frames = 0

    @property
    def bytes_skipped(self) -> int:
        return self.parser.skipped

    @classmethod
    def open(cls, url: str, timeout_s: float, runtime: Runtime) -> _MjpegPortSource | None:
        """Open the port, send the GET and wait for the response head (None: no stream)."""
        try:
            port = open_port(url, baudrate=ETHERNET_BAUD, timeout=timeout_s, device="camera")
        except DeviceError:
            return None
        source = cls(port, MjpegParser(), timeout_s, runtime)
        try:
            port.write(request(host=urllib.parse.urlsplit(url).netloc))
            if source._receive(lambda: source.parser.status is not None):
                return source
        except (serial.SerialException, OSError, MjpegError):
            pass
        source.release()
        return None

    def _receive(self, done: Callable[[], bool]) -> bool:
        """Feed the parser until ``done()``; False when ``timeout_s`` passes first or the
        stream ended (a failed link raises)."""
        deadline = self._runtime.monotonic() + self._timeout_s
        while not done():
            if self.parser.ended or self._runtime.monotonic() >= deadline:
                return False
            data = self._port.read(1)         # blocks up to the port's timeout
            if data:
                data += self._port.read(self._port.in_waiting)
                self._jpegs.extend(self.parser.feed(data))
        return True

    def read(self) -> np.ndarray | None:
        import cv2

        while True:
            try:
                if not self._receive(lambda: bool(self._jpegs)):
                    return None
            except (serial.SerialException, OSError, MjpegError):
                return None
            frame = cv2.imdecode(np.frombuffer(self._jpegs.popleft(), np.uint8), cv2.IMREAD_COLOR)
            if frame is not None:
                self._shape = frame.shape[:2]
                return frame
            self.bad_frames += 1

    def properties(self) -> tuple[str, int, int, float]:
        """Backend, and the size of the last frame (the stream does not announce one)."""
        return ("MJPEG", self._shape[1], self._shape[0], 0.0)

    def release(self) -> None:
        try:
            self._port.close()
        except (serial.SerialException, OSError):
            pass    # a port whose device has gone may fail to close; it is gone either way


class CameraCapture:
    """Frames from a device index, a file, a URL or a ``sim://`` link, reopened with
    backoff when they stop.

    ``read()`` returns ``(t, frame)`` with ``t`` from ``clock`` at the frame's arrival
    (default the runtime's clock: host monotonic seconds, or world time in simulated time)
    and ``frame`` a BGR ``uint8`` array, or ``None`` when no frame is available now (still
    reconnecting, or a file has ``ended``).  It never raises for a lost live source: it
    counts ``disconnects`` and ``reconnects`` instead.  Backoff, its pauses and a
    ``sim://`` stream's timeouts are on ``runtime`` (:data:`actimap.host.runtime.WALL` on a
    robot).  A ``sim://`` stream also counts ``bytes_skipped`` (junk between parts) and
    ``bad_frames`` (parts that would not decode), over all its connections.
    """

    def __init__(self, source, clock: Callable[[], float] | None = None,
                 backoff_s: tuple[float, float] = (0.5, 8.0), timeout_s: float = 5.0,
                 log: Callable[[str], None] | None = None, runtime: Runtime = WALL) -> None:
        self.source = parse_source(source)
        self._runtime = runtime
        self._clock = clock or runtime.monotonic
        self.backoff_min_s, self.backoff_max_s = backoff_s
        self.timeout_s = float(timeout_s)
        self._log = log or (lambda message: None)
        self._cap = None
        self._backoff_s = self.backoff_min_s
        self._next_try = 0.0
        self.is_file = isinstance(self.source, str) and not _is_url(self.source) \
            and not self.source.startswith("/dev/") and os.path.exists(self.source)
        self.ended = False
        self.frames = 0
        self.disconnects = 0
        self.reconnects = 0
        self.last_error = None
        self._closed_skipped = 0
        self._closed_bad = 0

    @property
    def connected(self) -> bool:
        return self._cap is not None

    @property
    def bytes_skipped(self) -> int:
        return self._closed_skipped + (self._cap.bytes_skipped if self._cap else 0)

    @property
    def bad_frames(self) -> int:
        return self._closed_bad + (self._cap.bad_frames if self._cap else 0)

    def _try_open(self):
        if _is_simulated(self.source):
            return _MjpegPortSource.open(self.source, self.timeout_s, self._runtime)
        return _OpenCvSource.open(self.source, self.timeout_s)

    def _hint(self):
        if _is_simulated(self.source):
            return "check the camera emulator runs on this kernel and its link is plugged in"
        if _is_url(self.source):
            return ("check the camera is on the network and streaming, and the URL "
                    "(try it in a browser)")
        if isinstance(self.source, int):
            return f"check the camera is plugged in (ls /dev/video*) and index {self.source} is right"
        return "check the path exists and is a video file OpenCV can read"

    def open(self) -> CameraCapture:
        """Open now; a source that cannot be opened is a :class:`DeviceError` saying what to check."""
        cap = self._try_open()
        if cap is None:
            raise DeviceError(f"camera: cannot open {self.source!r}; {self._hint()}")
        self._cap = cap
        self._backoff_s = self.backoff_min_s
        return self

    def _reconnect(self):
        now = self._runtime.monotonic()
        if now < self._next_try:
            return False
        cap = self._try_open()
        if cap is None:
            self.last_error = f"camera: cannot reopen {self.source!r}; {self._hint()}"
            self._next_try = now + self._backoff_s
            self._backoff_s = min(self._backoff_s * 2, self.backoff_max_s)
            return False
        self._cap = cap
        self.reconnects += 1
        self._backoff_s = self.backoff_min_s
        self._log(f"camera: reconnected to {self.source!r}")
        return True

    def read(self) -> tuple[float, np.ndarray] | None:
        """The next frame as ``(t, frame)``, or ``None`` if there is none right now."""
        if self.ended:
            return None
        if self._cap is None and not self._reconnect():
            self._runtime.sleep(RETRY_POLL_S)
            return None
        frame = self._cap.read()
        if frame is not None:
            self.frames += 1
            return self._clock(), frame
        self._release()
        if self.is_file:
            self.ended = True
            return None
        self.disconnects += 1
        self.last_error = f"camera: lost {self.source!r}"
        self._log(self.last_error + "; retrying with backoff")
        self._next_try = self._runtime.monotonic() + self._backoff_s
        return None

    def properties(self) -> tuple[str, int, int, float]:
        """What the backend reports: ``(backend name, width, height, frames/s)``."""
        if self._cap is None:
            return ("closed", 0, 0, 0.0)
        return self._cap.properties()

    def _release(self):
        self._closed_skipped, self._closed_bad = self.bytes_skipped, self.bad_frames
        self._cap.release()
        self._cap = None

    def close(self) -> None:
        if self._cap is not None:
            self._release()

    def __enter__(self) -> CameraCapture:
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

