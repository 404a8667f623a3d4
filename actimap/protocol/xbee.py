"""Digi XBee API frames: building, decoding, and a resynchronising stream reader.

A frame on the wire is ``0x7E``, a big-endian 16-bit length of the frame data, the frame
data (frame type byte first) and a checksum ``0xFF - (sum(frame data) & 0xFF)``.  In API
mode 2 (``AP=2``, ``escaped=True`` here) every byte after the start byte that equals 0x7E,
0x7D, 0x11 or 0x13 is sent as 0x7D followed by the byte XOR 0x20, so a 0x7E on the wire
always starts a frame.  Frame layouts: ``docs/protocol.md``.

Two paths, one format:

* the node (MicroPython, heap locked) frames with ``encode_into`` / ``tx16_into`` into a
  preallocated bytearray and reads with ``FrameReader.push(byte)``, which leaves the frame
  data in ``reader.frame``;
* the host builds frame data with ``tx16(...)``, ``at_command(...)`` etc., frames it with
  ``encode`` and reads with ``FrameReader.feed(bytes) -> [frame data, ...]`` then ``decode``.
"""

try:
    from micropython import const
except ImportError:  # CPython
    def const(value):
        return value

START = const(0x7E)
ESCAPE = const(0x7D)
XON = const(0x11)
XOFF = const(0x13)
ESCAPE_XOR = const(0x20)

TX64 = const(0x00)
TX16 = const(0x01)
AT_COMMAND = const(0x08)
TRANSMIT_REQUEST = const(0x10)
RX64 = const(0x80)
RX16 = const(0x81)
AT_RESPONSE = const(0x88)
TX_STATUS = const(0x89)
MODEM_STATUS = const(0x8A)
TRANSMIT_STATUS = const(0x8B)
RECEIVE_PACKET = const(0x90)

#: Largest frame-data length the reader accepts; a longer (or zero) length is impossible and
#: counted as ``bad_length``.  802.15.4 frames are at most 111 bytes (RX64 with 100 bytes of
#: RF data); 256 leaves room for long AT responses.
MAX_FRAME_DATA = const(256)
#: Bytes a complete frame of ``MAX_FRAME_DATA`` can take on the wire, all escaped.
MAX_WIRE_BYTES = const(1 + 2 * (2 + 256 + 1))

#: TX status (0x89) codes.
TX_STATUS_SUCCESS = const(0)
TX_STATUS_NO_ACK = const(1)
TX_STATUS_CCA_FAILURE = const(2)
TX_STATUS_PURGED = const(3)
#: TX option bit: do not request an acknowledgement (802.15.4).
OPTION_DISABLE_ACK = const(0x01)
#: 16-bit "address unknown" for 0x10 frames, and the broadcast addresses.
ADDRESS16_UNKNOWN = const(0xFFFE)
BROADCAST16 = const(0xFFFF)
BROADCAST64 = 0x000000000000FFFF


class XBeeFrameError(ValueError):
    """Frame data or a frame that does not follow the XBee API format (says what is wrong)."""


def needs_escape(byte):
    """True if ``byte`` must be escaped in API mode 2."""
    return byte == START or byte == ESCAPE or byte == XON or byte == XOFF


def checksum(frame_data, start=0, end=None):
    """The XBee checksum byte of ``frame_data[start:end]``."""
    if end is None:
        end = len(frame_data)
    total = 0
    for i in range(start, end):
        total += frame_data[i]
    return 0xFF - (total & 0xFF)


def _emit(buf, pos, byte, escaped):
    """Write one byte of a frame (escaping it in API mode 2); return the next position."""
    if escaped and (byte == START or byte == ESCAPE or byte == XON or byte == XOFF):
        buf[pos] = ESCAPE
        buf[pos + 1] = byte ^ ESCAPE_XOR
        return pos + 2
    buf[pos] = byte
    return pos + 1


def encode_into(buf, frame_data, n, escaped=True):
    """Write the complete frame for ``frame_data[:n]`` at ``buf[0:]``; return its length.

    ``buf`` must hold the worst case (``4 + n`` unescaped, ``1 + 2 * (n + 3)`` escaped).
    Allocates nothing.
    """
    buf[0] = START
    pos = _emit(buf, 1, (n >> 8) & 0xFF, escaped)
    pos = _emit(buf, pos, n & 0xFF, escaped)
    total = 0
    for i in range(n):
        byte = frame_data[i]
        total += byte
        pos = _emit(buf, pos, byte, escaped)
    return _emit(buf, pos, 0xFF - (total & 0xFF), escaped)


def encode(frame_data, escaped=True):
    """The complete frame (start, length, data, checksum) for ``frame_data``, as bytes."""
    n = len(frame_data)
    if n == 0 or n > 0xFFFF:
        raise XBeeFrameError("frame data must be 1..65535 bytes, got %d" % n)
    buf = bytearray(1 + 2 * (n + 3))
    return bytes(buf[:encode_into(buf, frame_data, n, escaped)])


def tx16_into(buf, frame_id, dest16, options, payload, n, escaped=True):
    """Frame a TX16 (0x01) request carrying ``payload[:n]`` straight into ``buf``.

    The node's send path: no intermediate frame-data buffer and no allocation.  Returns the
    frame's length on the wire.
    """
    length = 5 + n
    buf[0] = START
    pos = _emit(buf, 1, (length >> 8) & 0xFF, escaped)
    pos = _emit(buf, pos, length & 0xFF, escaped)
    hi = (dest16 >> 8) & 0xFF
    lo = dest16 & 0xFF
    frame_id &= 0xFF
    options &= 0xFF
    pos = _emit(buf, pos, TX16, escaped)
    pos = _emit(buf, pos, frame_id, escaped)
    pos = _emit(buf, pos, hi, escaped)
    pos = _emit(buf, pos, lo, escaped)
    pos = _emit(buf, pos, options, escaped)
    total = TX16 + frame_id + hi + lo + options
    for i in range(n):
        byte = payload[i]
        total += byte
        pos = _emit(buf, pos, byte, escaped)
    return _emit(buf, pos, 0xFF - (total & 0xFF), escaped)


def unescape(wire):
    """Undo API-mode-2 escaping of a whole frame (host helper, e.g. for test oracles)."""
    out = bytearray()
    escape_next = False
    for byte in wire:
        if escape_next:
            out.append(byte ^ ESCAPE_XOR)
            escape_next = False
        elif byte == ESCAPE:
            escape_next = True
        else:
            out.append(byte)
    if escape_next:
        raise XBeeFrameError("frame ends with a dangling escape byte 0x7D")
    return bytes(out)


# ---------------------------------------------------------------- frame objects


def _u64(data, offset):
    value = 0
    for i in range(8):
        value = (value << 8) | data[offset + i]
    return value


def _u64_bytes(value):
    if not 0 <= value <= 0xFFFFFFFFFFFFFFFF:
        raise XBeeFrameError("64-bit address out of range: %r" % (value,))
    return bytes((value >> (56 - 8 * i)) & 0xFF for i in range(8))


def _u16_bytes(value, what):
    if not 0 <= value <= 0xFFFF:
        raise XBeeFrameError("%s out of range 0..0xFFFF: %r" % (what, value))
    return bytes(((value >> 8) & 0xFF, value & 0xFF))


def _u8(value, what):
    if not 0 <= value <= 0xFF:
        raise XBeeFrameError("%s out of range 0..255: %r" % (what, value))
    return value


def _at_name(command):
    if isinstance(command, str):
        command = command.encode()
    command = bytes(command)
    if len(command) != 2:
        raise XBeeFrameError("AT command must be 2 ASCII characters, got %r" % (command,))
    return command


class Frame:
    """Base of decoded frames: ``frame_type`` plus the named fields listed in ``FIELDS``."""

    frame_type = -1
    FIELDS = ()

    def fields(self):
        return tuple(getattr(self, name) for name in self.FIELDS)

    def __eq__(self, other):
        return (type(other) is type(self) and self.frame_type == other.frame_type
                and self.fields() == other.fields())

    def __repr__(self):
        return "%s(%s)" % (type(self).__name__, ", ".join(
            "%s=%r" % (name, value) for name, value in zip(self.FIELDS, self.fields())))


class Tx64(Frame):
    """0x00 TX request, 64-bit destination: [id][dest64][options][data]."""
    frame_type = TX64
    FIELDS = ("frame_id", "dest64", "options", "data")
    MIN = 11

    def __init__(self, frame_id, dest64, options, data):
        self.frame_id, self.dest64, self.options, self.data = frame_id, dest64, options, data

    def frame_data(self):
        return (bytes((TX64, _u8(self.frame_id, "frame id"))) + _u64_bytes(self.dest64)
                + bytes((_u8(self.options, "options"),)) + bytes(self.data))

    @classmethod
    def parse(cls, d):
        return cls(d[1], _u64(d, 2), d[10], bytes(d[11:]))


class Tx16(Frame):
    """0x01 TX request, 16-bit destination: [id][dest16][options][data]."""
    frame_type = TX16
    FIELDS = ("frame_id", "dest16", "options", "data")
    MIN = 5

    def __init__(self, frame_id, dest16, options, data):
        self.frame_id, self.dest16, self.options, self.data = frame_id, dest16, options, data

    def frame_data(self):
        return (bytes((TX16, _u8(self.frame_id, "frame id"))) + _u16_bytes(self.dest16, "dest16")
                + bytes((_u8(self.options, "options"),)) + bytes(self.data))

    @classmethod
    def parse(cls, d):
        return cls(d[1], (d[2] << 8) | d[3], d[4], bytes(d[5:]))


class Rx64(Frame):
    """0x80 RX packet, 64-bit source: [src64][RSSI as -dBm][options][data]."""
    frame_type = RX64
    FIELDS = ("src64", "rssi_dbm", "options", "data")
    MIN = 11

    def __init__(self, src64, rssi_dbm, options, data):
        self.src64, self.rssi_dbm, self.options, self.data = src64, rssi_dbm, options, data

    def frame_data(self):
        return (bytes((RX64,)) + _u64_bytes(self.src64)
                + bytes((_u8(-self.rssi_dbm, "RSSI (-dBm)"), _u8(self.options, "options")))
                + bytes(self.data))

    @classmethod
    def parse(cls, d):
        return cls(_u64(d, 1), -d[9], d[10], bytes(d[11:]))


class Rx16(Frame):
    """0x81 RX packet, 16-bit source: [src16][RSSI as -dBm][options][data]."""
    frame_type = RX16
    FIELDS = ("src16", "rssi_dbm", "options", "data")
    MIN = 5

    def __init__(self, src16, rssi_dbm, options, data):
        self.src16, self.rssi_dbm, self.options, self.data = src16, rssi_dbm, options, data

    def frame_data(self):
        return (bytes((RX16,)) + _u16_bytes(self.src16, "src16")
                + bytes((_u8(-self.rssi_dbm, "RSSI (-dBm)"), _u8(self.options, "options")))
                + bytes(self.data))

    @classmethod
    def parse(cls, d):
        return cls((d[1] << 8) | d[2], -d[3], d[4], bytes(d[5:]))


class TxStatus(Frame):
    """0x89 TX status: [id][status] (0 success, 1 no ACK, 2 CCA failure, 3 purged)."""
    frame_type = TX_STATUS
    FIELDS = ("frame_id", "status")
    MIN = 3
    EXACT = True

    def __init__(self, frame_id, status):
        self.frame_id, self.status = frame_id, status

    def frame_data(self):
        return bytes((TX_STATUS, _u8(self.frame_id, "frame id"), _u8(self.status, "status")))

    @classmethod
    def parse(cls, d):
        return cls(d[1], d[2])


class TransmitRequest(Frame):
    """0x10 transmit request: [id][dest64][dest16][radius][options][data]."""
    frame_type = TRANSMIT_REQUEST
    FIELDS = ("frame_id", "dest64", "dest16", "radius", "options", "data")
    MIN = 14

    def __init__(self, frame_id, dest64, dest16, radius, options, data):
        self.frame_id, self.dest64, self.dest16 = frame_id, dest64, dest16
        self.radius, self.options, self.data = radius, options, data

    def frame_data(self):
        return (bytes((TRANSMIT_REQUEST, _u8(self.frame_id, "frame id")))
                + _u64_bytes(self.dest64) + _u16_bytes(self.dest16, "dest16")
                + bytes((_u8(self.radius, "radius"), _u8(self.options, "options")))
                + bytes(self.data))

    @classmethod
    def parse(cls, d):
        return cls(d[1], _u64(d, 2), (d[10] << 8) | d[11], d[12], d[13], bytes(d[14:]))


class ReceivePacket(Frame):
    """0x90 receive packet: [src64][src16][options][data]."""
    frame_type = RECEIVE_PACKET
    FIELDS = ("src64", "src16", "options", "data")
    MIN = 12

    def __init__(self, src64, src16, options, data):
        self.src64, self.src16, self.options, self.data = src64, src16, options, data

    def frame_data(self):
        return (bytes((RECEIVE_PACKET,)) + _u64_bytes(self.src64)
                + _u16_bytes(self.src16, "src16") + bytes((_u8(self.options, "options"),))
                + bytes(self.data))

    @classmethod
    def parse(cls, d):
        return cls(_u64(d, 1), (d[9] << 8) | d[10], d[11], bytes(d[12:]))


class TransmitStatus(Frame):
    """0x8B transmit status: [id][dest16][retries][delivery status][discovery status]."""
    frame_type = TRANSMIT_STATUS
    FIELDS = ("frame_id", "dest16", "retries", "delivery_status", "discovery_status")
    MIN = 7
    EXACT = True

    def __init__(self, frame_id, dest16, retries, delivery_status, discovery_status):
        self.frame_id, self.dest16, self.retries = frame_id, dest16, retries
        self.delivery_status, self.discovery_status = delivery_status, discovery_status

    def frame_data(self):
        return (bytes((TRANSMIT_STATUS, _u8(self.frame_id, "frame id")))
                + _u16_bytes(self.dest16, "dest16")
                + bytes((_u8(self.retries, "retries"),
                         _u8(self.delivery_status, "delivery status"),
                         _u8(self.discovery_status, "discovery status"))))

    @classmethod
    def parse(cls, d):
        return cls(d[1], (d[2] << 8) | d[3], d[4], d[5], d[6])


class AtCommand(Frame):
    """0x08 AT command: [id][2 ASCII chars][parameter]."""
    frame_type = AT_COMMAND
    FIELDS = ("frame_id", "command", "parameter")
    MIN = 4

    def __init__(self, frame_id, command, parameter=b""):
        self.frame_id, self.command, self.parameter = frame_id, command, parameter

    def frame_data(self):
        return (bytes((AT_COMMAND, _u8(self.frame_id, "frame id"))) + _at_name(self.command)
                + bytes(self.parameter))

    @classmethod
    def parse(cls, d):
        return cls(d[1], bytes(d[2:4]), bytes(d[4:]))


class AtResponse(Frame):
    """0x88 AT response: [id][2 ASCII chars][status 0 OK..4 TX failure][value]."""
    frame_type = AT_RESPONSE
    FIELDS = ("frame_id", "command", "status", "value")
    MIN = 5

    def __init__(self, frame_id, command, status=0, value=b""):
        self.frame_id, self.command, self.status, self.value = frame_id, command, status, value

    def frame_data(self):
        return (bytes((AT_RESPONSE, _u8(self.frame_id, "frame id"))) + _at_name(self.command)
                + bytes((_u8(self.status, "status"),)) + bytes(self.value))

    @classmethod
    def parse(cls, d):
        return cls(d[1], bytes(d[2:4]), d[4], bytes(d[5:]))


class ModemStatus(Frame):
    """0x8A modem status: [status] (0 hardware reset, 1 watchdog, 2 associated, ...)."""
    frame_type = MODEM_STATUS
    FIELDS = ("status",)
    MIN = 2
    EXACT = True

    def __init__(self, status):
        self.status = status

    def frame_data(self):
        return bytes((MODEM_STATUS, _u8(self.status, "status")))

    @classmethod
    def parse(cls, d):
        return cls(d[1])


class UnknownFrame(Frame):
    """A well-formed frame of a type this module does not model (kept, not dropped)."""
    FIELDS = ("data",)

    def __init__(self, frame_type, data):
        self.frame_type, self.data = frame_type, data

    def frame_data(self):
        return bytes((self.frame_type,)) + bytes(self.data)


FRAME_CLASSES = {cls.frame_type: cls for cls in (
    Tx64, Tx16, Rx64, Rx16, TxStatus, TransmitRequest, ReceivePacket, TransmitStatus,
    AtCommand, AtResponse, ModemStatus)}


def decode(frame_data):
    """Decode frame data (type byte first, no start/length/checksum) to a frame object.

    Raises ``XBeeFrameError`` for empty data or a frame shorter (or, for fixed-size types,
    longer) than its type's layout.  Types not modelled here come back as ``UnknownFrame``.
    """
    if len(frame_data) == 0:
        raise XBeeFrameError("empty frame data (no frame type byte)")
    frame_type = frame_data[0]
    cls = FRAME_CLASSES.get(frame_type)
    if cls is None:
        return UnknownFrame(frame_type, bytes(frame_data[1:]))
    size = len(frame_data)
    if size < cls.MIN or (getattr(cls, "EXACT", False) and size != cls.MIN):
        raise XBeeFrameError("%s frame (0x%02X) needs %s%d bytes of frame data, got %d" % (
            cls.__name__, frame_type, "" if getattr(cls, "EXACT", False) else "at least ",
            cls.MIN, size))
    return cls.parse(frame_data)


# ------------------------------------------------------------------ builders


def tx64(frame_id, dest64, data, options=0):
    return Tx64(frame_id, dest64, options, data).frame_data()


def tx16(frame_id, dest16, data, options=0):
    return Tx16(frame_id, dest16, options, data).frame_data()


def transmit_request(frame_id, dest64, data, dest16=ADDRESS16_UNKNOWN, radius=0, options=0):
    return TransmitRequest(frame_id, dest64, dest16, radius, options, data).frame_data()


def at_command(frame_id, command, parameter=b""):
    return AtCommand(frame_id, command, parameter).frame_data()


def at_response(frame_id, command, status=0, value=b""):
    return AtResponse(frame_id, command, status, value).frame_data()


def rx64(src64, rssi_dbm, data, options=0):
    return Rx64(src64, rssi_dbm, options, data).frame_data()


def rx16(src16, rssi_dbm, data, options=0):
    return Rx16(src16, rssi_dbm, options, data).frame_data()


def receive_packet(src64, src16, data, options=0):
    return ReceivePacket(src64, src16, options, data).frame_data()


def tx_status(frame_id, status):
    return TxStatus(frame_id, status).frame_data()


def transmit_status(frame_id, dest16, retries, delivery_status, discovery_status=0):
    return TransmitStatus(frame_id, dest16, retries, delivery_status,
                          discovery_status).frame_data()


def modem_status(status):
    return ModemStatus(status).frame_data()


# ------------------------------------------------------------------ stream reader


class FrameReader:
    """Incremental XBee frame reader that resynchronises after any fault.

    Bytes before a start byte are garbage.  A candidate frame that fails (length 0 or above
    ``MAX_FRAME_DATA``, bad checksum, or in API mode 2 a new 0x7E before it completes:
    truncated) is abandoned and the search resumes *at the byte after its start byte*, so a
    frame hidden inside a false candidate (possible in API mode 1) is still found.

    Counters: ``frames`` delivered, ``garbage_bytes`` (every byte not part of a delivered
    frame, once it is known not to be), ``bad_checksum``, ``bad_length``, ``truncated``.

    Zero-allocation use (node): ``n = reader.push(byte)``; when ``n`` is non-zero the frame
    data is ``reader.frame[:n]`` (``reader.view`` is a memoryview of it), valid until the next
    ``push``/``poll``.  A byte can complete more than one frame after a resync, so drain with
    ``poll()`` until it returns 0.  Host use: ``reader.feed(data) -> [bytes, ...]``.
    """

    def __init__(self, escaped=True):
        self.escaped = escaped
        self.frame = bytearray(MAX_FRAME_DATA)
        self.view = memoryview(self.frame)
        # Held bytes never exceed MAX_WIRE_BYTES before a push: a candidate is resolved by
        # the time it is that long, and what is left after a frame is shorter than before.
        self._raw = bytearray(MAX_WIRE_BYTES + 1)
        self._n = 0          # bytes held in _raw; _raw[0] is a start byte whenever _n > 0
        self.frames = 0
        self.garbage_bytes = 0
        self.bad_checksum = 0
        self.bad_length = 0
        self.truncated = 0
        self._restart()

    def _restart(self):
        self._pos = 1        # next byte of _raw to parse (0 is the start byte)
        self._got = 0        # unescaped bytes after the start byte parsed so far
        self._length = 0
        self._sum = 0
        self._esc = False

    def pending_bytes(self):
        """Bytes held for a frame not yet complete (counted nowhere else yet)."""
        return self._n

    def _discard(self, k):
        """Drop ``_raw[:k]`` and any non-start bytes after it (counted as garbage)."""
        raw = self._raw
        n = self._n
        while k < n and raw[k] != START:
            k += 1
            self.garbage_bytes += 1
        for i in range(k, n):
            raw[i - k] = raw[i]
        self._n = n - k
        self._restart()

    def _abandon(self):
        """The current candidate failed: its start byte is garbage; rescan after it."""
        self.garbage_bytes += 1
        self._discard(1)

    def push(self, byte):
        """Take one byte; return the frame-data length if a frame completed, else 0."""
        if self._n == 0 and byte != START:
            self.garbage_bytes += 1
            return 0
        self._raw[self._n] = byte
        self._n += 1
        return self.poll()

    def poll(self):
        """Parse held bytes; return the next complete frame's data length, or 0."""
        raw = self._raw
        escaped = self.escaped
        while self._n:
            while self._pos < self._n:
                byte = raw[self._pos]
                self._pos += 1
                if escaped:
                    if byte == START:
                        self.truncated += 1
                        self.garbage_bytes += self._pos - 1
                        self._discard(self._pos - 1)
                        break
                    if self._esc:
                        byte ^= ESCAPE_XOR
                        self._esc = False
                    elif byte == ESCAPE:
                        self._esc = True
                        continue
                got = self._got
                self._got = got + 1
                if got == 0:
                    self._length = byte << 8
                elif got == 1:
                    self._length |= byte
                    if self._length == 0 or self._length > MAX_FRAME_DATA:
                        self.bad_length += 1
                        self._abandon()
                        break
                elif got < self._length + 2:
                    self.frame[got - 2] = byte
                    self._sum += byte
                elif (self._sum + byte) & 0xFF == 0xFF:
                    length = self._length
                    self.frames += 1
                    self._discard(self._pos)
                    return length
                else:
                    self.bad_checksum += 1
                    self._abandon()
                    break
            else:
                return 0
        return 0

    def feed(self, data):
        """Take a chunk of bytes; return the complete frames' data (type byte first).

        The same frames and counters as pushing the bytes one by one, but the held buffer
        is filled a run at a time and parsed in one ``poll`` loop (the host takes a few
        hundred bytes per read).  When ``poll`` returns 0 every held byte belongs to one
        unresolved candidate, shorter than ``MAX_WIRE_BYTES``, so there is always room.
        """
        frames = []
        frame = self.frame
        raw = self._raw
        room = len(raw)
        i, end = 0, len(data)
        while i < end:
            while i < end and self._n == 0 and data[i] != START:
                self.garbage_bytes += 1
                i += 1
            held = self._n
            k = min(end - i, room - held)
            raw[held:held + k] = data[i:i + k]
            self._n = held + k
            i += k
            n = self.poll()
            while n:
                frames.append(bytes(frame[:n]))
                n = self.poll()
        return frames
