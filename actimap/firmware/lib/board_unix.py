"""Unix HAL: the node's board interface mapped onto the emulators' ptys and sockets.

The same interface as ``board_rp2`` (docs/firmware.md, "Board HAL"), so the unchanged
firmware runs on the real ``micropython`` unix binary (and, as a fallback, on CPython):

* the two UARTs are the ptys of the VN-100 emulator and of this node's XBee radio, put in
  raw mode with VMIN = VTIME = 0 so ``readinto`` returns what has arrived (0 if nothing);
* the VN-100 power gate and the XBee SLEEP_RQ are pin sockets (``tools.emulators.line``):
  each level is one byte, ``b"1"`` or ``b"0"``, answered once the emulator has applied
  it.  A socket is another channel than the UART's pty, so a SLEEP_RQ level could
  overtake the frame written just before it, or a wake land after the bytes written
  after it; the XBee emulator takes what the UART holds before it applies the pin, and
  this HAL writes neither the UART nor the pin again before the last level's answer (a
  wake waits for it at once: the wake-up time counts from the pin falling), so the
  order is the one on a board's wires;
* the ADXL362 is a byte-level SPI server on a unix socket: ``'T' n:u16 mosi[n]`` ->
  ``'T' miso[n]``, INT1 edges arrive as ``'E' lines`` once subscribed with ``'N' 1``;
* the clock is the rig's world clock: ``world = world0 + (CLOCK_MONOTONIC - wall0) * speed``
  from the wiring file, so every period and timeout of the firmware is in world time.

The wiring file (JSON, path in ``$ACTIMAP_WIRING``, default ``wiring.json``) is written by
``tools.emulators.node.FirmwareNode``.  Nothing here allocates on the sample path
(``wait``, ``vn_read``, ``xb_read``, ``xb_write``, ``ticks_ms``, ``service_int1``) under
MicroPython.
"""

import json
import os
import select
import socket
import struct
import sys
import time

try:
    import termios
except ImportError:  # pragma: no cover - every unix interpreter we use has it
    termios = None

MICROPYTHON = sys.implementation.name == "micropython"

READY_VN100 = 1
READY_XBEE = 2
READY_INT1 = 4

_PIN_VN_POWER = 0      # the pin sockets, in Board._pins
_PIN_SLEEP_RQ = 1

_VMIN = 6    # termios c_cc indices on Linux (MicroPython's termios has no names for them)
_VTIME = 5
_CLOCK_MASK = 0x3FFFFFFF   # node clock wraps at 2**30: a small int on every port


if MICROPYTHON:
    def _mono_us():
        return time.ticks_us()          # CLOCK_MONOTONIC on the unix port (2**62 period)

    def _read(f, buf, n):
        got = f.readinto(buf, n)
        return got if got else 0

    def _write(f, buf, n):
        return f.write(buf, n)

    def _send(s, buf, n):
        s.write(buf, n)

    def _recv(s, buf, n):
        got = s.readinto(buf, n)
        return got if got else 0

    def _connect(s, path):
        s.connect(struct.pack("H", socket.AF_UNIX) + path.encode() + b"\0")

    def _sleep_us(us):
        time.sleep_us(us)
else:
    def _mono_us():
        return time.monotonic_ns() // 1000

    def _read(f, buf, n):
        got = f.readinto(memoryview(buf)[:n])
        return got if got else 0

    def _write(f, buf, n):
        return f.write(memoryview(buf)[:n])

    def _send(s, buf, n):
        s.sendall(memoryview(buf)[:n])

    def _recv(s, buf, n):
        return s.recv_into(memoryview(buf)[:n], n)


    def _connect(s, path):
        s.connect(path)

    def _sleep_us(us):
        time.sleep(us / 1e6)


def _open_tty(path):
    if MICROPYTHON:
        f = open(path, "r+b")
    else:
        f = open(path, "r+b", buffering=0)
    if termios is not None:
        attrs = termios.tcgetattr(f.fileno())
        attrs[6][_VMIN] = 0
        attrs[6][_VTIME] = 0
        termios.tcsetattr(f.fileno(), termios.TCSANOW, attrs)
    return f


def _unix_socket(path):
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    _connect(s, path)
    return s


class Board:
    """The node's pins, buses and clock on a PC, wired to the emulators."""

    name = "unix"

    def __init__(self, wiring_path=None):
        if wiring_path is None:
            wiring_path = os.getenv("ACTIMAP_WIRING") or "wiring.json"
        with open(wiring_path) as f:
            wiring = json.load(f)
        clock = wiring["clock"]
        self._wall0_us = int(clock["wall0_us"])
        self._world0_us = int(clock["world0_us"])
        self._speed_milli = max(1, int(clock["speed_milli"]))
        self._battery_mv = int(wiring.get("battery_mv", 3900))
        self._vn = _open_tty(wiring["vn100_uart"])
        self._xb = _open_tty(wiring["xbee_uart"])
        self._power = _unix_socket(wiring["vn100_power"])
        self._sleep_rq = _unix_socket(wiring["xbee_sleep"])
        self._spi = _unix_socket(wiring["adxl362_spi"])
        self._spi_cmd = bytearray(3)        # 'T' n:u16, then the MOSI bytes themselves
        self._spi_hdr = bytearray(2)
        self._spi_lines = bytearray(1)
        self._pins = (self._power, self._sleep_rq)
        self._unanswered = bytearray(2)     # per pin: its last level not yet answered
        self._level = bytearray(1)          # a pin socket's level, then its answer
        self._poller = select.poll()
        self._poller.register(self._vn, select.POLLIN)
        self._poller.register(self._xb, select.POLLIN)
        self._poller.register(self._spi, select.POLLIN)
        self._int1_poller = select.poll()
        self._int1_poller.register(self._spi, select.POLLIN)
        self._fd_vn = self._vn.fileno()
        self._fd_xb = self._xb.fileno()
        self.int1 = 1
        if MICROPYTHON:   # the first ipoll makes its result tuple; later calls reuse it
            for _ in self._poller.ipoll(0):
                pass
            for _ in self._int1_poller.ipoll(0):
                pass
        self._spi_send_simple(b"L")
        self._spi_expect(ord("L"))
        self.int1 = self._spi_hdr[1] & 1
        self._spi_send_simple(b"N\x01")
        self._spi_expect(ord("N"))

    # -- clock (world time) --------------------------------------------------------------
    def world_us(self):
        return self._world0_us + (_mono_us() - self._wall0_us) * self._speed_milli // 1000

    def ticks_ms(self):
        """The node clock: world milliseconds, wrapping at 2**30."""
        return (self.world_us() // 1000) & _CLOCK_MASK

    def _wall_ms(self, world_ms):
        if world_ms <= 0:
            return 0
        wall = world_ms * 1000 // self._speed_milli
        return wall if wall > 0 else 1

    def sleep_ms(self, world_ms):
        if world_ms > 0:
            _sleep_us(world_ms * 1000000 // self._speed_milli)

    # -- waiting -------------------------------------------------------------------------
    def ticks_add(self, ticks, ms):
        return (ticks + ms) & _CLOCK_MASK

    def ticks_diff(self, a, b):
        return ((a - b + 0x20000000) & _CLOCK_MASK) - 0x20000000

    def nap(self, world_ms):
        """Light sleep between samples; a pty keeps what arrives meanwhile (the simulation
        board models the RP2040's loss)."""
        self.sleep_ms(world_ms)

    def wait(self, world_ms):
        """Block up to ``world_ms`` for input; a mask of READY_VN100 | READY_XBEE | READY_INT1."""
        mask = 0
        if MICROPYTHON:
            for obj, _ in self._poller.ipoll(self._wall_ms(world_ms)):
                if obj is self._vn:
                    mask |= READY_VN100
                elif obj is self._xb:
                    mask |= READY_XBEE
                else:
                    mask |= READY_INT1
        else:
            for fd, _ in self._poller.poll(self._wall_ms(world_ms)):
                if fd == self._fd_vn:
                    mask |= READY_VN100
                elif fd == self._fd_xb:
                    mask |= READY_XBEE
                else:
                    mask |= READY_INT1
        return mask

    def lightsleep(self, world_ms):
        """The MCU's light sleep: return when INT1 goes high or after ``world_ms``."""
        deadline = self.ticks_add(self.ticks_ms(), world_ms)
        while not self.int1:
            left = self.ticks_diff(deadline, self.ticks_ms())
            if left <= 0:
                break
            ready = False
            if MICROPYTHON:
                for _ in self._int1_poller.ipoll(self._wall_ms(left)):
                    ready = True
            else:
                ready = bool(self._int1_poller.poll(self._wall_ms(left)))
            if ready:
                self.service_int1()
        return self.int1

    # -- UARTs ---------------------------------------------------------------------------
    def vn_read(self, buf, n):
        return _read(self._vn, buf, n)

    def vn_write(self, buf, n):
        return _write(self._vn, buf, n)

    def xb_read(self, buf, n):
        return _read(self._xb, buf, n)

    def xb_write(self, buf, n):
        if self._unanswered[_PIN_SLEEP_RQ]:
            self._answered(_PIN_SLEEP_RQ)   # never ahead of a SLEEP_RQ level
        return _write(self._xb, buf, n)

    def xb_baud(self, baud):
        """A pty carries any speed; the radio emulator does not check a node's baud."""

    # -- pins ----------------------------------------------------------------------------
    def _answered(self, pin):
        """Wait for the answer to ``pin``'s last level: the emulator has applied it."""
        if self._unanswered[pin]:
            self._unanswered[pin] = 0
            if _recv(self._pins[pin], self._level, 1) <= 0:
                raise OSError("pin socket closed")

    def _drive(self, pin, high):
        """Write ``pin``'s level (after the previous level's answer); the answer to this
        one is taken before the next UART write or level, not now: a doze costs the
        firmware no wait."""
        self._answered(pin)
        level = self._level
        level[0] = 0x31 if high else 0x30
        _send(self._pins[pin], level, 1)
        self._unanswered[pin] = 1

    def vn_power(self, on):
        self._drive(_PIN_VN_POWER, on)

    def xbee_sleep_rq(self, asserted):
        self._drive(_PIN_SLEEP_RQ, asserted)
        if not asserted:       # the radio's wake-up time runs from the pin's falling
            self._answered(_PIN_SLEEP_RQ)

    def battery_mv(self):
        return self._battery_mv

    # -- ADXL362 (SPI + INT1) ------------------------------------------------------------
    def _spi_send_simple(self, data):
        _send(self._spi, data, len(data))

    def _spi_read_exact(self, buf, offset, n):
        got = 0
        while got < n:
            if offset + got == 0:
                k = _recv(self._spi, buf, n)
            else:
                k = _recv(self._spi, memoryview(buf)[offset + got:], n - got)
            if k <= 0:
                raise OSError("adxl362 socket closed")
            got += k

    def _spi_expect(self, kind):
        """Read messages until one of ``kind``; 'E' edges on the way update ``int1``.

        The byte after the message kind is read into a buffer of its own (offset 0), so
        no memoryview is made: SPI transactions run on the wake path under heap_lock too.
        """
        hdr = self._spi_hdr
        lines = self._spi_lines
        while True:
            self._spi_read_exact(hdr, 0, 1)
            if hdr[0] == kind:
                if kind != ord("T"):
                    self._spi_read_exact(lines, 0, 1)
                    hdr[1] = lines[0]
                return
            if hdr[0] == 0x45:                  # 'E' lines
                self._spi_read_exact(lines, 0, 1)
                self.int1 = lines[0] & 1
            else:
                raise OSError("adxl362 socket out of step")

    def service_int1(self):
        """Take INT1 edge messages that have arrived; returns the INT1 level."""
        hdr = self._spi_hdr
        while True:
            ready = False
            if MICROPYTHON:
                for _ in self._int1_poller.ipoll(0):
                    ready = True
            else:
                ready = bool(self._int1_poller.poll(0))
            if not ready:
                return self.int1
            self._spi_read_exact(hdr, 0, 2)
            if hdr[0] == 0x45:
                self.int1 = hdr[1] & 1

    def refresh_int1(self):
        """Ask for the INT1 level now (after reconfiguring the part)."""
        self._spi_send_simple(b"L")
        self._spi_expect(ord("L"))
        self.int1 = self._spi_hdr[1] & 1
        return self.int1

    def spi_transfer(self, mosi, miso, n):
        """One CS-low..CS-high transaction of ``n`` bytes; MISO into ``miso[:n]``.

        The header and ``mosi[:n]`` go out as two writes, so a 1,025-byte FIFO read is not
        copied byte by byte.
        """
        cmd = self._spi_cmd
        cmd[0] = 0x54                           # 'T'
        cmd[1] = n & 0xFF
        cmd[2] = n >> 8
        _send(self._spi, cmd, 3)
        _send(self._spi, mosi, n)
        self._spi_expect(0x54)
        self._spi_read_exact(miso, 0, n)
