"""The node's charge *measured*: the firmware in simulated time over an activity trace.

``actimap power`` (``tools.power``) states its analytic model; this module runs the real
firmware source (``firmware/lib``) on the simulation board (``tools.simtime``) against the
VN-100, ADXL362 and XBee emulators, whose :class:`~tools.emulators.energy.StateMeter`\\ s
integrate the time each part spends in each state, and turns that into charge with the
same current table (``tools.emulators.energy.CURRENTS``).

The wearer is a :class:`TraceBody`: still (gravity only) or moving (a walking gait) as the
trace says, with a short movement every ``fidget_s`` of a still stretch, as in the model.
The person of the emulated world lives a scripted visit, not a 24-hour trace, so the day
of the power figures is this body's.

A day is measured stretch by stretch: the node firmware, started afresh and settled
moving, lives each *distinct* still stretch (its fall asleep after ``inactivity_s``, its
heartbeats, the wake at the movement that ends it) once, and a minute of movement; the
day's charge is the sum over its stretches (docs/power.md: a whole simulated day would
take 15–20 minutes).  On two cores the default day takes about a minute of wall time
(``actimap power`` prints it).
"""

from __future__ import annotations

import math
import time
from typing import Any, Iterable

import numpy as np

from actimap.tools.emulators.energy import CURRENTS, Current
from actimap.tools.emulators.motion import ImuReading

G_MPS2 = 9.80665
#: a walking gait at the waist: vertical bounce and sway (g) at the step frequency
GAIT_HZ = 1.8
GAIT_VERTICAL_G = 0.35
GAIT_LATERAL_G = 0.15
#: the node settles this long, moving, before a stretch is measured (radio set-up, VN-100
#: boot and configuration are not part of a day)
SETTLE_S = 20.0
#: a stretch of movement is measured this long and scaled
MOVING_S = 60.0


class TraceBody:
    """The wearer as the power trace has them: ``TraceBody([(duration_s, moving), ...])``
    from world time 0 (moving after the last); ``imu`` / ``accel_g`` / ``accel_g_at``
    as the VN-100 and ADXL362 emulators read a person."""

    def __init__(self, stretches: Iterable[tuple[float, bool]]) -> None:
        edges, moving, t = [], [], 0.0
        for duration, move in stretches:
            edges.append(t)
            moving.append(bool(move))
            t += float(duration)
        edges.append(t)
        moving.append(True)
        self._edges = np.array(edges)
        self._moving = np.array(moving)

    def moving(self, times: np.ndarray) -> np.ndarray:
        index = np.searchsorted(self._edges, np.asarray(times, float), side="right") - 1
        return self._moving[np.clip(index, 0, len(self._moving) - 1)]

    def _body_g(self, times: np.ndarray) -> np.ndarray:
        """(n, 3) specific force in g, body axes x forward, y left, z up."""
        t = np.asarray(times, float)
        move = self.moving(t)
        phase = 2 * math.pi * GAIT_HZ * t
        out = np.zeros((len(t), 3))
        out[:, 2] = 1.0 + move * GAIT_VERTICAL_G * np.sin(phase)
        out[:, 1] = move * GAIT_LATERAL_G * np.sin(phase / 2)
        return out

    def accel_g_at(self, times: np.ndarray, location: str) -> np.ndarray:
        return self._body_g(times)

    def accel_g(self, t: float, location: str) -> tuple[float, float, float]:
        x, y, z = self._body_g(np.array([float(t)]))[0]
        return (float(x), float(y), float(z))

    def imu(self, t: float, location: str) -> ImuReading:
        """A VN-100 reading: level, facing north; NED body axes (z down)."""
        x, y, z = self._body_g(np.array([float(t)]))[0]
        return ImuReading(
            0.0, 0.0, 0.0, (0.2, 0.0, 0.45), (x * G_MPS2, -y * G_MPS2, -z * G_MPS2), (0.0, 0.0, 0.0)
        )


def _meters(node, network) -> list:
    return [
        node.vn100.meter,
        network.radios[node.node_id].meter,
        node.board.meter,
        node.adxl362.meter,
    ]


def measure(
    stretches: list[tuple[float, bool]], config: dict[str, Any] | None = None, seed: int = 0
) -> dict[tuple[str, str], float]:
    """Seconds per (part, state) the node spent over ``stretches`` (after ``SETTLE_S``
    moving), the firmware running with ``config`` on one simulated node."""
    from actimap.tools.emulators.sim import Simulation
    from actimap.tools.emulators.world import World
    from actimap.tools.emulators.xbee import XBeeNetworkEmulator
    from actimap.tools.simtime import install
    from actimap.tools.simtime.kernel import Kernel
    from actimap.tools.simtime.node import SimNode

    install()
    kernel = Kernel()
    body = TraceBody([(SETTLE_S, True)] + list(stretches))
    sim = Simulation(World.default(), seed=seed, kernel=kernel, person=body)
    network = XBeeNetworkEmulator(sim, nodes=(1,)).start()
    node = SimNode(sim, network, 1, "waist", config).start()
    try:
        kernel.run(until_s=SETTLE_S)
        before = {
            (m.part, s): v for m in _meters(node, network) for s, v in m.seconds(SETTLE_S).items()
        }
        end = SETTLE_S + sum(d for d, _ in stretches)
        kernel.run(until_s=end)
        after = {(m.part, s): v for m in _meters(node, network) for s, v in m.seconds(end).items()}
    finally:
        kernel.close()
    return {key: after[key] - before.get(key, 0.0) for key in after}


def _chunks(trace, fidget_s: float, fidget_len_s: float) -> list[tuple[float, bool]]:
    """The trace as the body lives it: still activities broken every ``fidget_s`` by a
    ``fidget_len_s`` movement (the analytic model's rule)."""
    out = []
    for _, duration, still in trace:
        if not still:
            out.append((duration, True))
            continue
        left = duration
        while left > 0:
            stretch = min(left, fidget_s)
            out.append((stretch, False))
            left -= stretch
            if left > 0:
                moved = min(left, fidget_len_s)
                out.append((moved, True))
                left -= moved
    return out


def measure_day(
    trace: Iterable[tuple[str, float, bool]],  # power.Trace: (activity, s, still) rows
    config: dict[str, Any] | None = None,
    fidget_s: float = 900.0,
    fidget_len_s: float = 5.0,
) -> dict[str, Any]:
    """The day's measured charge: every distinct still stretch lived once (followed by
    ``fidget_len_s`` of movement, its wake), movement at the rate of a measured minute.
    ``{"total_s", "seconds": {(part, state): s}, "rows": charge rows, "avg_ma", "wall_s",
    "simulated_s"}``."""
    wall0 = time.perf_counter()
    stretches = _chunks(trace, fidget_s, fidget_len_s)
    moving_s = sum(d for d, move in stretches if move)
    still = [round(d, 3) for d, move in stretches if not move]
    seconds: dict[tuple[str, str], float] = {}
    simulated = 0.0

    def add(measured, times) -> None:
        for key, s in measured.items():
            seconds[key] = seconds.get(key, 0.0) + s * times

    for length in sorted(set(still)):
        # the stretch's wake is paid inside it; the movement that follows is paid below
        add(measure([(length, False), (fidget_len_s, True)], config), still.count(length))
        moving_s -= fidget_len_s * still.count(length)
        simulated += length + fidget_len_s + SETTLE_S
    minute = measure([(MOVING_S, True)], config)
    add(minute, max(moving_s, 0.0) / MOVING_S)
    simulated += MOVING_S + SETTLE_S
    # a wake's movement the trace did not have (a still stretch at its end, or before
    # another still activity) is lived all the same: the day is that much longer
    total_s = sum(d for d, _ in stretches) + max(-moving_s, 0.0)
    rows = _rows(seconds)
    return {
        "total_s": total_s,
        "seconds": seconds,
        "rows": rows,
        "avg_ma": sum(mas for _, _, mas in rows) / total_s,
        "wall_s": time.perf_counter() - wall0,
        "simulated_s": simulated,
    }


def _rows(seconds: dict[tuple[str, str], float]) -> list[tuple[Current, float, float]]:
    return [
        (CURRENTS[key], seconds[key], seconds[key] * CURRENTS[key].ma)
        for key in CURRENTS
        if seconds.get(key, 0.0) > 0
    ]


def always_on_ma() -> dict[str, Any]:
    """The node without power management, measured: radio never dozing, MCU never
    napping, never asleep (a minute of movement is the whole story)."""
    config = {"radio_duty": 0, "mcu_nap": 0, "inactivity_s": 600}
    seconds = measure([(MOVING_S, True)], config)
    rows = _rows(seconds)
    return {"rows": rows, "avg_ma": sum(mas for _, _, mas in rows) / MOVING_S}
