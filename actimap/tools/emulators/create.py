"""iRobot Create (1st gen) and Create 2 emulator: the Open Interface over a pty.

:class:`OpenInterface` is the robot's OI as a state machine (bytes in, bytes out, no I/O):
modes Off/Passive/Safe/Full, every opcode of hardware.md §3 with its data bytes (unknown
opcodes are skipped silently, as the robot does), Sensors / Query List / Stream (a frame
every 15 ms with its checksum) / Pause-Resume, songs, LEDs and digit LEDs parsed and kept.
Create 1 (57600 baud, packets 7–42, groups 0–6) and Create 2 (115200 baud, packets 7–58,
groups 0–6 and 100/101/106/107, encoder counts 43/44) differ in their tables.

:class:`CreateEmulator` drives the simulated robot (``sim.robot``): wheel speeds from Drive
/ Drive Direct / Drive PWM, distance and angle from its wheel encoders, bumps from its
contacts, and wheel drops when a test lifts it (``lift()``).  Safe mode drops to Passive and
stops the wheels on a wheel drop, as the real OI does.  The robot is battery powered, so
unplugging the cable (``unplug()``) leaves its mode and wheels as they were.

Not modelled: cliffs, the charger, the 5-minute Passive sleep, Create 1 scripts and waits
(parsed and ignored), cleaning motors (parsed and ignored).
"""

from __future__ import annotations

import math
import struct
import threading
from collections import deque
from collections.abc import Mapping, Sequence

from actimap.host.runtime import Task
from actimap.tools.emulators.robot import Robot
from actimap.tools.emulators.sim import Simulation

OFF, PASSIVE, SAFE, FULL = 0, 1, 2, 3

STREAM_PERIOD_S = 0.015
STREAM_HEADER = 19

#: Packet id → (bytes, signed) for single packets 7–58 (Create 2 OI spec; 7–42 on Create 1).
PACKETS = {pid: (1, False) for pid in range(7, 59)}
PACKETS.update(
    {
        pid: (2, False)
        for pid in (22, 25, 26, 27, 28, 29, 30, 31, 33, 43, 44, 46, 47, 48, 49, 50, 51)
    }
)
PACKETS.update({pid: (2, True) for pid in (19, 20, 23, 39, 40, 41, 42, 54, 55, 56, 57)})
PACKETS[24] = (1, True)
PACKETS[15] = (1, True)

#: Group packet id → the single packets it concatenates.
GROUPS = {
    0: range(7, 27),
    1: range(7, 17),
    2: range(17, 21),
    3: range(21, 27),
    4: range(27, 35),
    5: range(35, 43),
    6: range(7, 43),
    100: range(7, 59),
    101: range(43, 59),
    106: range(46, 52),
    107: range(54, 59),
}

#: Baud opcode code → bits per second (hardware.md §3).
BAUD_CODES = (300, 600, 1200, 2400, 4800, 9600, 14400, 19200, 28800, 38400, 57600, 115200)


class CreateModel:
    """What differs between the two robots' Open Interfaces."""

    def __init__(
        self,
        name: str,
        baud: int,
        wheel_base_m: float,
        last_packet: int,
        groups: Sequence[int],
        songs: int,
        data_bytes: Mapping[int, int],
    ) -> None:
        self.name = name
        self.baud = baud
        self.wheel_base_m = wheel_base_m
        self.last_packet = last_packet
        self.groups = groups
        self.songs = songs
        self.data_bytes = data_bytes

    def packet_ids(self, pid: int) -> list[int] | None:
        """Single packets making up ``pid``, or None if this model has no such packet."""
        if pid in self.groups:
            return list(GROUPS[pid])
        if 7 <= pid <= self.last_packet:
            return [pid]
        return None


# Fixed-length opcodes → data byte count.  Song (140), Stream (148), Query List (149) and
# Create 1's Script (152) are variable and parsed separately.
_COMMON = {
    128: 0,
    129: 1,
    130: 0,
    131: 0,
    132: 0,
    134: 0,
    135: 0,
    136: 0,
    137: 4,
    138: 1,
    139: 3,
    141: 1,
    142: 1,
    143: 0,
    144: 3,
    145: 4,
    150: 1,
}
CREATE1 = CreateModel(
    "create1",
    57600,
    0.258,
    42,
    (0, 1, 2, 3, 4, 5, 6),
    16,
    {**_COMMON, 136: 1, 146: 1, 147: 1, 151: 1, 153: 0, 154: 0, 155: 1, 156: 2, 157: 2, 158: 1},
)
CREATE2 = CreateModel(
    "create2",
    115200,
    0.235,
    58,
    (0, 1, 2, 3, 4, 5, 6, 100, 101, 106, 107),
    5,
    {**_COMMON, 7: 0, 133: 0, 146: 4, 162: 2, 163: 4, 164: 4, 165: 1, 167: 15, 168: 3, 173: 0},
)
MODELS = {"create1": CREATE1, "create2": CREATE2}

#: What a Create 2 prints after Reset (7), shortened (pycreate2 documents the real text).
BOOT_TEXT = (
    b"bl-start\r\nSTR730\r\nbootloader id: #x47186549 82ECCFFF\r\n"
    b"2015-08-24-1648-L   \r\nRoomba by iRobot!\r\n"
)

WHEEL_MAX_MM_S = 500


def checksum(frame: bytes) -> int:
    """The byte that makes the low byte of the frame's sum zero (header included)."""
    return (-sum(frame)) & 0xFF


class OpenInterface:
    """The OI state machine of one robot; ``feed`` bytes, ``tick`` every 15 ms."""

    def __init__(self, model: str = "create2", robot: Robot | None = None) -> None:
        self.model = MODELS[model]
        self.robot = robot
        self.mode = OFF
        self.baud = self.model.baud
        self._buffer = bytearray()
        self.stream_ids: list[int] = []
        self.stream_paused = False
        self.songs: dict[int, bytes] = {}
        self.song_number = 0
        self.song_end_t = -1.0
        self.leds = (0, 0, 0)
        self.digits = b"    "
        self.requested = (0, 0)  # velocity mm/s, radius mm (packets 39/40)
        self.wheels_mm_s = (0, 0)  # right, left (packets 41/42)
        self.lifted = False
        self._last_counts: tuple[int, ...] | None = None
        self._distance_mm = 0.0
        self._angle_rad = 0.0
        self._encoders: tuple[int, ...] = (0, 0)
        self._now = 0.0
        self.ignored_bytes = 0
        self.commands = 0

    # -- bytes in ------------------------------------------------------------------------

    def feed(self, data: bytes, now: float) -> bytes:
        """Parse command bytes; returns the reply bytes (sensor data, boot text)."""
        self._now = now
        self._buffer += data
        out = bytearray()
        while self._buffer:
            length = self._command_length()
            if length is None or len(self._buffer) < length:
                break
            command = bytes(self._buffer[:length])
            del self._buffer[:length]
            out += self._execute(command[0], command[1:])
        return bytes(out)

    def _command_length(self):
        """Total bytes of the command at the buffer's head; None if more bytes are needed."""
        opcode = self._buffer[0]
        if self.mode == OFF and opcode != 128:
            return 1  # in Off the OI listens only for Start
        if opcode in (148, 149) or (opcode == 152 and self.model is CREATE1):
            return None if len(self._buffer) < 2 else 2 + self._buffer[1]
        if opcode == 140:
            return None if len(self._buffer) < 3 else 3 + 2 * self._buffer[2]
        fixed = self.model.data_bytes.get(opcode)
        return 1 if fixed is None else 1 + fixed

    def _execute(self, opcode, args):
        if self.mode == OFF and opcode != 128:
            self.ignored_bytes += 1
            return b""
        if opcode not in self.model.data_bytes and opcode not in (140, 148, 149, 152):
            self.ignored_bytes += 1
            return b""
        self.commands += 1
        if opcode == 128:
            self._set_mode(PASSIVE)
        elif opcode in (130, 131):
            self._set_mode(SAFE)
        elif opcode == 132:
            self._set_mode(FULL)
        elif opcode in (133, 134, 135, 136, 143) and self.model is CREATE2:
            self._set_mode(PASSIVE)  # Power and the cleaning modes leave user control
        elif opcode == 173:
            self._set_mode(OFF)
            self.stream_ids = []
        elif opcode == 7 and self.model is CREATE2:
            self._set_mode(OFF)
            self.stream_ids = []
            return BOOT_TEXT
        elif opcode == 129:
            if args[0] < len(BAUD_CODES):
                self.baud = BAUD_CODES[args[0]]
        elif opcode in (137, 145, 146):
            self._drive(opcode, args)
        elif opcode == 139:
            self.leds = tuple(args)
        elif opcode == 164:
            self.digits = bytes(args)
        elif opcode == 140:
            if args[0] < self.model.songs and 1 <= args[1] <= 16:
                self.songs[args[0]] = bytes(args[2:])
        elif opcode == 141:
            self._play(args[0])
        elif opcode == 142:
            return self._sensors([args[0]])
        elif opcode == 149:
            return self._sensors(list(args[1:]))
        elif opcode == 148:
            ids = list(args[1:])
            if all(self.model.packet_ids(pid) for pid in ids):
                self.stream_ids = ids
                self.stream_paused = False
        elif opcode == 150:
            self.stream_paused = args[0] == 0
        return b""

    def _set_mode(self, mode):
        if mode in (OFF, PASSIVE):
            self._set_wheels(0, 0)
            self.requested = (0, 0)
        self.mode = mode

    def _play(self, number):
        notes = self.songs.get(number)
        if notes is None:
            return
        self.song_number = number
        self.song_end_t = self._now + sum(notes[1::2]) / 64.0

    # -- driving -------------------------------------------------------------------------

    def _drive(self, opcode, args):
        if self.mode not in (SAFE, FULL):
            return
        a, b = struct.unpack(">hh", args)
        if opcode == 145:
            right, left = a, b
            self.requested = ((a + b) // 2, 0)
        elif opcode == 146:
            right, left = (int(p * WHEEL_MAX_MM_S / 255) for p in (_clamp(a, 255), _clamp(b, 255)))
            self.requested = ((right + left) // 2, 0)
        else:
            self.requested = (_clamp(a, WHEEL_MAX_MM_S), b)
            right, left = self._arc(_clamp(a, WHEEL_MAX_MM_S), b)
        self._set_wheels(_clamp(right, WHEEL_MAX_MM_S), _clamp(left, WHEEL_MAX_MM_S))

    def _arc(self, velocity, radius):
        """Drive (137): velocity along an arc of ``radius`` mm → (right, left) mm/s."""
        if radius in (-32768, 32767):
            return velocity, velocity
        if radius == -1:
            return -velocity, velocity  # spin clockwise
        if radius == 1:
            return velocity, -velocity  # spin counter-clockwise
        if radius == 0:
            return velocity, velocity  # not in the OI's range (±2000 mm): driven straight
        half = self.model.wheel_base_m * 500.0
        radius = _clamp(radius, 2000)
        return (
            int(round(velocity * (radius + half) / radius)),
            int(round(velocity * (radius - half) / radius)),
        )

    def _set_wheels(self, right, left):
        """New wheel speeds from now on (the robot has moved at the old ones until now)."""
        self.wheels_mm_s = (right, left)
        if self.robot is not None:
            self.robot.set_wheel_speeds(left / 1000.0, right / 1000.0, t=self._now)

    # -- the robot's senses ---------------------------------------------------------------

    def tick(self, now: float) -> None:
        """Advance the robot to ``now``, integrate odometry, apply Safe-mode reflexes."""
        self._now = now
        robot = self.robot
        assert robot is not None, "an OI that ticks drives a robot"
        robot.advance(now)
        counts = tuple(int(c) & 0xFFFF for c in robot.encoder_counts)
        if self._last_counts is not None:
            left, right = (
                ((c - p + 0x8000) & 0xFFFF) - 0x8000 for c, p in zip(counts, self._last_counts)
            )
            mm_per_count = robot.model.m_per_count * 1000.0
            left_mm, right_mm = left * mm_per_count, right * mm_per_count
            self._distance_mm += (left_mm + right_mm) / 2.0
            self._angle_rad += (right_mm - left_mm) / (robot.model.wheel_base_m * 1000.0)
        self._last_counts = counts
        self._encoders = counts
        if self.mode == SAFE and self.lifted:
            self._set_mode(PASSIVE)

    def stream_frame(self) -> bytes:
        """One stream frame (header, N, ids and data, checksum), or b"" when not streaming."""
        if not self.stream_ids or self.stream_paused or self.mode == OFF:
            return b""
        body = bytearray()
        for pid in self.stream_ids:
            body.append(pid)
            body += self._packet(pid)
        frame = bytes((STREAM_HEADER, len(body))) + bytes(body)
        return frame + bytes((checksum(frame),))

    def _sensors(self, ids):
        if not ids or not all(self.model.packet_ids(pid) for pid in ids):
            return b""
        return b"".join(self._packet(pid) for pid in ids)

    def _packet(self, pid):
        ids = self.model.packet_ids(pid)
        layout = _LAYOUTS.get(tuple(ids))
        if layout is None:
            layout = _LAYOUTS[tuple(ids)] = struct.Struct(
                ">" + "".join(_FORMATS[PACKETS[one]] for one in ids)
            )
        table = self._table()
        return layout.pack(*[self._value(one, table) for one in ids])

    def _table(self):
        """The plain-state packets' values, built once per request rather than per packet."""
        return {
            22: 15400,
            23: -280 - abs(self.wheels_mm_s[0]) - abs(self.wheels_mm_s[1]),
            24: 27,
            25: 2400,
            26: 2696,
            35: self.mode,
            36: self.song_number,
            37: int(self._now < self.song_end_t),
            38: len(self.stream_ids),
            39: self.requested[0],
            40: self.requested[1],
            41: self.wheels_mm_s[0],
            42: self.wheels_mm_s[1],
            43: self._encoders[0],
            44: self._encoders[1],
        }

    def _value(self, pid, table):
        if pid == 7:
            left, right = _bumps(self.robot)
            drops = 0b1100 if self.lifted else 0
            return (1 if right else 0) | (2 if left else 0) | drops
        if pid == 19:
            whole = _clamp(int(self._distance_mm), 32767)
            self._distance_mm -= whole
            return whole
        if pid == 20:
            degrees = math.degrees(self._angle_rad)
            whole = _clamp(int(degrees), 32767)
            self._angle_rad -= math.radians(whole)
            return whole
        return table.get(pid, 0)


_FORMATS = {(1, False): "B", (1, True): "b", (2, False): "H", (2, True): "h"}
#: Packet id lists -> their struct, compiled on first use.
_LAYOUTS: dict[tuple[int, ...], struct.Struct] = {}


def _clamp(value, limit):
    return max(-limit, min(limit, value))


def _bumps(robot):
    """(left, right) bumper contacts of the simulated robot."""
    bumps = robot.bumps
    if isinstance(bumps, bool):
        return bumps, bumps
    return bool(bumps[0]), bool(bumps[1])


class CreateEmulator:
    """A Create 1 or Create 2 on a pty (``link`` = optional symlink), driving ``sim.robot``.

    ``endpoint`` is the port a driver opens.  ``inject(data)`` puts stray bytes on the line
    (the ASCII debug text a real Create 2 sometimes prints), between two stream frames.
    """

    def __init__(self, sim: Simulation, model: str = "create2", link: str | None = None) -> None:
        self.sim = sim
        self.oi = OpenInterface(model, sim.robot)
        self.link = sim.serial_link(link, "create", self.oi.model.baud)
        self._injected: deque[bytes] = deque()
        self._stop = threading.Event()
        self._thread: Task | None = None
        self._lock = threading.Lock()
        self.frames_sent = 0

    @property
    def endpoint(self) -> str:
        return self.link.name

    url = endpoint

    def start(self) -> CreateEmulator:
        self.oi.tick(self.sim.clock.now())
        self._thread = self.sim.spawn(self._run, "create-emulator")
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=2.0)
        self.link.close()

    def __enter__(self) -> CreateEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def unplug(self) -> None:
        self.link.unplug()

    def replug(self) -> None:
        self.link.replug()

    def lift(self, lifted: bool = True) -> None:
        """Pick the robot up (both wheel drops) or put it back down."""
        with self._lock:
            self.oi.lifted = lifted

    def inject(self, data: bytes) -> None:
        """Put ``data`` on the line between two stream frames (a Create 2's debug text)."""
        self._injected.append(bytes(data))

    def _line(self):
        """How bytes cross the cable: unchanged, or garbled when the driver's baud is wrong.

        A UART at the wrong speed turns every byte into another one (framing errors); the
        pty's termios speed is what the driver set (``PtyLink.baudrate``).
        """
        baud = self.link.baudrate
        if baud is None or baud == self.oi.baud:
            return bytes
        return lambda data: bytes(b ^ 0x5A for b in data)

    def _run(self):
        clock = self.sim.clock
        next_tick = clock.now()
        while not self._stop.is_set() and not clock.stopped:
            wait = clock.wall_seconds(max(0.0, next_tick - clock.now()))
            data = self.link.read(timeout=min(wait, 0.015))
            with self._lock:
                now = clock.now()
                send = self._line()
                while self._injected:
                    self.link.write(self._injected.popleft())
                if data:
                    reply = self.oi.feed(send(data), now)
                    if reply:
                        self.link.write(send(reply))
                if now >= next_tick:
                    self.oi.tick(now)
                    frame = self.oi.stream_frame()
                    if frame:
                        self.link.write(send(frame))
                        self.frames_sent += 1
                    next_tick = max(next_tick + STREAM_PERIOD_S, now - STREAM_PERIOD_S)
