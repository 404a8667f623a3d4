"""The sensor node's board HAL in simulated time: the firmware's ``hal`` on a kernel.

The interface of ``firmware/lib/board_unix.py`` and ``board_rp2.py`` (docs/firmware.md,
"Board HAL"), so the unchanged firmware (``firmware/lib/node.py`` and its drivers, loaded
by :mod:`.firmware_loader`) runs as a kernel process in this interpreter:

* **UARTs** are the :class:`~.line.HostEnd`\\ s of the VN-100's and the node radio's
  :class:`~.line.SimLine`: bytes take ``10 / baud`` s each, at the speed the board set
  (115200 for the VN-100, 9600 for the XBee until ``xb_baud``, as ``board_rp2`` opens
  them).  Each receive buffer holds what ``board_rp2``'s ring buffer does (1,024 and 512
  bytes); bytes arriving at a full buffer are lost, as there, and counted in ``overruns``.
* **Pins**: the VN-100 supply and the XBee SLEEP_RQ are callables (the emulators'
  ``power(on)`` and ``set_sleep_rq``); INT1 is the ADXL362 core's ``line_levels()``,
  watched by a kernel event at each of the part's own sample times (the only moments it
  changes by itself), so an edge is seen when it happens, like the RP2040's pin IRQ.
* **SPI** calls the ADXL362 core (``tools.emulators.adxl362.Adxl362.transfer``) at the
  moment CS goes low; the transaction then takes its bus time at ``board_rp2``'s 5 MHz
  (1.6 ms for a full FIFO read), which the FIFO stamps in the firmware see.
* **MCU light sleep**: ``lightsleep`` (the SLEEP state's, until INT1 or a deadline) and
  ``nap`` (between samples, for a fixed time) stop the clocks the UARTs run from, as
  ``machine.lightsleep`` does on the RP2040 [U: the UART receive path in light sleep not
  measured on a board], so bytes that arrive during a nap are lost (``napped_bytes``): the
  firmware must be awake before its next input is due.  The board's
  :class:`~tools.emulators.energy.StateMeter` (``.meter``) integrates run and light sleep.
* **Clock**: ``ticks_ms`` is world milliseconds since the board was powered (built),
  wrapping at 2**30 like ``board_unix``: on a rig started at world time 0 the same clock
  as the live rig's, and like an MCU's it starts again from 0 after a reboot.

Blocking calls (``sleep_ms``, ``wait``, ``lightsleep``, SPI) hand control to the kernel
until the world time or the input they wait for.  The firmware's own computation costs
no world time, with one exception: a ``wait`` that finds input already there returns at
once on a real board, and the firmware has loops that do not read every kind of input
they are woken by (``xbee_drv.flush`` leaves the VN-100's bytes; ``vn100_drv``'s echo
wait leaves the radio's), so on a board they spin until their own deadline.  At zero
cost such a loop would never let world time move; each such pass costs ``BUSY_WAIT_S``
instead, the order of one pass of a MicroPython polling loop on an RP2040 [U: not
measured on a board].
"""

from __future__ import annotations

from typing import Callable

from actimap.tools.emulators.adxl362 import Adxl362
from actimap.tools.emulators.energy import StateMeter
from actimap.tools.simtime.kernel import ORDER, Kernel, SimCondition, Timer
from actimap.tools.simtime.line import HostEnd, SimLine

READY_VN100 = 1
READY_XBEE = 2
READY_INT1 = 4

_CLOCK_MASK = 0x3FFFFFFF
_CLOCK_HALF = 0x20000000
#: board_rp2's UART and SPI set-up: speeds at power-on and receive ring buffers
VN100_BAUD, XBEE_BAUD = 115200, 9600
VN100_RXBUF, XBEE_RXBUF = 1024, 512
SPI_HZ = 5_000_000
#: world time one pass of a polling loop costs when ``wait`` returns at once (see above)
BUSY_WAIT_S = 100e-6


class PowerOff(BaseException):
    """Raised in the firmware's process at its next blocking call once the board's supply
    is cut (:meth:`SimBoard.power_off`); a BaseException, so the firmware's own
    ``except`` clauses let it through."""


class SimBoard:
    """One node's board: ``SimBoard(kernel, vn100_line, xbee_line, adxl362, vn_power,
    xbee_sleep_rq)``; the firmware's ``hal.Board`` interface (``int1`` included)."""

    name = "sim"

    def __init__(
        self,
        kernel: Kernel,
        vn100_line: SimLine,
        xbee_line: SimLine,
        adxl362: Adxl362,
        vn_power: Callable[[bool], None],
        xbee_sleep_rq: Callable[[bool], None],
        battery_mv: int = 3900,
    ) -> None:
        self.kernel = kernel
        self._vn = HostEnd(vn100_line)
        self._xb = HostEnd(xbee_line)
        self._vn_line = vn100_line
        self._xb_line = xbee_line
        self._adxl = adxl362
        self._vn_power = vn_power
        self._xbee_sleep_rq = xbee_sleep_rq
        self._battery_mv = int(battery_mv)
        self._ready = SimCondition(kernel)
        self._powered = True
        self._t0_us = round(kernel.now * 1e6)
        #: bytes lost at a full receive buffer, per UART
        self.overruns = {"vn100": 0, "xbee": 0}
        #: bytes that arrived while the MCU napped (lost, see the module docstring)
        self.napped_bytes = {"vn100": 0, "xbee": 0}
        self._napping = False
        self._kept = {"vn100": 0, "xbee": 0}
        self.meter = StateMeter("mcu", "run", kernel.now)
        vn100_line.host_baud = VN100_BAUD
        xbee_line.host_baud = XBEE_BAUD
        vn100_line.host.on_data = lambda: self._received("vn100", vn100_line, VN100_RXBUF)
        xbee_line.host.on_data = lambda: self._received("xbee", xbee_line, XBEE_RXBUF)
        adxl362.advance(kernel.now)
        self._pin = adxl362.line_levels() & 1  # INT1's level now
        self.int1 = self._pin  # ... as the firmware last read it
        self._edge = False
        self._watch: Timer | None = None
        self._arm()

    # -- supply --------------------------------------------------------------------------
    def power_off(self) -> None:
        """Cut the board's supply: the firmware stops at its next blocking call (at once
        if it is waiting now); the pin watcher stops."""
        self._powered = False
        if self._watch is not None:
            self._watch.cancel()
            self._watch = None
        self._ready.notify_all()

    def _block(self, seconds: float) -> None:
        self.kernel.sleep(seconds)
        if not self._powered:
            raise PowerOff()

    def _block_for_input(self, seconds: float) -> None:
        self._ready.wait(seconds)
        if not self._powered:
            raise PowerOff()

    # -- clock (world time) --------------------------------------------------------------
    def ticks_ms(self) -> int:
        """The node clock: world milliseconds since power-on, wrapping at 2**30."""
        return ((round(self.kernel.now * 1e6) - self._t0_us) // 1000) & _CLOCK_MASK

    def sleep_ms(self, ms: int) -> None:
        if ms > 0:
            self._block(ms / 1000.0)

    def ticks_add(self, ticks: int, ms: int) -> int:
        """``ticks + ms`` on the node clock (MicroPython's ``time.ticks_add``)."""
        return (ticks + ms) & _CLOCK_MASK

    def ticks_diff(self, a: int, b: int) -> int:
        """``a - b`` on the node clock, right across a wrap (``time.ticks_diff``)."""
        return ((a - b + _CLOCK_HALF) & _CLOCK_MASK) - _CLOCK_HALF

    def nap(self, ms: int) -> None:
        """The MCU light-sleeps ``ms``: UART input meanwhile is lost; INT1 edges are kept
        (a GPIO wake source) for the next ``wait``."""
        if ms <= 0:
            return
        self.meter.set("light sleep", self.kernel.now)
        self._kept = {"vn100": len(self._vn_line.host.rx), "xbee": len(self._xb_line.host.rx)}
        self._napping = True
        try:
            self._block(ms / 1000.0)
        finally:
            self._napping = False
            self.meter.set("run", self.kernel.now)

    # -- waiting -------------------------------------------------------------------------
    def _mask(self) -> int:
        mask = 0
        if self._vn.available():
            mask |= READY_VN100
        if self._xb.available():
            mask |= READY_XBEE
        if self._edge:
            mask |= READY_INT1
        return mask

    def wait(self, ms: int) -> int:
        """Block up to ``ms`` for input: a mask of READY_VN100 | READY_XBEE | READY_INT1
        (level-triggered, as on the board: input left unread is reported again)."""
        mask = self._mask()
        if mask:
            self._block(BUSY_WAIT_S)
        elif ms > 0:
            self._block_for_input(ms / 1000.0)
            mask = self._mask()
        return mask

    def lightsleep(self, ms: int) -> int:
        """The MCU's light sleep: return when INT1 goes high or after ``ms``; INT1."""
        deadline = self.kernel.now + ms / 1000.0
        self.meter.set("light sleep", self.kernel.now)
        try:
            self._sleep_until(deadline)
        finally:
            self.meter.set("run", self.kernel.now)
        return self.int1

    def _sleep_until(self, deadline: float) -> None:
        while not self.int1:
            left = deadline - self.kernel.now
            if left <= 0:
                break
            if not self._edge:
                self._block_for_input(left)
            if self._edge:
                self.service_int1()

    # -- UARTs ---------------------------------------------------------------------------
    def _received(self, uart: str, line: SimLine, capacity: int) -> None:
        rx = line.host.rx
        if self._napping:
            kept = self._kept[uart]
            self.napped_bytes[uart] += len(rx) - kept
            del rx[kept:]
            return
        if len(rx) > capacity:
            self.overruns[uart] += len(rx) - capacity
            del rx[capacity:]
        self._ready.notify_all()

    def vn_read(self, buf: bytearray, n: int) -> int:
        return self._vn.read_into(buf, n)

    def vn_write(self, buf: bytearray, n: int) -> int:
        return self._vn.write(memoryview(buf)[:n])

    def xb_read(self, buf: bytearray, n: int) -> int:
        return self._xb.read_into(buf, n)

    def xb_write(self, buf: bytearray, n: int) -> int:
        return self._xb.write(memoryview(buf)[:n])

    def xb_baud(self, baud: int) -> None:
        """The XBee UART's speed (the radio's line is timed by it)."""
        self._xb_line.host_baud = int(baud)

    # -- pins ----------------------------------------------------------------------------
    def vn_power(self, on: bool) -> None:
        self._vn_power(bool(on))

    def xbee_sleep_rq(self, asserted: bool) -> None:
        self._xbee_sleep_rq(bool(asserted))

    def battery_mv(self) -> int:
        return self._battery_mv

    # -- ADXL362 (SPI + INT1) ------------------------------------------------------------
    def _arm(self) -> None:
        """Watch INT1 at the part's next sample (none while it does not measure)."""
        due = self._adxl.next_sample_t
        if self._watch is not None:
            if due is not None and self._watch.t == due:
                return
            self._watch.cancel()
            self._watch = None
        if due is not None and self._powered:
            self._watch = self.kernel.call_at(due, self._sample, ORDER["device"])

    def _sample(self) -> None:
        self._watch = None
        self._adxl.advance(self.kernel.now)
        self._look()
        self._arm()

    def _look(self) -> None:
        """An INT1 edge raises the flag ``wait`` reports (the RP2040's pin IRQ)."""
        level = self._adxl.line_levels() & 1
        if level != self._pin:
            self._pin = level
            self._edge = True
            self._ready.notify_all()

    def service_int1(self) -> int:
        """Take the edge flag and read INT1; its level."""
        self._edge = False
        self.int1 = self._pin
        return self.int1

    def refresh_int1(self) -> int:
        """INT1 now (after reconfiguring the part)."""
        return self.service_int1()

    def spi_transfer(self, mosi: bytearray, miso: bytearray, n: int) -> None:
        """One CS-low..CS-high transaction of ``n`` bytes; MISO into ``miso[:n]``."""
        miso[:n] = self._adxl.transfer(bytes(memoryview(mosi)[:n]), self.kernel.now)
        self._look()
        self._arm()
        self._block(n * 8 / SPI_HZ)


#: the name the firmware's ``hal`` module exports
Board = SimBoard
