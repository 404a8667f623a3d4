"""The checks every input file shares: read it as UTF-8 text of bounded size, and numbers
of the right kind within documented limits (docs/limits.md).

World files, robot configs and recordings each have their own schema, but the ways a file
can be hostile before the schema is even reached are the same: a directory or a FIFO given
as the file (open() on a FIFO blocks forever), bytes that are not UTF-8, a file too big to
be what it claims, a value that is a string where a number belongs, NaN, infinity or 1e300.
Each becomes one :class:`~actimap.host.errors.InputError` line naming the file, so the CLI
exits 2 with something the user can act on instead of a traceback.
"""

import math
import os
import stat
from typing import BinaryIO, Literal, overload

from actimap.host.errors import InputError


def open_regular(path: str | os.PathLike, kind: str, hint: str) -> BinaryIO:
    """``path`` opened for binary reading, after checking it is an ordinary file.

    ``kind`` names what the file should be ("world file"), ``hint`` says what to do
    ("check the --world path"); both go into the one-line error.
    """
    path = os.fspath(path)
    try:
        mode = os.stat(path).st_mode
        if stat.S_ISDIR(mode):
            raise _unreadable(path, kind, hint, "it is a directory")
        if not stat.S_ISREG(mode):
            # A FIFO or a device would block or never end; no input of ours is one.
            raise _unreadable(path, kind, hint, "not a regular file")
        return open(path, "rb")
    except FileNotFoundError:
        raise _unreadable(path, kind, hint, f"no such {kind}") from None
    except OSError as err:
        raise _unreadable(path, kind, hint, err.strerror or str(err)) from None


#: The slowest pace a replay or a run may be given (world seconds per wall second): a
#: world second in 100 s.  Slower is a wait no one means (--speed 1e-300 asked to sleep
#: past the end of time: OverflowError).
MIN_SPEED = 0.01


def speed(value: float | None, flag: str = "--speed") -> float | None:
    """A pace flag checked: None (flat out), or MIN_SPEED up to a finite number."""
    if value is not None and not MIN_SPEED <= value < math.inf:
        raise InputError(
            f"{flag} must be a number from {MIN_SPEED:g} (a world second in "
            f"{1 / MIN_SPEED:g} s) up, and finite, got {value}"
        )
    return value


def output_folder(path: str | os.PathLike, flag: str) -> str:
    """``path`` checked to be a folder outputs can go into, or one that can be made there,
    before anything starts (and without making it: bad input leaves nothing behind); an
    InputError naming ``flag`` if a file is in the way."""
    path = os.fspath(path)
    if os.path.exists(path) and not os.path.isdir(path):
        raise InputError(
            f"{flag} {path}: exists and is not a folder; name a folder for the outputs"
        )
    _makeable_below(path, flag, "folder")
    return path


def output_file(path: str | os.PathLike, flag: str) -> str:
    """``path`` checked, as :func:`output_folder`, to be a file that can be written: not a
    folder, below folders that are or can be made."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise InputError(f"{flag} {path}: is a folder; name the file to write")
    _makeable_below(path, flag, "file")
    return path


def _makeable_below(path: str, flag: str, kind: str) -> None:
    parent = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise InputError(
            f"{flag} {path}: cannot make the {kind} ({parent} is a file); "
            f"name a {kind} you can write"
        )


def _unreadable(path: str, kind: str, hint: str, reason: str) -> InputError:
    return InputError(f"{path}: cannot read {kind} ({reason}); {hint}")


def read_text(path: str | os.PathLike, kind: str, hint: str, max_bytes: int) -> str:
    """The whole of a small UTF-8 input file (a world, a config), at most ``max_bytes``."""
    with open_regular(path, kind, hint) as handle:
        try:
            data = handle.read(max_bytes + 1)
        except OSError as err:
            raise _unreadable(os.fspath(path), kind, hint, err.strerror or str(err)) from None
    if len(data) > max_bytes:
        raise InputError(
            f"{os.fspath(path)}: larger than {max_bytes // 1024} KiB, the most a "
            f"{kind} may be (docs/limits.md); {hint}"
        )
    return decode_utf8(os.fspath(path), data, kind)


def decode_utf8(source: str, data: bytes, kind: str, line: int | None = None) -> str:
    """``data`` as text; bytes that are not UTF-8 are an InputError naming where they are."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        where = line if line is not None else data.count(b"\n", 0, err.start) + 1
        raise InputError(
            f"{source}: line {where}: byte 0x{data[err.start]:02x} is not UTF-8 "
            f"text; save the {kind} as UTF-8"
        ) from None


class Invalid(ValueError):
    """A value of the wrong kind or out of range; ``str()`` says which, for one line."""


@overload
def number(
    value: object, low: float, high: float, *, integer: Literal[True], above_low: bool = False
) -> int: ...


@overload
def number(
    value: object,
    low: float,
    high: float,
    *,
    integer: Literal[False] = False,
    above_low: bool = False,
) -> float: ...


def number(
    value: object, low: float, high: float, *, integer: bool = False, above_low: bool = False
) -> int | float:
    """``value`` checked to be a finite number (an int if ``integer``) in ``[low, high]``.

    ``above_low`` makes the lower bound exclusive (a field of view of 0 degrees is not a
    camera).  Booleans are not numbers here, though Python counts them as ints: ``baud =
    true`` is a mistake, not 1 baud.
    """
    if integer:
        if isinstance(value, bool) or not isinstance(value, int):
            raise Invalid(f"expected a whole number, got {show(value)}")
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        raise Invalid(f"expected a number, got {show(value)}")
    elif not math.isfinite(value):
        raise Invalid(f"must be a finite number, got {value!r}")
    if value < low or value > high or (above_low and value == low):
        lower = f"> {_bound(low)}" if above_low else f">= {_bound(low)}"
        raise Invalid(f"must be {lower} and <= {_bound(high)}, got {show(value)}")
    return value


def text(value: object, max_chars: int, *, empty: bool = False) -> str:
    """``value`` checked to be a string of at most ``max_chars`` (and not empty unless allowed)."""
    if not isinstance(value, str):
        raise Invalid(f"expected a string, got {show(value)}")
    if not value and not empty:
        raise Invalid("must not be empty")
    if len(value) > max_chars:
        raise Invalid(f"is {len(value)} characters long, the most is {max_chars}")
    return value


def _bound(limit: float) -> str:
    return f"{limit:g}" if isinstance(limit, float) else str(limit)


def show(value: object) -> str:
    """A short ``repr`` for an error line: a megabyte-long string stays one short line."""
    try:
        shown = repr(value)
    except ValueError:  # an int of more digits than Python will print
        return "a number too large to print"
    return shown if len(shown) <= 60 else shown[:57] + "..."


def parse_toml(text: str, source: str) -> dict:
    """A TOML document decoded, every way it can fail being one InputError line.

    tomllib raises more than TOMLDecodeError on hostile text: ValueError for an integer of
    more than 4300 digits, RecursionError for arrays nested thousands deep.
    """
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{source}: not valid TOML ({err})") from None
    except ValueError as err:
        raise InputError(f"{source}: not valid TOML ({_first_line(err)})") from None
    except RecursionError:
        raise InputError(f"{source}: not valid TOML (nested too deeply)") from None


def _first_line(err: BaseException) -> str:
    lines = str(err).splitlines()
    return lines[0] if lines else type(err).__name__
