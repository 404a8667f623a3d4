"""Hokuyo SCIP 2.0 lines and replies (spec C-42-03320B §5–7, hardware.md §2).

Shared by the host's SCIP driver (``actimap.host.drivers.scip``) and the URG-04LX emulator
(``actimap.tools.emulators.hokuyo``), so both sides of the cable frame, sum and encode one
way.  A reply is a block of LF-terminated lines closed by an empty line: the echoed command,
a 2-character status with its sum, then the command's data lines, each with a sum character
(the low 6 bits of the byte sum, plus 0x30).  Numbers travel in SCIP's 6-bit encoding: each
character carries 6 bits plus 0x30, most significant first.

Written like ``protocol/xbee.py``: plain bytes and ints, no I/O, no clock, so it compiles with
mpy-cross and runs under MicroPython.  The two whole-scan helpers at the end convert a scan
to and from numpy arrays; they are host only and import numpy inside.
"""

LF = b"\n"
#: The status of a scan that streams (MD/MS data) and of any success.
STATUS_STREAM = b"99"
STATUS_OK = b"00"
#: Scan commands: M = stream, G = one scan; D = 3 characters a value, S = 2.
SCAN_COMMANDS = (b"MD", b"MS", b"GD", b"GS")
#: Characters a command's ``;string`` may hold (spec §6: letters, digits, space, ``._+@``).
STRING_CHARS = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789 ._+@"
#: Data characters a line may carry before its sum (a 64-character block, then LF).
DATA_LINE_CHARS = 64


def scip_sum(body):
    """The sum character of a line: low 6 bits of the byte sum, plus 0x30 (one byte)."""
    return bytes(((sum(body) & 0x3F) + 0x30,))


def line_ok(line):
    """True if ``line`` (without LF) ends with the right sum character of what precedes it."""
    return len(line) >= 2 and line[-1] == (sum(line[:-1]) & 0x3F) + 0x30


def encode_int(value, chars):
    """``value`` in SCIP's ``chars``-character 6-bit encoding (most significant first)."""
    return bytes([((value >> (6 * (chars - 1 - i))) & 0x3F) + 0x30 for i in range(chars)])


def decode_int(text):
    """The integer carried by SCIP-encoded characters ``text`` (bytes)."""
    value = 0
    for char in text:
        value = (value << 6) | ((char - 0x30) & 0x3F)
    return value


def data_lines(encoded):
    """Split encoded scan data into SCIP data lines: ≤64 characters, each with its sum and LF."""
    out = bytearray()
    for i in range(0, len(encoded), DATA_LINE_CHARS):
        chunk = encoded[i:i + DATA_LINE_CHARS]
        out += chunk
        out += scip_sum(chunk)
        out += LF
    return bytes(out)


def status_line(status):
    """A 2-character status (bytes) with its sum and LF, e.g. ``b"00P\\n"``."""
    return status + scip_sum(status) + LF


def info_line(key, value):
    """A ``KEY:value;S`` line of VV/PP/II: the sum excludes the ``;`` (hardware.md §2)."""
    body = ("%s:%s" % (key, value)).encode("ascii")
    return body + b";" + scip_sum(body) + LF


def parse_info(lines):
    """``KEY:value;S`` lines → dict of str → str; lines with a bad sum are left out.

    urg_library also accepts the sum computed with the ``;``, so both forms pass here.
    """
    info = {}
    for line in lines:
        if len(line) < 4 or b":" not in line:
            continue
        body = line[:-2] if line[-2:-1] == b";" else line[:-1]
        if line[-1] not in ((sum(body) & 0x3F) + 0x30, (sum(line[:-1]) & 0x3F) + 0x30):
            continue
        key, _, value = body.partition(b":")
        info[key.decode("ascii", "replace")] = value.rstrip(b";").decode("ascii", "replace")
    return info


class ScanRequest:
    """One MD/MS/GD/GS request: which steps, grouped by how many, with how many chars each."""

    def __init__(self, start, end, cluster=1, command="MD", interval=0, scans=0):
        if command not in ("MD", "MS", "GD", "GS"):
            raise ValueError("not a SCIP scan command: %r" % (command,))
        self.start, self.end = start, end
        self.cluster = max(1, cluster)
        self.command = command
        self.interval, self.scans = interval, scans
        self.chars = 3 if command[1] == "D" else 2
        self.points = -(-(end - start + 1) // self.cluster)

    def line(self):
        text = "%s%04d%04d%02d" % (self.command, self.start, self.end, self.cluster)
        if self.command[0] == "M":
            text += "%d%02d" % (self.interval, self.scans)
        return text.encode("ascii")

    def echo_prefix(self):
        """What every streamed scan's echo starts with (the last 2 digits count down)."""
        line = self.line()
        return line[:-2] if self.command[0] == "M" else line


def parse_scan_params(params, multi, max_step):
    """The digits after a scan command → ``(start, end, cluster, interval, scans)``, or the
    2-byte status of the first bad field (spec §7: 0C length, 01 start, 02 end, 03 cluster,
    06 interval, 07 scans, 04 end past the device's ``max_step``, 05 end before start).
    ``cluster`` 0 means 1."""
    want = 13 if multi else 10
    if len(params) != want:
        return b"0C"
    fields = [(params[0:4], b"01"), (params[4:8], b"02"), (params[8:10], b"03")]
    if multi:
        fields += [(params[10:11], b"06"), (params[11:13], b"07")]
    for text, status in fields:
        if not text.isdigit():
            return status
    start, end, cluster = int(params[0:4]), int(params[4:8]), int(params[8:10])
    if end > max_step:
        return b"04"
    if end < start:
        return b"05"
    if multi:
        return start, end, max(1, cluster), int(params[10:11]), int(params[11:13])
    return start, end, max(1, cluster), 0, 0


def decode_block(block, request):
    """A reply block (lines without the final LF LF) → (timestamp_ms, encoded values) or a
    reason.

    The encoded values are the data lines' characters joined (``request.points`` values of
    ``request.chars`` characters each; :func:`decode_values` makes them numbers).  Returns
    ``(None, reason)`` for a block that is not a good scan for ``request``: ``"status XX"``
    for a well-formed non-scan status, ``"garbled"`` otherwise.
    """
    lines = block.split(LF)
    if len(lines) < 2:
        return None, "garbled"
    status = lines[1]
    if not line_ok(status) or len(status) != 3:
        return None, "garbled"
    if status[:2] not in (STATUS_STREAM, STATUS_OK) or len(lines) == 2:
        return None, "status " + status[:2].decode("ascii", "replace")
    if len(lines) < 4 or not line_ok(lines[2]) or len(lines[2]) != 5:
        return None, "garbled"
    payload = bytearray()
    for line in lines[3:]:
        if not line_ok(line) or len(line) > DATA_LINE_CHARS + 1:
            return None, "garbled"
        payload += line[:-1]
    if len(payload) != request.points * request.chars:
        return None, "garbled"
    return decode_int(lines[2][:4]), bytes(payload)


def encode_values(values, chars):
    """Host only: non-negative ints (a numpy array) → the concatenated ``chars``-character
    encodings, one scan at once."""
    import numpy as np
    values = np.asarray(values, dtype=np.int64)
    shifts = 6 * np.arange(chars - 1, -1, -1)
    digits = ((values[:, None] >> shifts) & 0x3F) + 0x30
    return digits.astype(np.uint8).tobytes()


def decode_values(data, chars):
    """Host only: concatenated ``chars``-character encodings (bytes) → numpy int array."""
    import numpy as np
    digits = (np.frombuffer(data, dtype=np.uint8).reshape(-1, chars).astype(np.int64)
              - 0x30) & 0x3F
    value = digits[:, 0]
    for i in range(1, chars):
        value = (value << 6) | digits[:, i]
    return value
