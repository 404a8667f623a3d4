"""VectorNav VN-100 IMU/AHRS on a pty, with a supply line.

The sensor node's VN-100 (hardware.md §1, UM001 for firmware 2.1.0.0), as seen on its
serial port:

* **ASCII commands**, each answered by an echo: ``RRG``/``WRG`` (registers below), ``WNV``
  (save to flash), ``RFS`` (restore factory settings, then reset), ``RST`` (reset: reload
  the saved settings), ``ASY,0|1`` (pause/resume async output), ``BOM,N`` (poll binary
  output N), and ``TAR``/``KMD``/``KAD``/``SGB`` (accepted, no effect here).  A line that
  fails its check gets ``$VNERR,03``; an unknown command ``04``; too few/many parameters
  ``05``/``06``; a bad value ``07``; an unknown register ``08``; a write to a read-only
  register ``09`` [U: 08 vs 09]; a line over 256 characters ``02``.  Register 30's
  ErrorMode decides whether errors are sent (0 silent, 1 send, 2 send and set ADOR off).
  Bytes outside ``$…\\n`` lines are ignored silently.  Codes are written in decimal (the
  host codec reads both decimal and hex).
* **Registers.**  1 model, 2 hardware revision, 3 serial number, 4 firmware version (read
  only); 5 baud (the reply goes out at the old rate, then the port switches); 6 async output
  type (0 off, 1 YPR, 10 MAG, 11 ACC, 12 GYR, 14 YMR — the others are not modelled and get
  ``07``); 7 async rate (1…200 Hz); 8 yaw/pitch/roll and 27 YMR (read only); 30
  communication protocol control (SerialChecksum 0 off/1 8-bit/2 CRC16 picks the check on
  every sentence sent; ErrorMode as above; the count/status fields are stored, not
  appended); 75–77 binary outputs (async mode, rate divisor of 800 Hz, groups and fields;
  fields without a source in the simulation are sent as zeros).
* **Async output** at the configured rate on the simulation clock, with values from
  ``sim.person.imu(t, location)``: NED body frame, degrees, gauss, m/s², rad/s.
* **Supply line.**  ``power(on)``: powered off it sends nothing and ignores input; powered
  on it boots for ``boot_s`` (world seconds, default 1.0 s [U: no datasheet figure found])
  into its saved settings.  Factory settings: 115200 baud, YMR at 40 Hz [U: the common
  claim and the ROS driver's default; the UM001 defaults page was not found].
* **Baud.**  With ``check_baud`` the emulator compares the speed the host set on the pty
  with register 5: at any other speed input is garbled (ignored) and output is garbage,
  as on a real UART.  Off by default, because the firmware's unix HAL does not set a pty
  speed; host-side tools (``actimap probe``) are tested with it on.

Sentences are built and parsed by ``protocol.vn100`` (one codec for the whole project).
"""

from __future__ import annotations

import os
import random
import re
import tempfile
import threading
from collections import deque
from typing import Any

import numpy as np

from actimap.protocol import vn100 as codec
from actimap.tools.emulators.energy import StateMeter
from actimap.tools.emulators.line import LineSocket
from actimap.tools.emulators.motion import ImuReading
from actimap.tools.emulators.person import TICK_S
from actimap.tools.emulators.sim import Simulation

MODEL = "VN-100T"
HARDWARE_REVISION = 2
FIRMWARE_VERSION = "2.1.0.0"
IMU_RATE_HZ = 800.0

#: ADOR value -> (header, function of an ImuReading giving the printed values).
ASYNC_OUTPUTS = {
    1: ("VNYPR", lambda r: _fixed((r.yaw_deg, r.pitch_deg, r.roll_deg), "%+08.3f")),
    10: ("VNMAG", lambda r: _fixed(r.mag_gauss, "%+07.4f")),
    11: ("VNACC", lambda r: _fixed(r.accel_mps2, "%+07.3f")),
    12: ("VNGYR", lambda r: _fixed(r.gyro_rps, "%+09.6f")),
    14: (
        "VNYMR",
        lambda r: codec.ymr_register_values(
            (r.yaw_deg, r.pitch_deg, r.roll_deg), r.mag_gauss, r.accel_mps2, r.gyro_rps
        ),
    ),
}

FACTORY = {
    5: 115200,
    6: 14,
    7: 40,
    30: (0, 0, 0, 0, 1, 1, 1),
    75: (0, 0, 0, ()),
    76: (0, 0, 0, ()),
    77: (0, 0, 0, ()),
}
READ_ONLY = (1, 2, 3, 4, 8, 27)

ERR_BUFFER_OVERFLOW, ERR_CHECKSUM, ERR_COMMAND = 2, 3, 4
ERR_FEW_PARAMS, ERR_MANY_PARAMS, ERR_PARAMETER, ERR_REGISTER, ERR_ACCESS = 5, 6, 7, 8, 9

_FMT = re.compile(r"(\d*)([a-zA-Z])")


def _fixed(values, fmt):
    return ",".join(fmt % v for v in values)


def _zeros(fmt):
    """Zero values for a struct format such as ``3f``, ``Q`` or ``40s``."""
    count, kind = _FMT.fullmatch(fmt).groups()
    count = int(count or 1)
    if kind == "s":
        return bytes(count)
    return (0,) * count if kind in "BHIQ" else (0.0,) * count


class VnError(Exception):
    """A command the sensor rejects with ``$VNERR,code``."""

    def __init__(self, code: int) -> None:
        Exception.__init__(self, code)
        self.code = code


class Vn100Emulator:
    """One VN-100 on a pty: ``Vn100Emulator(sim, location, link=None, node_seed=0)``.

    ``.endpoint`` is the pty (or symlink) a driver opens; ``power(on)`` is the supply line
    (also reachable as a :class:`tools.emulators.line.LineSocket` at ``.power_socket``
    when built with ``power_socket=True``).  Starts powered unless ``powered=False``.
    """

    #: Longest wait for input (wall s) when no output is due sooner: how soon the serving
    #: thread notices a stop, a power cycle or a replugged cable.
    POLL_WALL_S = 0.02
    #: Output due this long ago (world s) is skipped, not sent late in a burst ...
    MAX_LAG_S = 0.25
    #: ... unless that is shorter than this much wall time, a busy machine's scheduling
    #: delay (at 40x, 0.25 world s is 6 ms of wall time).
    MAX_LAG_WALL_S = 0.05
    #: Async output is prepared this many world seconds of sentences at a time.
    CHUNK_S = 1.0

    def __init__(
        self,
        sim: Simulation,
        location: str,
        link: str | None = None,
        node_seed: int = 0,
        powered: bool = True,
        boot_s: float = 1.0,
        check_baud: bool = False,
        power_socket: bool = False,
    ) -> None:
        self.sim = sim
        self.location = location
        self.link = sim.serial_link(link, "vn100-" + location, 115200)
        self.serial_number = 100000 + node_seed
        self.boot_s = boot_s
        self.check_baud = check_baud
        self._rng = random.Random(node_seed)
        self._lock = threading.RLock()
        self.saved = dict(FACTORY)
        self.regs = dict(FACTORY)
        self.counters = dict(
            lines=0,
            errors_sent=0,
            garbled_bytes=0,
            ignored_off_bytes=0,
            async_sent=0,
            binary_sent=0,
            skipped_outputs=0,
        )
        self._reader = codec.SentenceReader()
        self._powered = False
        #: time on and off (tools.emulators.energy): what the supply delivered
        self.meter = StateMeter("vn100", "off", sim.clock.now())
        self._ready_at: float | None = None
        self._async_paused = False
        self._next_async: float | None = None
        self._async_chunk: deque[tuple[float, Any, str]] = (
            deque()
        )  # (due t, output type, body) of the coming async outputs
        self._next_binary: dict[int, float] = {}
        self._startup_t = 0.0
        self._thread: Any = None  # the serving loop: a thread, or a kernel process
        self._running = False
        self._tmpdir: str | None = None
        self._power_line: LineSocket | None = None
        if power_socket:
            self._tmpdir = tempfile.mkdtemp(prefix="vn100-")
            self._power_line = LineSocket(
                os.path.join(self._tmpdir, "power.sock"), self.power, name="vn100-power"
            )
        if powered:
            self.power(True)

    # -- lifecycle -----------------------------------------------------------------------
    @property
    def endpoint(self) -> str:
        return self.link.name

    @property
    def power_socket(self) -> str | None:
        return self._power_line.path if self._power_line else None

    def start(self) -> Vn100Emulator:
        self._running = True
        if self._power_line:
            self._power_line.start()
        self._thread = self.sim.spawn(self._serve, "vn100-" + self.location)
        return self

    def stop(self) -> None:
        self._running = False
        if self._thread:
            self._thread.join(timeout=2)
        if self._power_line:
            self._power_line.stop()
        if self._tmpdir:
            os.rmdir(self._tmpdir)
            self._tmpdir = None
        self.link.close()

    def __enter__(self) -> Vn100Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- supply --------------------------------------------------------------------------
    def power(self, on: bool) -> None:
        """Switch the supply: off goes silent at once; on boots into the saved settings."""
        with self._lock:
            if on and not self._powered:
                self._boot(self.sim.clock.now())
            elif not on:
                self._ready_at = None
            self._powered = bool(on)
            self.meter.set("on" if on else "off", self.sim.clock.now())

    @property
    def powered(self) -> bool:
        return self._powered

    def ready(self, now: float | None = None) -> bool:
        """Powered and finished booting."""
        now = self.sim.clock.now() if now is None else now
        return self._powered and self._ready_at is not None and now >= self._ready_at

    def _boot(self, now):
        self.regs = dict(self.saved)
        self._ready_at = now + self.boot_s
        self._startup_t = now
        self._async_paused = False
        self._reader = codec.SentenceReader()
        self._schedule_outputs(self._ready_at)

    def _schedule_outputs(self, start):
        rate = self.regs[7]
        self._next_async = start + 1.0 / rate if self.regs[6] else None
        self._next_binary = {}
        for reg in (75, 76, 77):
            mode, divisor, groups, _ = self.regs[reg]
            if mode & 1 and divisor and groups:
                self._next_binary[reg] = start + divisor / IMU_RATE_HZ

    # -- serving -------------------------------------------------------------------------
    def _serve(self):
        clock = self.sim.clock
        while self._running:
            if not self.link.plugged:  # unplugged: nothing to read until replug()
                self.sim.idle(self.POLL_WALL_S)
            data = self.link.read(timeout=self._wait_wall_s(clock))
            with self._lock:
                now = clock.now()
                if data:
                    self._input(data, now)
                if self.ready(now) and not self._async_paused:
                    self._emit_due(now)

    def _wait_wall_s(self, clock):
        """Wall seconds to wait for input: until the next output is due, at most a poll."""
        with self._lock:
            dues = list(self._next_binary.values())
            if self._next_async is not None and self.regs[6]:
                dues.append(self._next_async)
            if not self._powered or self._async_paused or not dues:
                return self.POLL_WALL_S
            left = clock.wall_seconds(min(dues) - clock.now())
        return min(self.POLL_WALL_S, max(left, 0.0))

    def _baud_ok(self, baud=None):
        baud = self.regs[5] if baud is None else baud
        return not self.check_baud or self.link.baudrate in (None, baud)

    def _send(self, data, baud=None):
        if not self._baud_ok(baud):
            data = bytes(self._rng.getrandbits(8) for _ in data)
        self.link.write(data)

    def _sentence(self, body, baud=None):
        mode = self.regs[30][4]
        self._send(
            codec.command(body, {0: codec.NO_CHECK, 2: codec.CRC16}.get(mode, codec.CHECKSUM8)),
            baud,
        )

    def _input(self, data, now):
        if not self.ready(now):
            self.counters["ignored_off_bytes"] += len(data)
            return
        if not self._baud_ok():
            self.counters["garbled_bytes"] += len(data)
            return
        overflow = self._reader.overflow
        lines = self._reader.feed(data)
        if self._reader.overflow != overflow:
            self._error(ERR_BUFFER_OVERFLOW)
        for line in lines:
            self.counters["lines"] += 1
            try:
                self._command(line, now)
            except VnError as err:
                self._error(err.code)

    def _error(self, code):
        error_mode = self.regs[30][6]
        if error_mode == 0:
            return
        self.counters["errors_sent"] += 1
        self._sentence("VNERR,%02d" % code)
        if error_mode == 2:
            self.regs[6] = 0
            self._next_async = None

    # -- commands ------------------------------------------------------------------------
    def _command(self, line, now):
        try:
            sentence = codec.parse(line)
        except codec.Vn100Error:
            raise VnError(ERR_CHECKSUM) from None
        header, fields = sentence.header.upper(), sentence.fields
        if header == "VNRRG":
            if not fields or not fields[0].strip():
                raise VnError(ERR_FEW_PARAMS)
            if len(fields) > 1:
                raise VnError(ERR_MANY_PARAMS)
            reg = self._register_id(fields[0])
            self._sentence("VNRRG,%02d,%s" % (reg, self._read_register(reg, now)))
        elif header == "VNWRG":
            if len(fields) < 2:
                raise VnError(ERR_FEW_PARAMS)
            reg = self._register_id(fields[0])
            old_baud = self.regs[5]
            port = self._write_register(reg, fields[1:], now)
            echo = "VNWRG,%02d,%s" % (reg, self._format_register(reg))
            # a new baud rate applies after the reply, which still goes out at the old one
            self._sentence(echo + (",%s" % port if port else ""), baud=old_baud)
        elif header in ("VNWNV", "VNRFS", "VNRST", "VNTAR", "VNSGB"):
            if fields:
                raise VnError(ERR_MANY_PARAMS)
            self._sentence(header)
            if header == "VNWNV":
                self.saved = dict(self.regs)
            elif header == "VNRFS":
                self.saved = dict(FACTORY)
                self._boot(now)
            elif header == "VNRST":
                self._boot(now)
        elif header in ("VNKMD", "VNKAD", "VNASY"):
            if len(fields) != 1:
                raise VnError(ERR_FEW_PARAMS if not fields else ERR_MANY_PARAMS)
            if fields[0] not in ("0", "1"):
                raise VnError(ERR_PARAMETER)
            if header == "VNASY":
                self._async_paused = fields[0] == "0"
                if not self._async_paused:
                    self._schedule_outputs(now)
            self._sentence("%s,%s" % (header, fields[0]))
        elif header == "VNBOM":
            if len(fields) != 1:
                raise VnError(ERR_FEW_PARAMS if not fields else ERR_MANY_PARAMS)
            reg = {"1": 75, "2": 76, "3": 77}.get(fields[0])
            if reg is None or not self.regs[reg][2]:
                raise VnError(ERR_PARAMETER)
            self._send(self._binary_packet(reg, now))
        else:
            raise VnError(ERR_COMMAND)

    @staticmethod
    def _register_id(text):
        try:
            return int(text, 10)
        except ValueError:
            raise VnError(ERR_REGISTER) from None

    # -- registers -----------------------------------------------------------------------
    def _read_register(self, reg, now):
        if reg == 1:
            return MODEL
        if reg == 2:
            return "%d" % HARDWARE_REVISION
        if reg == 3:
            return "%010d" % self.serial_number
        if reg == 4:
            return FIRMWARE_VERSION
        if reg in (8, 27):
            reading = self.sim.person.imu(now, self.location)
            return ASYNC_OUTPUTS[1 if reg == 8 else 14][1](reading)
        if reg in self.regs:
            return self._format_register(reg)
        raise VnError(ERR_REGISTER)

    def _format_register(self, reg):
        value = self.regs[reg]
        if reg in (5, 6, 7):
            return "%d" % value
        if reg == 30:
            return ",".join("%d" % v for v in value)
        mode, divisor, groups, masks = value
        return ",".join(
            ["%d" % mode, "%d" % divisor, "%02X" % groups] + ["%04X" % m for m in masks]
        )

    def _write_register(self, reg, fields, now):
        """Set register ``reg``; returns the port argument to echo (or None)."""
        if reg in READ_ONLY:
            raise VnError(ERR_ACCESS)
        if reg in (5, 6, 7):
            if len(fields) > 2:
                raise VnError(ERR_MANY_PARAMS)
            port = fields[1] if len(fields) == 2 else None
            if port is not None and port not in ("1", "2"):
                raise VnError(ERR_PARAMETER)
            value = self._int(fields[0])
            allowed = {
                5: codec.BAUD_RATES,
                6: (0,) + tuple(ASYNC_OUTPUTS),
                7: codec.OUTPUT_RATES_HZ,
            }[reg]
            if value not in allowed:
                raise VnError(ERR_PARAMETER)
            self.regs[reg] = value
            if reg in (6, 7):
                self._schedule_outputs(now)
            return port
        if reg == 30:
            if len(fields) < 7:
                raise VnError(ERR_FEW_PARAMS)
            if len(fields) > 7:
                raise VnError(ERR_MANY_PARAMS)
            values = tuple(self._int(f) for f in fields)
            if values[4] not in (0, 1, 2) or values[6] not in (0, 1, 2):
                raise VnError(ERR_PARAMETER)
            self.regs[30] = values
            return None
        if reg in (75, 76, 77):
            self.regs[reg] = self._binary_config(fields)
            self._schedule_outputs(now)
            return None
        raise VnError(ERR_REGISTER)

    @staticmethod
    def _int(text, base=10):
        try:
            return int(text, base)
        except ValueError:
            raise VnError(ERR_PARAMETER) from None

    def _binary_config(self, fields):
        if len(fields) < 3:
            raise VnError(ERR_FEW_PARAMS)
        mode, divisor = self._int(fields[0]), self._int(fields[1])
        groups = self._int(fields[2], 16)
        if mode not in (0, 1, 2, 3) or not 0 <= divisor <= 0xFFFF or not 0 <= groups <= 0xFF:
            raise VnError(ERR_PARAMETER)
        wanted = bin(groups).count("1")
        masks = tuple(self._int(f, 16) for f in fields[3:])
        if len(masks) < wanted:
            raise VnError(ERR_FEW_PARAMS)
        if len(masks) > wanted:
            raise VnError(ERR_MANY_PARAMS)
        try:
            codec.binary_payload_length(groups, masks)
        except codec.Vn100Error:
            raise VnError(ERR_PARAMETER) from None
        if groups and not divisor and mode:
            raise VnError(ERR_PARAMETER)
        return mode, divisor, groups, masks

    # -- output --------------------------------------------------------------------------
    def _emit_due(self, now):
        if self._next_async is not None and self.regs[6]:
            period = 1.0 / self.regs[7]
            self._next_async = self._skip_lag(self._next_async, now, period)
            while self._next_async <= now:
                self._sentence(self._async_body(self._next_async, period))
                self.counters["async_sent"] += 1
                self._next_async += period
        for reg, due in list(self._next_binary.items()):
            period = self.regs[reg][1] / IMU_RATE_HZ
            due = self._skip_lag(due, now, period)
            while due <= now:
                self._send(self._binary_packet(reg, due))
                self.counters["binary_sent"] += 1
                due += period
            self._next_binary[reg] = due

    def _async_body(self, t, period):
        """The async sentence body (``VNYMR,...``) due at ``t``, from the prepared chunk.

        A chunk is ``CHUNK_S`` of outputs at the current type and rate, due at ``t``,
        ``t + period``, ... (summed as the schedule sums them); it is prepared again when
        the schedule no longer meets it (a rate change, a skip, a reboot).
        """
        chunk, kind = self._async_chunk, self.regs[6]
        while chunk and chunk[0][0] < t:
            chunk.popleft()
        if not chunk or chunk[0][0] != t or chunk[0][1] != kind:
            chunk.clear()
            header, values = ASYNC_OUTPUTS[kind]
            times = [t]
            for _ in range(max(1, int(round(self.CHUNK_S / period))) - 1):
                times.append(times[-1] + period)
            for due, reading in zip(times, self._readings(times)):
                chunk.append((due, kind, "%s,%s" % (header, values(reading))))
        return chunk.popleft()[2]

    def _readings(self, times):
        """``person.imu(t)`` for each of ``times``, in one vectorised call if the person has
        ``imu_at``: ``imu(t)`` is ``imu_at`` on the ``TICK_S`` grid (docs/architecture.md),
        so the readings are the same, without a numpy call per sample."""
        person = self.sim.person
        imu_at = getattr(person, "imu_at", None)
        if imu_at is None:
            return [person.imu(t, self.location) for t in times]
        ticks = np.array([int(round(t / TICK_S)) for t in times])
        block = imu_at(ticks * TICK_S, self.location)
        rows = zip(
            block.yaw_deg.tolist(),
            block.pitch_deg.tolist(),
            block.roll_deg.tolist(),
            map(tuple, block.mag_gauss.tolist()),
            map(tuple, block.accel_mps2.tolist()),
            map(tuple, block.gyro_rps.tolist()),
        )
        return [ImuReading(*row) for row in rows]

    def _skip_lag(self, due, now, period):
        if now - due > max(self.MAX_LAG_S, self.MAX_LAG_WALL_S * self.sim.clock.speed):
            skipped = int((now - due) / period)
            self.counters["skipped_outputs"] += skipped
            due += skipped * period
        return due

    def _binary_packet(self, reg, t):
        _, _, groups, masks = self.regs[reg]
        reading = self.sim.person.imu(t, self.location)
        ypr = (reading.yaw_deg, reading.pitch_deg, reading.roll_deg)
        known = {
            "time_startup": int(round((t - self._startup_t) * 1e9)),
            "yaw_pitch_roll": ypr,
            "angular_rate": tuple(reading.gyro_rps),
            "accel": tuple(reading.accel_mps2),
            "mag": tuple(reading.mag_gauss),
            "uncomp_accel": tuple(reading.accel_mps2),
            "uncomp_gyro": tuple(reading.gyro_rps),
            "uncomp_mag": tuple(reading.mag_gauss),
            "imu": tuple(reading.accel_mps2) + tuple(reading.gyro_rps),
            "temp": 25.0,
            "pres": 101.325,
            "mag_pres": tuple(reading.mag_gauss) + (25.0, 101.325),
        }
        values = {}
        k = 0
        for bit, entry in enumerate(codec.GROUPS):
            if not groups & (1 << bit):
                continue
            name, fields = entry
            mask = masks[k]
            k += 1
            values[name] = {}
            for fbit, (field, fmt) in enumerate(fields):
                if mask & (1 << fbit):
                    values[name][field] = known.get(field, _zeros(fmt))
        return codec.encode_binary(values)
