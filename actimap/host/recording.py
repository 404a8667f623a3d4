"""Session recordings: every timestamped input message, one JSON object per line.

The format (docs/recording.md) is open, streamable and survives a crash: each line is
complete on its own, the writer flushes at least every ``flush_s`` seconds, and the reader
stops cleanly at a torn last line, so a recording cut off by SIGKILL is readable up to the
crash.  Line 1 is a header ``{"format": "actimap-recording", "version": 1, ...}``; every
other line is ``{"type": <message class>, <field>: <value>, ...}`` where numpy arrays are
``{"nd": dtype, "shape": [...], "b64": little-endian bytes}`` (exact, compact), images are
``{"png": base64}`` (lossless), and bytes are ``{"bytes": base64}``.
"""

import base64
import dataclasses
import json
import os
import time

import numpy as np

from actimap.host.errors import InputError
from actimap.host.messages import MESSAGE_TYPES

FORMAT = "actimap-recording"
VERSION = 1


def _encode_value(value):
    if isinstance(value, np.ndarray):
        if value.dtype == np.uint8 and value.ndim == 3:
            import cv2

            ok, png = cv2.imencode(".png", value)
            if not ok:
                raise ValueError("could not PNG-encode a camera frame")
            return {"png": base64.b64encode(png.tobytes()).decode("ascii")}
        array = np.ascontiguousarray(value)
        return {"nd": array.dtype.newbyteorder("<").str, "shape": list(array.shape),
                "b64": base64.b64encode(array.astype(array.dtype.newbyteorder("<")).tobytes())
                .decode("ascii")}
    if isinstance(value, (bytes, bytearray)):
        return {"bytes": base64.b64encode(bytes(value)).decode("ascii")}
    if isinstance(value, tuple):
        return [_encode_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _encode_value(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value


def _decode_value(value):
    if isinstance(value, dict):
        if "nd" in value and "b64" in value:
            raw = base64.b64decode(value["b64"])
            return np.frombuffer(raw, dtype=np.dtype(value["nd"])).reshape(value["shape"]).copy()
        if "png" in value and len(value) == 1:
            import cv2

            raw = np.frombuffer(base64.b64decode(value["png"]), dtype=np.uint8)
            return cv2.imdecode(raw, cv2.IMREAD_COLOR)
        if "bytes" in value and len(value) == 1:
            return base64.b64decode(value["bytes"])
        return {k: _decode_value(v) for k, v in value.items()}
    if isinstance(value, list):
        return tuple(_decode_value(v) for v in value)
    return value


def encode_message(message):
    """One recording line (without newline) for a ``host.messages`` record."""
    record = {"type": type(message).__name__}
    for f in dataclasses.fields(message):
        record[f.name] = _encode_value(getattr(message, f.name))
    return json.dumps(record, separators=(",", ":"))


def decode_message(line):
    """The ``host.messages`` record stored in one recording line."""
    record = json.loads(line)
    cls = MESSAGE_TYPES.get(record.pop("type", None))
    if cls is None:
        raise ValueError("unknown message type")
    return cls(**{k: _decode_value(v) for k, v in record.items()})


class Recorder:
    """Appends messages to a recording file, flushing often enough to survive a crash."""

    def __init__(self, path, metadata=None, flush_s=0.5):
        self.path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(folder, exist_ok=True)
        self._file = open(self.path, "w", encoding="utf-8")
        header = {"format": FORMAT, "version": VERSION, **(metadata or {})}
        self._file.write(json.dumps(header) + "\n")
        self._file.flush()
        self._flush_s = flush_s
        self._last_flush = time.monotonic()
        self.count = 0

    def write(self, message):
        self._file.write(encode_message(message) + "\n")
        self.count += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_s:
            self._file.flush()
            self._last_flush = now

    def close(self):
        if not self._file.closed:
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class Recording:
    """A recording opened for reading: ``header`` plus an iterator over its messages.

    A torn final line (the writer was killed mid-line) ends the iteration and sets
    ``truncated``; a damaged line elsewhere is an :class:`InputError` naming the line.
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        self.truncated = False
        try:
            with open(self.path, "r", encoding="utf-8") as f:
                first = f.readline()
        except FileNotFoundError:
            raise InputError(f"{self.path}: no such recording") from None
        try:
            self.header = json.loads(first)
        except json.JSONDecodeError:
            raise InputError(f"{self.path}: line 1 is not an actimap recording header") from None
        if self.header.get("format") != FORMAT:
            raise InputError(f"{self.path}: not an actimap recording (format "
                             f"{self.header.get('format')!r})")
        if self.header.get("version") != VERSION:
            raise InputError(f"{self.path}: recording version {self.header.get('version')} "
                             f"is not supported (this actimap reads version {VERSION})")

    def __iter__(self):
        with open(self.path, "r", encoding="utf-8") as f:
            f.readline()
            number = 1
            for line in f:
                number += 1
                if not line.endswith("\n"):
                    self.truncated = True
                    return
                try:
                    yield decode_message(line)
                except (ValueError, TypeError, KeyError) as err:
                    raise InputError(f"{self.path}: line {number} is damaged ({err})") from None
