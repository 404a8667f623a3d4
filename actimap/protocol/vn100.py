"""VectorNav VN-100 serial protocol: ASCII sentences and binary output packets.

ASCII: ``$`` + ``VN`` + 3-letter command + ``,fields`` + ``*`` + check + ``\\r\\n``, where the
check is the 8-bit XOR of the bytes between ``$`` and ``*`` (2 hex digits), the CRC-16/XMODEM
of the same bytes (4 hex digits), or ``XX`` (unchecked).  Binary: sync 0xFA, group byte,
one little-endian u16 field mask per group, little-endian payload, big-endian CRC-16 over
everything after the sync byte.  Facts and sources: ``docs/protocol.md``.

Host paths (``command``, ``parse``, ``SentenceReader.feed``, ``decode_binary``) allocate
freely; the node's path (``SentenceReader.push`` into a preallocated line buffer, then
``parse_ymr_into`` into an ``array('h')``) allocates nothing and uses no floats.
"""

try:
    from micropython import const
except ImportError:  # CPython
    def const(value):
        return value

import struct

from . import motion

CHECKSUM8 = const(1)
CRC16 = const(2)
NO_CHECK = const(0)

#: The VN-100's serial input buffer (and our line buffer): 256 characters.
MAX_LINE = const(256)

_DOLLAR = const(0x24)
_STAR = const(0x2A)
_COMMA = const(0x2C)
_CR = const(0x0D)
_LF = const(0x0A)
_PLUS = const(0x2B)
_MINUS = const(0x2D)
_DOT = const(0x2E)
_X = const(0x58)

#: ``$VNERR`` codes (UM004 §4.5).
ERRORS = {
    1: "hard fault", 2: "serial buffer overflow", 3: "invalid checksum",
    4: "invalid command", 5: "not enough parameters", 6: "too many parameters",
    7: "invalid parameter", 8: "invalid register", 9: "unauthorized access",
    10: "watchdog reset", 11: "output buffer overflow", 12: "insufficient baud rate",
    255: "error buffer overflow",
}

#: Register 6 (ADOR) values for the async ASCII outputs.
ADOR_OFF = const(0)
ADOR_YMR = const(14)
#: Register 7 (ADOF) rates the VN-100 accepts, Hz.
OUTPUT_RATES_HZ = (1, 2, 4, 5, 10, 20, 25, 40, 50, 100, 200)
#: Register 5 baud rates.
BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 128000, 230400, 460800, 921600)


class Vn100Error(ValueError):
    """Base of every VN-100 protocol error."""


class Vn100FormatError(Vn100Error):
    """A sentence or packet that is not laid out as the VN-100 protocol says."""


class Vn100ChecksumError(Vn100Error):
    """A sentence or packet whose checksum or CRC does not match its contents."""


class Vn100SensorError(Vn100Error):
    """The sensor answered ``$VNERR``; ``code`` is the error number."""

    def __init__(self, code):
        Vn100Error.__init__(self, "VN-100 error %d (%s)" % (code, ERRORS.get(code, "unknown")))
        self.code = code


def _as_bytes(data):
    return data.encode() if isinstance(data, str) else data


def checksum8(data, start=0, end=None):
    """8-bit XOR checksum of ``data[start:end]`` (the bytes between ``$`` and ``*``)."""
    data = _as_bytes(data)
    if end is None:
        end = len(data)
    value = 0
    for i in range(start, end):
        value ^= data[i]
    return value


def crc16(data, start=0, end=None):
    """CRC-16/XMODEM (poly 0x1021, init 0) of ``data[start:end]``; = ``crc_hqx(data, 0)``."""
    data = _as_bytes(data)
    if end is None:
        end = len(data)
    crc = 0
    for i in range(start, end):
        crc ^= data[i] << 8
        for _ in range(8):
            if crc & 0x8000:
                crc = ((crc << 1) ^ 0x1021) & 0xFFFF
            else:
                crc = (crc << 1) & 0xFFFF
    return crc


def command(body, mode=CHECKSUM8):
    """A complete sentence for ``body`` (e.g. ``"VNWRG,07,20"``): ``$body*CS\\r\\n`` as bytes."""
    body = _as_bytes(body)
    for c in body:
        if c == _DOLLAR or c == _STAR or c == _CR or c == _LF:
            raise Vn100FormatError("command body %r must not contain '$', '*', CR or LF"
                                   % (bytes(body),))
    if mode == CHECKSUM8:
        check = b"%02X" % checksum8(body)
    elif mode == CRC16:
        check = b"%04X" % crc16(body)
    elif mode == NO_CHECK:
        check = b"XX"
    else:
        raise Vn100Error("unknown checksum mode %r" % (mode,))
    return b"$" + body + b"*" + check + b"\r\n"


class Sentence:
    """A parsed ASCII sentence: ``header`` (e.g. ``"VNYMR"``), ``fields`` (list of str),
    ``check_mode`` (CHECKSUM8, CRC16 or NO_CHECK as found on the wire)."""

    def __init__(self, header, fields, check_mode):
        self.header = header
        self.fields = fields
        self.check_mode = check_mode

    def __eq__(self, other):
        return (isinstance(other, Sentence) and self.header == other.header
                and self.fields == other.fields and self.check_mode == other.check_mode)

    def __repr__(self):
        return "Sentence(%r, %r, mode=%d)" % (self.header, self.fields, self.check_mode)


def _hex_value(data, start, end):
    """The value of hex digits ``data[start:end]``, or -1 if any is not a hex digit."""
    value = 0
    for i in range(start, end):
        c = data[i]
        if 0x30 <= c <= 0x39:
            digit = c - 0x30
        elif 0x41 <= c <= 0x46:
            digit = c - 0x37
        elif 0x61 <= c <= 0x66:
            digit = c - 0x57
        else:
            return -1
        value = (value << 4) | digit
    return value


def _check_sentence(data, star, end):
    """Verify the check after ``data[star]`` ending at ``end``; return the mode or a
    negative code: -1 bad layout, -2 mismatch.  Allocates nothing."""
    digits = end - star - 1
    if digits == 2 and data[star + 1] == _X and data[star + 2] == _X:
        return NO_CHECK
    if digits == 2:
        expected = _hex_value(data, star + 1, end)
        if expected < 0:
            return -1
        return CHECKSUM8 if checksum8(data, 1, star) == expected else -2
    if digits == 4:
        expected = _hex_value(data, star + 1, end)
        if expected < 0:
            return -1
        return CRC16 if crc16(data, 1, star) == expected else -2
    return -1


def _line_end(data, n):
    """Length of ``data[:n]`` without its trailing CR/LF characters."""
    while n > 0 and (data[n - 1] == _LF or data[n - 1] == _CR):
        n -= 1
    return n


def parse(line):
    """Parse one sentence (bytes or str, trailing ``\\r\\n`` optional) to a ``Sentence``.

    Raises ``Vn100FormatError`` (no ``$``, no ``*``, a check that is not 2 or 4 hex digits or
    ``XX``, non-ASCII) or ``Vn100ChecksumError`` (check does not match).
    """
    data = _as_bytes(line)
    end = _line_end(data, len(data))
    if end == 0 or data[0] != _DOLLAR:
        raise Vn100FormatError("sentence does not start with '$': %r" % (bytes(data[:40]),))
    star = -1
    for i in range(end - 1, 0, -1):
        if data[i] == _STAR:
            star = i
            break
    if star < 0:
        raise Vn100FormatError("sentence has no '*' before its checksum: %r"
                               % (bytes(data[:40]),))
    mode = _check_sentence(data, star, end)
    if mode == -1:
        raise Vn100FormatError("checksum field %r is neither 2 hex digits, 4 hex digits nor "
                               "XX" % (bytes(data[star + 1:end]),))
    if mode == -2:
        raise Vn100ChecksumError("checksum %r does not match %r" % (
            bytes(data[star + 1:end]), bytes(data[1:star])))
    try:
        text = bytes(data[1:star]).decode()
    except UnicodeError:
        raise Vn100FormatError("sentence is not ASCII: %r" % (bytes(data[:40]),))
    parts = text.split(",")
    return Sentence(parts[0], parts[1:], mode)


def error_code(sentence):
    """The code of a ``$VNERR`` sentence; digits-only codes are decimal, others hex.

    vnproglib writes codes in hex (``0C``), other firmware/clients in decimal (``12``); the
    valid codes (1-12, 255) read the same either way under this rule.
    """
    if sentence.header != "VNERR" or len(sentence.fields) < 1:
        raise Vn100FormatError("not a $VNERR sentence: %r" % (sentence,))
    text = sentence.fields[0].strip()
    try:
        return int(text, 10) if text.isdigit() else int(text, 16)
    except ValueError:
        raise Vn100FormatError("$VNERR code %r is neither decimal nor hex" % (text,))


def raise_for_error(sentence):
    """Raise ``Vn100SensorError`` if ``sentence`` is ``$VNERR``; otherwise return it."""
    if sentence.header == "VNERR":
        raise Vn100SensorError(error_code(sentence))
    return sentence


class SentenceReader:
    """Splits a VN-100 byte stream into ``$...\\n`` lines, skipping and counting the rest.

    ``garbage_bytes``: bytes outside any line (binary packets, noise, a line cut short by a
    new ``$``).  ``overflow``: lines longer than ``MAX_LINE`` (dropped whole).  ``lines``:
    complete lines delivered.

    Zero-allocation use (node): ``n = reader.push(byte)``, or for a whole UART chunk
    ``i = reader.scan(buf, i, end)`` then ``n = reader.ready``; when ``n`` is non-zero,
    ``reader.line[:n]`` holds the line from ``$`` through ``\\n``, valid until the next call.
    Host use: ``reader.feed(data) -> [bytes, ...]``.
    """

    def __init__(self):
        self.line = bytearray(MAX_LINE)
        self._n = 0
        self._skipping = False   # inside an over-long line: drop until its end
        self.lines = 0
        self.garbage_bytes = 0
        self.overflow = 0
        self.ready = 0
        self._one = bytearray(1)

    def pending_bytes(self):
        """Bytes held for a line not yet complete."""
        return self._n

    def scan(self, data, start, end):
        """Consume ``data[start:end]`` up to and including the first line end.

        Returns the index after the last byte consumed; ``self.ready`` is then the length of
        the line completed there (in ``self.line``), or 0.  The node calls this on the chunk
        its UART ``readinto`` gave it, saving a call per byte.  Allocates nothing.
        """
        line = self.line
        n = self._n
        skipping = self._skipping
        garbage = 0
        ready = 0
        i = start
        while i < end:
            byte = data[i]
            i += 1
            if byte == _DOLLAR:
                garbage += n          # a line cut short by a new start
                skipping = False
                line[0] = byte
                n = 1
            elif skipping:
                garbage += 1
                if byte == _LF:
                    skipping = False
            elif n == 0:
                garbage += 1
            elif n >= MAX_LINE:
                self.overflow += 1
                garbage += n + 1
                n = 0
                skipping = byte != _LF
            else:
                line[n] = byte
                n += 1
                if byte == _LF:
                    ready = n
                    n = 0
                    self.lines += 1
                    break
        self._n = n
        self._skipping = skipping
        self.garbage_bytes += garbage
        self.ready = ready
        return i

    def push(self, byte):
        """Take one byte; return the line length if it completed a line, else 0."""
        self._one[0] = byte
        self.scan(self._one, 0, 1)
        return self.ready

    def feed(self, data):
        """Take a chunk of bytes; return the complete lines (``$`` through ``\\n``)."""
        out = []
        i = 0
        end = len(data)
        while i < end:
            i = self.scan(data, i, end)
            if self.ready:
                out.append(bytes(self.line[:self.ready]))
        return out


# ------------------------------------------------------------------ $VNYMR (register 27)

#: Slot in the motion sample of each $VNYMR field (YMR order: ypr, mag, accel, gyro).
_YMR_SLOT = (0, 1, 2, 9, 10, 11, 3, 4, 5, 6, 7, 8)
_YMR_HEADER = b"$VNYMR,"
_YMR_HEADER_XOR = const(0x56 ^ 0x4E ^ 0x59 ^ 0x4D ^ 0x52 ^ 0x2C)   # "VNYMR,"
_MICRO_DIGITS = const(6)
# A magnitude that would reach 10 * _MICRO_LIMIT becomes _MICRO_HUGE (beyond every field's
# int16 full scale, so it saturates).  Both stay below 2**30, the small-int limit of a
# 32-bit board: a corrupt field can never make a long int, which would allocate.
_MICRO_LIMIT = const(100000000)
_MICRO_HUGE = const(1000000000)


def parse_ymr_into(buf, n, out):
    """Parse the ``$VNYMR,...*CS\\r\\n`` sentence in ``buf[:n]`` into ``out`` (12 ints).

    ``out`` (an ``array('h')``) receives the sample in ``motion.SAMPLE_FIELDS`` order and
    ``motion`` scales, rounded half away from zero and saturated to int16.  Extra fields
    after the 12 (register 30 counters) are ignored.  Returns False, leaving ``out``
    partly written, for anything else: other headers, bad checksum, a malformed number.
    One pass over the bytes (the 8-bit checksum is accumulated while the digits are read);
    no allocation, no floats.
    """
    end = _line_end(buf, n)
    if end < 9:
        return False
    for i in range(7):
        if buf[i] != _YMR_HEADER[i]:
            return False
    star = end - 3
    expected = -1                 # 8-bit checksum to match; -1 = none (XX or CRC)
    if buf[star] == _STAR:
        if buf[star + 1] != _X or buf[star + 2] != _X:
            expected = _hex_value(buf, star + 1, end)
            if expected < 0:
                return False
    else:
        star = end - 5
        if star < 7 or buf[star] != _STAR or _check_sentence(buf, star, end) != CRC16:
            return False
    lsb = motion.SAMPLE_LSB_MICRO
    slots = _YMR_SLOT
    check = _YMR_HEADER_XOR
    field = 0
    value = 0
    digits = 0
    frac = -1                     # digits after the point; -1 before the point
    negative = False
    fresh = True                  # at the first character of a field (a sign may follow)
    for pos in range(7, star + 1):
        c = buf[pos]
        if pos < star:
            check ^= c
        if field >= 12:           # register-30 extras: checksummed, not parsed
            continue
        if 0x30 <= c <= 0x39:
            if frac < _MICRO_DIGITS:
                value = value * 10 + (c - 0x30) if value < _MICRO_LIMIT else _MICRO_HUGE
                if frac >= 0:
                    frac += 1
            digits += 1
            fresh = False
        elif c == _COMMA or pos == star:
            if digits == 0:
                return False
            if frac < 0:
                frac = 0
            while frac < _MICRO_DIGITS:
                value = value * 10 if value < _MICRO_LIMIT else _MICRO_HUGE
                frac += 1
            slot = slots[field]
            step = lsb[slot]
            value = (value + (step >> 1)) // step
            if negative:
                out[slot] = -32768 if value > 32768 else -value
            else:
                out[slot] = 32767 if value > 32767 else value
            field += 1
            value = 0
            digits = 0
            frac = -1
            negative = False
            fresh = True
        elif c == _DOT and frac < 0:
            frac = 0
            fresh = False
        elif fresh and (c == _PLUS or c == _MINUS):
            negative = c == _MINUS
            fresh = False
        else:
            return False
    if field < 12:
        return False
    return expected < 0 or check == expected


def ymr_register_values(ypr_deg, mag_gauss, accel_mps2, gyro_rps):
    """The 12 register-27 values as the VN-100 prints them (signed, fixed width).

    ``+006.380,+000.023,-001.953,+1.0640,...``: used for ``$VNYMR`` async output and for the
    ``$VNRRG,27,...`` reply.  Arguments are 3-sequences in the VN-100's NED body frame.
    """
    parts = ["%+08.3f" % v for v in ypr_deg]
    parts += ["%+07.4f" % v for v in mag_gauss]
    parts += ["%+07.3f" % v for v in accel_mps2]
    parts += ["%+09.6f" % v for v in gyro_rps]
    return ",".join(parts)


def ymr_sentence(ypr_deg, mag_gauss, accel_mps2, gyro_rps, mode=CHECKSUM8):
    """A complete ``$VNYMR`` async output sentence (bytes, with check and CRLF)."""
    return command("VNYMR," + ymr_register_values(ypr_deg, mag_gauss, accel_mps2, gyro_rps),
                   mode)


#: The most a YMR value may be, by group: yaw/pitch/roll (deg), magnetic (gauss),
#: acceleration (m/s^2), angular rate (rad/s) — the VN-100's measuring ranges (+-16 g,
#: +-2000 deg/s, +-2.5 gauss: the ranges protocol/motion.py's scales cover), with room.
YMR_LIMITS = (360.0, 2.5 * 1.25, 16 * 9.80665 * 1.25, 2000 * 3.14159265 / 180 * 1.25)


def ymr_values(sentence):
    """Host side: (ypr_deg, mag_gauss, accel_mps2, gyro_rps) floats of a YMR / reg-27 reply."""
    fields = sentence.fields
    if sentence.header == "VNRRG":
        if not fields or fields[0].lstrip("0") != "27":
            raise Vn100FormatError("register reply is not register 27: %r" % (sentence,))
        fields = fields[1:]
    elif sentence.header != "VNYMR":
        raise Vn100FormatError("not a $VNYMR sentence: %r" % (sentence,))
    if len(fields) < 12:
        raise Vn100FormatError("YMR needs 12 values, got %d" % len(fields))
    try:
        v = [float(f) for f in fields[:12]]
    except ValueError:
        raise Vn100FormatError("YMR has a value that is not a number: %r" % (fields[:12],))
    for i, x in enumerate(v):
        # x - x is NaN for NaN and +-inf; beyond the sensor's ranges no VN-100 reads
        if x - x != 0 or abs(x) > YMR_LIMITS[i // 3]:
            raise Vn100FormatError("YMR value %r is outside what a VN-100 measures: %r"
                                   % (x, fields[:12]))
    return tuple(v[0:3]), tuple(v[3:6]), tuple(v[6:9]), tuple(v[9:12])


# ------------------------------------------------------------------ binary output packets

SYNC = const(0xFA)

#: Binary groups (bit of the group byte) and their fields by bit: (name, struct format).
#: Sizes follow vnproglib's BinaryGroupLengths; names we do not decode keep raw bytes ("Ns").
GROUPS = (
    ("common", (
        ("time_startup", "Q"), ("time_gps", "Q"), ("time_syncin", "Q"),
        ("yaw_pitch_roll", "3f"), ("quaternion", "4f"), ("angular_rate", "3f"),
        ("position", "3d"), ("velocity", "3f"), ("accel", "3f"), ("imu", "6f"),
        ("mag_pres", "5f"), ("delta_theta", "7f"), ("ins_status", "H"),
        ("sync_in_cnt", "I"), ("time_gps_pps", "Q"))),
    ("time", (
        ("time_startup", "Q"), ("time_gps", "Q"), ("gps_tow", "Q"), ("gps_week", "H"),
        ("time_syncin", "Q"), ("time_gps_pps", "Q"), ("time_utc", "8s"),
        ("sync_in_cnt", "I"), ("sync_out_cnt", "I"), ("time_status", "B"))),
    ("imu", (
        ("imu_status", "H"), ("uncomp_mag", "3f"), ("uncomp_accel", "3f"),
        ("uncomp_gyro", "3f"), ("temp", "f"), ("pres", "f"), ("delta_theta", "4f"),
        ("delta_vel", "3f"), ("mag", "3f"), ("accel", "3f"), ("angular_rate", "3f"),
        ("sens_sat", "H"), ("raw", "40s"))),
    None,  # group 4 (GPS): not used on the VN-100
    ("attitude", (
        ("vpe_status", "H"), ("yaw_pitch_roll", "3f"), ("quaternion", "4f"), ("dcm", "9f"),
        ("mag_ned", "3f"), ("accel_ned", "3f"), ("linear_accel_body", "3f"),
        ("linear_accel_ned", "3f"), ("ypr_u", "3f"), ("field9", "12s"), ("field10", "28s"),
        ("field11", "24s"), ("field12", "12s"))),
)


def _group_fields(group_bit):
    if group_bit >= len(GROUPS) or GROUPS[group_bit] is None:
        raise Vn100FormatError("binary group bit %d is not used on the VN-100" % group_bit)
    return GROUPS[group_bit]


def binary_payload_length(groups, masks):
    """Payload bytes for a group byte and its field masks; ``Vn100FormatError`` if unknown."""
    total = 0
    k = 0
    for bit in range(8):
        if groups & (1 << bit):
            name, fields = _group_fields(bit)
            mask = masks[k]
            k += 1
            for fbit in range(16):
                if mask & (1 << fbit):
                    if fbit >= len(fields):
                        raise Vn100FormatError("field bit %d of group %s is not defined"
                                               % (fbit, name))
                    total += struct.calcsize("<" + fields[fbit][1])
    return total


def encode_binary(values):
    """Build a binary output packet from ``{group: {field: value(s)}}`` (emulator, tests).

    Fields are written in protocol order whatever the dict order; values are a number, a
    sequence of numbers, or bytes for raw fields.
    """
    groups = 0
    masks = []
    payload = b""
    for bit, entry in enumerate(GROUPS):
        if entry is None or entry[0] not in values:
            continue
        name, fields = entry
        wanted = values[name]
        unknown = set(wanted) - set(f[0] for f in fields)
        if unknown:
            raise Vn100FormatError("group %s has no field %s" % (name, ", ".join(sorted(unknown))))
        groups |= 1 << bit
        mask = 0
        for fbit, (field, fmt) in enumerate(fields):
            if field in wanted:
                mask |= 1 << fbit
                value = wanted[field]
                if not isinstance(value, (tuple, list)):
                    value = (value,)
                payload += struct.pack("<" + fmt, *value)
        masks.append(mask)
    if not groups:
        raise Vn100FormatError("a binary packet needs at least one group")
    body = bytes((groups,)) + b"".join(struct.pack("<H", m) for m in masks) + payload
    crc = crc16(body)
    return bytes((SYNC,)) + body + bytes((crc >> 8, crc & 0xFF))


def _binary_header(packet):
    """(groups, masks, header length) of a packet starting with the sync byte, or None if
    the packet is too short to hold its header yet."""
    if len(packet) < 2:
        return None
    groups = packet[1]
    count = 0
    for bit in range(8):
        if groups & (1 << bit):
            count += 1
    if len(packet) < 2 + 2 * count:
        return None
    masks = [packet[2 + 2 * i] | (packet[3 + 2 * i] << 8) for i in range(count)]
    return groups, masks, 2 + 2 * count


def decode_binary(packet):
    """Decode one binary output packet to ``{group: {field: value or tuple}}``.

    Raises ``Vn100FormatError`` (no sync, unknown group/field, wrong length) or
    ``Vn100ChecksumError`` (CRC mismatch).
    """
    if len(packet) < 1 or packet[0] != SYNC:
        raise Vn100FormatError("binary packet does not start with sync byte 0xFA")
    header = _binary_header(packet)
    if header is None:
        raise Vn100FormatError("binary packet of %d bytes is too short for its header"
                               % len(packet))
    groups, masks, offset = header
    if groups == 0:
        raise Vn100FormatError("binary packet selects no group")
    expected = offset + binary_payload_length(groups, masks) + 2
    if len(packet) != expected:
        raise Vn100FormatError("binary packet has %d bytes, its masks say %d"
                               % (len(packet), expected))
    if crc16(packet, 1, len(packet)) != 0:
        raise Vn100ChecksumError("binary packet CRC mismatch")
    out = {}
    k = 0
    for bit in range(8):
        if not groups & (1 << bit):
            continue
        name, fields = _group_fields(bit)
        mask = masks[k]
        k += 1
        decoded = {}
        for fbit in range(len(fields)):
            if mask & (1 << fbit):
                field, fmt = fields[fbit]
                values = struct.unpack_from("<" + fmt, packet, offset)
                offset += struct.calcsize("<" + fmt)
                decoded[field] = values[0] if len(values) == 1 else values
        out[name] = decoded
    return out


class BinaryReader:
    """Finds binary output packets in a byte stream (which may also carry ASCII lines).

    A candidate at a 0xFA whose groups are unknown or whose CRC fails is abandoned and the
    search resumes at the byte after it.  Counters: ``packets``, ``garbage_bytes``,
    ``bad_crc``, ``bad_header``.
    """

    MAX_PACKET = 600

    def __init__(self):
        self._buf = b""
        self.packets = 0
        self.garbage_bytes = 0
        self.bad_crc = 0
        self.bad_header = 0

    def feed(self, data):
        """Take a chunk of bytes; return complete, CRC-checked packets (bytes, with sync)."""
        buf = self._buf + bytes(data)
        out = []
        start = 0
        while True:
            found = buf.find(bytes((SYNC,)), start)
            if found < 0:
                self.garbage_bytes += len(buf) - start
                start = len(buf)
                break
            self.garbage_bytes += found - start
            start = found
            header = _binary_header(memoryview(buf)[start:])
            if header is None:
                break
            groups, masks, offset = header
            try:
                if groups == 0:
                    raise Vn100FormatError("no group")
                total = offset + binary_payload_length(groups, masks) + 2
            except Vn100FormatError:
                self.bad_header += 1
                self.garbage_bytes += 1
                start += 1
                continue
            if len(buf) - start < total:
                break
            if crc16(buf, start + 1, start + total) != 0:
                self.bad_crc += 1
                self.garbage_bytes += 1
                start += 1
                continue
            out.append(bytes(buf[start:start + total]))
            self.packets += 1
            start += total
        self._buf = buf[start:]
        return out


def binary_output_body(register, async_mode, rate_divisor, fields):
    """Body of ``$VNWRG,75..77`` configuring a binary output: ``fields`` maps group names to
    lists of field names, e.g. ``{"common": ["time_startup", "yaw_pitch_roll"]}``.

    Output rate = 800 Hz / ``rate_divisor`` on the VN-100.
    """
    if register not in (75, 76, 77):
        raise Vn100Error("binary output registers are 75, 76 and 77, not %r" % (register,))
    groups = 0
    masks = []
    for bit, entry in enumerate(GROUPS):
        if entry is None or entry[0] not in fields:
            continue
        names = [f[0] for f in entry[1]]
        mask = 0
        for field in fields[entry[0]]:
            if field not in names:
                raise Vn100FormatError("group %s has no field %s" % (entry[0], field))
            mask |= 1 << names.index(field)
        groups |= 1 << bit
        masks.append(mask)
    return "VNWRG,%d,%d,%d,%X,%s" % (register, async_mode, rate_divisor, groups,
                                     ",".join("%04X" % m for m in masks))
