"""A node waking from sleep on the real firmware: the wearer, the rig and its measures.

Shared by ``actimap bench firmware`` (its wake figures) and ``tests/test_firmware_wake.py``
(the same run, asserted): here, in a tools module, so the tests need not import a
benchmark.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the rig's parts load when a rig is built
    from actimap.host.messages import ImuSample
    from actimap.tools.emulators.motion import ImuReading
    from actimap.tools.emulators.node import CoordinatorTap, FirmwareNode
    from actimap.tools.emulators.sim import Simulation
    from actimap.tools.emulators.xbee import XBeeNetworkEmulator

G_MPS2 = 9.80665


class ShakingPerson:
    """A wearer who is still (level, facing 30° east of north) except inside ``moving``
    windows (world s), where the body shakes at 2 Hz from rest: each window's start is a
    motion onset known to the sample.

    It has the sensor interface the emulators read (docs/architecture.md): ``imu(t,
    location)`` (VN-100, NED body) and ``accel_g(t, location)`` (ADXL362, its own axes:
    turned 180° about x from the VN-100's, so (x, -y, -z) of the VN-100's specific force,
    in g), and the two agree, so accelerometer-only samples can be checked against the
    same motion as the VN-100's.  A module-level class: the node's device process unpickles
    it.
    """

    def __init__(
        self,
        moving: Iterable[tuple[float, float]],
        shake_g: float = 0.5,
        shake_hz: float = 2.0,
        yaw_deg: float = 30.0,
    ) -> None:
        self.moving = tuple(moving)
        self.shake_g = shake_g
        self.shake_hz = shake_hz
        self.yaw_deg = yaw_deg

    def shake_g_at(self, t: float) -> float:
        """The shake (g) at world time ``t``: a 2 Hz sine from each window's start, else 0."""
        for start, end in self.moving:
            if start <= t < end:
                return self.shake_g * math.sin(2 * math.pi * self.shake_hz * (t - start))
        return 0.0

    def specific_force_g(self, t: float) -> tuple[float, float, float]:
        """The VN-100 body's specific force (NED, g) at world time ``t``."""
        shake = self.shake_g_at(t)
        return (shake, 0.5 * shake, -(1.0 + 0.25 * shake))

    def accel_g(self, t: float, location: str) -> tuple[float, float, float]:
        """The ADXL362's reading (g, its own axes) at world time ``t``."""
        x, y, z = self.specific_force_g(t)
        return (x, -y, -z)

    def imu(self, t: float, location: str) -> ImuReading:
        """The VN-100's reading (NED body) at world time ``t``."""
        from actimap.tools.emulators.motion import ImuReading

        shake = self.shake_g_at(t)
        accel = tuple(G_MPS2 * v for v in self.specific_force_g(t))
        return ImuReading(
            self.yaw_deg + 10.0 * shake,
            1.5,
            -2.0,
            (0.21, 0.05, 0.42),
            accel,
            (0.1 * shake, -0.2 * shake, 0.3 * shake),
        )


def onset_coverage(
    samples: Iterable[ImuSample], t0_s: float, period_ms: float
) -> dict[str, Any] | None:
    """How one node's host samples cover a motion onset at world time ``t0_s``.

    ``samples``: that node's ``ImuSample`` records (node clock = world time on the rig).
    Up to the first VN-100 sample after t0, returns ``max_gap_ms``, the longest stretch
    between consecutive samples from t0 on (from t0 itself when the last sample before it
    is more than ``period_ms`` earlier); ``lead_ms``, how far before t0 the run of samples
    reaches without a gap over ``period_ms`` (None if it does not reach t0); ``accel_only``,
    the ADXL362 samples after t0; and ``vn_ms``, t0 to the first VN-100 sample (the onset's
    gap without the FIFO).  None if no VN-100 sample follows t0.
    """
    t0_ms = t0_s * 1000.0
    times = sorted((r.node_t_ms, r.accel_only) for r in samples)
    after_vn = [t for t, only in times if not only and t > t0_ms]
    if not after_vn:
        return None
    first_vn = after_vn[0]
    before = [t for t, _ in times if t <= t0_ms]
    lead = None
    if before and t0_ms - before[-1] <= period_ms:
        i = len(before) - 1
        while i > 0 and before[i] - before[i - 1] <= period_ms:
            i -= 1
        lead = t0_ms - before[i]
    edges = [before[-1] if lead is not None else t0_ms]
    edges += [t for t, _ in times if t0_ms < t <= first_vn]
    gaps = [b - a for a, b in zip(edges, edges[1:])]
    return {
        "max_gap_ms": max(gaps) if gaps else 0.0,
        "lead_ms": lead,
        "accel_only": sum(1 for t, only in times if only and t0_ms < t < first_vn),
        "vn_ms": first_vn - t0_ms,
    }


def wake_rig(
    wakes: int,
    speed: float = 10.0,
    still_s: float = 3,
    heartbeat_s: float = 2,
    timeout_s: float = 60.0,
) -> dict[str, Any]:
    """One node (waist) on the real firmware through ``wakes`` sleep/wake cycles.

    The wearer moves until the node streams (start-up takes ~13 world s, more on a busy
    machine), then keeps still; once the node reports it sleeps (after ``still_s``), the
    next onset is set 2 s ahead and the wearer shakes for 3 s from it.  Each step waits
    for the node (at most ``timeout_s`` world seconds), so a slow machine delays the run
    rather than moving an onset before the sleep.  The device emulators run in this
    process to share the person (the ADXL362 emulator computes 1 s of samples ahead, so
    the motion is never changed less than 1.5 s ahead).

    Returns a dict: ``person``, ``onsets`` (world s), ``samples`` (the node's host
    ImuSamples), ``statuses`` and ``accel_batches`` ((arrival world t, payload) as sent),
    ``stats`` (the coordinator's for the node), ``alive`` and ``tail`` (the firmware's
    last output).
    """
    from actimap.host.messages import ImuSample
    from actimap.protocol import motion
    from actimap.tools.emulators.node import CoordinatorTap, FirmwareNode
    from actimap.tools.emulators.sim import Simulation
    from actimap.tools.emulators.xbee import XBeeNetworkEmulator

    person = ShakingPerson([(0.0, math.inf)])
    sim = Simulation(speed=speed, person=person)
    net = XBeeNetworkEmulator(sim, nodes=[1], sleep_sockets=True).start()
    tap = CoordinatorTap(sim, net)
    node = FirmwareNode(
        sim,
        1,
        "waist",
        net,
        devices_process=False,
        config={"inactivity_s": still_s, "heartbeat_s": heartbeat_s},
    )

    def wait_for(done):
        deadline = sim.now() + timeout_s
        while node.alive and not done() and sim.now() < deadline:
            tap.poll()
        if node.alive and not done():
            raise RuntimeError(
                "wake bench: the node did not get there in %g world s; "
                "statuses %r"
                % (timeout_s, [(s.power_state, s.state_change_t_ms) for _, s in tap.statuses(1)])
            )

    def asleep_since(t_s):
        return any(
            s.power_state == motion.POWER_SLEEP and s.state_change_t_ms >= t_s * 1e3
            for _, s in tap.statuses(1)
        )

    onsets: list[float] = []
    try:
        node.start()
        wait_for(lambda: tap.batches(1))
        still_from = sim.now() + 1.5
        person.moving = ((0.0, still_from),)
        for _ in range(wakes):
            wait_for(lambda since=still_from: asleep_since(since))
            t0 = sim.now() + 2.0
            onsets.append(t0)
            person.moving += ((t0, t0 + 3.0),)
            still_from = t0 + 3.0
            tap.run_until(still_from, node)
        tap.run_until(still_from + 1.0, node)
        alive = node.alive
        tail = node.stderr_tail
    finally:
        stop_rig(node, tap, net, sim)
    return {
        "person": person,
        "onsets": onsets,
        "statuses": tap.statuses(1),
        "accel_batches": tap.accel_batches(1),
        "samples": [r for r in tap.records if isinstance(r, ImuSample) and r.node_id == 1],
        "stats": tap.coordinator.stats()["nodes"].get(1, {}),
        "alive": alive,
        "tail": tail,
    }


def stop_rig(
    node: FirmwareNode, tap: CoordinatorTap, net: XBeeNetworkEmulator, sim: Simulation
) -> None:
    """Stop a bench rig, the node first so it sends nothing into a closed network."""
    node.stop()
    tap.close()
    net.stop()
    sim.stop()


def wake_latencies_ms(statuses: Sequence[tuple[float, Any]], t0_s: float) -> int | None:
    """The wake latency the node reported for the wake that followed ``t0_s``."""
    from actimap.protocol import motion

    for _, status in statuses:
        if (
            status.power_state == motion.POWER_ACTIVE
            and status.prev_power_state == motion.POWER_WAKING
            and status.state_change_t_ms >= t0_s * 1000.0
        ):
            return status.wake_latency_ms
    return None
