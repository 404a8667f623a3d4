"""Session recordings: every timestamped input message, one JSON object per line.

The format (docs/recording.md) is open, streamable and survives a crash: each line is
complete on its own, the writer flushes at least every ``flush_s`` seconds, and the reader
stops cleanly at a torn last line, so a recording cut off by SIGKILL is readable up to the
crash.  Line 1 is a header ``{"format": "actimap-recording", "version": 1, ...}``; every
other line is ``{"type": <message class>, <field>: <value>, ...}`` where numpy arrays are
``{"nd": dtype, "shape": [...], "b64": little-endian bytes}`` (exact, compact), images are
``{"png": base64}`` (lossless), and bytes are ``{"bytes": base64}``.

The reader trusts nothing (docs/limits.md): a line is at most ``MAX_LINE_BYTES`` and is
read no further, an image's size is read from its PNG header before it is decoded, arrays
must be numeric, and every field must have its message's type, so a damaged or hostile
recording is one :class:`InputError` line naming the line and never a pipeline fed a string
where it expects a number.
"""

import base64
import binascii
import collections.abc
import dataclasses
import functools
import io
import json
import math
import os
import re
import struct
import time
import types
import typing
from typing import Any

import numpy as np

from actimap.host import atomic, validate
from actimap.host.errors import InputError, OutputError
from actimap.host.messages import MESSAGE_TYPES
from actimap.host.recording_header import FORMAT, MAX_IMAGE_PIXELS, VERSION, value_problem

#: Limits (docs/limits.md).  A camera frame of the largest image, incompressible, is a
#: 48 MiB PNG, 64 MiB in base64: the longest line a recording needs.
MAX_LINE_BYTES = 64 << 20
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_INT_BOUND = 1 << 63
_ARRAY_TYPE = re.compile(r"[<>|=]?[biufc][0-9]{1,2}")


def _encode_value(value):
    if isinstance(value, np.ndarray):
        if value.dtype == np.uint8 and value.ndim == 3:
            import cv2

            ok, png = cv2.imencode(".png", value)
            if not ok:
                raise ValueError("could not PNG-encode a camera frame")
            return {"png": base64.b64encode(png.tobytes()).decode("ascii")}
        array = np.ascontiguousarray(value)
        return {
            "nd": array.dtype.newbyteorder("<").str,
            "shape": list(array.shape),
            "b64": base64.b64encode(array.astype(array.dtype.newbyteorder("<")).tobytes()).decode(
                "ascii"
            ),
        }
    if isinstance(value, (bytes, bytearray)):
        return {"bytes": base64.b64encode(bytes(value)).decode("ascii")}
    if isinstance(value, tuple):
        return [_encode_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _encode_value(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value


class _Damaged(ValueError):
    """What is wrong with one recording line, for the one-line error naming it."""


def _decode_value(value):
    if isinstance(value, dict):
        if "nd" in value and "b64" in value:
            return _decode_array(value)
        if "png" in value and len(value) == 1:
            return _decode_png(value["png"])
        if "bytes" in value and len(value) == 1:
            return _b64(value["bytes"])
        return {k: _decode_value(v) for k, v in value.items()}
    if isinstance(value, list):
        return tuple(_decode_value(v) for v in value)
    return value


def _b64(text):
    if not isinstance(text, str):
        raise _Damaged("base64 data is not a string")
    try:
        return base64.b64decode(text, validate=True)
    except binascii.Error:
        raise _Damaged("base64 data is damaged") from None


def _decode_array(value):
    # Only what the recorder writes ("<f4", "|u1"): numpy parses much more from a string,
    # raising SyntaxError or warning on the way.
    kind = value["nd"]
    if not isinstance(kind, str) or not _ARRAY_TYPE.fullmatch(kind):
        raise _Damaged(f"array type {validate.show(kind)} is not a numeric type")
    try:
        dtype = np.dtype(kind)
    except TypeError:
        raise _Damaged(f"unknown array type {validate.show(kind)}") from None
    shape = value.get("shape")
    if (
        not isinstance(shape, list)
        or len(shape) > 8
        or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape)
    ):
        raise _Damaged("array shape must be a list of at most 8 sizes")
    raw = _b64(value["b64"])
    if math.prod(shape) * dtype.itemsize != len(raw):
        raise _Damaged(f"array of shape {shape} does not match its {len(raw)} bytes")
    return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()


def _decode_png(text):
    """A BGR uint8 image from base64 PNG, its size checked in the header before decoding.

    Pillow rather than OpenCV decodes it: on a damaged PNG libpng, under OpenCV, prints its
    complaint straight onto the terminal; Pillow raises.  PNG is lossless, so the pixels
    are the ones OpenCV wrote either way.
    """
    from PIL import Image

    if not isinstance(text, str):
        raise _Damaged("image data is not a string")
    head = _b64(text[:32]) if len(text) >= 32 else b""
    if head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise _Damaged("camera image is not a PNG")
    width, height = struct.unpack(">II", head[16:24])
    if width * height > MAX_IMAGE_PIXELS:
        raise _Damaged(
            f"camera image of {width} x {height} pixels is larger than the "
            f"{MAX_IMAGE_PIXELS} pixels a recording may hold"
        )
    try:
        with Image.open(io.BytesIO(_b64(text)), formats=["PNG"]) as picture:
            rgb = np.asarray(picture if picture.mode == "RGB" else picture.convert("RGB"))
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError):
        raise _Damaged("camera image is a damaged PNG") from None
    import cv2

    return cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)  # one pass, not a reversed-view copy


def encode_message(message: Any) -> str:
    """One recording line (without newline) for a ``host.messages`` record."""
    record = {"type": type(message).__name__}
    for f in dataclasses.fields(message):
        record[f.name] = _encode_value(getattr(message, f.name))
    return json.dumps(record, separators=(",", ":"))


def decode_message(line: str | bytes) -> Any:
    """The ``host.messages`` record stored in one recording line.

    Raises ``ValueError`` (the reader names the line) for anything that is not a message
    as the recorder writes them: not JSON, nested absurdly deep, an unknown type or field,
    or a field of the wrong type.
    """
    try:
        record = json.loads(line)
    except RecursionError:
        raise _Damaged("nested too deeply") from None
    if not isinstance(record, dict):
        raise _Damaged("not a JSON object")
    cls = MESSAGE_TYPES.get(record.pop("type", None))
    if cls is None:
        raise _Damaged("unknown message type")
    hints = _field_types(cls)
    fields = {}
    for name, value in record.items():
        if name not in hints:
            raise _Damaged(f"{cls.__name__} has no field {validate.show(name)}")
        try:
            fields[name] = _decode_value(value)
        except RecursionError:
            raise _Damaged("nested too deeply") from None
        if not _conforms(hints[name])(fields[name]):
            raise _Damaged(f"{cls.__name__}.{name} is not a {_type_name(hints[name])}")
    if not math.isfinite(fields.get("t", math.nan)):
        raise _Damaged(f"{cls.__name__} needs a finite time t")
    message = cls(**fields)
    problem = value_problem(message)
    if problem:
        raise _Damaged(problem)
    return message


@functools.cache
def _field_types(cls):
    return typing.get_type_hints(cls)


@functools.cache
def _conforms(hint):
    """A test of whether a decoded value has the type ``hint`` a message field is declared
    with, built once per type: reading the type at every value (typing's generics compare
    slowly) cost as much as parsing the JSON."""
    if hint is int or hint is float:

        def number(value):  # an int for a float too; 400 digits is not an id or a time
            if isinstance(value, int) and not isinstance(value, bool):
                return -_INT_BOUND <= value < _INT_BOUND
            return hint is float and isinstance(value, float)

        return number
    if hint in (str, bool, type(None)) or hint is np.ndarray:
        # Scan ranges, camera images: numbers (object arrays never come out of _decode_array).
        return lambda value: isinstance(value, hint)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    parts = tuple(_conforms(arg) for arg in args)
    if origin is typing.Union or origin is types.UnionType:  # Optional[X], or X | None
        return lambda value: any(part(value) for part in parts)
    if origin is tuple:
        return lambda value: (
            isinstance(value, tuple)
            and len(value) == len(parts)
            and all(part(v) for v, part in zip(value, parts))
        )
    if origin is collections.abc.Mapping:
        key, item = parts
        return lambda value: (
            isinstance(value, dict) and all(key(k) and item(v) for k, v in value.items())
        )
    return lambda value: False


def _type_name(hint):
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


class Recorder:
    """Appends messages to a recording file, flushing often enough to survive a crash.

    The file is always a prefix of the stream of lines: the recorder keeps its own buffer
    and hands it to the kernel with ``os.write``, and after the first write that fails (the
    disk full, an I/O error) it writes nothing more, so the recording ends at the failure
    — at worst in a torn last line, which the reader reports as truncated — and is never
    followed by lines that would make the torn one a damaged line in the middle.  That
    write's OSError is raised once, as an :class:`OutputError` naming the file; ``error``
    keeps its line; ``count`` counts the messages in the file (or on their way to it) and
    ``lost`` those handed in that never reached it.
    """

    def __init__(
        self, path: str | os.PathLike, metadata: dict | None = None, flush_s: float = 0.5
    ) -> None:
        self.path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(self.path))
        try:
            os.makedirs(folder, exist_ok=True)
            self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        except OSError as err:
            raise InputError(
                f"{self.path}: cannot record there ({err.strerror or err}); check the --record path"
            ) from None
        self._pending: list[bytes] = []
        self._unflushed = 0  # messages in _pending
        self._flush_s = flush_s
        self._last_flush = time.monotonic()
        self.count = 0
        self.error: str | None = None
        self.lost = 0
        header = {"format": FORMAT, "version": VERSION, **(metadata or {})}
        self._pending.append(json.dumps(header).encode("utf-8") + b"\n")
        self._flush()

    def write(self, message: Any) -> None:
        """Append ``message``; an OutputError the first time the file cannot take it."""
        if self._fd is None:
            self.lost += 1
            return
        self._pending.append(encode_message(message).encode("utf-8") + b"\n")
        self._unflushed += 1
        self.count += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_s:
            self._flush()
            self._last_flush = now

    def _flush(self, sync: bool = False) -> None:
        data, self._pending = b"".join(self._pending), []
        unflushed, self._unflushed = self._unflushed, 0
        assert self._fd is not None  # _flush runs only while open
        try:
            atomic.write_fd(self._fd, data, sync)
        except OSError as err:
            self.count -= unflushed
            self.lost += unflushed
            reason = err.strerror or str(err)
            self.error = f"recording to {self.path} stopped ({reason}); it replays up to there"
            os.close(self._fd)
            self._fd = None
            raise OutputError(self.error, reason) from None

    def close(self) -> None:
        """Write what is buffered and close; an OutputError if that write fails."""
        if self._fd is not None:
            self._flush(sync=True)
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Recording:
    """A recording opened for reading: ``header`` plus an iterator over its messages.

    A torn final line (the writer was killed mid-line) ends the iteration and sets
    ``truncated``; a damaged line elsewhere is an :class:`InputError` naming the line.
    """

    #: What a truncated recording lost, for the report line.
    truncation = "its last line is torn: the recorder was stopped mid-write, or its disk failed"

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = os.fspath(path)
        self.truncated = False
        with self._open() as f:
            first = self._line(f, 1)
        if first is None:
            raise InputError(f"{self.path}: line 1 is not an actimap recording header")
        try:
            self.header = json.loads(first)
        except (ValueError, RecursionError):
            self.header = None
        if not isinstance(self.header, dict):
            raise InputError(f"{self.path}: line 1 is not an actimap recording header")
        if self.header.get("format") != FORMAT:
            raise InputError(
                f"{self.path}: not an actimap recording (format "
                f"{validate.show(self.header.get('format'))})"
            )
        if self.header.get("version") != VERSION:
            raise InputError(
                f"{self.path}: recording version "
                f"{validate.show(self.header.get('version'))} is not supported "
                f"(this actimap reads version {VERSION})"
            )

    def _open(self):
        return validate.open_regular(self.path, "recording", "check the recording's path")

    def _line(self, f, number):
        """Line ``number`` as text; None at the end or at a torn (unterminated) last line."""
        raw = f.readline(MAX_LINE_BYTES + 1)
        if len(raw) > MAX_LINE_BYTES:
            raise InputError(
                f"{self.path}: line {number} is longer than "
                f"{MAX_LINE_BYTES >> 20} MiB, the most a recording line may be "
                "(docs/limits.md); the file is damaged or not a recording"
            )
        if not raw.endswith(b"\n"):
            self.truncated = bool(raw)
            return None
        return validate.decode_utf8(self.path, raw, "recording", line=number)

    def __iter__(self):
        with self._open() as f:
            self._line(f, 1)
            number = 1
            while True:
                number += 1
                line = self._line(f, number)
                if line is None:
                    return
                try:
                    message = decode_message(line)
                except (ValueError, TypeError, KeyError) as err:
                    raise InputError(f"{self.path}: line {number} is damaged ({err})") from None
                yield message


#: The first bytes of an MCAP file: a ROS 2 bag recording (``host.rosbag``).
MCAP_MAGIC = b"\x89MCAP0\r\n"


def open_recording(path: str | os.PathLike) -> Any:
    """A recording opened for reading, whichever kind it is: a ROS 2 bag (an MCAP file, by
    its first bytes whatever its name, or a rosbag2 folder; ``host.rosbag.BagRecording``)
    or JSON Lines (:class:`Recording`).  Both give ``header`` and the messages in order."""
    path = os.fspath(path)
    if os.path.isdir(path) and os.path.exists(os.path.join(path, "metadata.yaml")):
        is_bag = True
    else:
        try:
            with open(path, "rb") as f:
                is_bag = f.read(len(MCAP_MAGIC)) == MCAP_MAGIC
        except OSError:
            is_bag = False  # Recording names the problem
    if is_bag:
        from actimap.host.rosbag import BagRecording

        return BagRecording(path)
    return Recording(path)
