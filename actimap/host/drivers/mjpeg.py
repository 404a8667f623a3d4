"""MJPEG over HTTP, sans I/O: bytes of an IP camera's stream in, complete JPEG payloads out.

An IP camera (and the camera emulator, ``actimap/tools/emulators/camera.py``) answers
``GET /stream.mjpg`` with an HTTP response whose body is ``multipart/x-mixed-replace``: one
part per frame, each ``--BOUNDARY`` CRLF, headers (``Content-Type: image/jpeg``,
``Content-Length: N``), CRLF, N bytes of JPEG, CRLF.  :class:`MjpegParser` takes whatever
bytes arrive, in any chunks, and returns each JPEG as soon as its last byte is in — the
parser does no I/O and reads no clock, so the same code parses a socket's stream and a
simulated link's (docs/camera.md, "Simulated time").

Robustness, because a link can deliver junk (a reconnect that catches the tail of the
previous stream, corrupted bytes): anything that is not a well-formed part is skipped
and counted in ``skipped`` while the parser hunts for the next boundary; a part is
accepted only if it starts with the JPEG start-of-image marker and ends with end-of-image.
A part is delimited by its ``Content-Length`` (so a frame is out the moment it is whole,
not when the next part begins), and the length is distrusted when the boundary delimiter
turns up before the part would end (RFC 2046: a body never contains its delimiter), so a
corrupted length costs one frame, never a stall.  Without ``Content-Length`` the part
runs to the next delimiter.
"""

from __future__ import annotations

import re

#: JPEG start-of-image and end-of-image markers.
SOI, EOI = b"\xff\xd8", b"\xff\xd9"
#: The longest response head / part head accepted before the bytes count as junk.
MAX_HEAD_BYTES = 8192
MAX_PART_HEAD_BYTES = 1024
#: The largest JPEG a part may carry (a 4K frame at high quality is well below).
MAX_PART_BYTES = 8 * 1024 * 1024

#: The most pixels a frame may have (docs/limits.md: a camera is at most 4096 x 4096).  A
#: JPEG's frame header states its size and the decoder allocates that much before reading
#: a pixel: a 16 x 16 JPEG whose header claims 30000 x 30000 cost OpenCV 5 GB and 56 s.
MAX_FRAME_PIXELS = 4096 * 4096

_STATUS_LINE = re.compile(rb"HTTP/1\.[01] (\d{3})(?: ([^\r\n]*))?")
_BOUNDARY = re.compile(r'boundary=(?:"([^"]+)"|([^;\s]+))', re.IGNORECASE)


class MjpegError(ValueError):
    """The camera answered, but not with an MJPEG stream (an HTTP error, or no boundary)."""


def request(path: str = "/stream.mjpg", host: str = "camera") -> bytes:
    """The HTTP/1.0 GET a client sends for the stream (what OpenCV's FFmpeg backend sends,
    less its optional headers)."""
    return (
        f"GET {path} HTTP/1.0\r\nHost: {host}\r\nUser-Agent: actimap\r\n"
        "Accept: multipart/x-mixed-replace\r\n\r\n"
    ).encode("latin-1")


def _headers(lines: list[bytes]) -> dict[str, str]:
    """``Name: value`` lines as a dict with lower-case names (junk lines are ignored)."""
    headers = {}
    for line in lines:
        name, sep, value = line.partition(b":")
        if sep:
            headers[name.strip().decode("latin-1").lower()] = value.strip().decode("latin-1")
    return headers


class MjpegParser:
    """Feed it a stream's bytes; it returns the JPEG payloads completed by each feed.

    ``MjpegParser()`` expects the HTTP response first (its status must be 200 and its
    ``Content-Type`` carry the boundary); ``MjpegParser(boundary=b"...")`` parses a bare
    multipart body.  Counters: ``parts`` accepted, ``rejected`` (well-framed but not a
    whole JPEG, or a distrusted length), ``skipped`` bytes that were in no accepted part
    nor the response head; ``pending`` bytes are held until more arrive.  ``ended`` once
    the closing delimiter (``--BOUNDARY--``) has arrived.
    """

    def __init__(self, boundary: bytes | None = None, max_part_bytes: int = MAX_PART_BYTES) -> None:
        self.status: int | None = None if boundary is None else 200
        self.headers: dict[str, str] = {}
        self.boundary: bytes | None = None
        self.max_part_bytes = int(max_part_bytes)
        self.parts = 0
        self.rejected = 0
        self.skipped = 0
        self.ended = False
        self._buf = bytearray()
        self._eat_crlf = False  # a part's trailing CRLF may still be to come
        if boundary is not None:
            self._set_boundary(boundary)

    @property
    def pending(self) -> int:
        return len(self._buf)

    def _set_boundary(self, boundary: bytes) -> None:
        self.boundary = boundary
        self._marker = b"--" + boundary
        self._delimiter = b"\r\n" + self._marker

    def _skip(self, n: int) -> None:
        self.skipped += n
        del self._buf[:n]

    def feed(self, data: bytes) -> list[bytes]:
        """Take ``data`` (any slice of the stream); the JPEGs it completed, in order.

        Raises :class:`MjpegError` if the response head says this is not a stream.
        """
        self._buf += data
        out: list[bytes] = []
        while not self.ended:
            if self._eat_crlf:
                if self._buf in (b"", b"\r"):
                    break  # wait: the CRLF may be on its way
                self._eat_crlf = False
                if self._buf.startswith(b"\r\n"):
                    del self._buf[:2]
            step = self._head() if self.boundary is None else self._part()
            if step is None:
                break
            if step:
                out.append(step)
        return out

    def _head(self) -> bytes | None:
        """Find and read the HTTP response head; b'' when done, None to wait for bytes."""
        buf = self._buf
        start = buf.find(b"HTTP/")
        if start < 0:
            self._skip(max(0, len(buf) - 4))  # keep what may begin "HTTP/"
            return None
        self._skip(start)
        end = buf.find(b"\r\n\r\n", 0, MAX_HEAD_BYTES)
        if end < 0:
            if len(buf) < MAX_HEAD_BYTES:
                return None
            self._skip(1)  # no head ends here: hunt on
            return b""
        lines = bytes(buf[:end]).split(b"\r\n")
        match = _STATUS_LINE.fullmatch(lines[0])
        if match is None:
            self._skip(1)
            return b""
        del buf[: end + 4]
        self.status = int(match.group(1))
        self.headers = _headers(lines[1:])
        if self.status != 200:
            reason = (match.group(2) or b"").decode("latin-1")
            raise MjpegError(f"HTTP {self.status} {reason}".rstrip())
        content_type = self.headers.get("content-type", "")
        found = _BOUNDARY.search(content_type)
        if not content_type.lower().startswith("multipart/") or found is None:
            raise MjpegError(f"not an MJPEG stream (Content-Type {content_type!r})")
        self._set_boundary((found.group(1) or found.group(2)).encode("latin-1"))
        return b""

    def _part(self) -> bytes | None:
        """One step through the body: a JPEG, b'' after skipping or rejecting, None to wait."""
        buf, marker = self._buf, self._marker
        start = buf.find(marker)
        if start < 0:
            self._skip(max(0, len(buf) - len(marker) + 1))
            return None
        self._skip(start)
        after = len(marker)
        if len(buf) < after + 2:
            return None
        if buf[after : after + 2] == b"--":
            self.ended = True
            return None
        head_end = buf.find(b"\r\n\r\n", after, after + MAX_PART_HEAD_BYTES)
        if head_end < 0:
            if len(buf) < after + MAX_PART_HEAD_BYTES and buf[after : after + 2] == b"\r\n":
                return None
            self._skip(1)
            return b""
        body = head_end + 4
        length = self._length(_headers(bytes(buf[after:head_end]).split(b"\r\n")))
        early = buf.find(self._delimiter, body)
        if length is None:  # no usable length: up to the delimiter
            if early < 0:
                return None if len(buf) - body <= self.max_part_bytes else self._reject()
            end = early
        elif 0 <= early < body + length:
            return self._reject()  # the delimiter came first: length is wrong
        elif len(buf) < body + length:
            return None
        else:
            end = body + length
        payload = bytes(buf[body:end])
        if not (payload.startswith(SOI) and payload.endswith(EOI)):
            return self._reject()
        del buf[:end]
        self._eat_crlf = True
        self.parts += 1
        return payload

    def _length(self, headers: dict[str, str]) -> int | None:
        text = headers.get("content-length", "")
        if not text.isdigit() or not 0 < int(text) <= self.max_part_bytes:
            return None
        return int(text)

    def _reject(self) -> bytes:
        """Drop the marker's first byte, so the hunt resumes inside the bad part."""
        self.rejected += 1
        self._skip(1)
        return b""


def jpeg_size(jpeg: bytes) -> tuple[int, int] | None:
    """(width, height) as a JPEG's start-of-frame header states them, or None if no frame
    header comes before the scan (ITU-T T.81 B.2.2: after the SOFn marker, the segment
    length Lf, precision P, then Y lines and X samples a line, 16-bit big-endian each)."""
    i, end = 2, len(jpeg)
    while i + 4 <= end:
        if jpeg[i] != 0xFF:
            return None
        marker = jpeg[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
        elif marker in (0x01, 0xD8) or 0xD0 <= marker <= 0xD7:  # markers with no segment
            i += 2
        elif 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > end:
                return None
            return (jpeg[i + 7] << 8 | jpeg[i + 8], jpeg[i + 5] << 8 | jpeg[i + 6])
        elif marker == 0xDA:  # a scan, no frame header yet
            return None
        else:
            i += 2 + (jpeg[i + 2] << 8 | jpeg[i + 3])
    return None
