"""ADXL362 driver: the node's motion switch and its pre-wake memory (hardware.md section 5).

Set-up follows the datasheet's motion-switch recipe (ADI example / CN-0274): soft reset,
activity and inactivity thresholds and times, ACT_INACT_CTL = loop | referenced | enabled,
AWAKE on INT1, then measurement.  In loop mode the AWAKE state clears after
``inactivity_s`` of stillness and is set again by the next movement above the activity
threshold; the firmware sleeps when INT1 falls and wakes when it rises.

AUTOSLEEP and WAKEUP are left clear on purpose: either drops the part to its ~6 Hz wake-up
rate while still, and then its FIFO would hold 6 Hz samples.  Measuring at the ODR all the
time (1.8 µA at 100 Hz against 270 nA, datasheet) keeps the FIFO in stream mode full of
the last ~1.7 s at 100 Hz, so on a wake the node sends what the wearer did from before
the interrupt until the VN-100 has booted (``read_fifo``).  TIME_ACT and TIME_INACT then
count ODR samples: the inactivity time is exact to 1/ODR, at most 65535 samples (655 s
at 100 Hz; longer settings are clamped).

ODR: the lowest rate that is a whole multiple of the node's sample rate and at least
twice it (``odr_for``), so each output sample averages a whole number (>= 2) of
accelerometer samples: 100 Hz for 20 Hz.  Range +-4 g (2 mg per code): the first second
of walking or a gesture stays inside it, where +-2 g would clip.
"""

from array import array

try:
    from micropython import const
except ImportError:
    def const(value):
        return value

_WRITE = const(0x0A)
_READ = const(0x0B)
_FIFO_READ = const(0x0D)
_DEVID_AD = const(0x00)
_FIFO_ENTRIES_L = const(0x0C)
_XDATA_L = const(0x0E)
_SOFT_RESET = const(0x1F)
_THRESH_ACT_L = const(0x20)
_ACT_INACT_CTL = const(0x27)
_FIFO_CTL = const(0x28)
_INTMAP1 = const(0x2A)
_FILTER_CTL = const(0x2C)
_POWER_CTL = const(0x2D)
_RESET_KEY = const(0x52)

_AWAKE = const(0x40)
_LOOP_REF_EN = const(0x3F)        # loop mode, INACT_REF, INACT_EN, ACT_REF, ACT_EN
_MEASURE = const(0x02)            # measurement at the ODR; no AUTOSLEEP, no WAKEUP
_FIFO_STREAM = const(0x02)        # stream mode, no temperature, AH = 0
#: FILTER_CTL: bits 7:6 = 01 (+-4 g), HALF_BW; the ODR code goes in bits 2:0.
_RANGE_4G_HALF_BW = const(0x50)
MG_PER_CODE = const(2)
#: FIFO entries (two bytes each, tagged with their axis in bits 15:14).
FIFO_ENTRIES = const(512)
#: complete x/y/z sets one read can return.
FIFO_SETS = const(170)
#: ODR codes 0..5 in tenths of a hertz.
ODR_X10 = (125, 250, 500, 1000, 2000, 4000)


def odr_for(rate_hz):
    """ODR code for a node sampling at ``rate_hz``: the lowest ODR that is a multiple of at
    least 2 of it (400 Hz when none is)."""
    for code in range(len(ODR_X10)):
        odr = ODR_X10[code]
        if odr % (10 * rate_hz) == 0 and odr >= 20 * rate_hz:
            return code
    return len(ODR_X10) - 1


class Adxl362:
    def __init__(self, board):
        self.board = board
        self._tx = bytearray(12)
        self._rx = bytearray(12)
        self.gravity_mg = [0, 0, 0]
        # FIFO reads: one transaction of the 0x0D command and up to every entry.
        self._fifo_tx = bytearray(1 + 2 * FIFO_ENTRIES)
        self._fifo_tx[0] = _FIFO_READ
        self._fifo_rx = bytearray(1 + 2 * FIFO_ENTRIES)
        self._part = array("h", [0, 0])     # x, y of a set whose z is still in the FIFO
        self._have = 0                      # 0: expecting x, 1: have x, 2: have x and y
        self.odr_x10 = ODR_X10[odr_for(20)]
        self.set_period_us = 10000000 // self.odr_x10
        self.fifo_t0_ms = 0
        self.fifo_t1_ms = 0
        self.fifo_lost = 0

    def _write(self, addr, values):
        tx = self._tx
        tx[0] = _WRITE
        tx[1] = addr
        for i in range(len(values)):
            tx[2 + i] = values[i] & 0xFF
        self.board.spi_transfer(tx, self._rx, 2 + len(values))

    def read(self, addr, n):
        """``n`` registers from ``addr`` into the receive buffer (from offset 2)."""
        tx = self._tx
        tx[0] = _READ
        tx[1] = addr
        for i in range(n):
            tx[2 + i] = 0
        self.board.spi_transfer(tx, self._rx, 2 + n)
        return self._rx

    def identify(self):
        ids = self.read(_DEVID_AD, 3)
        return ids[2] == 0xAD and ids[4] == 0xF2

    def setup(self, activity_mg, inactivity_mg, inactivity_s, rate_hz=20):
        """Soft reset and configure switch and FIFO; returns False if the part is absent."""
        self._write(_SOFT_RESET, (_RESET_KEY,))
        self.board.sleep_ms(1)            # 0.5 ms after a soft reset (datasheet)
        if not self.identify():
            return False
        code = odr_for(rate_hz)
        self.odr_x10 = ODR_X10[code]
        self.set_period_us = 10000000 // self.odr_x10
        act = max(0, min(2047, activity_mg // MG_PER_CODE))
        inact = max(0, min(2047, inactivity_mg // MG_PER_CODE))
        time_inact = max(1, min(0xFFFF, inactivity_s * self.odr_x10 // 10))
        self._write(_FILTER_CTL, (_RANGE_4G_HALF_BW | code,))
        # THRESH_ACT L/H, TIME_ACT (1 sample), THRESH_INACT L/H, TIME_INACT L/H
        self._write(_THRESH_ACT_L, (act & 0xFF, act >> 8, 1, inact & 0xFF, inact >> 8,
                                    time_inact & 0xFF, time_inact >> 8))
        self._write(_ACT_INACT_CTL, (_LOOP_REF_EN,))
        self._write(_FIFO_CTL, (_FIFO_STREAM,))
        self._write(_INTMAP1, (_AWAKE,))
        self._write(_POWER_CTL, (_MEASURE,))
        self._have = 0
        return True

    def read_gravity(self, out):
        """Gravity in milli-g in the VN-100 body axes into ``out`` (3 ints).

        The ADXL362 sits turned 180 degrees about x from the VN-100 (x forward, y left,
        z up), so VN-100 body = (x, -y, -z).
        """
        raw = self.read(_XDATA_L, 6)
        for i in range(3):
            value = raw[2 + 2 * i] | (raw[3 + 2 * i] << 8)
            if value & 0x8000:
                value -= 0x10000
            value *= MG_PER_CODE
            out[i] = value if i == 0 else -value
        return out

    def read_fifo(self, out):
        """Every complete x/y/z set now in the FIFO into ``out``, oldest first; the count.

        ``out`` (an ``array('h')`` of ``3 * FIFO_SETS``) gets milli-g in the VN-100 body
        axes, as ``read_gravity``.  When the newest set returned was taken: after
        ``fifo_t0_ms`` minus one ODR period and no later than ``fifo_t1_ms`` (node clock,
        ms), the moments the transaction that fixed the FIFO's contents was started and
        answered: the FIFO_ENTRIES read, or for a full FIFO the FIFO read itself (stream
        mode replaces the oldest entries in between).  Entries are aligned on their axis
        tags: a head that is not an x entry (stream mode after an overflow) is skipped,
        counted in ``fifo_lost``; an x (and y) whose set is not complete yet is kept for
        the next read.  Allocates nothing.
        """
        board = self.board
        self.fifo_t0_ms = board.ticks_ms()
        rx = self.read(_FIFO_ENTRIES_L, 2)
        entries = (rx[2] | (rx[3] << 8)) & 0x3FF
        self.fifo_t1_ms = board.ticks_ms()
        if entries > FIFO_ENTRIES:
            entries = FIFO_ENTRIES
        if entries == 0:
            return 0
        buf = self._fifo_rx
        full = entries >= FIFO_ENTRIES - 2
        if full:
            self.fifo_t0_ms = board.ticks_ms()
        board.spi_transfer(self._fifo_tx, buf, 1 + 2 * entries)
        if full:
            self.fifo_t1_ms = board.ticks_ms()
        part = self._part
        have = self._have
        n = 0
        for i in range(entries):
            word = buf[1 + 2 * i] | (buf[2 + 2 * i] << 8)
            axis = word >> 14
            value = word & 0x3FFF
            if value & 0x2000:
                value -= 0x4000
            value *= MG_PER_CODE
            if axis == have and axis < 2:
                part[axis] = value
                have += 1
            elif axis == 2 and have == 2 and n < FIFO_SETS:
                base = 3 * n
                out[base] = part[0]
                out[base + 1] = -part[1]
                out[base + 2] = -value
                n += 1
                have = 0
            else:
                self.fifo_lost += 1
                if axis == 0:               # a new set starts: keep its x
                    part[0] = value
                    have = 1
                else:
                    have = 0
        self._have = have
        return n
