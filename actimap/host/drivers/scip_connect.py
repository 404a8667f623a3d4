"""The SCIP 2.0 connect sequence as a sans-I/O core (hardware.md §2, urg_library's order).

What to send and what follows from each reply, with no port and no clock: the sequence is
a generator that yields *steps* — :class:`Write` bytes, :class:`Drain` the line for a while,
send a :class:`Command` and get its reply's lines back, read the :class:`HostTime` — and
receives each step's answer.  Whatever drives it does the I/O: the threaded driver on a
serial port or a TCP socket on the wall clock (:class:`~actimap.host.drivers.scip.ScipDriver`),
the same driver on a simulated line in world time, or a test that answers from the URG
emulator's command core with no line at all.  The order and the decisions — ``QT``'s status
picks the recovery (``0Ee`` time-adjust mode → ``TM2``, ``E`` SCIP 1.1 → ``SCIP2.0``, other
errors → ``RS``), ``VV`` the identity, ``PP`` the geometry, ``TM0``/``TM1``×n/``TM2`` the
sensor timer's offset from the host clock by the sample with the shortest round trip —
live here once.

A failure is a :class:`ConnectError` whose text names the sensor as ``{url}``; the driver
fills in its port and raises it as a ``DeviceError``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Generator

from actimap.protocol.scip import LF, decode_int, line_ok, parse_info

#: Seconds the line is drained after the LF that ends any half-sent command.
DRAIN_S = 0.05


@dataclass(frozen=True)
class Write:
    """Send ``data`` as it is; no reply is awaited (answer: None)."""

    data: bytes


@dataclass(frozen=True)
class Drain:
    """Read and discard whatever arrives for ``seconds`` (answer: None)."""

    seconds: float


@dataclass(frozen=True)
class Command:
    """Send ``line`` + LF; answer: the reply's lines (echo first), or None if none came
    within the reply timeout."""

    line: bytes


@dataclass(frozen=True)
class HostTime:
    """Answer: the host clock now (s), for the time sync's round trips."""


Step = Write | Drain | Command | HostTime


class ConnectError(Exception):
    """The sensor did not complete the sequence; ``str`` names it as ``{url}``."""

    def line(self, url: str) -> str:
        return "hokuyo: " + str(self).replace("{url}", url)


@dataclass(frozen=True)
class Connected:
    """What the sequence learnt: ``VV``'s identity (empty if it failed), ``PP``'s geometry,
    and the host time (s) of the sensor timer's zero."""

    identity: dict
    geometry: Any
    time_offset_s: float


def _status(reply: list[bytes] | None) -> bytes:
    return reply[1] if reply and len(reply) > 1 else b""


def connect_sequence(
    tm_samples: int, geometry_from: Callable[[dict], Any]
) -> Generator[Step, Any, Connected]:
    """The whole sequence; ``geometry_from(pp_info)`` builds the geometry (a ValueError
    there — figures no scanner has — ends the sequence as a ConnectError)."""
    yield Write(LF)
    yield Drain(DRAIN_S)
    reply = yield Command(b"QT")
    if reply is None:
        raise ConnectError(
            "no reply from {url} to QT; check the sensor is powered (USB bus "
            "power, or its 12 V supply) and the port/address"
        )
    status = _status(reply)
    if status == b"0Ee":
        yield Command(b"TM2")
    elif status == b"E":
        yield Command(b"SCIP2.0")
    elif status[:2] != b"00":
        yield Command(b"RS")
    reply = yield Command(b"VV")
    identity = parse_info(reply[2:]) if reply and _status(reply)[:2] == b"00" else {}
    reply = yield Command(b"PP")
    if reply is None or _status(reply)[:2] != b"00":
        raise ConnectError("{url} did not answer PP; is it a SCIP 2.0 sensor?")
    try:
        geometry = geometry_from(parse_info(reply[2:]))
    except ValueError as err:
        raise ConnectError("{url}: " + str(err)) from err
    offset_s = yield from time_sync(tm_samples)
    return Connected(identity, geometry, offset_s)


def time_sync(tm_samples: int) -> Generator[Step, Any, float]:
    """``TM0``, ``TM1`` × ``tm_samples``, ``TM2``: the host time of the sensor timer's zero
    from the sample with the shortest round trip (its midpoint is the best-bounded)."""
    if (yield Command(b"TM0")) is None:
        raise ConnectError("{url} stopped answering during TM time sync")
    best = None
    for _ in range(tm_samples):
        t_sent = yield HostTime()
        reply = yield Command(b"TM1")
        t_back = yield HostTime()
        if not reply or len(reply) < 3 or _status(reply)[:2] != b"00" or not line_ok(reply[2]):
            continue
        ts_ms = decode_int(reply[2][:4])
        trip = t_back - t_sent
        if best is None or trip < best[0]:
            best = (trip, (t_sent + t_back) / 2.0 - ts_ms / 1000.0)
    yield Command(b"TM2")
    if best is None:
        raise ConnectError("{url} gave no valid TM1 time; check the firmware")
    return best[1]


def drive(sequence: Generator[Step, Any, Connected], perform: Callable[[Step], Any]) -> Connected:
    """Run ``sequence`` to its end, ``perform(step)`` doing each step's I/O and returning
    its answer; the sequence's result (a ConnectError propagates)."""
    answer = None
    while True:
        try:
            step = sequence.send(answer)
        except StopIteration as done:
            return done.value
        answer = perform(step)
