"""The sensor node: sample path and power state machine (docs/firmware.md).

ACTIVE   VN-100 on at ``rate_hz``; every sample goes into a batch of
         ``samples_for_payload(NP)`` samples -> motion payload -> TX16 frame -> XBee UART.
         A node status every ``heartbeat_s``.  When the ADXL362's AWAKE (INT1) falls —
         ``inactivity_s`` of stillness below ``inactivity_threshold_mg`` — go to SLEEP.
SLEEP    Status (power_state sleep, last attitude, gravity) sent and acknowledged, VN-100
         supply off, XBee pin-dozing, MCU in light sleep waiting on INT1.  Every
         ``heartbeat_s`` the radio wakes for one status (battery, ADXL362 gravity).
WAKING   INT1 rose (movement above ``activity_threshold_mg``): radio awake, VN-100 on,
         status.  The ADXL362 has kept its FIFO in stream mode at 100 Hz all along, so the
         node reads it back and sends accelerometer-only batches (kind 4) from
         ``_PRE_ROLL_MS`` before the interrupt, averaged onto the node's sample grid, and
         keeps draining it every batch period while the VN-100 boots; the first VN-100
         sample ends WAKING (the accelerometer stream stops less than one sample period
         before it): ACTIVE again, status with ``wake_latency_ms`` (motion interrupt ->
         first VN-100 sample, world ms); the VN-100 is re-initialised (bounded retries,
         power cycles).

Duty cycling while ACTIVE (docs/power.md): with ``radio_duty`` the XBee dozes between
batches — each ``send`` wakes it, and ``step`` puts it back once every frame has its TX
status (``xbee_drv.rest``); a host message for the node is held by the coordinator until
the radio polls on that wake (docs/protocol.md §2).  With ``mcu_nap`` the MCU then
light-sleeps until ``_NAP_GUARD_MS`` before the next VN-100 sample is due (the UARTs
receive nothing meanwhile on the RP2040), so it is awake for the sample's bytes.

Everything in ``step()`` while ACTIVE allocates nothing (tests run 1,000+ samples under
``micropython.heap_lock()``), nor does the FIFO path of a wake (``_fifo_begin``,
``_listen``, ``_fifo_end``); state changes and set-up may allocate.  All times are the
board's clock: world time on the emulated rig.
"""

from array import array

from protocol import motion
import adxl362_drv
import hal
import vn100_drv
import xbee_drv

try:
    from micropython import const
except ImportError:
    def const(value):
        return value

ACTIVE = motion.POWER_ACTIVE
SLEEP = motion.POWER_SLEEP
WAKING = motion.POWER_WAKING

_CLOCK_HALF = const(0x20000000)
_CLOCK_MASK = const(0x3FFFFFFF)
_VN_SILENT_MS = const(3000)          # this long without a sample -> recover the VN-100
_VN_POWER_CYCLES = const(3)          # bounded recovery; then wait ``retry_s`` and try again
_VN_RETRY_S = const(30)
#: a wake's accelerometer stream starts this long before the motion interrupt: a slow
#: onset (getting up) can take several hundred ms to cross the activity threshold.
_PRE_ROLL_MS = const(1000)
#: a VN-100 with saved settings streams within this long of power-up (vn100_drv's listen).
_LISTEN_MS = const(1500)
#: the MCU wakes from a nap this long before the next sample is due: a $VNYMR sentence
#: (~120 bytes) takes 10.4 ms at 115200 baud and must find the UART clocked
_NAP_GUARD_MS = const(14)

DEFAULTS = {
    "node_id": 1, "location": "waist", "rate_hz": 20, "inactivity_s": 60,
    "activity_threshold_mg": 150, "inactivity_threshold_mg": 100, "heartbeat_s": 10,
    "dest16": 0, "boot_timeout_ms": 3000, "radio_duty": 1, "mcu_nap": 1, "batch_frames": 1,
}


def diff(a, b):
    """a - b on the node clock (wraps at 2**30)."""
    return ((a - b + _CLOCK_HALF) & _CLOCK_MASK) - _CLOCK_HALF


def _mean(total, n):
    """``total / n`` rounded half away from zero, in integers (no float under heap_lock)."""
    if total >= 0:
        return (2 * total + n) // (2 * n)
    return -((n - 2 * total) // (2 * n))


def load_config(path="node_config.json"):
    import json
    config = dict(DEFAULTS)
    try:
        with open(path) as f:
            config.update(json.load(f))
    except OSError:
        pass
    return config


class Node:
    def __init__(self, board, config):
        self.board = board
        self.config = config
        self.node_id = int(config["node_id"])
        self.location = motion.LOCATIONS.index(config["location"])
        self.vn = vn100_drv.Vn100(board)
        self.adxl = adxl362_drv.Adxl362(board)
        self.radio = xbee_drv.XBee(board, self.node_id, int(config.get("dest16", 0)))
        self.status = motion.NodeStatus(node_id=self.node_id, location=self.location)
        self.payload = bytearray(motion.MAX_RF_PAYLOAD)
        self.per_batch = 3
        self.batch = array("h", [0] * (12 * 3))
        self.k = 0
        self.batch_t = 0
        self.seq = 0
        self.state = ACTIVE
        self.samples = 0
        self.batches = 0
        self.sleeps = 0
        self.wakes = 0
        self.vn_failures = 0
        self.last_sample_t = 0
        self.next_heartbeat = 0
        self.wake_t = 0
        self.gravity = [0, 0, 0]
        self.adxl_ok = False
        # a wake's accelerometer stream: one FIFO read, one kind-4 batch, one open window
        self.fifo = array("h", [0] * (3 * adxl362_drv.FIFO_SETS))
        self.accel = array("h", [0] * (3 * motion.ACCEL_PER_BATCH))
        self.accel_per_batch = motion.ACCEL_PER_BATCH
        self.accel_k = 0
        self.accel_t = 0
        self.accel_samples = 0
        self.accel_batches = 0
        self.grid_us = 0        # the open output sample, µs after wake_t
        self.end_us = 0         # no output sample from here on (the VN-100's first)
        self.set_us = 0         # the newest FIFO set read, µs after wake_t
        self.set_lo = 0         # ... known to lie in (set_lo, set_hi]
        self.set_hi = 0
        self.sets_read = 0
        self.acc_x = self.acc_y = self.acc_z = self.acc_n = 0
        self._apply(config)

    def _apply(self, config):
        self.rate_hz = int(config["rate_hz"])
        self.period_ms = 1000 // self.rate_hz
        self.inactivity_s = int(config["inactivity_s"])
        self.activity_mg = int(config["activity_threshold_mg"])
        self.inactivity_mg = int(config["inactivity_threshold_mg"])
        self.heartbeat_ms = int(config["heartbeat_s"]) * 1000
        self.radio.duty = bool(config.get("radio_duty", 1))
        # motion frames per radio wake: 1..3 (one of the 4 slots stays free for a status)
        self.radio.batch_frames = max(1, min(3, int(config.get("batch_frames", 1))))
        self.nap = bool(config.get("mcu_nap", 1))

    # -- start-up ------------------------------------------------------------------------
    def start(self):
        board = self.board
        board.vn_power(False)
        while not self.radio.setup():          # bounded attempts, then a pause: no crash loop
            board.sleep_ms(5000)
        per = motion.samples_for_payload(self.radio.max_payload)
        self.per_batch = max(1, min(3, per))
        per = motion.samples_for_payload(self.radio.max_payload, motion.ACCEL_BYTES)
        self.accel_per_batch = max(1, min(motion.ACCEL_PER_BATCH, per))
        self.adxl_ok = self.adxl.setup(self.activity_mg, self.inactivity_mg,
                                       self.inactivity_s, self.rate_hz)
        board.refresh_int1()
        now = board.ticks_ms()
        self.status.state_change_t_ms = now
        self._vn_up(save=True)
        self.state = ACTIVE
        self.last_sample_t = board.ticks_ms()
        self.send_status()
        self.next_heartbeat = (board.ticks_ms() + self.heartbeat_ms) & _CLOCK_MASK

    def _vn_up(self, save=False):
        """Power the VN-100 and configure it; bounded power cycles.  True when streaming."""
        vn = self.vn
        for _ in range(_VN_POWER_CYCLES):
            vn.power(True)
            if vn.wait_ready(int(self.config.get("boot_timeout_ms", 3000))) \
                    and vn.configure(self.rate_hz):
                if save:
                    vn.save()
                return True
            vn.no_answer += 1
            vn.power(False)
            self.board.sleep_ms(100)
        self.vn_failures += 1
        vn.power(True)          # leave it on; the active loop keeps asking (bounded)
        return False

    # -- status --------------------------------------------------------------------------
    def _fill_status(self):
        s = self.status
        vn = self.vn
        s.node_t_ms = self.board.ticks_ms()
        s.battery_mv = self.board.battery_mv()
        garbage = vn.reader.garbage_bytes
        if garbage > _CLOCK_MASK:                # stay a small int on a 32-bit board
            vn.reader.garbage_bytes = garbage & _CLOCK_MASK
        s.vn100_garbage = vn.reader.garbage_bytes
        s.vn100_bad = (vn.bad + vn.no_answer) & 0xFFFF
        s.tx_failures = self.radio.tx_failures & 0xFFFF
        s.tx_retries = self.radio.tx_retries & 0xFFFF

    def send_status(self):
        self._fill_status()
        n = motion.encode_status_into(self.payload, 0, self.status)
        self.radio.send(self.payload, n)
        self.status.seq = (self.status.seq + 1) & 0xFFFF

    def _change_state(self, state):
        s = self.status
        s.prev_power_state = self.state
        s.power_state = state
        s.state_change_t_ms = self.board.ticks_ms()
        self.state = state

    # -- sample path (no allocation) -----------------------------------------------------
    def _add_sample(self, now):
        k = self.k
        if k == 0:
            self.batch_t = now
        sample = self.vn.sample
        batch = self.batch
        base = 12 * k
        for j in range(12):
            batch[base + j] = sample[j]
        self.samples += 1
        self.last_sample_t = now
        k += 1
        if k >= self.per_batch:
            n = motion.encode_motion_into(self.payload, 0, self.node_id, self.location,
                                          self.state, self.seq, self.batch_t,
                                          self.period_ms, batch, k)
            self.radio.send(self.payload, n, True)
            self.seq = (self.seq + 1) & 0xFFFF
            self.batches += 1
            k = 0
        self.k = k

    def step(self):
        """One pass of the ACTIVE loop: wait for input up to one sample period, handle it."""
        board = self.board
        ready = board.wait(self.period_ms)
        if ready & hal.READY_XBEE:
            self.radio.service()
            if self.radio.rx_len:
                self._config_received()
        if ready & hal.READY_INT1:
            board.service_int1()
        vn = self.vn
        while vn.next_sample():
            self._add_sample(board.ticks_ms())
        now = board.ticks_ms()
        if diff(now, self.next_heartbeat) >= 0:
            self.next_heartbeat = (now + self.heartbeat_ms) & _CLOCK_MASK
            self.send_status()
        if not board.int1:
            self.sleep()
        elif diff(now, self.last_sample_t) > _VN_SILENT_MS:
            self._vn_silent()
        elif self.radio.rest() and self.nap:
            left = self.period_ms - diff(board.ticks_ms(), self.last_sample_t) - _NAP_GUARD_MS
            if left > 0:
                board.nap(left)

    def _vn_silent(self):
        """No samples for a while: count it, re-initialise (bounded), never loop fast.

        After a failed recovery the node reports its counters and holds off (1 s the
        first time, then ``_VN_RETRY_S``), still answering the radio and sending its
        heartbeats, before it tries again.
        """
        self.vn.no_answer += 1
        self.vn.power(False)
        self.board.sleep_ms(100)
        if not self._vn_up():
            self.send_status()
            self._hold(1000 if self.vn_failures <= 1 else _VN_RETRY_S * 1000)
        self.last_sample_t = self.board.ticks_ms()

    def _hold(self, ms):
        board = self.board
        deadline = (board.ticks_ms() + ms) & _CLOCK_MASK
        while diff(deadline, board.ticks_ms()) > 0:
            if board.wait(100) & hal.READY_INT1:
                board.service_int1()             # the edge flag, or every wait returns at once
            self.radio.service()
            self.vn.drain()
            now = board.ticks_ms()
            if diff(now, self.next_heartbeat) >= 0:
                self.next_heartbeat = (now + self.heartbeat_ms) & _CLOCK_MASK
                self.send_status()

    # -- host config (kind 3) ------------------------------------------------------------
    def _config_received(self):
        p = self.radio.rx_payload
        n = self.radio.rx_len
        self.radio.rx_len = 0
        if n != motion.CONFIG_BYTES or p[0] != motion.VERSION or p[1] != motion.KIND_CONFIG:
            return
        if p[2] != self.node_id and p[2] != motion.BROADCAST_NODE:
            return
        rate = p[6] | (p[7] << 8)
        if rate not in (1, 2, 4, 5, 10, 20, 25, 40, 50, 100, 200):
            return
        config = dict(self.config)
        config["rate_hz"] = rate
        config["inactivity_s"] = p[8] | (p[9] << 8)
        config["activity_threshold_mg"] = p[10] | (p[11] << 8)
        config["inactivity_threshold_mg"] = p[12] | (p[13] << 8)
        config["heartbeat_s"] = max(1, p[14] | (p[15] << 8))
        self.config = config
        self._apply(config)
        self.status.config_seq = p[4] | (p[5] << 8)
        self.adxl_ok = self.adxl.setup(self.activity_mg, self.inactivity_mg,
                                       self.inactivity_s, self.rate_hz)
        self.board.refresh_int1()
        self.vn.configure(self.rate_hz)
        self.send_status()

    # -- sleep / wake --------------------------------------------------------------------
    def sleep(self):
        board = self.board
        radio = self.radio
        sample = self.vn.sample
        for i in range(3):
            self.status.last_attitude[i] = sample[i]
        self.adxl.read_gravity(self.gravity)
        for i in range(3):
            self.status.gravity_mg[i] = self.gravity[i]
        self.k = 0                                   # a partial batch is not sent
        self._change_state(SLEEP)
        self.send_status()
        radio.flush(200)
        self.vn.power(False)
        radio.sleep(True)
        self.sleeps += 1
        while True:
            left = diff(self.next_heartbeat, board.ticks_ms())
            if left > 0 and board.lightsleep(left):
                break
            if diff(board.ticks_ms(), self.next_heartbeat) >= 0:
                self.next_heartbeat = (board.ticks_ms() + self.heartbeat_ms) & _CLOCK_MASK
                self.adxl.read_gravity(self.gravity)
                for i in range(3):
                    self.status.gravity_mg[i] = self.gravity[i]
                radio.sleep(False)
                self.send_status()
                radio.flush(100)
                radio.sleep(True)
        self.wake()

    def _on_config_sample(self):
        self._add_sample(self.board.ticks_ms())

    def _woke(self, t):
        """ACTIVE again: status with the wake latency (interrupt -> the first VN-100 sample,
        read at node time ``t``; -1 if none came), then that sample."""
        now = self.board.ticks_ms()
        latency = diff(t if t >= 0 else now, self.wake_t)
        self.status.wake_latency_ms = latency if latency < 0xFFFF else 0xFFFF
        self.last_sample_t = t if t >= 0 else now
        self.next_heartbeat = (now + self.heartbeat_ms) & _CLOCK_MASK
        self._change_state(ACTIVE)
        self.send_status()
        if t >= 0:
            self._add_sample(t)

    def wake(self):
        """WAKING: power up; the ADXL362's FIFO covers the wearer's motion from before the
        interrupt until the VN-100's first sample (its time is the wake latency); then
        re-initialise the VN-100."""
        board = self.board
        vn = self.vn
        self.wake_t = board.ticks_ms()
        self.wakes += 1
        vn.power(True)                               # boot starts now
        self.radio.sleep(False)
        self._change_state(WAKING)
        self.send_status()
        if self.adxl_ok:
            self._fifo_begin()
        boot_ms = int(self.config.get("boot_timeout_ms", 3000))
        listen_ms = min(boot_ms, _LISTEN_MS)
        t = self._listen(listen_ms)
        if t < 0 and vn.wait_ready(boot_ms - listen_ms, 0) and vn.ready_by_sample:
            t = board.ticks_ms()                     # it answered the register read
        if t >= 0:                                   # saved settings: streaming already
            if self.adxl_ok:
                self._fifo_end(t)
            self._woke(t)
            vn.on_sample = self._on_config_sample
            vn.configure(self.rate_hz)               # re-initialise, keeping the samples
            vn.on_sample = None
            return
        ok = vn.configure(self.rate_hz) or self._vn_up()
        t = self._listen(20 * self.period_ms) if ok else -1
        if self.adxl_ok:
            self._fifo_end(t if t >= 0 else board.ticks_ms())
        self._woke(t)

    # -- wake: the ADXL362 FIFO until the VN-100 streams (no allocation) -----------------
    def _listen(self, ms):
        """Up to ``ms`` for the VN-100's next sample, draining the FIFO every batch period
        (and answering the radio) meanwhile; the node clock when it was read, or -1."""
        board = self.board
        vn = self.vn
        start = board.ticks_ms()
        drain_ms = self.per_batch * self.period_ms
        next_drain = (start + drain_ms) & _CLOCK_MASK
        while diff(board.ticks_ms(), start) < ms:
            ready = board.wait(self.period_ms)
            if ready & hal.READY_XBEE:
                self.radio.service()
            if ready & hal.READY_INT1:
                board.service_int1()
            if vn.next_sample():
                return board.ticks_ms()
            now = board.ticks_ms()
            if self.adxl_ok and diff(now, next_drain) >= 0:
                next_drain = (now + drain_ms) & _CLOCK_MASK
                self._drain()
        return -1

    def _fifo_begin(self):
        """Start a wake's accelerometer stream: the output grid begins ``_PRE_ROLL_MS``
        before the interrupt (after the last VN-100 sample, and not before the FIFO's
        oldest set), and the FIFO's backlog goes out at once."""
        start = -_PRE_ROLL_MS * 1000
        after_last = (diff(self.last_sample_t, self.wake_t) + self.period_ms) * 1000
        self.grid_us = after_last if after_last > start else start
        self.end_us = _CLOCK_HALF           # open until the VN-100 streams
        self.sets_read = 0
        self.acc_x = self.acc_y = self.acc_z = self.acc_n = 0
        self.accel_k = 0
        self._drain()

    def _fifo_end(self, t_ms):
        """The VN-100 streams from ``t_ms``: read the FIFO a last time and close every
        output sample before ``t_ms`` with the sets there are, so the accelerometer stream
        ends at most one sample period before the VN-100's first sample (and never after
        it: this last read has sets from after ``t_ms``)."""
        end = diff(t_ms, self.wake_t) * 1000
        self.end_us = end
        self._drain()
        g = self.grid_us
        period = self.period_ms * 1000
        while g < end:
            self._emit(g)
            g += period
        self.grid_us = g
        self._send_accel()

    def _drain(self):
        """Read the FIFO and average its sets onto the output grid, sending what is done.

        When a set was taken is known only within bounds (``read_fifo``): the newest set
        of a read lies in (t0 - one set period, t1].  Carried on at the ODR, every read's
        bounds narrow those of the reads before; each read's sets are stamped from the
        last set on, stretched or squeezed so that its newest lands in the middle of what
        is still possible.  The stamps thus settle on the part's clock within a few reads
        and never jump, so they leave no hole.  If the bounds stop overlapping (the part's
        clock is off its nominal rate) this read starts them afresh.  An output sample at
        ``g`` is the mean of the sets in [g - period/2, g + period/2).
        """
        adxl = self.adxl
        n = adxl.read_fifo(self.fifo)
        if n == 0:
            return
        step = adxl.set_period_us
        lo = diff(adxl.fifo_t0_ms, self.wake_t) * 1000 - step
        hi = (diff(adxl.fifo_t1_ms, self.wake_t) + 1) * 1000
        if self.sets_read:
            carried = n * step
            if self.set_lo + carried > lo:
                lo = self.set_lo + carried
            if self.set_hi + carried < hi:
                hi = self.set_hi + carried
            if lo >= hi:                             # clocks disagree: this read alone
                lo = diff(adxl.fifo_t0_ms, self.wake_t) * 1000 - step
                hi = (diff(adxl.fifo_t1_ms, self.wake_t) + 1) * 1000
        newest = (lo + hi) >> 1
        self.set_lo = lo
        self.set_hi = hi
        if self.sets_read:
            base = self.set_us
            if newest < base:
                newest = base
            span = newest - base
        else:
            span = n * step
            base = newest - span
            if self.grid_us < base + step:           # not before the oldest set
                self.grid_us = -((-base - step) // 1000) * 1000     # ceil to a ms
        self.set_us = newest
        self.sets_read += n
        period = self.period_ms * 1000
        half = period >> 1
        g = self.grid_us
        fifo = self.fifo
        for i in range(n):
            t = base + ((i + 1) * span) // n
            while t >= g + half:
                self._emit(g)
                g += period
            if t >= g - half:
                j = 3 * i
                self.acc_x += fifo[j]
                self.acc_y += fifo[j + 1]
                self.acc_z += fifo[j + 2]
                self.acc_n += 1
        self.grid_us = g
        self._send_accel()

    def _emit(self, g):
        """Close output sample ``g`` (µs after wake_t): its mean into the kind-4 batch.  An
        empty window (FIFO sets lost) ends the batch there: the host sees the gap; one at or
        after ``end_us`` is dropped (the VN-100 covers it)."""
        n = self.acc_n
        if n == 0 or g >= self.end_us:
            self.acc_x = self.acc_y = self.acc_z = self.acc_n = 0
            self._send_accel()
            return
        k = self.accel_k
        if k == 0:
            self.accel_t = (self.wake_t + g // 1000) & _CLOCK_MASK
        base = 3 * k
        accel = self.accel
        accel[base] = _mean(self.acc_x, n)
        accel[base + 1] = _mean(self.acc_y, n)
        accel[base + 2] = _mean(self.acc_z, n)
        self.acc_x = self.acc_y = self.acc_z = self.acc_n = 0
        self.accel_samples += 1
        k += 1
        self.accel_k = k
        if k >= self.accel_per_batch:
            self._send_accel()

    def _send_accel(self):
        k = self.accel_k
        if k == 0:
            return
        n = motion.encode_accel_into(self.payload, 0, self.node_id, self.location,
                                     self.state, self.seq, self.accel_t, self.period_ms,
                                     self.accel, k)
        self.radio.send(self.payload, n)
        self.seq = (self.seq + 1) & 0xFFFF
        self.accel_batches += 1
        self.accel_k = 0

    def run(self):
        while True:
            self.step()


def main():
    board = hal.Board()
    node = Node(board, load_config())
    node.start()
    node.run()
