"""ADXL362 low-power accelerometer, register-level, behind a byte-level SPI server.

The sensor node uses the ADXL362 as a motion switch: while the VN-100 is powered off, the
ADXL362 watches for activity at ~6 Hz and raises its AWAKE state on INT1 (hardware.md §5).
This module models the part at the register level (:class:`Adxl362`, pure, driven by world
time) and serves it on a unix socket (:class:`Adxl362Emulator`) so the firmware's unix HAL
can reach it with the same SPI transactions it sends on a board.

SPI (ADXL362 datasheet Rev D; ADI no-OS ``adxl362.h``): within one CS-low..CS-high
transaction the host sends ``0x0A addr data…`` (write), ``0x0B addr …`` (read; the device
clocks out ``reg[addr]``, ``reg[addr+1]``… while the host sends filler) or ``0x0D …`` (FIFO
read, two bytes per entry, little-endian).  The first command/address bytes clock out 0x00.

Socket framing (this project's, documented in docs/architecture.md)
-------------------------------------------------------------------
One byte names each message; multi-byte integers are little-endian.

============================  ===========================================================
host → device                 device → host
============================  ===========================================================
``'T' n:u16 mosi[n]``         ``'T' miso[n]`` — one whole transaction: CS low, n bytes
                              clocked full duplex, CS high
``'L'``                       ``'L' lines`` — current pin levels
``'N' on:u8``                 ``'N' on`` — subscribe (1) / unsubscribe (0) to edges; while
                              subscribed the device also sends ``'E' lines`` whenever a
                              level changes, only ever between replies
============================  ===========================================================

``lines`` bit0 = INT1 level, bit1 = INT2 level (electrical: with INT_LOW set in INTMAPx an
active interrupt reads 0).  A byte that starts no message is skipped and counted in
``framing_errors``.  A MicroPython unix HAL connects with
``s.connect(struct.pack('H', socket.AF_UNIX) + path + b'\\0')`` and can wait for INT1 by
polling the socket for an ``'E'`` message (a light sleep on the pin).

Modelled: ID registers; 8- and 12-bit data from ``sim.person.accel_g(t, location)`` with the
part's noise, range (±2/4/8 g) and 12-bit clipping; STATUS (DATA_RDY, FIFO bits, ACT, INACT,
AWAKE; reading it clears ACT/INACT); activity/inactivity per THRESH_ACT/TIME_ACT and
THRESH_INACT/TIME_INACT in absolute and referenced modes; default, linked and loop modes;
wake-up mode (~6 Hz) and autosleep; INTMAP1/2 onto INT1/INT2 with INT_LOW; the FIFO (off,
oldest-saved, stream; triggered mode behaves as stream); soft reset (0x52 to 0x1F).
Not modelled: self test, external clock/trigger, the FIFO's temperature tagging of partial
sets, and analog filtering (HALF_BW) beyond the noise level.

Times TIME_ACT and TIME_INACT are counted in samples at the rate in force (ODR, or ~6 Hz in
wake-up mode) [S datasheet; the exact wake-up rate is "approximately 6 Hz"].  In wake-up
mode (WAKEUP set, or AUTOSLEEP while inactive) the activity timer is not available: one
sample above THRESH_ACT is activity, whatever TIME_ACT says [U: from memory of the
datasheet's "Wake-Up Mode" section].  Linked mode waits for the host to read STATUS before
it looks for the next event; loop mode does not [U: from memory of the datasheet's "Linked
Mode"/"Loop Mode" sections].

FIFO (datasheet "FIFO"; ADI EngineerZone "ADXL362 FIFO advantages"): 512 two-byte entries
at the rate in force, each tagged with its axis in bits 15:14 (00 x, 01 y, 10 z, 11
temperature), bits 13:12 the sign extension of the 12-bit value.  Stream mode always holds
the newest 512 entries, dropping the oldest entry by entry, so once it has overflowed its
head need not be an x entry (512 is not a multiple of 3): a reader aligns on the tags
[U: the datasheet does not say whether whole sets are dropped].  Oldest-saved mode stops
taking entries when full.  Both set FIFO_OVERRUN on a lost entry.

While detection or the FIFO uses every sample, samples are computed a block of the part's
own sample times at a time (``accel_g_at(times)`` when the person offers it, else
``accel_g(t)`` per sample) with the noise drawn for the whole block, so a 100 Hz FIFO costs
the rig little more than the 12.5 Hz motion switch did.
"""

from __future__ import annotations

import collections
import os
import select
import socket
import struct
import tempfile
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from actimap.tools.emulators.energy import StateMeter
from actimap.tools.emulators.sim import Simulation

#: register addresses (datasheet Table "Register Summary").
DEVID_AD, DEVID_MST, PARTID, REVID = 0x00, 0x01, 0x02, 0x03
XDATA, YDATA, ZDATA, STATUS = 0x08, 0x09, 0x0A, 0x0B
FIFO_ENTRIES_L, FIFO_ENTRIES_H = 0x0C, 0x0D
XDATA_L, TEMP_L, TEMP_H = 0x0E, 0x14, 0x15
SOFT_RESET = 0x1F
THRESH_ACT_L, THRESH_ACT_H, TIME_ACT = 0x20, 0x21, 0x22
THRESH_INACT_L, THRESH_INACT_H, TIME_INACT_L, TIME_INACT_H = 0x23, 0x24, 0x25, 0x26
ACT_INACT_CTL, FIFO_CTL, FIFO_SAMPLES = 0x27, 0x28, 0x29
INTMAP1, INTMAP2, FILTER_CTL, POWER_CTL, SELF_TEST = 0x2A, 0x2B, 0x2C, 0x2D, 0x2E

CMD_WRITE, CMD_READ, CMD_FIFO = 0x0A, 0x0B, 0x0D
SOFT_RESET_KEY = 0x52

#: STATUS / INTMAP bits.
DATA_RDY, FIFO_RDY, FIFO_WATERMARK, FIFO_OVERRUN = 0x01, 0x02, 0x04, 0x08
ACT, INACT, AWAKE, INT_LOW = 0x10, 0x20, 0x40, 0x80

#: ACT_INACT_CTL bits.
ACT_EN, ACT_REF, INACT_EN, INACT_REF = 0x01, 0x02, 0x04, 0x08
LINKLOOP_LINKED, LINKLOOP_LOOP = 1, 3

#: POWER_CTL bits.
MEASURE_ON, AUTOSLEEP, WAKEUP = 0x02, 0x04, 0x08

ODR_HZ = (12.5, 25.0, 50.0, 100.0, 200.0, 400.0, 400.0, 400.0)
WAKEUP_RATE_HZ = 6.0
FIFO_CAPACITY = 512
#: r/w register window; everything below it is read-only, SOFT_RESET is write-only.
WRITABLE = range(THRESH_ACT_L, SELF_TEST + 1)

#: datasheet "Register Summary" reset values (all others 0).
RESET_VALUES = {
    DEVID_AD: 0xAD,
    DEVID_MST: 0x1D,
    PARTID: 0xF2,
    REVID: 0x02,
    STATUS: AWAKE,
    FIFO_SAMPLES: 0x80,
    FILTER_CTL: 0x13,
}

#: temperature output: ~0.065 °C/LSB; the 25 °C code is a typical bias [U].
TEMP_BIAS_LSB, TEMP_SCALE_C_PER_LSB = 350, 0.065
#: output noise (g rms) at the normal noise setting, ~550 µg/√Hz over ODR/4 bandwidth.
NOISE_G_RMS = 0.0025
#: world seconds of sample times computed at once while samples are taken one by one.
BLOCK_S = 1.0


class Adxl362:
    """The register file and detection logic, advanced in world time (no I/O).

    ``accel_g(t)`` gives the true acceleration (g, sensor axes) at world time ``t``;
    ``accel_g_at(times)``, if given, the same for an array of times as an (n, 3) array (one
    call per block of samples).  ``advance(t)`` runs the part's sampling up to ``t``;
    ``transfer(mosi, t)`` performs one SPI transaction at ``t`` and returns the MISO bytes.
    """

    def __init__(
        self,
        accel_g: Callable[[float], Any],
        seed: int = 0,
        temperature_c: float = 25.0,
        accel_g_at: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self._accel_g = accel_g
        self._accel_g_at = accel_g_at
        self._rng = np.random.default_rng(seed)
        self.temperature_c = temperature_c
        self.samples_taken = 0
        #: time in each POWER_CTL mode (tools.emulators.energy)
        self.meter = StateMeter("adxl362", "standby")
        self._reset(0.0)

    # -- state -------------------------------------------------------------------------
    def _reset(self, t):
        self.regs = bytearray(0x40)
        for addr, value in RESET_VALUES.items():
            self.regs[addr] = value
        self.awake = True
        self.sample = (0, 0, 0)
        self.fifo = collections.deque(maxlen=FIFO_CAPACITY)
        self._fifo_low_byte = None
        self._next_sample_t = None
        self._block = None  # (first sample time, period, lsb, codes) ahead of sampling
        self._restart_detection()
        self._last_t = t
        self._metered(t)

    def _metered(self, t):
        power = self.regs[POWER_CTL]
        mode = "standby" if not self.measuring else "wake-up" if power & WAKEUP else "measure"
        self.meter.set(mode, t)

    def _restart_detection(self):
        self._act_count = self._inact_count = 0
        self._act_ref = self._inact_ref = None

    @property
    def next_sample_t(self) -> float | None:
        """World time of the part's next sample, None while it does not measure: the only
        moments INT1/INT2 can change by themselves (a register write aside), so a board in
        simulated time watches its pins there instead of polling."""
        return self._next_sample_t

    @property
    def measuring(self) -> bool:
        return self.regs[POWER_CTL] & 0x03 == MEASURE_ON

    @property
    def link_mode(self) -> int:
        """0 default, 1 linked, 3 loop (bits 5:4 of ACT_INACT_CTL; 0b10 acts as default)."""
        mode = (self.regs[ACT_INACT_CTL] >> 4) & 0x03
        return mode if mode in (LINKLOOP_LINKED, LINKLOOP_LOOP) else 0

    @property
    def sample_rate_hz(self) -> float:
        power = self.regs[POWER_CTL]
        if power & WAKEUP:
            return WAKEUP_RATE_HZ
        if power & AUTOSLEEP and self.link_mode and not self.awake:
            return WAKEUP_RATE_HZ
        return ODR_HZ[self.regs[FILTER_CTL] & 0x07]

    @property
    def lsb_g(self) -> float:
        """g per 12-bit code: 1, 2 or 4 mg at ±2, ±4, ±8 g."""
        return (0.001, 0.002, 0.004, 0.004)[self.regs[FILTER_CTL] >> 6]

    def _status(self):
        status = self.regs[STATUS] & (DATA_RDY | FIFO_OVERRUN | ACT | INACT)
        if self.fifo:
            status |= FIFO_RDY
        watermark = self.regs[FIFO_SAMPLES] | ((self.regs[FIFO_CTL] & 0x08) << 5)
        if self.fifo and len(self.fifo) >= watermark:
            status |= FIFO_WATERMARK
        if self.awake or not self.link_mode:
            status |= AWAKE
        return status

    def line_levels(self) -> int:
        """Pin levels: bit0 INT1, bit1 INT2 (INT_LOW inverts the active level)."""
        status = self._status()
        levels = 0
        for bit, mapping in ((1, self.regs[INTMAP1]), (2, self.regs[INTMAP2])):
            active = bool(status & mapping & 0x7F)
            if active != bool(mapping & INT_LOW):
                levels |= bit
        return levels

    # -- sampling ----------------------------------------------------------------------
    def _detecting(self):
        return bool(self.regs[ACT_INACT_CTL] & (ACT_EN | INACT_EN)) or self.regs[FIFO_CTL] & 3

    def advance(self, t: float) -> None:
        """Take every sample due up to world time ``t``.

        Samples matter one by one only while detection or the FIFO uses them; otherwise
        only the latest is computed, which is all the data registers can show.
        """
        if t < self._last_t:
            t = self._last_t
        self._last_t = t
        if not self.measuring:
            self._next_sample_t = None
            return
        if self._next_sample_t is None:
            self._next_sample_t = t + 1.0 / self.sample_rate_hz
            return
        if not self._detecting():
            period = 1.0 / self.sample_rate_hz
            if self._next_sample_t <= t:
                due = int((t - self._next_sample_t) / period)
                self._next_sample_t += due * period
                self._take_sample(self._next_sample_t)
                self._next_sample_t += period
            return
        while self._next_sample_t <= t:
            first = self._next_sample_t
            period = 1.0 / self.sample_rate_hz
            run = self._run_codes(first, period, int((t - first) / period) + 1)
            taken = self._take_run(run)
            self._next_sample_t = first + (taken - 1) * period + 1.0 / self.sample_rate_hz

    def _take_sample(self, t):
        self._take_run(self._codes([self._accel_g(t)]))

    def _codes(self, g_rows):
        """True accelerations (g) -> noisy 12-bit codes in the range in force, as tuples."""
        noisy = np.asarray(g_rows, dtype=float) + self._rng.normal(
            0.0, NOISE_G_RMS, (len(g_rows), 3)
        )
        codes = np.clip(np.rint(noisy / self.lsb_g), -2048, 2047).astype(int)
        return [tuple(row) for row in codes.tolist()]

    def _run_codes(self, t, period, k):
        """The codes of up to ``k`` samples from ``t``, ``period`` apart, from a block of the
        part's sample times (``BLOCK_S`` long, or ``k`` samples if more).

        A block is recomputed when a register write may have changed the range or rate,
        or ``t`` is not in it; a run never reaches past its block.
        """
        block = self._block
        if block is not None and block[1] == period:
            i = int(round((t - block[0]) / period))
            if 0 <= i < len(block[2]) and abs(block[0] + i * period - t) < 1e-6:
                return block[2][i : i + k]
        times = t + period * np.arange(max(k, int(round(BLOCK_S / period))))
        if self._accel_g_at is not None:
            rows = self._accel_g_at(times)
        else:
            rows = [self._accel_g(float(ti)) for ti in times]
        self._block = (t, period, self._codes(rows))
        return self._block[2][:k]

    def _take_run(self, run):
        """Take consecutive samples; returns how many.  A run ends early after an event
        that changed AWAKE, since with AUTOSLEEP that changes the rate of the next one."""
        taken = self._detect_run(run)
        self._push_fifo(run if taken == len(run) else run[:taken])
        self.sample = run[taken - 1]
        self.samples_taken += taken
        self.regs[STATUS] |= DATA_RDY
        return taken

    def _temperature_code(self):
        return int(round(TEMP_BIAS_LSB + (self.temperature_c - 25.0) / TEMP_SCALE_C_PER_LSB))

    # -- activity / inactivity -----------------------------------------------------------
    def _thresholds(self):
        r = self.regs
        thresh_act = (r[THRESH_ACT_L] | r[THRESH_ACT_H] << 8) & 0x7FF
        thresh_inact = (r[THRESH_INACT_L] | r[THRESH_INACT_H] << 8) & 0x7FF
        time_act = max(1, r[TIME_ACT])
        time_inact = max(1, r[TIME_INACT_L] | r[TIME_INACT_H] << 8)
        return thresh_act, time_act, thresh_inact, time_inact

    def _detect_run(self, run):
        """Activity / inactivity detection over consecutive samples (see the module notes);
        returns how many were looked at: all, or up to the first that changed AWAKE."""
        ctl = self.regs[ACT_INACT_CTL]
        if not ctl & (ACT_EN | INACT_EN):
            return len(run)
        mode = self.link_mode
        thresh_act, time_act, thresh_inact, time_inact = self._thresholds()
        if self.sample_rate_hz == WAKEUP_RATE_HZ:
            time_act = 1  # wake-up mode has no activity timer
        act_ref = ctl & ACT_REF
        inact_ref = ctl & INACT_REF
        for i, sample in enumerate(run):
            if mode == LINKLOOP_LINKED and self.regs[STATUS] & (ACT | INACT):
                continue  # linked mode: the last event has not been acknowledged yet
            awake = self.awake
            x, y, z = sample
            if ctl & ACT_EN and (not mode or not awake):
                if act_ref:
                    ref = self._act_ref
                    if ref is None:
                        self._act_ref = sample  # the first sample once detection is engaged
                        moved = False
                    else:
                        moved = (
                            abs(x - ref[0]) > thresh_act
                            or abs(y - ref[1]) > thresh_act
                            or abs(z - ref[2]) > thresh_act
                        )
                else:
                    moved = abs(x) > thresh_act or abs(y) > thresh_act or abs(z) > thresh_act
                if moved:
                    self._act_count += 1
                    if self._act_count >= time_act:
                        self._event(ACT, INACT, awake=True)
                else:
                    self._act_count = 0
            if ctl & INACT_EN and (not mode or awake):
                if inact_ref:
                    ref = self._inact_ref
                    if ref is None or (
                        abs(x - ref[0]) > thresh_inact
                        or abs(y - ref[1]) > thresh_inact
                        or abs(z - ref[2]) > thresh_inact
                    ):
                        self._inact_ref = sample  # moved: the still period restarts here
                        still = False
                    else:
                        still = True
                else:
                    still = (
                        abs(x) < thresh_inact and abs(y) < thresh_inact and abs(z) < thresh_inact
                    )
                if still:
                    self._inact_count += 1
                    if self._inact_count >= time_inact:
                        self._event(INACT, ACT, awake=False)
                else:
                    self._inact_count = 0
            if self.awake != awake:
                return i + 1
        return len(run)

    def _event(self, bit, other, awake):
        mode = self.link_mode
        self.regs[STATUS] |= bit
        if mode == LINKLOOP_LOOP:
            self.regs[STATUS] &= ~other & 0xFF
        if mode:
            self.awake = awake
        self._restart_detection()

    # -- FIFO ----------------------------------------------------------------------------
    def _push_fifo(self, run):
        """Entries of consecutive samples into the FIFO (a deque of at most 512: stream mode
        keeps the newest; oldest-saved takes what fits)."""
        fifo_mode = self.regs[FIFO_CTL] & 0x03
        if not fifo_mode:
            return
        entries = []
        temp = 0xC000 | (self._temperature_code() & 0x3FFF) if self.regs[FIFO_CTL] & 0x04 else None
        for x, y, z in run:
            entries += (x & 0x3FFF, 0x4000 | (y & 0x3FFF), 0x8000 | (z & 0x3FFF))
            if temp is not None:
                entries.append(temp)
        room = FIFO_CAPACITY - len(self.fifo)
        if len(entries) > room:
            self.regs[STATUS] |= FIFO_OVERRUN
            if fifo_mode == 1:
                entries = entries[:room]  # oldest saved: new data is dropped
        self.fifo.extend(entries)

    def _fifo_read(self, n):
        """``n`` bytes of FIFO read: entries low byte first, popped once both bytes went out
        (an entry half read stays for the next transaction); zeros once it is empty."""
        out = bytearray(n)
        fifo = self.fifo
        i = 0
        if n and self._fifo_low_byte is not None:
            out[0] = self._fifo_low_byte >> 8
            self._fifo_low_byte = None
            fifo.popleft()
            i = 1
        take = min((n - i) // 2, len(fifo))
        struct.pack_into("<%dH" % take, out, i, *[fifo.popleft() for _ in range(take)])
        i += 2 * take
        if i < n and fifo:
            self._fifo_low_byte = fifo[0]
            out[i] = fifo[0] & 0xFF
        if not fifo:
            self.regs[STATUS] &= ~FIFO_OVERRUN & 0xFF
        return out

    # -- registers -----------------------------------------------------------------------
    def _read_register(self, addr, snapshot):
        x, y, z = snapshot
        if addr in (XDATA, YDATA, ZDATA):
            self.regs[STATUS] &= ~DATA_RDY & 0xFF
            return ((x, y, z)[addr - XDATA] >> 4) & 0xFF
        if addr == STATUS:
            status = self._status()
            self.regs[STATUS] &= ~(ACT | INACT) & 0xFF
            return status
        if addr in (FIFO_ENTRIES_L, FIFO_ENTRIES_H):
            count = len(self.fifo)
            return count & 0xFF if addr == FIFO_ENTRIES_L else count >> 8
        if XDATA_L <= addr <= TEMP_H:
            self.regs[STATUS] &= ~DATA_RDY & 0xFF
            index = (addr - XDATA_L) // 2
            value = (x, y, z, self._temperature_code())[index] & 0xFFFF
            return value & 0xFF if addr % 2 == 0 else value >> 8
        if addr == SOFT_RESET or addr >= len(self.regs):
            return 0
        return self.regs[addr]

    def _write_register(self, addr, value, t):
        self._block = None  # range or rate may change: recompute ahead
        if addr == SOFT_RESET:
            if value == SOFT_RESET_KEY:
                self._reset(t)
            return
        if addr not in WRITABLE:
            return
        before = self.regs[addr]
        self.regs[addr] = value
        if addr == POWER_CTL:
            self._metered(t)
        if addr == ACT_INACT_CTL and value != before:
            self._restart_detection()
            if not self.link_mode:
                self.awake = True
        elif addr == POWER_CTL and (value ^ before) & 0x03:
            self._next_sample_t = None
            self._restart_detection()
            self.advance(t)
        elif addr == FIFO_CTL and not value & 0x03:
            self.fifo.clear()
            self._fifo_low_byte = None

    def transfer(self, mosi: bytes, t: float) -> bytes:
        """One CS-low..CS-high SPI transaction at world time ``t``; returns MISO bytes."""
        self.advance(t)
        miso = bytearray(len(mosi))
        if not mosi:
            return bytes(miso)
        command = mosi[0]
        if command == CMD_FIFO:
            miso[1:] = self._fifo_read(len(mosi) - 1)
            return bytes(miso)
        if command not in (CMD_READ, CMD_WRITE) or len(mosi) < 2:
            return bytes(miso)  # unknown command: the part ignores it, MISO stays low
        addr = mosi[1]
        snapshot = self.sample  # multi-byte reads are coherent: one sample per transaction
        for i in range(2, len(mosi)):
            reg = (addr + i - 2) & 0xFF
            if command == CMD_READ:
                miso[i] = self._read_register(reg, snapshot)
            else:
                self._write_register(reg, mosi[i], t)
        return bytes(miso)


def worn_by(person: Any, location: str, seed: int = 0) -> Adxl362:
    """The :class:`Adxl362` of the node at ``location`` on ``person`` (sampling
    ``person.accel_g``, in blocks through ``accel_g_at`` where the person has it): the core
    both the socket server below and the simulated-time board (``tools.simtime.board``)
    drive."""
    at = getattr(person, "accel_g_at", None)
    return Adxl362(
        lambda t: person.accel_g(t, location),
        seed=seed,
        accel_g_at=None if at is None else (lambda times: at(times, location)),
    )


class Adxl362Emulator:
    """Serves one :class:`Adxl362` on a unix socket, one client at a time.

    ``Adxl362Emulator(sim, location, socket_path=None, seed=0)``; ``.endpoint`` is the
    socket path the firmware's unix HAL connects to.  The part samples
    ``sim.person.accel_g(t, location)`` at world time from ``sim.clock``.
    """

    #: wall seconds between sampling passes while idle (for edge notifications).
    POLL_WALL_S = 0.005

    def __init__(
        self, sim: Simulation, location: str, socket_path: str | None = None, seed: int = 0
    ) -> None:
        self.sim = sim
        self.location = location
        self.device = worn_by(sim.person, location, seed)
        self._tmpdir: str | None = None
        if socket_path is None:
            self._tmpdir = tempfile.mkdtemp(prefix="adxl362-")
            socket_path = os.path.join(self._tmpdir, "spi.sock")
        self.endpoint = socket_path
        self.framing_errors = 0
        self.transactions = 0
        self._listener: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._running = False

    def start(self) -> Adxl362Emulator:
        if os.path.exists(self.endpoint):
            os.unlink(self.endpoint)
        self._listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._listener.bind(self.endpoint)
        self._listener.listen(1)
        self._running = True
        self._thread = threading.Thread(target=self._serve, name="adxl362", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running = False
        if self._thread:
            self._thread.join(timeout=2)
        if self._listener:
            self._listener.close()
        for path in (self.endpoint,):
            if os.path.exists(path):
                os.unlink(path)
        if self._tmpdir:
            os.rmdir(self._tmpdir)
            self._tmpdir = None

    def __enter__(self) -> Adxl362Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _serve(self):
        client = None
        inbox = bytearray()
        subscribed = False
        last_lines = None
        while self._running:
            watch = [client] if client else [self._listener]
            try:
                ready, _, _ = select.select(watch, [], [], self.POLL_WALL_S)
            except (OSError, ValueError):
                break
            now = self.sim.clock.now()
            self.device.advance(now)
            if client is None:
                if ready:
                    client, _ = self._listener.accept()
                    inbox.clear()
                    subscribed, last_lines = False, None
                continue
            try:
                if ready:
                    data = client.recv(4096)
                    if not data:
                        raise ConnectionResetError
                    inbox += data
                    subscribed = self._handle(client, inbox, subscribed)
                lines = self.device.line_levels()
                if subscribed and lines != last_lines:
                    client.sendall(bytes((ord("E"), lines)))
                last_lines = lines
            except OSError:
                client.close()
                client = None
        if client:
            client.close()

    def _handle(self, client, inbox, subscribed):
        """Answer every complete message in ``inbox``; returns the subscription state."""
        while inbox:
            kind = inbox[0]
            if kind == ord("T"):
                if len(inbox) < 3:
                    break
                (length,) = struct.unpack_from("<H", inbox, 1)
                if len(inbox) < 3 + length:
                    break
                mosi = bytes(inbox[3 : 3 + length])
                del inbox[: 3 + length]
                miso = self.device.transfer(mosi, self.sim.clock.now())
                self.transactions += 1
                client.sendall(b"T" + miso)
            elif kind == ord("L"):
                del inbox[:1]
                client.sendall(bytes((ord("L"), self.device.line_levels())))
            elif kind == ord("N"):
                if len(inbox) < 2:
                    break
                subscribed = bool(inbox[1])
                del inbox[:2]
                client.sendall(bytes((ord("N"), int(subscribed))))
            else:
                del inbox[:1]
                self.framing_errors += 1
        return subscribed
