"""Hokuyo laser range finders over SCIP 2.0 (URG-04LX on USB, Ethernet models on TCP).

One driver for ``/dev/ttyACM0`` and ``socket://host:port``: both are byte streams of SCIP
lines, opened with pyserial's ``serial_for_url`` (:mod:`host.drivers.port`).  The connect
sequence is urg_library's (hardware.md §2): an LF to end any half-sent line and a drain,
``QT`` whose reply says which state the sensor is in (``00P`` SCIP 2.0, ``E`` SCIP 1.1 →
``SCIP2.0``, ``0Ee`` time-adjust mode → ``TM2``), ``VV`` for the identity, ``PP`` for the scan
geometry, ``TM0``/``TM1``×n/``TM2`` to map the sensor's millisecond timer onto the host clock,
then an ``MD`` stream.  Scans become :class:`host.messages.LaserScan` in metres with REP-117
special values.

Every reply is a block ending in LF LF; a block that fails its line sums, has the wrong
length or does not start with the expected echo is counted and skipped, and the stream goes
on with the next block.  When the stream stalls (errors, a sensor reset, an unplugged cable),
the driver runs the connect sequence again; the port reopens itself with backoff.

Line framing, sums and the 6-bit encoding are :mod:`actimap.protocol.scip`, which the
URG-04LX emulator speaks too; the connect sequence and the time sync are the sans-I/O core
:mod:`actimap.host.drivers.scip_connect`; this module does their I/O, reads the stream and
converts it to SI.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping
from typing import Any, TextIO

import numpy as np
import serial

from actimap.host.drivers.driver import CLOSE_TIMEOUT_S, Driver, join_reader
from actimap.host.drivers.port import ReconnectingPort
from actimap.host.drivers.scip_connect import (
    Command,
    ConnectError,
    Drain,
    HostTime,
    Step,
    Write,
    connect_sequence,
    drive,
)
from actimap.host.errors import DeviceError
from actimap.host.messages import LaserScan
from actimap.host.runtime import WALL, Runtime, Task
from actimap.protocol.scip import LF, ScanRequest, decode_block, decode_values

# ---------------------------------------------------------------------------------------
# Scan geometry and range conversion.

#: URG-04LX readings below DMIN are error codes (SCIP 2.0 spec, table 3).  Codes 0–2 mean
#: nothing usable came back (an object "possibly at 22 m", or too little reflected light),
#: which REP-117 calls no return (+inf); every other code is an invalid reading (nan).  The
#: URG-04LX has no "too close" code, so −inf only comes from models that report one.
NO_RETURN_CODES = (0, 1, 2)


#: The largest step number a scan request can carry (4 decimal digits).
MAX_STEP = 9999
#: The fastest mirror PP may report (a scan per millisecond; real URGs turn at 600-2400).
MAX_SCAN_RPM = 60_000
#: The furthest (s) a scan's timestamp may put it from the host clock: a scan is read
#: within a sweep or two of being taken, seconds late only after a stall.
MAX_CLOCK_JUMP_S = 5.0


class ScanGeometry:
    """What ``PP`` says about the scanner, and the step ↔ angle and timing maps it implies.

    A reply with valid framing but figures no scanner has (``SCAN:0``, ``ARES:0``,
    ``AMIN > AMAX``, …) is a ValueError naming the field, so the driver reports the port
    and the field instead of failing later in arithmetic.
    """

    def __init__(self, params: Mapping[str, str | int]) -> None:
        try:
            self.model = params.get("MODL", "unknown")
            self.dmin_mm = int(params["DMIN"])
            self.dmax_mm = int(params["DMAX"])
            self.ares = int(params["ARES"])
            self.amin = int(params["AMIN"])
            self.amax = int(params["AMAX"])
            self.afrt = int(params["AFRT"])
            self.scan_rpm = int(params["SCAN"])
        except (KeyError, ValueError) as err:
            raise ValueError(f"PP reply lacks or garbles {err}") from err
        self._check()
        self.scan_time_s = 60.0 / self.scan_rpm

    def _check(self) -> None:
        """Refuse figures no scanner has, which would otherwise divide by zero or ask for
        steps a SCIP request cannot name (4 decimal digits) once scans arrive."""
        if not 1 <= self.ares <= MAX_STEP:
            raise ValueError(f"PP reply: ARES {self.ares} is not 1 to {MAX_STEP} steps a turn")
        if not 0 <= self.amin <= self.amax <= MAX_STEP:
            raise ValueError(
                f"PP reply: AMIN {self.amin} and AMAX {self.amax} are not "
                f"0 <= AMIN <= AMAX <= {MAX_STEP}"
            )
        if not 0 <= self.afrt <= MAX_STEP:
            raise ValueError(f"PP reply: AFRT {self.afrt} is not 0 to {MAX_STEP}")
        if not 0 <= self.dmin_mm < self.dmax_mm:
            raise ValueError(
                f"PP reply: DMIN {self.dmin_mm} and DMAX {self.dmax_mm} are not 0 <= DMIN < DMAX mm"
            )
        if not 1 <= self.scan_rpm <= MAX_SCAN_RPM:
            raise ValueError(f"PP reply: SCAN {self.scan_rpm} is not 1 to {MAX_SCAN_RPM} rpm")

    def angle_rad(self, step: float) -> float:
        """Angle of ``step`` (may be fractional), counter-clockwise from the front."""
        return (step - self.afrt) * 2.0 * math.pi / self.ares

    def ranges_m(self, values: np.ndarray | list[int]) -> np.ndarray:
        """Raw SCIP distances (mm or error codes) → metres with REP-117 special values."""
        values = np.asarray(values)
        ranges = values.astype(np.float64) / 1000.0
        ranges[values > self.dmax_mm] = math.inf
        errors = values < self.dmin_mm
        ranges[errors] = np.where(np.isin(values[errors], NO_RETURN_CODES), math.inf, math.nan)
        return ranges


# ---------------------------------------------------------------------------------------
# The driver.


class ScipDriver(Driver):
    """A SCIP 2.0 range finder as a stream of :class:`LaserScan` records.

    ``clock`` gives host time in seconds (world time on the emulated rig); every scan's
    ``t`` is the host time of its first ray, from the sensor's own timestamp mapped through
    the ``TM`` time sync.  ``on_scan(scan)`` is called from the reader thread.  Counters:
    ``scans``, ``garbage_bytes`` (bytes outside any reply), ``bad_blocks`` (replies failing
    a sum, length or echo check), ``error_statuses``, ``restarts`` (connect sequence re-run
    after a stall), and the port's ``disconnects``/``reconnects``.
    """

    #: A stream with no good scan for this many scan periods is restarted (urg_library: 16).
    STALL_PERIODS = 16
    name = "hokuyo"

    def __init__(
        self,
        url: str,
        baudrate: int = 115200,
        clock: Callable[[], float] | None = None,
        on_scan: Callable[[LaserScan], None] | None = None,
        cluster: int = 1,
        steps: tuple[int, int] | None = None,
        reply_timeout_s: float = 1.0,
        tm_samples: int = 5,
        log: Callable[[str], None] | None = None,
        runtime: Runtime | None = None,
    ) -> None:
        self.url = url
        #: deadlines, pauses and the reader thread (WALL, or world time when simulated)
        self._rt = runtime or WALL
        self.clock = clock or self._rt.monotonic
        self.on_scan = on_scan
        self.cluster = cluster
        self.steps = steps
        self.reply_timeout_s = reply_timeout_s
        self.tm_samples = tm_samples
        self._log = log or (lambda message: None)
        self.port = ReconnectingPort(
            url,
            baudrate,
            timeout=0.05,
            device="hokuyo",
            on_reconnect=self._on_reopen,
            log=self._log,
            runtime=self._rt,
        )
        self.identity: dict[str, str] = {}
        self.geometry: ScanGeometry | None = None
        self.request: ScanRequest | None = None
        self.time_offset_s = 0.0
        self.timestamp_jumps = 0
        self._rx = bytearray()
        self._ts_last: int | None = None
        self._ts_wraps = 0
        self._needs_init = True
        self._thread: Task | None = None
        self._running = threading.Event()
        self.latest: LaserScan | None = None
        self.scans = 0
        self.garbage_bytes = 0
        self.bad_blocks = 0
        self.error_statuses = 0
        self.restarts = 0
        self.last_status: str | None = None

    # -- the byte stream -------------------------------------------------------------

    def _on_reopen(self, raw_port: object) -> None:
        self._needs_init = True

    def _fill(self) -> bool:
        data = self.port.read_available()
        if data and self.url.startswith("socket://"):
            data += self._socket_rest()
        if data:
            self._rx += data
        return bool(data)

    def _socket_rest(self) -> bytes:
        """Everything already received on a TCP port.

        pyserial's ``in_waiting`` on ``socket://`` is 0 or 1 (a select), not a byte count,
        so ``read_available`` gets a scan two bytes at a time; a zero-timeout read drains
        the socket in one call instead.  A failure is left to the next ``read_available``,
        which reports the loss and reconnects.
        """
        raw = self.port.raw
        if raw is None:
            return b""
        try:
            raw.timeout = 0
            return raw.read(1 << 16)
        except (OSError, ValueError, serial.SerialException):
            return b""
        finally:
            if self.port.raw is raw:
                raw.timeout = self.port.timeout

    def _next_block(self, deadline_wall: float) -> bytes | None:
        """The next reply block (without LF LF), or None at the wall-clock deadline."""
        while True:
            end = self._rx.find(b"\n\n")
            if end >= 0:
                block = bytes(self._rx[:end])
                del self._rx[: end + 2]
                return block
            if self._rt.monotonic() >= deadline_wall:
                return None
            self._fill()

    def _command(self, line: bytes, expect: object = None) -> list[bytes] | None:
        """Send a command line and return its reply's lines (echo first), or None if silent.

        Blocks that arrive first but do not echo ``line`` (stream leftovers, garbage) are
        counted and skipped; garbage glued in front of the echo is cut off and counted.
        """
        self.port.write(line + LF)
        deadline = self._rt.monotonic() + self.reply_timeout_s
        while True:
            block = self._next_block(deadline)
            if block is None:
                return None
            at = block.find(line)
            if at < 0:
                self._count_stray(block)
                continue
            self.garbage_bytes += at
            return block[at:].split(LF)

    def _count_stray(self, block: bytes) -> None:
        if block.startswith((b"MD", b"MS")):
            return
        self.garbage_bytes += len(block) + 2

    # -- connect sequence (hardware.md §2) --------------------------------------------

    def open(self) -> ScipDriver:
        """Open the port (DeviceError names it if missing) and run the connect sequence."""
        self.port.open()
        self._initialise()
        return self

    def _initialise(self) -> None:
        """The connect sequence (:mod:`~actimap.host.drivers.scip_connect`) on this port;
        raises DeviceError."""
        self._needs_init = False
        try:
            connected = drive(connect_sequence(self.tm_samples, ScanGeometry), self._perform)
        except ConnectError as err:
            raise DeviceError(err.line(self.url)) from None
        self.identity = connected.identity
        self.geometry = connected.geometry
        self.time_offset_s = connected.time_offset_s
        self._ts_last = None
        self._ts_wraps = 0

    def _perform(self, step: Step) -> Any:
        """One step of the connect sequence, on the port and this driver's clocks."""
        if isinstance(step, Command):
            return self._command(step.line)
        if isinstance(step, HostTime):
            return self.clock()
        if isinstance(step, Write):
            self.port.write(step.data)
        elif isinstance(step, Drain):
            self._drain(step.seconds)
        return None

    def _drain(self, wall_s: float) -> None:
        end = self._rt.monotonic() + wall_s
        while self._rt.monotonic() < end:
            self._fill()
        self._rx.clear()

    def _host_time(self, ts_ms: int) -> float:
        """Sensor timestamp (24-bit ms, wrapping) → host seconds.

        A timestamp that puts the scan more than ``MAX_CLOCK_JUMP_S`` from the host clock
        (a valid block whose timer jumped: a glitch, a sensor reset) re-anchors the offset
        to now instead of stamping the scan hours away; counted in ``timestamp_jumps``."""
        if self._ts_last is not None and ts_ms < self._ts_last - (1 << 23):
            self._ts_wraps += 1
        self._ts_last = ts_ms
        t = self.time_offset_s + (ts_ms + (self._ts_wraps << 24)) / 1000.0
        now = self.clock()
        if abs(t - now) > MAX_CLOCK_JUMP_S:
            self.timestamp_jumps += 1
            self.time_offset_s, self._ts_wraps = now - ts_ms / 1000.0, 0
            t = now
        return t

    def _request(self, command: str) -> ScanRequest:
        g = self.geometry
        assert g is not None, "the connect sequence sets the geometry before any request"
        start, end = self.steps if self.steps else (g.amin, g.amax)
        return ScanRequest(start, end, self.cluster, command)

    # -- scans -------------------------------------------------------------------------

    def _scan(self, ts_ms: int, values: np.ndarray, request: ScanRequest) -> LaserScan:
        g = self.geometry
        assert g is not None, "a scan follows its request, made with the geometry"
        first_centre = request.start + (request.cluster - 1) / 2.0
        step_time_s = g.scan_time_s / g.ares
        return LaserScan(
            t=self._host_time(ts_ms) + request.start * step_time_s,
            angle_min=g.angle_rad(first_centre),
            angle_increment=request.cluster * 2.0 * math.pi / g.ares,
            time_increment=request.cluster * step_time_s,
            scan_time=g.scan_time_s,
            range_min=g.dmin_mm / 1000.0,
            range_max=g.dmax_mm / 1000.0,
            ranges=g.ranges_m(values),
        )

    def single_scan(self) -> LaserScan | None:
        """One ``GD`` scan (laser switched on with ``BM`` first); None if it failed."""
        if self.geometry is None or self._needs_init:
            self._initialise()
        request = self._request("GD")
        self._command(b"BM")
        reply = self._command(request.line())
        if reply is None:
            return None
        ts_ms, encoded = decode_block(LF.join(reply), request)
        if ts_ms is None:
            self._count_failure(encoded)
            return None
        return self._scan(ts_ms, decode_values(encoded, request.chars), request)

    def _count_failure(self, reason: str) -> None:
        if reason.startswith("status"):
            self.error_statuses += 1
            self.last_status = reason[7:]
        else:
            self.bad_blocks += 1

    def _start_stream(self) -> bool:
        self.request = self._request("MD")
        reply = self._command(self.request.line())
        if reply is None:
            raise DeviceError(f"hokuyo: {self.url} did not acknowledge MD")
        if len(reply) < 2 or reply[1][:2] != b"00":
            self._count_failure(
                "status " + (reply[1:2] or [b"??"])[0][:2].decode("ascii", "replace")
            )
            return False
        return True

    def poll(self) -> list[LaserScan]:
        """Read what has arrived; returns the scans completed (also given to ``on_scan``)."""
        self._fill()
        return self.decode(b"")

    def decode(self, data: bytes) -> list[LaserScan]:
        """Take stream bytes (``geometry`` and ``request`` set); return the completed scans."""
        self._rx += data
        out: list[LaserScan] = []
        while True:
            end = self._rx.find(b"\n\n")
            if end < 0:
                break
            block = bytes(self._rx[:end])
            del self._rx[: end + 2]
            scan = self._stream_block(block)
            if scan is not None:
                out.append(scan)
        return out

    def _stream_block(self, block: bytes) -> LaserScan | None:
        request = self.request
        assert request is not None, "stream blocks are decoded once MD was requested"
        prefix = request.echo_prefix()
        at = block.find(prefix)
        if at < 0:
            self.garbage_bytes += len(block) + 2
            return None
        self.garbage_bytes += at
        ts_ms, encoded = decode_block(block[at:], request)
        if ts_ms is None:
            if encoded != "status 00":  # the stream's acknowledgement
                self._count_failure(encoded)
            return None
        scan = self._scan(ts_ms, decode_values(encoded, request.chars), request)
        self.scans += 1
        self.latest = scan
        if self.on_scan:
            self.on_scan(scan)
        return scan

    def stream(self, stop: threading.Event) -> None:
        """Run the MD stream until ``stop`` (a threading.Event) is set; restarts on stalls."""
        last_good = None
        while not stop.is_set():
            if self._needs_init or self.request is None or last_good is None:
                if not self._restart():
                    self._rt.sleep(0.05)
                    continue
                last_good = self.clock()
            assert self.geometry is not None, "a started stream has its geometry"
            if self.poll():
                last_good = self.clock()
            elif self.clock() - last_good > self.STALL_PERIODS * self.geometry.scan_time_s:
                self._log(
                    f"hokuyo: no scan from {self.url} for "
                    f"{self.STALL_PERIODS} periods; restarting the stream"
                )
                self.restarts += 1
                last_good = None

    def _restart(self) -> bool:
        try:
            if self._needs_init or self.geometry is None:
                self._initialise()
            else:
                self._command(b"QT")
            return self._start_stream()
        except DeviceError as err:
            self._log(str(err))
            self._needs_init = True
            return False

    def start(self) -> ScipDriver:
        """Stream in a background thread (``open()`` first)."""
        self._running.clear()
        self._thread = self._rt.spawn(lambda: self.stream(self._running), "scip-driver")
        return self

    def close(self) -> None:
        """Stop streaming, switch the laser off, close the port."""
        self._running.set()
        join_reader(self._thread, CLOSE_TIMEOUT_S, self._log, f"hokuyo: the reader on {self.url}")
        if self.port.connected:
            self.port.write(b"QT\n")
        self.port.close()

    def stats(self) -> dict[str, int]:
        """Stream counters and the port's losses, for the status document."""
        return {
            "scans": self.scans,
            "garbage_bytes": self.garbage_bytes,
            "bad_blocks": self.bad_blocks,
            "timestamp_jumps": self.timestamp_jumps,
            "restarts": self.restarts,
            "disconnects": self.port.disconnects,
            "reconnects": self.port.reconnects,
        }


def probe(port_url: str, out: TextIO, baudrate: int | None = None) -> None:
    """``actimap probe hokuyo PORT``: identity, geometry and one live scan; DeviceError if not."""
    driver = ScipDriver(port_url, baudrate or 115200, reply_timeout_s=1.0, tm_samples=3)
    try:
        driver.open()
        g = driver.geometry
        assert g is not None, "open ran the connect sequence"
        ident = driver.identity
        out.write(
            f"hokuyo on {port_url}: {ident.get('PROD', g.model)} firmware "
            f"{ident.get('FIRM', '?')} serial {ident.get('SERI', '?')} "
            f"({ident.get('PROT', 'SCIP 2.0')})\n"
        )
        out.write(
            f"  {g.amax - g.amin + 1} steps {math.degrees(g.angle_rad(g.amin)):+.1f}° to "
            f"{math.degrees(g.angle_rad(g.amax)):+.1f}°, {g.dmin_mm}–{g.dmax_mm} mm, "
            f"{g.scan_time_s * 1000:.0f} ms/scan\n"
        )
        scan = driver.single_scan()
        if scan is None:
            raise DeviceError(
                f"hokuyo: {port_url} answered but sent no valid scan to GD; "
                "check the laser (II shows LASR) and the cable"
            )
        valid = np.isfinite(scan.ranges)
        nearest = int(np.nanargmin(np.where(valid, scan.ranges, np.inf))) if valid.any() else None
        line = f"  scan: {int(valid.sum())}/{len(scan.ranges)} valid ranges"
        if nearest is not None:
            line += (
                f", nearest {scan.ranges[nearest]:.2f} m at "
                f"{math.degrees(scan.angles[nearest]):+.1f}°"
            )
        out.write(line + "\n")
    finally:
        driver.close()
