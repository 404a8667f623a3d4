"""VN-100 driver: configure ASCII $VNYMR output at boot and after every power-up, read it
without allocating (hardware.md section 1, docs/protocol.md section 3).

Sample path: ``next_sample()`` reads what the UART has into one preallocated chunk,
``SentenceReader.scan`` cuts it into lines and ``parse_ymr_into`` fills ``self.sample``
(12 int16 in motion units).  Lines that are not a valid $VNYMR are counted: ``bad``
(a $VNYMR with a bad checksum or format), ``errors`` ($VNERR from the sensor); garbage
bytes are the reader's ``garbage_bytes``.  Command echoes are recognised during
``configure`` and ignored otherwise.
"""

from array import array

from protocol import vn100

try:
    from micropython import const
except ImportError:
    def const(value):
        return value

_CHUNK = const(256)
_V = const(0x56)
_N = const(0x4E)
_Y = const(0x59)
_M = const(0x4D)
_R = const(0x52)
_E = const(0x45)
_W = const(0x57)
_G = const(0x47)


class Vn100:
    def __init__(self, board):
        self.board = board
        self.reader = vn100.SentenceReader()
        self.sample = array("h", [0] * 12)
        self._rx = bytearray(_CHUNK)
        self._i = 0
        self._n = 0
        self._drained = False
        self.bad = 0
        self.errors = 0
        self.no_answer = 0
        self.last_error = 0
        self.powered = False
        self.on_sample = None          # called for samples that arrive while configuring
        self.ready_by_sample = False

    def power(self, on):
        """Switch the supply.  Bytes still in the UART from before are stale: dropped."""
        if on:
            while self.board.vn_read(self._rx, _CHUNK) > 0:
                pass
        self.board.vn_power(on)
        self.powered = bool(on)
        self._i = self._n = 0

    def _header_is(self, a, b, c):
        line = self.reader.line
        return line[1] == _V and line[2] == _N and line[3] == a and line[4] == b \
            and line[5] == c

    def next_sample(self):
        """True when a new sample is in ``self.sample``; False once the UART is drained."""
        buf = self._rx
        reader = self.reader
        i = self._i
        n = self._n
        while True:
            if i >= n:
                if self._drained:             # the last read emptied the UART: no syscall
                    self._drained = False
                    self._i = self._n = 0
                    return False
                n = self.board.vn_read(buf, _CHUNK)
                i = 0
                if n <= 0:
                    self._i = self._n = 0
                    return False
                self._drained = n < _CHUNK
            i = reader.scan(buf, i, n)
            m = reader.ready
            if m:
                if vn100.parse_ymr_into(reader.line, m, self.sample):
                    self._i = i
                    self._n = n
                    return True
                if self._header_is(_Y, _M, _R):
                    self.bad += 1
                elif self._header_is(_E, _R, _R):
                    self.errors += 1
                    self.bad += 1

    def drain(self):
        """Read and drop everything the UART holds (counting it as usual)."""
        while self.next_sample():
            pass

    def _send(self, body):
        data = vn100.command(body)
        self.board.vn_write(data, len(data))

    def _await_echo(self, prefix, timeout_ms, accept_sample=False):
        """Wait for a line starting with ``prefix`` (bytes after '$'); False on $VNERR/timeout.

        Samples that arrive meanwhile are parsed (they prove the sensor is up) and dropped.
        """
        board = self.board
        deadline = board.ticks_add(board.ticks_ms(), timeout_ms)
        reader = self.reader
        buf = self._rx
        k = len(prefix)
        while board.ticks_diff(deadline, board.ticks_ms()) > 0:
            board.wait(10)
            while True:
                n = board.vn_read(buf, _CHUNK)
                if n <= 0:
                    break
                i = 0
                while i < n:
                    i = reader.scan(buf, i, n)
                    m = reader.ready
                    if not m:
                        continue
                    line = reader.line
                    if m > k and line[1:1 + k] == prefix:
                        return True
                    if self._header_is(_E, _R, _R):
                        self.errors += 1
                        self.bad += 1
                        self.last_error = vn100.error_code(vn100.parse(bytes(line[:m]))) \
                            if _safe_parse(line, m) else 0
                        return False
                    if self._header_is(_Y, _M, _R):
                        if vn100.parse_ymr_into(line, m, self.sample):
                            if accept_sample:
                                self.ready_by_sample = True
                                return True
                            if self.on_sample is not None:
                                self.on_sample()
                        else:
                            self.bad += 1
        return False

    def configure(self, rate_hz, attempts=3, timeout_ms=1000):
        """Set YMR output at ``rate_hz`` (registers 6 and 7); bounded retries.

        Returns True once both writes were echoed.  Each unanswered or rejected write
        counts in ``no_answer``.
        """
        for body, prefix in (("VNWRG,06,14", b"VNWRG,06"),
                             ("VNWRG,07,%d" % rate_hz, b"VNWRG,07")):
            for _ in range(attempts):
                self._send(body)
                if self._await_echo(prefix, timeout_ms):
                    break
                self.no_answer += 1
            else:
                return False
        self._i = self._n = 0
        return True

    def save(self):
        """``$VNWNV``: keep the output settings over a power cycle, so the sensor streams
        at the node's rate as soon as it has booted (shorter wake latency)."""
        self._send("VNWNV")
        return self._await_echo(b"VNWNV", 1000)

    def wait_ready(self, timeout_ms, listen_ms=1500):
        """After power-up: wait until the sensor speaks.

        First listen for ``listen_ms`` (a sensor with saved settings streams as soon as it
        has booted, and that first sample is the end of a wake); then ask with register
        reads until ``timeout_ms``.  ``ready_by_sample`` says which ended the wait.
        """
        board = self.board
        start = board.ticks_ms()
        self.ready_by_sample = False
        if self._await_echo(b"\xff", min(listen_ms, timeout_ms), accept_sample=True):
            return True
        while board.ticks_diff(board.ticks_ms(), start) < timeout_ms:
            self._send("VNRRG,01")
            if self._await_echo(b"VNRRG,01", 250, accept_sample=True):
                return True
        return False


def _safe_parse(line, m):
    try:
        vn100.parse(bytes(line[:m]))
        return True
    except ValueError:
        return False
