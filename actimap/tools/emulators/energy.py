"""Energy accounting for the emulated node: how long each part spends in each state.

A battery's charge goes as Σ time × current over a part's states, so each emulated part
keeps a :class:`StateMeter` — the VN-100 its supply (``tools.emulators.vn100``), each XBee
its sleep/wake state and its air time (``tools.emulators.xbee``), the MCU run / light
sleep (the simulated board HAL, ``tools.simtime.board``) and the ADXL362 its POWER_CTL
mode (``tools.emulators.adxl362``) — and :func:`charge` turns the seconds into mA·s with
the currents below.  ``actimap power`` (``tools.power``) reports what a simulated day of
the firmware measured beside its analytic model, which uses the same table, so the two
can only disagree on *time* in each state, which is what the measurement is for.

Every current is at 3.3 V and carries its source: [S] = from the cited datasheet or
manual, [U] = not confirmed (hardware.md says so, or a typical figure).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping


@dataclass(frozen=True)
class Current:
    part: str
    state: str
    ma: float
    source: str


#: (part, state) -> its current.  The XBee 802.15.4 figures are from Digi's product manual
#: 90000982 (v1.xEx, "Sleep Mode" section and Table 9).
CURRENTS: dict[tuple[str, str], Current] = {
    c[:2]: Current(*c[2:])
    for c in (
        (
            "vn100",
            "on",
            "VN-100",
            "on (streaming)",
            45.0,
            "[U] hardware.md §1: no confirmed figure ('tens of mA'); 45 mA at 3.3 V assumed",
        ),
        ("vn100", "off", "VN-100", "supply off", 0.0, "[S] high-side switch open"),
        (
            "xbee",
            "receiving",
            "XBee 802.15.4 (S1)",
            "awake: idle / receiving",
            50.0,
            "[U] hardware.md §4: XBee S1 RX ~50 mA at 3.3 V (idle = receive current)",
        ),
        (
            "xbee",
            "transmitting",
            "XBee 802.15.4 (S1)",
            "transmitting",
            45.0,
            "[U] hardware.md §4: XBee S1 TX ~45 mA at 3.3 V",
        ),
        (
            "xbee",
            "waking",
            "XBee 802.15.4 (S1)",
            "waking from pin sleep",
            50.0,
            "[S] 802.15.4 manual, Sleep Mode: the wake transient ramps up to and never exceeds "
            "the idle current (counted at the idle current: an upper bound)",
        ),
        (
            "xbee",
            "hibernate",
            "XBee 802.15.4 (S1)",
            "pin hibernate (SM=1)",
            0.010,
            "[S] 802.15.4 manual Table 9: < 10 µA at 3.0 V",
        ),
        (
            "xbee",
            "doze",
            "XBee 802.15.4 (S1)",
            "pin doze (SM=2)",
            0.050,
            "[S] 802.15.4 manual Table 9: < 50 µA",
        ),
        (
            "mcu",
            "run",
            "RP2040 (Pico)",
            "running",
            20.0,
            "[U] Raspberry Pi Pico datasheet, typical idle-loop figure ~20 mA",
        ),
        (
            "mcu",
            "light sleep",
            "RP2040 (Pico)",
            "light sleep",
            1.3,
            "[U] Raspberry Pi Pico datasheet, SLEEP ~1.3 mA",
        ),
        (
            "adxl362",
            "measure",
            "ADXL362",
            "measuring, 100 Hz ODR",
            0.0018,
            "[S] hardware.md §5, ADXL362 Rev D: 1.8 µA at 100 Hz ODR (2.0 V supply)",
        ),
        (
            "adxl362",
            "wake-up",
            "ADXL362",
            "wake-up mode (~6 Hz)",
            0.00027,
            "[S] hardware.md §5: 270 nA in motion-activated wake-up mode",
        ),
        ("adxl362", "standby", "ADXL362", "standby", 0.00001, "[S] hardware.md §5: 10 nA standby"),
    )
}

#: 802.15.4 at 250 kbit/s [S hardware.md §4]; per frame 6 PHY + 9 MAC header + 2 FCS bytes.
AIR_BPS = 250000
FRAME_OVERHEAD_BYTES = 17
#: an unacknowledged unicast is sent up to three more times [S 802.15.4 manual,
#: "Acknowledgment"].
MAC_RETRIES = 3


def air_time_s(payload_bytes: int) -> float:
    """Seconds one 802.15.4 data frame carrying ``payload_bytes`` is on the air."""
    return (payload_bytes + FRAME_OVERHEAD_BYTES) * 8 / AIR_BPS


class StateMeter:
    """Seconds spent in each state of one part, integrated as the part changes state.

    ``set(state, now)`` records a change at world time ``now`` (changes come in time
    order); ``set(state, now, until=t, then=other)`` a state that ends by itself at ``t``
    (the XBee's wake-up).  ``borrow(state, seconds, from_state)`` moves time spent inside
    one state to another (the XBee's air time, within its awake time).
    """

    def __init__(self, part: str, state: str, now: float = 0.0) -> None:
        self.part = part
        self.state = state
        self._since = float(now)
        self._until: float | None = None
        self._then = state
        self._seconds: dict[str, float] = {}

    def _settle(self, now: float) -> None:
        if self._until is not None and now >= self._until:
            self._add(self.state, self._until - self._since)
            self.state, self._since, self._until = self._then, self._until, None
        self._add(self.state, now - self._since)
        self._since = now

    def _add(self, state: str, seconds: float) -> None:
        if seconds > 0:
            self._seconds[state] = self._seconds.get(state, 0.0) + seconds

    def set(
        self, state: str, now: float, until: float | None = None, then: str | None = None
    ) -> None:
        self._settle(now)
        if until is not None and until <= now:
            state, until = then or state, None
        self.state = state
        self._until = until
        self._then = then or state

    def borrow(self, state: str, seconds: float, from_state: str) -> None:
        self._add(state, seconds)
        self._seconds[from_state] = self._seconds.get(from_state, 0.0) - seconds

    def seconds(self, now: float) -> dict[str, float]:
        """Seconds per state up to ``now``."""
        self._settle(now)
        return dict(self._seconds)


def charge(meters: Iterable[StateMeter], now: float) -> list[tuple[Current, float, float]]:
    """``[(current, seconds, mA·s), ...]`` for every state any of ``meters`` spent time
    in up to ``now``, in :data:`CURRENTS` order."""
    seconds: dict[tuple[str, str], float] = {}
    for meter in meters:
        for state, s in meter.seconds(now).items():
            key = (meter.part, state)
            if key not in CURRENTS:
                raise KeyError("no current for %s in state %r" % key)
            seconds[key] = seconds.get(key, 0.0) + s
    return [
        (CURRENTS[key], seconds[key], seconds[key] * CURRENTS[key].ma)
        for key in CURRENTS
        if seconds.get(key, 0.0) > 0
    ]


def by_part(rows: Iterable[tuple[Current, float, float]]) -> Mapping[str, float]:
    """mA·s per part name from :func:`charge`'s rows."""
    out: dict[str, float] = {}
    for current, _, mas in rows:
        out[current.part] = out.get(current.part, 0.0) + mas
    return out
