"""``actimap power``: the node's battery life with and without power management.

The firmware's power state machine (docs/firmware.md) over a day-long activity trace:
while the wearer moves the node is ACTIVE (VN-100 on, radio listening and sending 20 Hz
batches, MCU running); after ``inactivity_s`` of stillness it SLEEPs (VN-100 supply off,
XBee pin hibernate, MCU light sleep) with a short radio wake every ``heartbeat_s``; a
movement wakes it (VN-100 boot ~1 s, counted as active, while the node sends what the
ADXL362's FIFO holds).  The ADXL362 measures at 100 Hz all the time, asleep too: its FIFO
in stream mode is what covers the motion from before the interrupt to the first VN-100
sample (docs/firmware.md), at 1.8 µA instead of the 270 nA of its wake-up mode.  Without
power management everything stays on all day.  Still stretches are broken every
``--fidget-s`` by a short movement (a shift of posture), which wakes the node.

The trace is CSV ``activity,duration_s[,still]`` (``still`` 1/0 overrides the default for
the activity; ``#`` starts a comment).  Default: a plausible day of the paper's activities.
Currents are listed with their source; [S] = from a cited datasheet (hardware.md), [U] =
not confirmed (hardware.md says so, or a typical figure), so the absolute hours are
estimates; the ratio mostly depends on how much of the day is still.
"""

import csv
from dataclasses import dataclass
from pathlib import Path

from actimap.host.errors import InputError

HELP = "battery life of a sensor node with and without power management over a day"


@dataclass(frozen=True)
class Current:
    part: str
    state: str
    ma: float
    source: str


CURRENTS = {
    "vn100_on": Current("VN-100", "on (streaming)", 45.0,
                        "[U] hardware.md §1: no confirmed figure ('tens of mA'); 45 mA at 3.3 V assumed"),
    "xbee_rx": Current("XBee 802.15.4 (S1)", "awake, receiving", 50.0,
                       "[U] hardware.md §4: XBee S1 RX ~50 mA at 3.3 V"),
    "xbee_tx": Current("XBee 802.15.4 (S1)", "transmitting", 45.0,
                       "[U] hardware.md §4: XBee S1 TX ~45 mA at 3.3 V"),
    "xbee_sleep": Current("XBee 802.15.4 (S1)", "pin hibernate (SM=1)", 0.010,
                          "[S] hardware.md §4, 802.15.4 manual Table 9: < 10 µA"),
    "mcu_run": Current("RP2040 (Pico)", "running", 20.0,
                       "[U] Raspberry Pi Pico datasheet, typical idle-loop figure ~20 mA"),
    "mcu_sleep": Current("RP2040 (Pico)", "light sleep", 1.3,
                         "[U] Raspberry Pi Pico datasheet, SLEEP ~1.3 mA"),
    "adxl_measure": Current("ADXL362", "100 Hz, FIFO streaming", 0.0018,
                            "[S] hardware.md §5, ADXL362 Rev D: 1.8 µA at 100 Hz ODR "
                            "(2.0 V supply; not its 270 nA wake-up mode, whose ~6 Hz "
                            "would leave the FIFO too coarse for a wake)"),
}

#: The paper's activities (and walking) that leave the waist node still.
STILL = {"lying", "sitting_on_sofa", "sitting_on_chair", "reading", "using_computer", "eating",
         "sitting"}
MOVING = {"walking", "cooking", "using_sink", "opening_fridge", "standing"}

#: A plausible day: (activity, minutes).
DEFAULT_DAY = (
    ("lying", 450), ("walking", 5), ("using_sink", 10), ("walking", 3), ("cooking", 20),
    ("eating", 25), ("walking", 3), ("using_sink", 5), ("using_computer", 150),
    ("walking", 5), ("opening_fridge", 3), ("walking", 5), ("reading", 60), ("walking", 20),
    ("using_computer", 120), ("walking", 5), ("cooking", 40), ("opening_fridge", 3),
    ("eating", 30), ("walking", 5), ("using_sink", 10), ("sitting_on_sofa", 150),
    ("walking", 10), ("reading", 60), ("walking", 15), ("sitting_on_chair", 60),
    ("using_sink", 10), ("walking", 5), ("sitting_on_sofa", 90), ("walking", 4),
    ("using_sink", 10), ("lying", 47),
)

#: Radio figures: 802.15.4 at 250 kbit/s [S hardware.md §4]; per frame 6 PHY + 9 MAC
#: header + 2 FCS bytes, an 11-byte ACK back, ~1 ms of turnaround and CSMA back-off.
AIR_BPS = 250000
FRAME_OVERHEAD_BYTES = 17
ACK_BYTES = 11
MOTION_PAYLOAD = 14 + 24 * 3
STATUS_PAYLOAD = 44
HEARTBEAT_AWAKE_S = 0.03     # radio wake 13.2 ms + one status and its TX status
VN100_BOOT_S = 1.0           # counted active after each wake (the emulator's boot time, [U])


def load_trace(path):
    """``[(activity, duration_s, still), ...]`` from a CSV trace file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise InputError("%s: cannot read the trace (%s)" % (path, err.strerror)) from None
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
            raise InputError("%s:%d: expected 'activity,duration_s[,still]', got %r"
                             % (path, number, ",".join(row))) from None
        if duration < 0:
            raise InputError("%s:%d: negative duration" % (path, number))
        if len(row) > 2 and row[2].strip():
            if row[2].strip() not in ("0", "1"):
                raise InputError("%s:%d: still must be 0 or 1" % (path, number))
            still = row[2].strip() == "1"
        elif activity in STILL or activity in MOVING:
            still = activity in STILL
        else:
            raise InputError("%s:%d: unknown activity %r; give the still column (0/1)"
                             % (path, number, activity))
        trace.append((activity, duration, still))
    if not trace:
        raise InputError("%s: the trace has no activities" % path)
    return trace


def default_trace():
    return [(a, minutes * 60.0, a in STILL) for a, minutes in DEFAULT_DAY]


def _tx_duty(frames_per_s, payload):
    return frames_per_s * ((payload + FRAME_OVERHEAD_BYTES + ACK_BYTES) * 8 / AIR_BPS + 0.001)


def active_ma(rate_hz=20):
    c = {k: v.ma for k, v in CURRENTS.items()}
    duty = min(1.0, _tx_duty(rate_hz / 3.0, MOTION_PAYLOAD))
    radio = c["xbee_rx"] * (1 - duty) + c["xbee_tx"] * duty
    return c["vn100_on"] + radio + c["mcu_run"] + c["adxl_measure"]


def sleep_ma(heartbeat_s):
    c = {k: v.ma for k, v in CURRENTS.items()}
    base = c["xbee_sleep"] + c["mcu_sleep"] + c["adxl_measure"]
    beat = HEARTBEAT_AWAKE_S / heartbeat_s * (c["xbee_rx"] + c["mcu_run"] - c["mcu_sleep"])
    return base + beat


def simulate(trace, inactivity_s=60.0, heartbeat_s=10.0, fidget_s=900.0, fidget_len_s=5.0,
             rate_hz=20):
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
            if left > 0:                  # a shift of posture wakes the node
                moved = min(left, fidget_len_s)
                active += moved
                left -= moved
    boot = min(asleep, wakes * VN100_BOOT_S)
    asleep -= boot
    active += boot
    total = active + asleep
    on = active_ma(rate_hz)
    with_pm = (active * on + asleep * sleep_ma(heartbeat_s)) / total
    return {"total_s": total, "active_s": active, "asleep_s": asleep, "wakes": wakes,
            "without_ma": on, "with_ma": with_pm, "ratio": on / with_pm}


def add_arguments(parser):
    parser.add_argument("--trace", help="CSV activity,duration_s[,still] (default: a "
                        "plausible day of the paper's activities)")
    parser.add_argument("--capacity-mah", type=float, default=600.0,
                        help="battery capacity (600 mAh: the always-on life is then the "
                        "paper's ~5 h; the ratio does not depend on it)")
    parser.add_argument("--inactivity-s", type=float, default=60.0)
    parser.add_argument("--heartbeat-s", type=float, default=10.0)
    parser.add_argument("--fidget-s", type=float, default=900.0,
                        help="a still stretch is broken by a movement this often (900 s)")


def run(args):
    if args.capacity_mah <= 0 or args.heartbeat_s <= 0 or args.inactivity_s < 0:
        raise InputError("capacity, heartbeat and inactivity must be positive")
    trace = load_trace(args.trace) if args.trace else default_trace()
    result = simulate(trace, args.inactivity_s, args.heartbeat_s, args.fidget_s)
    print("currents (3.3 V):")
    for current in CURRENTS.values():
        print("  %-20s %-26s %9.4f mA  %s" % (current.part, current.state, current.ma,
                                              current.source))
    hours = result["total_s"] / 3600.0
    still = sum(d for _, d, s in trace if s) / result["total_s"]
    print("trace: %s, %.1f h, still %.0f %%, node asleep %.0f %%, %d wakes"
          % (args.trace or "default day", hours, 100 * still,
             100 * result["asleep_s"] / result["total_s"], result["wakes"]))
    print("  %-28s %12s %14s" % ("", "avg current", "battery life"))
    for name, ma in (("without power management", result["without_ma"]),
                     ("with power management", result["with_ma"])):
        print("  %-28s %9.2f mA %12.1f h" % (name, ma, args.capacity_mah / ma))
    print("  %-28s %27.2fx  (paper: 5 h -> 14 h, 2.8x)" % ("ratio", result["ratio"]))
    return 0
