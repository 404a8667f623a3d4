"""``actimap power``: the node's battery life with and without power management.

The firmware's power state machine (docs/firmware.md) over a day-long activity trace:
while the wearer moves the node is ACTIVE (VN-100 on; the radio dozing between the 20 Hz
batches and the MCU napping between samples, docs/power.md); after ``inactivity_s`` of
stillness it SLEEPs (VN-100 supply off, XBee pin doze, MCU light sleep) with a short
radio wake every ``heartbeat_s``; a movement wakes it (VN-100 boot ~1 s, counted as
active, while the node sends what the ADXL362's FIFO holds).  The ADXL362 measures at
100 Hz all the time, asleep too: its FIFO in stream mode is what covers the motion from
before the interrupt to the first VN-100 sample (docs/firmware.md), at 1.8 µA instead of
the 270 nA of its wake-up mode.  Without power management everything stays on all day.
Still stretches are broken every ``--fidget-s`` by a short movement (a shift of
posture), which wakes the node.

Beside this analytic model the command prints the *measured* day: the firmware itself
in simulated time, each emulated part integrating its time per state
(``tools.power_measured``; ``--analytic`` skips it).  Both use the one current table,
``tools.emulators.energy.CURRENTS``.

The trace is CSV ``activity,duration_s[,still]`` (``still`` 1/0 overrides the default for
the activity; ``#`` starts a comment).  Default: a plausible day of the paper's activities.
Currents are listed with their source; [S] = from a cited datasheet or manual, [U] =
not confirmed (hardware.md says so, or a typical figure), so the absolute hours are
estimates; the ratio mostly depends on how much of the day is still.
"""

import argparse
import csv
import math
from pathlib import Path
from typing import Any

from actimap.host import validate
from actimap.host.errors import InputError
from actimap.tools.emulators import energy

#: A day as (activity, duration in seconds, whether the body is still then), in order.
Trace = list[tuple[str, float, bool]]

HELP = "battery life of a sensor node with and without power management over a day"


#: the currents of the model and of the measurement (tools.emulators.energy), by name
CURRENTS = {
    name: energy.CURRENTS[key]
    for name, key in (
        ("vn100_on", ("vn100", "on")),
        ("xbee_rx", ("xbee", "receiving")),
        ("xbee_tx", ("xbee", "transmitting")),
        ("xbee_wake", ("xbee", "waking")),
        ("xbee_sleep", ("xbee", "doze")),
        ("mcu_run", ("mcu", "run")),
        ("mcu_sleep", ("mcu", "light sleep")),
        ("adxl_measure", ("adxl362", "measure")),
    )
}

#: The paper's activities (and walking) that leave the waist node still.
STILL = {
    "lying",
    "sitting_on_sofa",
    "sitting_on_chair",
    "reading",
    "using_computer",
    "eating",
    "sitting",
}
MOVING = {"walking", "cooking", "using_sink", "opening_fridge", "standing"}

#: A plausible day: (activity, minutes).
DEFAULT_DAY = (
    ("lying", 450),
    ("walking", 5),
    ("using_sink", 10),
    ("walking", 3),
    ("cooking", 20),
    ("eating", 25),
    ("walking", 3),
    ("using_sink", 5),
    ("using_computer", 150),
    ("walking", 5),
    ("opening_fridge", 3),
    ("walking", 5),
    ("reading", 60),
    ("walking", 20),
    ("using_computer", 120),
    ("walking", 5),
    ("cooking", 40),
    ("opening_fridge", 3),
    ("eating", 30),
    ("walking", 5),
    ("using_sink", 10),
    ("sitting_on_sofa", 150),
    ("walking", 10),
    ("reading", 60),
    ("walking", 15),
    ("sitting_on_chair", 60),
    ("using_sink", 10),
    ("walking", 5),
    ("sitting_on_sofa", 90),
    ("walking", 4),
    ("using_sink", 10),
    ("lying", 47),
)

#: The firmware's radio cycle per batch (docs/power.md): the pin-doze wake (2.6 ms, 802.15.4
#: manual "Sleep Mode"; the firmware waits WAKE_MS = 3), its ATMY probe and answer (the
#: emulator's 2 ms of AT processing, [U]), the TX16 frame over the 115200-baud
#: UART (10 bits a byte), the hop to the coordinator and back (the emulated network's
#: 4 ms, [U]), the TX status over the UART; on the air the frame and the wake's poll.
MOTION_PAYLOAD = 14 + 24 * 3
TX16_FRAMING_BYTES = 9  # 7E, length, type, id, dest16, options ... checksum
TX_STATUS_BYTES = 7
UART_BPS = 115200
HOP_S = 0.004
PROBE_BYTES, PROBE_ANSWER_BYTES, AT_PROCESSING_S = 8, 11, 0.002
#: The largest trace file read (a day at one row a second is ~1 MiB).
MAX_TRACE_BYTES = 16 << 20
RADIO_WAKE_S = 0.0026
FIRMWARE_WAKE_S = 0.003
POLL_BYTES = 10
#: the MCU is awake this long before each VN-100 sample (firmware _NAP_GUARD_MS)
NAP_GUARD_S = 0.014
HEARTBEAT_AWAKE_S = 0.03  # radio wake + the MY check + one status and its TX status
VN100_BOOT_S = 1.0  # counted active after each wake (the emulator's boot time, [U])


def load_trace(path: str | Path) -> Trace:
    """``[(activity, duration_s, still), ...]`` from a CSV trace file."""
    path = Path(path)
    text = validate.read_text(path, "trace", "check the --trace path", MAX_TRACE_BYTES)
    trace = []
    for number, row in enumerate(csv.reader(text.splitlines()), 1):
        if not row or not row[0].strip() or row[0].strip().startswith("#"):
            continue
        if row[0].strip() == "activity":
            continue
        activity = row[0].strip()
        try:
            duration = float(row[1])
        except (IndexError, ValueError):
            raise InputError(
                "%s:%d: expected 'activity,duration_s[,still]', got %r"
                % (path, number, ",".join(row))
            ) from None
        if duration < 0:
            raise InputError("%s:%d: negative duration" % (path, number))
        if len(row) > 2 and row[2].strip():
            if row[2].strip() not in ("0", "1"):
                raise InputError("%s:%d: still must be 0 or 1" % (path, number))
            still = row[2].strip() == "1"
        elif activity in STILL or activity in MOVING:
            still = activity in STILL
        else:
            raise InputError(
                "%s:%d: unknown activity %r; give the still column (0/1)" % (path, number, activity)
            )
        trace.append((activity, duration, still))
    if not trace:
        raise InputError("%s: the trace has no activities" % path)
    return trace


def default_trace() -> Trace:
    return [(a, minutes * 60.0, a in STILL) for a, minutes in DEFAULT_DAY]


def _uart_s(nbytes):
    return nbytes * 10 / UART_BPS


def radio_cycle_s(payload: int = MOTION_PAYLOAD) -> tuple[float, float]:
    """(awake after the wake, on the air) seconds per batch of a duty-cycled radio."""
    awake = (
        _uart_s(PROBE_BYTES)
        + AT_PROCESSING_S
        + _uart_s(PROBE_ANSWER_BYTES)
        + _uart_s(payload + TX16_FRAMING_BYTES)
        + HOP_S
        + _uart_s(TX_STATUS_BYTES)
    )
    return awake, energy.air_time_s(payload) + energy.air_time_s(POLL_BYTES)


def active_ma(rate_hz: float = 20, duty: bool = True) -> float:
    """Average current while ACTIVE: VN-100 on; with ``duty`` the radio dozes between
    batches and the MCU naps between samples, without it both stay up."""
    c = {k: v.ma for k, v in CURRENTS.items()}
    batches = rate_hz / 3.0
    awake, air = radio_cycle_s()
    if not duty:
        air_duty = batches * energy.air_time_s(MOTION_PAYLOAD)
        return (
            c["vn100_on"]
            + c["xbee_rx"] * (1 - air_duty)
            + c["xbee_tx"] * air_duty
            + c["mcu_run"]
            + c["adxl_measure"]
        )
    radio = batches * (
        RADIO_WAKE_S * c["xbee_wake"] + (awake - air) * c["xbee_rx"] + air * c["xbee_tx"]
    )
    asleep = 1 - batches * (RADIO_WAKE_S + awake)
    run = min(1.0, rate_hz * NAP_GUARD_S + batches * (FIRMWARE_WAKE_S + awake))
    mcu = run * c["mcu_run"] + (1 - run) * c["mcu_sleep"]
    return c["vn100_on"] + radio + asleep * c["xbee_sleep"] + mcu + c["adxl_measure"]


def sleep_ma(heartbeat_s: float) -> float:
    c = {k: v.ma for k, v in CURRENTS.items()}
    base = c["xbee_sleep"] + c["mcu_sleep"] + c["adxl_measure"]
    beat = HEARTBEAT_AWAKE_S / heartbeat_s * (c["xbee_rx"] + c["mcu_run"] - c["mcu_sleep"])
    return base + beat


def simulate(
    trace: Trace,
    inactivity_s: float = 60.0,
    heartbeat_s: float = 10.0,
    fidget_s: float = 900.0,
    fidget_len_s: float = 5.0,
    rate_hz: float = 20,
) -> dict[str, Any]:
    """Seconds ACTIVE and ASLEEP over the trace, and the average currents (mA)."""
    active = asleep = 0.0
    wakes = 0
    for _, duration, still in trace:
        if not still:
            active += duration
            continue
        left = duration
        while left > 0:
            stretch = min(left, fidget_s)
            awake_part = min(stretch, inactivity_s)
            active += awake_part
            asleep += stretch - awake_part
            left -= stretch
            if stretch > inactivity_s:
                wakes += 1
            if left > 0:  # a shift of posture wakes the node
                moved = min(left, fidget_len_s)
                active += moved
                left -= moved
    boot = min(asleep, wakes * VN100_BOOT_S)
    asleep -= boot
    active += boot
    total = active + asleep
    on = active_ma(rate_hz, duty=False)
    with_pm = (active * active_ma(rate_hz) + asleep * sleep_ma(heartbeat_s)) / total
    return {
        "total_s": total,
        "active_s": active,
        "asleep_s": asleep,
        "wakes": wakes,
        "without_ma": on,
        "with_ma": with_pm,
        "ratio": on / with_pm,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--trace",
        help="CSV activity,duration_s[,still] (default: a plausible day of the paper's activities)",
    )
    parser.add_argument(
        "--capacity-mah",
        type=float,
        default=600.0,
        help="battery capacity (600 mAh: the always-on life is then the "
        "paper's ~5 h; the ratio does not depend on it)",
    )
    parser.add_argument("--inactivity-s", type=float, default=60.0)
    parser.add_argument("--heartbeat-s", type=float, default=10.0)
    parser.add_argument(
        "--fidget-s",
        type=float,
        default=900.0,
        help="a still stretch is broken by a movement this often (900 s)",
    )
    parser.add_argument(
        "--analytic",
        action="store_true",
        help="the model only: skip the measurement (the firmware in "
        "simulated time, about a minute for the default day)",
    )


def _life(name, ma, capacity_mah) -> None:
    print("  %-34s %9.2f mA %12.1f h" % (name, ma, capacity_mah / ma))


def run(args: argparse.Namespace) -> int:
    # not (x > 0): NaN fails too (it was taken, and printed NaN hours); a fidget period of
    # 0 or less never ended a still stretch, and the model looped for ever
    if not (
        0 < args.capacity_mah < math.inf
        and 0 < args.heartbeat_s < math.inf
        and 0 <= args.inactivity_s < math.inf
    ):
        raise InputError("capacity, heartbeat and inactivity must be positive, finite numbers")
    if not args.fidget_s > 0:
        raise InputError(f"--fidget-s must be > 0 s (inf: never), got {args.fidget_s}")
    if not args.analytic and (
        not 1 <= args.inactivity_s <= 600 or args.heartbeat_s != int(args.heartbeat_s)
    ):
        raise InputError(
            "measured, --inactivity-s must be 1..600 s (the ADXL362's timer) "
            "and --heartbeat-s whole seconds (the firmware's); --analytic "
            "takes any"
        )
    trace = load_trace(args.trace) if args.trace else default_trace()
    result = simulate(trace, args.inactivity_s, args.heartbeat_s, args.fidget_s)
    print("currents (3.3 V):")
    for current in energy.CURRENTS.values():
        print(
            "  %-20s %-26s %9.5f mA  %s" % (current.part, current.state, current.ma, current.source)
        )
    hours = result["total_s"] / 3600.0
    still = sum(d for _, d, s in trace if s) / result["total_s"]
    print(
        "trace: %s, %.1f h, still %.0f %%, node asleep %.0f %% (model), %d wakes"
        % (
            args.trace or "default day",
            hours,
            100 * still,
            100 * result["asleep_s"] / result["total_s"],
            result["wakes"],
        )
    )
    print("model (tools/power.py):             avg current  battery life")
    _life("without power management", result["without_ma"], args.capacity_mah)
    _life("with power management", result["with_ma"], args.capacity_mah)
    print("  %-34s %27.2fx  (paper: 5 h -> 14 h, 2.8x)" % ("ratio", result["ratio"]))
    if args.analytic:
        return 0
    from actimap.tools import power_measured

    config = {"inactivity_s": int(args.inactivity_s), "heartbeat_s": int(args.heartbeat_s)}
    day = power_measured.measure_day(trace, config, args.fidget_s)
    on = power_measured.always_on_ma()
    print(
        "measured (the firmware in simulated time, %.0f world s lived, %.0f s wall):"
        % (day["simulated_s"] + power_measured.MOVING_S + power_measured.SETTLE_S, day["wall_s"])
    )
    _life("without power management", on["avg_ma"], args.capacity_mah)
    _life("with power management", day["avg_ma"], args.capacity_mah)
    ratio = on["avg_ma"] / day["avg_ma"]
    print("  %-34s %27.2fx" % ("ratio", ratio))
    print(
        "  model vs measured (with power management): %+.1f %%"
        % (100 * (result["with_ma"] / day["avg_ma"] - 1))
    )
    print("  per part, with power management:   time     avg current")
    for current, seconds, mas in day["rows"]:
        print(
            "    %-20s %-26s %6.2f %%  %9.4f mA"
            % (current.part, current.state, 100 * seconds / day["total_s"], mas / day["total_s"])
        )
    for part, mas in energy.by_part(day["rows"]).items():
        print("    %-47s %9.4f mA" % (part + " total", mas / day["total_s"]))
    return 0
