"""The robot's camera as a driver: frames from OpenCV, or MJPEG on a ``sim://`` link.

:class:`CameraCapture` opens a device index (``0``), a video file, or a URL
such as an IP camera's MJPEG stream (``http://host:port/stream.mjpg``, what the emulator
serves) with OpenCV.  A live source that stops delivering (stream dropped, camera
unplugged) is released and reopened with exponential backoff; a file simply ends.
``start()`` reads it on a thread of its own (OpenCV's capture blocks) and posts every frame
as a :class:`~actimap.host.messages.CameraFrame`, like every other driver
(:class:`~actimap.host.drivers.driver.Driver`); ``read()`` takes one frame without it.

A ``sim://NAME`` source is the camera emulator in simulated time (docs/camera.md,
"Simulated time"): the same MJPEG-over-HTTP bytes on a simulated link, which OpenCV cannot
open, so the capture opens it with pyserial (``open_port``), sends the GET itself and parses
the stream with :class:`actimap.host.drivers.mjpeg.MjpegParser`.  Every wait and backoff is
on the capture's :class:`~actimap.host.runtime.Runtime`, so in simulated time it blocks in
world time and never reads the wall clock.

The camera's geometry (what a pixel means) is perception's:
:class:`actimap.host.perception.camera.CameraModel`.
"""

from __future__ import annotations

import os
import threading
import urllib.parse
from collections import deque
from typing import Any, Callable

import numpy as np
import serial

from actimap.host.drivers.driver import Driver, join_reader
from actimap.host.drivers.mjpeg import MAX_FRAME_PIXELS, MjpegError, MjpegParser, jpeg_size, request
from actimap.host.drivers.port import open_port
from actimap.host.errors import DeviceError
from actimap.host.messages import CameraFrame
from actimap.host.runtime import WALL, Runtime, Task

#: The rate of a simulated camera link (the port's "baud"; 10 bits a byte, so 10 MB/s):
#: 100 Mbit/s Ethernet, whose TCP payload rate is about 11.7 MB/s.
ETHERNET_BAUD = 100_000_000
#: How long ``read()`` pauses while a lost source waits for its next reopen (s).
RETRY_POLL_S = 0.02
#: How long ``close()`` waits for the reader thread to finish its current read (s).
CLOSE_TIMEOUT_S = 5.0


def parse_source(text: int | str) -> int | str:
    """A capture source from the command line: digits are a device index, else a path/URL."""
    if isinstance(text, int):
        return text
    text = str(text).strip()
    return int(text) if text.isdigit() else text


def _is_url(source):
    return isinstance(source, str) and "://" in source


def _is_simulated(source):
    return isinstance(source, str) and source.startswith("sim://")


def _decode_jpeg(jpeg: bytes) -> np.ndarray | None:
    """A JPEG's BGR pixels, or None when it does not decode or states more than
    :data:`MAX_FRAME_PIXELS`: its size is read from its frame header before decoding, since
    a decoder believes the header and allocates that much first (a JPEG claiming
    30000 x 30000 cost 5 GB)."""
    import cv2

    size = jpeg_size(jpeg)
    if size is None or not 0 < size[0] * size[1] <= MAX_FRAME_PIXELS:
        return None
    return cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)


class _OpenCvSource:
    """A ``cv2.VideoCapture`` (device, file or URL) behind the capture's source interface.

    An MJPEG source (an IP camera's stream, an MJPG video, a USB camera in MJPEG mode) is
    read raw where the backend allows it (``CAP_PROP_FORMAT`` -1: each frame's JPEG as it
    came) and decoded by :func:`_decode_jpeg` under the limits of the ``sim://`` path; a
    JPEG stating more than :data:`MAX_FRAME_PIXELS` is dropped and counted in
    ``bad_frames``, never decoded.  Any other codec is decoded by OpenCV at the size the
    stream declares, which is checked on opening; a decoded frame over the limit is
    dropped and counted too.
    """

    #: OpenCV parses the stream out of sight: no junk bytes to count.
    bytes_skipped = 0

    def __init__(self, cap, raw_jpeg: bool) -> None:
        self._cap = cap
        self._raw_jpeg = raw_jpeg
        self.bad_frames = 0

    @classmethod
    def open(cls, source, timeout_s: float) -> _OpenCvSource | None:
        """The opened source, or None when OpenCV cannot open it; a source declaring
        frames over :data:`MAX_FRAME_PIXELS` is a :class:`DeviceError`."""
        import cv2
        import cv2.utils.logging

        # OpenCV's own warnings ("can't open camera by index") went to the terminal beside
        # our one line; errors still show
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        if _is_url(source):
            timeout_ms = int(timeout_s * 1000)
            cap = cv2.VideoCapture(
                source,
                cv2.CAP_FFMPEG,
                [
                    cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
                    timeout_ms,
                    cv2.CAP_PROP_READ_TIMEOUT_MSEC,
                    timeout_ms,
                ],
            )
        else:
            cap = cv2.VideoCapture(source)
        if not cap.isOpened():
            cap.release()
            return None
        width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        if width * height > MAX_FRAME_PIXELS:
            cap.release()
            raise DeviceError(
                f"camera: {source!r} declares {width} x {height} frames, more "
                f"than the {MAX_FRAME_PIXELS} pixels (4096 x 4096) a frame may "
                "have (docs/limits.md); set the camera to a smaller size"
            )
        # A backend that has no codec tag answers 0 or -1: masked, never an OverflowError.
        fourcc = (int(cap.get(cv2.CAP_PROP_FOURCC)) & 0xFFFFFFFF).to_bytes(4, "little")
        return cls(cap, raw_jpeg=fourcc == b"MJPG" and cap.set(cv2.CAP_PROP_FORMAT, -1))

    def read(self) -> np.ndarray | None:
        """The next frame within the limits (those over it are counted and skipped), or
        None when the source has none."""
        while True:
            ok, frame = self._cap.read()
            if not ok:
                return None
            if self._raw_jpeg:
                frame = _decode_jpeg(frame.tobytes())
            if frame is not None and frame.shape[0] * frame.shape[1] <= MAX_FRAME_PIXELS:
                return frame
            self.bad_frames += 1

    def properties(self) -> tuple[str, int, int, float]:
        import cv2

        return (
            self._cap.getBackendName(),
            int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            float(self._cap.get(cv2.CAP_PROP_FPS)),
        )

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
            data = self._port.read(1)  # blocks up to the port's timeout
            if data:
                data += self._port.read(self._port.in_waiting)
                self._jpegs.extend(self.parser.feed(data))
        return True

    def read(self) -> np.ndarray | None:
        while True:
            try:
                if not self._receive(lambda: bool(self._jpegs)):
                    return None
            except (serial.SerialException, OSError, MjpegError):
                return None
            frame = _decode_jpeg(self._jpegs.popleft())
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
            pass  # a port whose device has gone may fail to close; it is gone either way


class CameraCapture(Driver):
    """Frames from a device index, a file, a URL or a ``sim://`` link, reopened with
    backoff when they stop.

    ``read()`` returns ``(t, frame)`` with ``t`` from ``clock`` at the frame's arrival
    (default the runtime's clock: host monotonic seconds, or world time in simulated time)
    and ``frame`` a BGR ``uint8`` array, or ``None`` when no frame is available now (still
    reconnecting, or a file has ``ended``).  It never raises for a lost live source: it
    counts ``disconnects`` and ``reconnects`` instead.  Backoff, its pauses and a
    ``sim://`` stream's timeouts are on ``runtime`` (:data:`actimap.host.runtime.WALL` on a
    robot).  Every source counts ``bad_frames`` (frames that would not decode or state more
    than :data:`MAX_FRAME_PIXELS`, dropped), a ``sim://`` stream also ``bytes_skipped`` (junk
    between parts), over all its connections.
    ``start()`` reads on a thread of its own and calls ``on_frame(CameraFrame)`` per frame.
    """

    name = "camera"

    def __init__(
        self,
        source: int | str,
        clock: Callable[[], float] | None = None,
        backoff_s: tuple[float, float] = (0.5, 8.0),
        timeout_s: float = 5.0,
        log: Callable[[str], None] | None = None,
        runtime: Runtime = WALL,
        on_frame: Callable[[CameraFrame], None] | None = None,
    ) -> None:
        self.source = parse_source(source)
        self.on_frame = on_frame
        self._reader: Task | None = None
        self._stopping = threading.Event()
        self._runtime = runtime
        self._clock = clock or runtime.monotonic
        self.backoff_min_s, self.backoff_max_s = backoff_s
        self.timeout_s = float(timeout_s)
        self._log = log or (lambda message: None)
        self._cap: _OpenCvSource | _MjpegPortSource | None = None
        self._backoff_s = self.backoff_min_s
        self._next_try = 0.0
        self.is_file = (
            isinstance(self.source, str)
            and not _is_url(self.source)
            and not self.source.startswith("/dev/")
            and os.path.exists(self.source)
        )
        self.ended = False
        self.frames = 0
        self.disconnects = 0
        self.reconnects = 0
        self.last_error: str | None = None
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
            return (
                "check the camera is on the network and streaming, and the URL "
                "(try it in a browser)"
            )
        if isinstance(self.source, int):
            return (
                f"check the camera is plugged in (ls /dev/video*) and index {self.source} is right"
            )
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
        try:
            cap = self._try_open()
            error = f"camera: cannot reopen {self.source!r}; {self._hint()}"
        except DeviceError as err:  # it came back declaring frames too large
            cap, error = None, str(err)
        if cap is None:
            self.last_error = error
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
        assert self._cap is not None  # open, or _reconnect just opened it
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
        assert self._cap is not None
        self._cap.release()
        self._cap = None

    def start(self) -> CameraCapture:
        """Read frames on a thread of its own (OpenCV's read blocks), each to ``on_frame``."""
        if self.on_frame is None:
            raise ValueError("CameraCapture.start posts every frame to on_frame: give one")
        self._stopping.clear()
        self._reader = self._runtime.spawn(self._read_frames, "camera")
        return self

    def _read_frames(self) -> None:
        on_frame = self.on_frame
        assert on_frame is not None  # start() checked
        while not self._stopping.is_set():
            got = self.read()
            if got is None:
                if self.ended:
                    return
                continue
            t, frame = got
            on_frame(CameraFrame(t=t, image=frame))

    def stats(self) -> dict[str, Any]:
        """Frames read and the source's losses, for the status document."""
        return {
            "frames": self.frames,
            "disconnects": self.disconnects,
            "reconnects": self.reconnects,
            "bad_frames": self.bad_frames,
        }

    def close(self) -> None:
        """Stop the reader (after the read it is in) and release the source."""
        self._stopping.set()
        join_reader(
            self._reader, CLOSE_TIMEOUT_S, self._log, f"camera: the reader of {self.source}"
        )
        self._reader = None
        if self._cap is not None:
            self._release()
