"""XBee 802.15.4 driver: API mode 2 set-up, frame ids, TX status, bounded retry, sleep pin
(hardware.md section 4, docs/protocol.md section 2).

Set-up: if the radio already answers API-2 AT frames it is used as it is; otherwise (a
factory radio in transparent mode) the driver enters command mode the real way (1 s of
silence, ``+++``, 1 s, ``OK``) and sends ``ATAP2,MY<id>,SM2,A18,BD7,WR,CN``, then
switches its UART to 115200.  It then reads ``NP``, ``SH`` and ``SL`` with AT frames.
``SM=2`` is pin doze: it wakes in 2.6 ms (pin hibernate, SM=1, takes 13.2 ms) for 40 µA
more while asleep (802.15.4 manual, "Sleep Mode"; docs/power.md), which suits a radio
woken for every batch; ``A1`` bit 3 makes it poll the coordinator on each pin wake, so a
host message held for it arrives then (docs/protocol.md §2).

Duty cycling (``duty``): ``send`` wakes a dozing radio (``WAKE_MS``) and writes (a
``hold`` frame, a motion batch, waits in its slot until ``batch_frames`` of them are
there, so one wake carries them all: fewer wakes for more latency); ``rest``
puts it back to doze once every frame has its TX status (retries included) and what the
poll brought has been read, or ``AWAKE_MAX_MS`` after the last frame written at the latest.

Sending: ``send(payload, n)`` frames the payload as TX16 (``protocol.xbee.tx16_into``)
into one of ``SLOTS`` preallocated frame buffers, keyed by frame id, and writes it.  A TX
status other than success counts in ``tx_failures`` and the same frame is written again,
up to ``MAX_RETRIES`` times (``tx_retries``); after that it is dropped (``tx_dropped``).
Nothing on this path allocates.
"""

from array import array

from protocol import xbee

try:
    from micropython import const
except ImportError:
    def const(value):
        return value

SLOTS = const(4)
MAX_RETRIES = const(2)
#: pin doze wake-up, 2.6 ms, rounded up (802.15.4 manual, "Sleep Mode")
WAKE_MS = const(3)
#: a duty-cycled radio goes back to doze this long after its last frame even without
#: every TX status (a frame the radio never took): the node must not listen for ever
AWAKE_MAX_MS = const(1000)
#: the wake probe: ATMY with a frame id ``send`` never uses (they run 1..252)
_PROBE_ID = const(253)
_PROBE_MS = const(50)
_MAX_WIRE = const(1 + 2 * (100 + 8))
_CHUNK = const(128)
_FRAME_ID_PERIOD = const(252)       # a multiple of SLOTS: frame id & 3 is its slot


class XBee:
    def __init__(self, board, my16, dest16=0):
        self.board = board
        self.my16 = my16
        self.dest16 = dest16
        self.reader = xbee.FrameReader(escaped=True)
        self._rx = bytearray(_CHUNK)
        self._frames = [bytearray(_MAX_WIRE) for _ in range(SLOTS)]
        self._lens = array("H", [0] * SLOTS)
        self._ids = array("B", [0] * SLOTS)
        self._tries = array("B", [0] * SLOTS)
        self._pending = array("B", [0] * SLOTS)
        self._next_id = 0
        self.tx_frames = 0
        self.tx_bytes = 0
        self.tx_ok = 0
        self.tx_failures = 0
        self.tx_retries = 0
        self.tx_dropped = 0
        self.at_id = 0
        self.at_status = -1
        self.at_value = bytearray(16)
        self.at_len = 0
        self.rx_payload = bytearray(100)
        self.rx_len = 0                 # an RX16 payload waiting in rx_payload
        self.max_payload = 100
        self.address64 = 0
        self.asleep = False
        self.wake_failures = 0
        self.duty = False
        self.sent_t = 0
        self.wakes = 0
        self._probe = xbee.encode(xbee.at_command(_PROBE_ID, "MY"))
        self.batch_frames = 1
        self.queued = 0             # held frames (the slots before the next one's)

    # -- set-up (allocates; runs at boot) ------------------------------------------------
    def _write_bytes(self, data):
        self.board.xb_write(data, len(data))

    def at(self, command, parameter=b"", timeout_ms=1000):
        """One AT command as an API frame; the value (bytes) or None without an answer."""
        self._next_id = self._next_id % _FRAME_ID_PERIOD + 1
        frame_id = self._next_id
        self.at_status = -1
        self._write_bytes(xbee.encode(xbee.at_command(frame_id, command, parameter)))
        board = self.board
        deadline = board.ticks_add(board.ticks_ms(), timeout_ms)
        while board.ticks_diff(deadline, board.ticks_ms()) > 0:
            board.wait(10)
            self.service()
            if self.at_status >= 0 and self.at_id == frame_id:
                if self.at_status != 0:
                    return None
                return bytes(self.at_value[:self.at_len])
        return None

    def _read_text(self, timeout_ms, want_ok):
        """Collect command-mode output until ``want_ok`` OK<CR> replies or the time is up.

        Anything else on the line (data other radios send to this factory-addressed one)
        is ignored.
        """
        board = self.board
        got = bytearray()
        deadline = board.ticks_add(board.ticks_ms(), timeout_ms)
        while board.ticks_diff(deadline, board.ticks_ms()) > 0 \
                and bytes(got).count(b"OK\r") < want_ok:
            board.wait(20)
            n = board.xb_read(self._rx, _CHUNK)
            if n > 0:
                got.extend(self._rx[:n])
        return bytes(got).count(b"OK\r")

    def _command_mode_setup(self):
        board = self.board
        board.sleep_ms(1100)                      # guard time GT = 1 s of silence
        self._write_bytes(b"+++")
        if self._read_text(2500, 1) < 1:
            return False
        line = "ATAP2,MY%X,SM2,A18,BD7,WR,CN\r" % self.my16
        self._write_bytes(line.encode())
        replies = self._read_text(1000, 7)
        board.xb_baud(115200)
        self.reader = xbee.FrameReader(escaped=True)
        return replies >= 7

    def setup(self, attempts=3):
        """Bring the radio into API mode 2 with MY, pin doze and poll-on-wake; True when it
        answers."""
        self.board.xbee_sleep_rq(False)
        for _ in range(attempts):
            if self.at("AP") is None:
                self.board.xb_baud(9600)
                self._command_mode_setup()
            if self.at("AP") is None:
                continue
            self.at("MY", bytes(((self.my16 >> 8) & 0xFF, self.my16 & 0xFF)))
            self.at("SM", b"\x02")
            self.at("A1", b"\x08")
            np = self.at("NP")
            sh = self.at("SH")
            sl = self.at("SL")
            if np:
                self.max_payload = int.from_bytes(np, "big")
            if sh and sl:
                self.address64 = (int.from_bytes(sh, "big") << 32) | int.from_bytes(sl, "big")
            return True
        return False

    # -- steady state (no allocation) ----------------------------------------------------
    def service(self):
        """Read what the radio sent; handle TX status, AT responses and RX16 payloads."""
        board = self.board
        reader = self.reader
        buf = self._rx
        while True:
            n = board.xb_read(buf, _CHUNK)
            if n <= 0:
                return
            for i in range(n):
                m = reader.push(buf[i])
                while m:
                    self._frame(reader.frame, m)
                    m = reader.poll()

    def _frame(self, frame, n):
        kind = frame[0]
        if kind == 0x89 and n == 3:                      # TX status
            self._status(frame[1], frame[2])
        elif kind == 0x88 and n >= 5:                    # AT response
            self.at_id = frame[1]
            k = n - 5
            if k > 16:
                k = 16
            for i in range(k):
                self.at_value[i] = frame[5 + i]
            self.at_len = k
            self.at_status = frame[4]
        elif kind == 0x81 and n >= 5:                    # RX16: host -> node payload
            k = n - 5
            if k > 100:
                k = 100
            for i in range(k):
                self.rx_payload[i] = frame[5 + i]
            self.rx_len = k

    def _status(self, frame_id, status):
        slot = frame_id & (SLOTS - 1)
        if not self._pending[slot] or self._ids[slot] != frame_id:
            return
        if status == 0:
            self._pending[slot] = 0
            self.tx_ok += 1
            return
        self.tx_failures += 1
        if self._tries[slot] < MAX_RETRIES:
            self._tries[slot] += 1
            self.tx_retries += 1
            self._write_slot(slot)
        else:
            self._pending[slot] = 0
            self.tx_dropped += 1

    def _write_slot(self, slot):
        n = self._lens[slot]
        self.board.xb_write(self._frames[slot], n)
        self.tx_frames += 1
        self.tx_bytes += n
        self.sent_t = self.board.ticks_ms()

    def send(self, payload, n, hold=False):
        """Frame ``payload[:n]`` as TX16 to ``dest16`` and write it (waking a dozing radio
        first, and writing the frames held before it); a ``hold`` frame to a dozing radio
        is only kept while fewer than ``batch_frames`` are.  Returns the frame id."""
        self._next_id = self._next_id % _FRAME_ID_PERIOD + 1
        frame_id = self._next_id
        slot = frame_id & (SLOTS - 1)
        if self._pending[slot]:
            self.tx_dropped += 1        # its status never came; the slot is reused
        self._ids[slot] = frame_id
        self._tries[slot] = 0
        self._pending[slot] = 1
        self._lens[slot] = xbee.tx16_into(self._frames[slot], frame_id, self.dest16, 0,
                                          payload, n)
        if hold and self.duty and self.asleep and self.queued + 1 < self.batch_frames:
            self.queued += 1
            return frame_id
        if self.asleep:
            self._wake()
        for k in range(self.queued, 0, -1):       # the held ones first, oldest first
            self._write_slot((slot - k) & (SLOTS - 1))
        self.queued = 0
        self._write_slot(slot)
        return frame_id

    def in_flight(self):
        count = 0
        for i in range(SLOTS):
            count += self._pending[i]
        return count

    def _wake(self, attempts=5):
        """Pin low, the doze wake-up time, then ``ATMY`` (the prebuilt probe, frame id
        ``_PROBE_ID``) until it answers, bounded: no CTS is wired to say the radio is
        ready, the 2.6 ms are unconfirmed (docs/power.md), and a frame the radio gets
        before it is awake is dropped.  False if it never answered (``wake_failures``).
        Allocates nothing."""
        board = self.board
        board.xbee_sleep_rq(False)
        self.asleep = False
        board.sleep_ms(WAKE_MS)
        self.wakes += 1
        probe = self._probe
        for _ in range(attempts):
            self.at_status = -1
            board.xb_write(probe, len(probe))
            deadline = board.ticks_add(board.ticks_ms(), _PROBE_MS)
            while board.ticks_diff(deadline, board.ticks_ms()) > 0:
                board.wait(2)
                self.service()
                if self.at_status >= 0 and self.at_id == _PROBE_ID:
                    return True
        self.wake_failures += 1
        return False

    def rest(self):
        """Duty cycling: back to doze when nothing is in flight (or after AWAKE_MAX_MS);
        True while the radio dozes."""
        if self.asleep:
            return True
        if not self.duty:
            return False
        board = self.board
        if self.in_flight() and board.ticks_diff(board.ticks_ms(), self.sent_t) < AWAKE_MAX_MS:
            return False
        board.xbee_sleep_rq(True)
        self.asleep = True
        return True

    def flush(self, timeout_ms):
        """Wait (bounded) for the TX status of every frame in flight."""
        board = self.board
        deadline = board.ticks_add(board.ticks_ms(), timeout_ms)
        while self.in_flight() and board.ticks_diff(deadline, board.ticks_ms()) > 0:
            board.wait(5)
            self.service()
        return not self.in_flight()

    def sleep(self, asleep, attempts=5):
        """Pin doze (SM=2): SLEEP_RQ high sleeps, low wakes (2.6 ms, manual).

        On waking, the radio is asked for ``MY`` until it answers (bounded): a frame sent
        before it is awake would be dropped (``_wake``).  The board HAL sees that the
        bytes written before the pin rises have left the UART (``board.xbee_sleep_rq``).
        Returns False if it never answered (counted in ``wake_failures``).
        """
        if asleep or not self.asleep:
            self.board.xbee_sleep_rq(asleep)
            self.asleep = bool(asleep)
            return True
        return self._wake(attempts)
