"""iRobot Create 2 (through pycreate2) and Create 1 (Open Interface directly) as odometry + wheels.

The host speaks m/s and rad/s (REP-103); this driver turns them into the OI's mm/s wheel
speeds and turns the robot's sensor stream into timestamped :class:`host.messages.Odometry`
poses in the ``odom`` frame.

pycreate2 sends the Create 2's commands (Start, Safe/Full, Drive Direct) and decodes its
80-byte group 100, but it reads replies blind: no input flush, no framing, so one stray byte
(the ASCII debug text a Create 2 sometimes prints) shifts every later packet.  So the
driver asks for an OI *stream* instead (opcode 148, one frame every 15 ms with a header, a
length and a checksum), resynchronises on the header after garbage, counts what it skips,
and hands only whole, checked payloads to pycreate2's decoder.  pycreate2 also labels the
bumpers the wrong way round (its ``bump_left`` is bit 0, the right bumper); the driver swaps
them back.  A Create 1 (57600 baud, no encoder packets) gets the same stream of group 6 and
integrates its distance (mm) and angle (degrees) packets.

Safety, on the reader thread every frame: if no drive command arrives for ``watchdog_s``
(0.5 s) the wheels are stopped; a pressed bumper stops the robot and refuses forward motion
until it is released; a wheel drop stops the robot and refuses all motion until it is back
on the floor.  The port reopens itself with backoff after an unplug, and the robot is put
back into its mode and stream.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import TextIO, TypedDict

from pycreate2 import Create2
from pycreate2.createSerial import SerialCommandInterface
from pycreate2.OI import ROBOT
from pycreate2.packets import SensorPacketDecoder

from actimap.host.drivers.driver import CLOSE_TIMEOUT_S, Driver, join_reader
from actimap.host.drivers.port import LINE_LOST, ReconnectingPort, hung_up, open_port
from actimap.host.errors import DeviceError
from actimap.host.geometry import wrap_mod
from actimap.host.messages import Odometry
from actimap.host.runtime import WALL, Runtime, Task

STREAM_HEADER = 19
MODE_SETTLE_S = 0.1  # pause after a mode change before the next command


class ModelSpec(TypedDict):
    """One Create model's link and geometry (see :data:`MODELS`)."""

    baud: int
    wheel_base_m: float
    group: int
    size: int


#: Per model: default baud, axle length (m), streamed packet group and its size (bytes).
MODELS: dict[str, ModelSpec] = {
    "create2": {
        "baud": 115200,
        "wheel_base_m": ROBOT.WHEEL_BASE / 1000.0,
        "group": 100,
        "size": 80,
    },
    "create1": {"baud": 57600, "wheel_base_m": 0.258, "group": 6, "size": 52},
}
M_PER_COUNT = ROBOT.TICK_TO_DISTANCE / 1000.0
WHEEL_MAX_MPS = 0.5
#: The most wheel travel one stream frame may report (m): a second at full speed, ~66
#: frames of 15 ms lost in a row.  A frame claiming more is a glitch with a valid checksum
#: (a 16-bit encoder count can jump 14.6 m in one frame, a Create 1's distance 32 m) and
#: moves nothing: counted in ``implausible_frames``, the encoders taken afresh from it.
MAX_FRAME_TRAVEL_M = WHEEL_MAX_MPS * 1.0


class _Create2(Create2):
    """pycreate2's Create 2 commands over a port this driver opened and keeps reopening.

    pycreate2's own constructor opens ``serial.Serial(path)`` (no ``socket://``, no clear
    error) and its destructor drives, sleeps ~2 s and writes to a port that may be gone; the
    driver does both jobs itself, so this wrapper skips them.
    """

    def __init__(self, port: ReconnectingPort) -> None:
        self.SCI = _Link(port)
        self.decoder = None
        # pycreate2 pauses with time.sleep(sleep_timer) after a mode change; the driver
        # pauses on its runtime instead (world time on the simulated rig)
        self.sleep_timer = 0
        self.song_list: dict[int, float] = {}

    def __del__(self):
        pass


class _Link(SerialCommandInterface):
    """pycreate2's byte writer on our port (its destructor would close a port it did not open)."""

    def __init__(self, port: ReconnectingPort) -> None:
        self.ser = port

    def __del__(self):
        pass


class StreamParser:
    """OI stream frames out of a byte stream: ``[19][N][id][data…][checksum]``, sum ≡ 0.

    Only frames of the expected length and packet id count; anything else is skipped a byte
    at a time until the next header (``garbage_bytes``), and a frame failing its checksum is
    counted (``bad_frames``) and rescanned from its second byte, so a real frame starting
    inside a false one is still found.
    """

    def __init__(self, packet_id: int, size: int) -> None:
        self.packet_id = packet_id
        self.length = size + 1
        self._buf = bytearray()
        self.garbage_bytes = 0
        self.bad_frames = 0
        self.frames = 0

    def clear(self) -> None:
        """Forget a partial frame (after a flush or a reopen); not counted as garbage."""
        self._buf.clear()

    def feed(self, data: bytes) -> list[bytes]:
        """Append bytes; return the payloads (``size`` bytes each) of the complete frames."""
        self._buf += data
        out: list[bytes] = []
        buf = self._buf
        while buf:
            start = buf.find(STREAM_HEADER)
            if start < 0:
                self.garbage_bytes += len(buf)
                buf.clear()
                break
            if start:
                self.garbage_bytes += start
                del buf[:start]
            if len(buf) < 3:
                break
            if buf[1] != self.length or buf[2] != self.packet_id:
                self.garbage_bytes += 1
                del buf[0]
                continue
            total = self.length + 3
            if len(buf) < total:
                break
            if sum(buf[:total]) & 0xFF:
                self.bad_frames += 1
                self.garbage_bytes += 1
                del buf[0]
                continue
            out.append(bytes(buf[3 : total - 1]))
            del buf[:total]
            self.frames += 1
        return out


class Reading:
    """What one stream frame says, in the units the driver needs."""

    __slots__ = (
        "bump_left",
        "bump_right",
        "drop_left",
        "drop_right",
        "encoders",
        "distance_mm",
        "angle_deg",
        "mode",
    )

    bump_left: bool
    bump_right: bool
    drop_left: bool
    drop_right: bool
    encoders: tuple[int, int] | None  # the wheels' counts (Create 2), None on a Create 1
    distance_mm: int
    angle_deg: int
    mode: int

    @classmethod
    def create2(cls, payload: bytes) -> Reading:
        sensors = SensorPacketDecoder(payload)
        r = cls()
        bumps = sensors.bumps_wheeldrops
        # pycreate2 labels bit 0 (right bumper) bump_left, bit 2 (right drop) wheeldrop_left.
        r.bump_left, r.bump_right = bumps.bump_right, bumps.bump_left
        r.drop_left, r.drop_right = bumps.wheeldrop_right, bumps.wheeldrop_left
        r.encoders = (sensors.encoder_counts_left, sensors.encoder_counts_right)
        r.distance_mm, r.angle_deg = sensors.distance, sensors.angle
        r.mode = sensors.open_interface_mode
        return r

    @classmethod
    def create1(cls, payload: bytes) -> Reading:
        r = cls()
        bits = payload[0]
        r.bump_right, r.bump_left = bool(bits & 1), bool(bits & 2)
        r.drop_right, r.drop_left = bool(bits & 4), bool(bits & 8)
        r.encoders = None
        r.distance_mm, r.angle_deg = struct.unpack_from(">hh", payload, 12)
        r.mode = payload[40]
        return r

    @property
    def bumped(self) -> bool:
        return self.bump_left or self.bump_right

    @property
    def dropped(self) -> bool:
        return self.drop_left or self.drop_right


class CreateDriver(Driver):
    """A Create 1 or 2: ``drive(v_mps, w_rps)`` in, :class:`Odometry` out.

    ``clock`` gives host seconds (world time on the emulated rig): odometry timestamps and
    the watchdog use it.  ``on_odometry(odom)`` is called from the reader thread for every
    frame; ``latest`` holds the last one.  ``mode`` is ``"safe"`` (the OI's own cliff and
    wheel-drop reflexes stay on) or ``"full"``.
    """

    name = "create"

    def __init__(
        self,
        url: str,
        model: str = "create2",
        baudrate: int | None = None,
        clock: Callable[[], float] | None = None,
        on_odometry: Callable[[Odometry], None] | None = None,
        watchdog_s: float = 0.5,
        mode: str = "safe",
        log: Callable[[str], None] | None = None,
        runtime: Runtime | None = None,
    ) -> None:
        if model not in MODELS:
            raise ValueError(f"model must be one of {sorted(MODELS)}, got {model!r}")
        if mode not in ("safe", "full"):
            raise ValueError(f"mode must be 'safe' or 'full', got {mode!r}")
        self.url = url
        self.model = model
        spec = MODELS[model]
        self.wheel_base_m = spec["wheel_base_m"]
        self._rt = runtime or WALL
        self.clock = clock or self._rt.monotonic
        self.on_odometry = on_odometry
        self.watchdog_s = watchdog_s
        self.mode = mode
        self._log = log or (lambda message: None)
        self.port = ReconnectingPort(
            url,
            baudrate or spec["baud"],
            timeout=0.05,
            device="create",
            on_reconnect=self._initialise,
            log=self._log,
            runtime=self._rt,
        )
        self.parser = StreamParser(spec["group"], spec["size"])
        self._decode = Reading.create2 if model == "create2" else Reading.create1
        self._bot = _Create2(self.port) if model == "create2" else None
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: Task | None = None
        self._pose = [0.0, 0.0, 0.0]
        self._last_encoders: tuple[int, int] | None = None
        self._history: deque[tuple[float, float, float, float]] = deque(maxlen=16)
        self._command = (0.0, 0.0)  # what the caller asked for (v, w)
        self._wheels = (0.0, 0.0)  # what the robot was last told (left, right) m/s
        self._last_command_t: float | None = None
        self._bumped = False
        self._dropped = False
        self.latest: Odometry | None = None
        self.watchdog_stops = 0
        self.safety_stops = 0
        self.implausible_frames = 0

    # -- counters ----------------------------------------------------------------------

    @property
    def frames(self) -> int:
        return self.parser.frames

    @property
    def garbage_bytes(self) -> int:
        return self.parser.garbage_bytes

    @property
    def bad_frames(self) -> int:
        return self.parser.bad_frames

    # -- set-up --------------------------------------------------------------------------

    def _write(self, data: bytes) -> None:
        with self._write_lock:
            self.port.write(bytes(data))

    def _initialise(self, raw_port: object = None) -> None:
        """Flush, Start, Safe/Full, then ask for the sensor stream (after every (re)open)."""
        self.port.reset_input_buffer()
        self.parser.clear()
        self._last_encoders = None
        self._wheels = (0.0, 0.0)
        # Each command under the write lock, the settling pauses outside it: a pause is a
        # yield in simulated time, and a drive command must never wait on this set-up.
        if self._bot is not None:
            bot = self._bot
            steps: Sequence[Callable[[], object]] = (
                bot.start,
                bot.full if self.mode == "full" else bot.safe,
                lambda: bot.SCI.write(148, (1, MODELS["create2"]["group"])),
            )
        else:
            steps = [
                lambda data=data: self.port.write(data)
                for data in (
                    bytes([128]),
                    bytes([132 if self.mode == "full" else 131]),
                    bytes([148, 1, MODELS["create1"]["group"]]),
                )
            ]
        for i, step in enumerate(steps):
            if i:
                self._rt.sleep(MODE_SETTLE_S)
            with self._write_lock:
                step()

    def open(self) -> CreateDriver:
        """Open the port (DeviceError naming it if missing) and set the robot up."""
        self.port.open()
        return self

    def start(self) -> CreateDriver:
        """Read the sensor stream, and watch the drive commands, on a thread of its own."""
        self._stop.clear()
        self._thread = self._rt.spawn(self._run, "create-driver")
        return self

    def close(self) -> None:
        """Stop the wheels, stop the stream and the reader, close the port."""
        self._stop.set()
        join_reader(self._thread, CLOSE_TIMEOUT_S, self._log, f"create: the reader on {self.url}")
        if self.port.connected:
            self._send_wheels(0.0, 0.0)
            self._write(bytes([150, 0]))
        self.port.close()

    def stats(self) -> dict[str, int]:
        """Frames, safety stops and the port's losses, for the status document."""
        return {
            "frames": self.frames,
            "implausible_frames": self.implausible_frames,
            "watchdog_stops": self.watchdog_stops,
            "safety_stops": self.safety_stops,
            "disconnects": self.port.disconnects,
            "reconnects": self.port.reconnects,
        }

    # -- commands ------------------------------------------------------------------------

    def drive(self, v_mps: float, w_rps: float) -> None:
        """Move at ``v_mps`` forward and ``w_rps`` counter-clockwise (clamped to the robot)."""
        self._command = (float(v_mps), float(w_rps))
        self._last_command_t = self.clock()
        self._apply()

    def stop(self) -> None:
        self.drive(0.0, 0.0)

    def _apply(self) -> None:
        v, w = self._command
        if self._dropped:
            v = w = 0.0
        elif self._bumped:
            v = min(v, 0.0)
        half = self.wheel_base_m / 2.0
        left, right = v - w * half, v + w * half
        scale = max(1.0, abs(left) / WHEEL_MAX_MPS, abs(right) / WHEEL_MAX_MPS)
        self._send_wheels(left / scale, right / scale)

    def _send_wheels(self, left_mps: float, right_mps: float) -> None:
        right_mm, left_mm = int(round(right_mps * 1000)), int(round(left_mps * 1000))
        with self._write_lock:
            if self._bot is not None:
                self._bot.drive_direct(right_mm, left_mm)
            else:
                self.port.write(bytes([145]) + struct.pack(">hh", right_mm, left_mm))
        self._wheels = (left_mm / 1000.0, right_mm / 1000.0)

    # -- the reader ----------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            data = self.port.read_available()
            for payload in self.parser.feed(data) if data else ():
                self._frame(self._decode(payload))
            self._watchdog()

    def _watchdog(self) -> None:
        if self._wheels == (0.0, 0.0) or self._last_command_t is None:
            return
        if self.clock() - self._last_command_t > self.watchdog_s:
            self._log(f"create: no drive command for {self.watchdog_s} s; stopping the wheels")
            self.watchdog_stops += 1
            self._command = (0.0, 0.0)
            self._send_wheels(0.0, 0.0)

    def _frame(self, reading: Reading) -> None:
        now = self.clock()
        self._integrate(reading)
        was = (self._bumped, self._dropped)
        self._bumped, self._dropped = reading.bumped, reading.dropped
        if (self._bumped, self._dropped) != was:
            moving_into = (self._dropped and self._wheels != (0.0, 0.0)) or (
                self._bumped and sum(self._wheels) > 0
            )
            if moving_into:
                what = "wheel drop" if self._dropped else "bumper"
                self._log(f"create: {what}; stopping the robot")
                self.safety_stops += 1
                self._command = (0.0, 0.0)  # nothing resumes by itself when it clears
            self._apply()
        x, y, yaw = self._pose
        self._history.append((now, x, y, yaw))
        t0, x0, y0, yaw0 = self._history[0]
        dt = now - t0
        v = (
            (math.hypot(x - x0, y - y0) * _sign_forward(x - x0, y - y0, yaw) / dt)
            if dt > 0
            else 0.0
        )
        w = ((yaw - yaw0) / dt) if dt > 0 else 0.0
        odom = Odometry(
            t=now, x=x, y=y, yaw=wrap_mod(yaw), v_mps=v, w_rps=w, bumped=bool(self._bumped)
        )
        self.latest = odom
        if self.on_odometry:
            self.on_odometry(odom)

    def _integrate(self, reading: Reading) -> None:
        """Advance the odom pose by one frame's wheel travel (midpoint rule)."""
        if reading.encoders is not None:
            if self._last_encoders is None:
                self._last_encoders = reading.encoders
                return
            left, right = (
                ((now - before + 0x8000) & 0xFFFF) - 0x8000
                for now, before in zip(reading.encoders, self._last_encoders)
            )
            self._last_encoders = reading.encoders
            left_m, right_m = left * M_PER_COUNT, right * M_PER_COUNT
            distance, turn = (left_m + right_m) / 2.0, (right_m - left_m) / self.wheel_base_m
        else:
            distance, turn = reading.distance_mm / 1000.0, math.radians(reading.angle_deg)
        if abs(distance) + abs(turn) * self.wheel_base_m / 2.0 > MAX_FRAME_TRAVEL_M:
            self.implausible_frames += 1  # the faster wheel's travel, beyond reach
            return
        heading = self._pose[2] + turn / 2.0
        self._pose[0] += distance * math.cos(heading)
        self._pose[1] += distance * math.sin(heading)
        self._pose[2] += turn


def _sign_forward(dx: float, dy: float, yaw: float) -> float:
    return 1.0 if dx * math.cos(yaw) + dy * math.sin(yaw) >= 0 else -1.0


MODE_NAMES = {0: "off", 1: "passive", 2: "safe", 3: "full"}


def probe(port_url: str, out: TextIO, baudrate: int | None = None) -> None:
    """``actimap probe create PORT``: model, mode, battery and encoders; DeviceError if not.

    Sends only Start (Passive mode: the robot cannot move) and sensor queries.
    """
    baud = baudrate or MODELS["create2"]["baud"]
    port = open_port(port_url, baud, timeout=0.5, device="create")
    try:
        port.reset_input_buffer()
        port.write(bytes([128]))
        time.sleep(MODE_SETTLE_S)
        port.reset_input_buffer()
        port.write(bytes([149, 4, 35, 22, 25, 26]))
        reply = port.read(7)
        if len(reply) != 7:
            raise DeviceError(
                f"create: no reply from {port_url} at {baud} baud to a sensor query; check the "
                "robot is switched on, the cable, and the baud (Create 2: 115200, "
                "Create 1: 57600)"
            )
        mode, millivolts, charge, capacity = struct.unpack(">BHHH", reply)
        if mode > 3 or not 5000 < millivolts < 20000:
            raise DeviceError(
                f"create: garbled reply from {port_url} at {baud} baud; check "
                "the baud (Create 2: 115200, Create 1: 57600)"
            )
        port.write(bytes([149, 3, 7, 43, 44]))
        extra = port.read(5)
        model = (
            "Create 2 (encoder packets 43/44 answer)"
            if len(extra) == 5
            else "Create 1 (no encoder packets)"
        )
        out.write(f"create on {port_url} at {baud} baud: {model}, OI mode {MODE_NAMES[mode]}\n")
        line = f"  battery {millivolts / 1000:.2f} V, charge {charge}/{capacity} mAh"
        if len(extra) == 5:
            bits, left, right = struct.unpack(">BHH", extra)
            bumpers = [name for bit, name in ((2, "left"), (1, "right")) if bits & bit]
            line += (
                f"; encoders left {left} right {right}; bumpers pressed: "
                f"{', '.join(bumpers) or 'none'}"
            )
        out.write(line + "\n")
    except LINE_LOST as err:
        raise hung_up("create", port_url, err) from err
    finally:
        port.close()
