"""Hokuyo URG-04LX emulator: SCIP 2.0 over a pty (the USB CDC model) or TCP (Ethernet models).

The sensor is a state machine fed command lines (:class:`UrgSensor`, no I/O); the emulator
(:class:`UrgEmulator`) moves bytes between it and a pty or one TCP client and sends the
scans of an ``MD``/``MS`` stream as the mirror completes them, on the simulation clock.
Ranges come from ray casting into the world's walls, furniture and the person's legs
(``sim.scan``), each step from the robot's pose when the mirror passed it (step k at k/1024
of the 100 ms revolution after the scan's timestamp, so a turning robot's scan is skewed as
the real one is), with the URG-04LX's geometry (683 steps, 44–725 valid, front 384, 1024 steps/rev, 20–5600
mm, 100 ms/scan), a range-dependent Gaussian error and the error codes it reports for no
return.  Replies follow SCIP 2.0 (C-42-03320B) and hardware.md §2 byte for byte, including
``%ST`` (a UST command) so hokuyolx's default constructor works.

The laser sits at the robot's centre, facing its x axis.  Not modelled: SS/CR/HS/DB (they
get ``0E`` like any undefined command), intensities (``GE``/``ME``).
"""

from __future__ import annotations

import math
import select
import socket
import threading
from collections import deque
from typing import Any

import numpy as np

from actimap.host.runtime import Task
from actimap.protocol.scip import (
    LF,
    STRING_CHARS,
    data_lines,
    encode_int,
    encode_values,
    info_line,
    parse_scan_params,
    scip_sum,
    status_line,
)
from actimap.tools.emulators.sim import Simulation


class Urg04lx:
    """URG-04LX figures (SCIP 2.0 spec p. 5 and the PP example)."""

    model = "URG-04LX"
    max_step = 768
    amin, amax, afrt, ares = 44, 725, 384, 1024
    dmin_mm, dmax_mm = 20, 5600
    scan_rpm = 600
    vendor = "Hokuyo Automatic Co.,Ltd."
    product = "SOKUIKI Sensor URG-04LX-UG01(Simple-URG)"
    firmware = "3.4.03(17/Dec./2012)"
    serial = "H0904213"

    @property
    def scan_period_s(self) -> float:
        return 60.0 / self.scan_rpm


#: Error codes the sensor puts in place of a distance (spec table 3).
NO_RETURN = 1  # "reflected light has low intensity": nothing within range
NON_MEASURABLE = 19  # steps outside AMIN..AMAX (the housing) and random dropouts


def range_sigma_mm(true_mm: np.ndarray | float) -> np.ndarray:
    """1-σ range error: the URG-04LX's stated accuracy, ±10 mm below 1 m, ±1 % beyond."""
    return np.maximum(10.0, 0.01 * np.asarray(true_mm, dtype=np.float64))


class UrgSensor:
    """The sensor's SCIP state: command lines in, reply bytes out; scans on the sim clock."""

    def __init__(
        self,
        sim: Simulation,
        seed: int = 0,
        dropout: float = 0.002,
        boot_scip1: bool = False,
        spec: Urg04lx | None = None,
    ) -> None:
        self.sim = sim
        self.spec = spec or Urg04lx()
        self.rng = np.random.default_rng(seed)
        self.dropout = dropout
        self.boot_scip1 = boot_scip1
        self.steps = np.arange(self.spec.max_step + 1)
        self.step_angles = (self.steps - self.spec.afrt) * 2.0 * math.pi / self.spec.ares
        self.commands = 0
        self.errors = 0
        self.scans_sent = 0
        self.power_on()

    # -- state -------------------------------------------------------------------------

    def power_on(self) -> None:
        """Boot: laser off, timer at zero, motor phase from now, SCIP 1.1 if configured."""
        self.scip2 = not self.boot_scip1
        self.laser_on = False
        self.time_adjust = False
        #: the MD/MS stream being served (echo, parsed request, next scan...), or None
        self.stream: dict[str, Any] | None = None
        self.boot_t = self.sim.clock.now()

    def stop_stream(self) -> None:
        if self.stream is not None:
            self.stream = None
            self.laser_on = False

    def timer_ms(self, t: float) -> int:
        """The sensor's 24-bit millisecond timer at world time ``t``."""
        return int(round((t - self.boot_t) * 1000.0)) & 0xFFFFFF

    def scan_start(self, k: int) -> float:
        """World time step 0 of scan ``k`` since boot passes."""
        return self.boot_t + k * self.spec.scan_period_s

    # -- measurement -------------------------------------------------------------------

    def measure(self, t0: float) -> np.ndarray:
        """Raw values (mm or error codes) for every step 0..max_step of the scan whose
        step 0 passes at world ``t0``.

        ``sim.scan`` casts the rays into the walls, the furniture and the person's legs,
        step ``k`` from the robot's pose at ``t0 + k * scan_period / ARES`` (the mirror turns
        once per scan period), the time the SCIP driver stamps it with.
        """
        spec = self.spec
        valid = slice(spec.amin, spec.amax + 1)
        step_s = spec.scan_period_s / spec.ares
        true_m = self.sim.scan(
            self.step_angles[valid],
            spec.dmax_mm / 1000.0,
            t0 + spec.amin * step_s,
            time_increment_s=step_s,
        )
        true_mm = np.asarray(true_m, dtype=np.float64) * 1000.0
        hit = np.isfinite(true_mm)
        noisy = true_mm + self.rng.normal(0.0, 1.0, true_mm.shape) * range_sigma_mm(
            np.where(hit, true_mm, 0.0)
        )
        values = np.full(len(self.steps), NON_MEASURABLE, dtype=np.int64)
        measured = np.where(hit, np.rint(noisy), NO_RETURN).astype(np.int64)
        measured[hit & ((noisy < spec.dmin_mm) | (noisy > spec.dmax_mm))] = NO_RETURN
        measured[self.rng.random(measured.shape) < self.dropout] = NON_MEASURABLE
        values[valid] = measured
        return values

    def encode_scan(
        self, values: np.ndarray, start: int, end: int, cluster: int, chars: int
    ) -> bytes:
        """Steps start..end grouped by ``cluster`` (minimum non-error value), SCIP-encoded."""
        picked = values[start : end + 1]
        if cluster > 1:
            pad = (-len(picked)) % cluster
            groups = np.concatenate([picked, np.full(pad, -1)]).reshape(-1, cluster)
            good = np.where(groups >= self.spec.dmin_mm, groups, np.iinfo(np.int64).max)
            best = good.min(axis=1)
            picked = np.where(best == np.iinfo(np.int64).max, groups[:, 0], best)
        limit = (1 << (6 * chars)) - 1
        return data_lines(encode_values(np.minimum(picked, limit), chars))

    # -- command lines -----------------------------------------------------------------

    def handle_line(self, line: bytes) -> bytes:
        """Reply bytes for one command line (without its terminator)."""
        if not line:
            return b""
        self.commands += 1
        command, _, string = line.partition(b";")
        if not self.scip2:
            if line == b"SCIP2.0":
                self.scip2 = True
                return line + LF + b"0" + LF + LF
            return line + LF + b"E" + LF + LF
        if len(string) > 16:
            return self._status(line, b"0G")
        if any(c not in STRING_CHARS for c in string):
            return self._status(line, b"0H")
        handler = self._handler(command)
        if handler is None or (
            self.time_adjust and command[:2] not in (b"TM", b"VV", b"II", b"RS", b"%S")
        ):
            return self._status(line, b"0E")
        return handler(line, command)

    def _handler(self, command):
        if command == b"SCIP2.0":
            return lambda line, _: self._status(line, b"0E")
        if command == b"%ST":
            return self._state
        return {
            b"VV": self._version,
            b"PP": self._parameters,
            b"II": self._info,
            b"BM": self._laser_on,
            b"QT": self._quit,
            b"RS": self._reset,
            b"TM": self._time,
            b"GD": self._single,
            b"GS": self._single,
            b"MD": self._multi,
            b"MS": self._multi,
        }.get(command[:2])

    def _status(self, echo, status):
        if status not in (b"00", b"99"):
            self.errors += 1
        return echo + LF + status_line(status) + LF

    def _info_reply(self, echo, fields):
        return echo + LF + status_line(b"00") + b"".join(info_line(k, v) for k, v in fields) + LF

    def _version(self, line, command):
        if command != b"VV":
            return self._status(line, b"0C")
        s = self.spec
        return self._info_reply(
            line,
            [
                ("VEND", s.vendor),
                ("PROD", s.product),
                ("FIRM", s.firmware),
                ("PROT", "SCIP 2.0"),
                ("SERI", s.serial),
            ],
        )

    def _parameters(self, line, command):
        if command != b"PP":
            return self._status(line, b"0C")
        s = self.spec
        return self._info_reply(
            line,
            [
                ("MODL", s.model),
                ("DMIN", s.dmin_mm),
                ("DMAX", s.dmax_mm),
                ("ARES", s.ares),
                ("AMIN", s.amin),
                ("AMAX", s.amax),
                ("AFRT", s.afrt),
                ("SCAN", s.scan_rpm),
            ],
        )

    def _info(self, line, command):
        if command != b"II":
            return self._status(line, b"0C")
        s = self.spec
        return self._info_reply(
            line,
            [
                ("MODL", s.model),
                ("LASR", "ON" if self.laser_on else "OFF"),
                ("SCSP", f"Initial({s.scan_rpm}[rpm])"),
                ("MESM", "Measuring by Normal Mode"),
                ("SBPS", "USB only"),
                ("TIME", f"{self.timer_ms(self.sim.clock.now()):06X}"),
                ("STAT", "Stable 000 no error."),
            ],
        )

    def _state(self, line, command):
        """``%ST`` (UST firmware): 000 standby, 002 time adjust, 003 laser on, 004 streaming."""
        state = (
            b"002"
            if self.time_adjust
            else b"004"
            if self.stream
            else b"003"
            if self.laser_on
            else b"000"
        )
        return line + LF + status_line(b"00") + state + scip_sum(state) + LF + LF

    def _laser_on(self, line, command):
        if command != b"BM":
            return self._status(line, b"0C")
        if self.laser_on:
            return self._status(line, b"02")
        self.laser_on = True
        return self._status(line, b"00")

    def _quit(self, line, command):
        if command != b"QT":
            return self._status(line, b"0C")
        self.stream = None
        self.laser_on = False
        return self._status(line, b"00")

    def _reset(self, line, command):
        if command != b"RS":
            return self._status(line, b"0C")
        self.power_on()
        self.scip2 = True
        return self._status(line, b"00")

    def _time(self, line, command):
        code = command[2:]
        if code == b"0":
            if self.time_adjust:
                return self._status(line, b"02")
            self.time_adjust = True
            self.stop_stream()
            return self._status(line, b"00")
        if code == b"1":
            if not self.time_adjust:
                return self._status(line, b"04")
            stamp = encode_int(self.timer_ms(self.sim.clock.now()), 4)
            return line + LF + status_line(b"00") + stamp + scip_sum(stamp) + LF + LF
        if code == b"2":
            if not self.time_adjust:
                return self._status(line, b"03")
            self.time_adjust = False
            return self._status(line, b"00")
        return self._status(line, b"01")

    def _single(self, line, command):
        parsed = parse_scan_params(command[2:], False, self.spec.max_step)
        if isinstance(parsed, bytes):
            return self._status(line, parsed)
        if not self.laser_on:
            return self._status(line, b"10")
        now = self.sim.clock.now()
        k = max(0, int((now - self.boot_t) // self.spec.scan_period_s) - 1)
        t0 = self.scan_start(k)  # the latest complete scan
        return self._scan_reply(line, b"00", t0, parsed, command[1:2] == b"D")

    def _scan_reply(self, echo, status, t0, parsed, three_chars):
        start, end, cluster = parsed[:3]
        stamp = encode_int(self.timer_ms(t0), 4)
        data = self.encode_scan(self.measure(t0), start, end, cluster, 3 if three_chars else 2)
        return echo + LF + status_line(status) + stamp + scip_sum(stamp) + LF + data + LF

    def _multi(self, line, command):
        parsed = parse_scan_params(command[2:], True, self.spec.max_step)
        if isinstance(parsed, bytes):
            return self._status(line, parsed)
        now = self.sim.clock.now()
        first = int(math.ceil((now - self.boot_t) / self.spec.scan_period_s))
        self.laser_on = True
        self.stream = {
            "echo": command[:13],
            "string": line[len(command) :],
            "parsed": parsed,
            "next": first,
            "remaining": parsed[4],
            "endless": parsed[4] == 0,
            "three_chars": command[1:2] == b"D",
        }
        return self._status(line, b"00")

    # -- the stream ----------------------------------------------------------------------

    def next_due(self) -> float | None:
        """World time the next streamed scan is ready, or None when not streaming."""
        if self.stream is None:
            return None
        return self.scan_start(self.stream["next"] + 1)

    def due_scans(self, now: float) -> bytes:
        """Reply bytes for every streamed scan completed by world time ``now``."""
        out = b""
        while (due := self.next_due()) is not None and due <= now:
            s = self.stream
            assert s is not None  # next_due is None without a stream
            t0 = self.scan_start(s["next"])
            if s["endless"]:
                left = 0
            else:
                s["remaining"] -= 1
                left = s["remaining"]
            echo = s["echo"] + b"%02d" % left + s["string"]
            out += self._scan_reply(echo, b"99", t0, s["parsed"], s["three_chars"])
            s["next"] += s["parsed"][3] + 1
            self.scans_sent += 1
            if not s["endless"] and left == 0:
                self.stop_stream()
        return out


class _PtyEnd:
    """The USB CDC side: one pty (unplugging it powers the bus-powered sensor down)."""

    def __init__(self, sim, link):
        # USB 1.1 full speed (12 Mbit/s): the URG-04LX-UG01 is a USB CDC device
        self.link = sim.serial_link(link, "urg", 12_000_000, usb=True)

    @property
    def endpoint(self):
        return self.link.name

    def read(self, timeout):
        return self.link.read(timeout=timeout)

    def write(self, data):
        self.link.write(data)

    def unplug(self):
        self.link.unplug()

    def replug(self):
        self.link.replug()

    def close(self):
        self.link.close()


class _TcpEnd:
    """The Ethernet side: a listener on 127.0.0.1 serving one client at a time."""

    def __init__(self, port):
        self.port = port
        self.client = None
        self.lock = threading.Lock()
        self._listen()

    def _listen(self):
        server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", self.port))
        server.listen(1)
        self.port = server.getsockname()[1]
        self.server = server

    @property
    def endpoint(self):
        return f"127.0.0.1:{self.port}"

    def read(self, timeout):
        """Bytes from the client; None when the client has gone (session over)."""
        with self.lock:
            watched = self.client or self.server
        if watched is None:
            select.select([], [], [], timeout)
            return b""
        try:
            ready, _, _ = select.select([watched], [], [], timeout)
        except (OSError, ValueError):
            return b""
        if not ready:
            return b""
        with self.lock:
            if watched is self.server and self.server is not None:
                try:
                    self.client, _ = self.server.accept()
                    self.client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                except OSError:
                    pass
                return b""
            if watched is not self.client:
                return b""
            try:
                data = self.client.recv(4096)
            except OSError:
                data = b""
            if not data:
                self._drop_client()
                return None
            return data

    def write(self, data):
        with self.lock:
            if self.client is None:
                return
            try:
                self.client.sendall(data)
            except OSError:
                self._drop_client()

    def _drop_client(self):
        if self.client is not None:
            try:
                self.client.close()
            except OSError:
                pass
            self.client = None

    def unplug(self):
        with self.lock:
            self._drop_client()
            if self.server is not None:
                self.server.close()
                self.server = None

    def replug(self):
        with self.lock:
            if self.server is None:
                self._listen()

    def close(self):
        self.unplug()


class UrgEmulator:
    """A URG-04LX on a pty (``link`` = optional symlink) or on TCP 127.0.0.1 (``port``).

    ``endpoint`` is what a driver opens: the pty path/symlink, or ``"127.0.0.1:N"``
    (pyserial: ``socket://127.0.0.1:N``).  ``unplug()``/``replug()`` pull and restore the
    cable (the sensor powers down and boots again); ``inject(data)`` puts raw bytes on the
    line between two replies, for garbage tests.  Lines longer than ``MAX_LINE`` are dropped
    unanswered (``overflows``), as the sensor's receive buffer would.
    """

    MAX_LINE = 64

    def __init__(
        self,
        sim: Simulation,
        link: str | None = None,
        port: int | None = None,
        seed: int = 0,
        dropout: float = 0.002,
        boot_scip1: bool = False,
    ) -> None:
        self.sim = sim
        self.sensor = UrgSensor(sim, seed=seed, dropout=dropout, boot_scip1=boot_scip1)
        self.end: _TcpEnd | _PtyEnd = _TcpEnd(port) if port is not None else _PtyEnd(sim, link)
        self._rx = bytearray()
        self._discarding = False
        self._injected: deque[bytes] = deque()
        self._stop = threading.Event()
        self._thread: Task | None = None
        self._lock = threading.Lock()
        self.overflows = 0

    @property
    def endpoint(self) -> str:
        return self.end.endpoint

    @property
    def url(self) -> str:
        """The pyserial URL a driver opens."""
        return f"socket://{self.endpoint}" if isinstance(self.end, _TcpEnd) else self.endpoint

    def start(self) -> UrgEmulator:
        self._thread = self.sim.spawn(self._run, "urg-emulator")
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=2.0)
        self.end.close()

    def __enter__(self) -> UrgEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def unplug(self) -> None:
        with self._lock:
            self.end.unplug()
            self.sensor.stop_stream()

    def replug(self) -> None:
        with self._lock:
            self.sensor.power_on()
            self._rx.clear()
            self.end.replug()

    def inject(self, data: bytes) -> None:
        """Put raw bytes on the line between two replies (garbage tests)."""
        self._injected.append(bytes(data))

    def feed(self, data: bytes) -> bytes:
        """Split received bytes into lines (LF, CR or CRLF) and return the replies."""
        out = b""
        for byte in data:
            if byte in (0x0A, 0x0D):
                if not self._discarding:
                    out += self.sensor.handle_line(bytes(self._rx))
                self._rx.clear()
                self._discarding = False
            elif not self._discarding:
                self._rx.append(byte)
                if len(self._rx) > self.MAX_LINE:
                    self.overflows += 1
                    self._rx.clear()
                    self._discarding = True
        return out

    def _run(self):
        clock = self.sim.clock
        while not self._stop.is_set() and not clock.stopped:
            due = self.sensor.next_due()
            wait = (
                0.02 if due is None else min(0.02, max(0.0, clock.wall_seconds(due - clock.now())))
            )
            data = self.end.read(wait)
            with self._lock:
                while self._injected:
                    self.end.write(self._injected.popleft())
                if data is None:
                    self.sensor.stop_stream()
                    self.sensor.laser_on = False
                    self._rx.clear()
                    continue
                if data:
                    reply = self.feed(data)
                    if reply:
                        self.end.write(reply)
                scans = self.sensor.due_scans(clock.now())
                if scans:
                    self.end.write(scans)
