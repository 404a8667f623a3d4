"""``actimap bench firmware``: what the node firmware costs, on the emulated rig.

* µs per sample on the unix port: the real ``node.Node`` loop (unix HAL, emulators)
  under ``micropython``, timed inside MicroPython with ``time.ticks_us`` around each
  ``step()`` minus the time spent waiting for input — the sample path with its syscalls
  (UART reads, frame writes, TX status reads).  Also the firmware process's whole CPU time
  per sample (``/proc``), idle polling included: what a node costs the rig's machine.
* bytes on air per sample: every frame the node sent (motion batches and statuses, as
  the coordinator received them) with 802.15.4 PHY+MAC overhead (17 bytes) and the 11-byte
  ACK; and UART bytes per sample (API-2 escaped frames, retries included).
* frames per second (world time) at the node's 20 Hz.
* the fastest rig speed at which three nodes (waist, thigh, hand) on one radio network
  keep up: >= 95 % of the samples arrive, no batch lost, no VN-100 output skipped.
* a wake: a still wearer (node asleep) starts moving at a known world time t0; the
  onset-to-data gap is the longest stretch without a sample at the host from t0 until
  the VN-100 streams again (the ADXL362 FIFO's accelerometer-only samples fill it), and
  the wake latency is the interrupt -> first VN-100 sample time the node reports.
"""

import math
import os

from actimap.tools.bench import Figure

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

    def __init__(self, moving, shake_g=0.5, shake_hz=2.0, yaw_deg=30.0):
        self.moving = tuple(moving)
        self.shake_g = shake_g
        self.shake_hz = shake_hz
        self.yaw_deg = yaw_deg

    def shake_g_at(self, t):
        for start, end in self.moving:
            if start <= t < end:
                return self.shake_g * math.sin(2 * math.pi * self.shake_hz * (t - start))
        return 0.0

    def specific_force_g(self, t):
        """The VN-100 body's specific force (NED, g) at world time ``t``."""
        shake = self.shake_g_at(t)
        return (shake, 0.5 * shake, -(1.0 + 0.25 * shake))

    def accel_g(self, t, location):
        x, y, z = self.specific_force_g(t)
        return (x, -y, -z)

    def imu(self, t, location):
        from actimap.tools.emulators.motion import ImuReading

        shake = self.shake_g_at(t)
        accel = tuple(G_MPS2 * v for v in self.specific_force_g(t))
        return ImuReading(self.yaw_deg + 10.0 * shake, 1.5, -2.0, (0.21, 0.05, 0.42), accel,
                          (0.1 * shake, -0.2 * shake, 0.3 * shake))


def onset_coverage(samples, t0_s, period_ms):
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
    return {"max_gap_ms": max(gaps) if gaps else 0.0, "lead_ms": lead,
            "accel_only": sum(1 for t, only in times if only and t0_ms < t < first_vn),
            "vn_ms": first_vn - t0_ms}


def wake_rig(wakes, speed=10.0, still_s=3, heartbeat_s=2, timeout_s=60.0):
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
    node = FirmwareNode(sim, 1, "waist", net, devices_process=False,
                        config={"inactivity_s": still_s, "heartbeat_s": heartbeat_s})

    def wait_for(done):
        deadline = sim.now() + timeout_s
        while node.alive and not done() and sim.now() < deadline:
            tap.poll()
        if node.alive and not done():
            raise RuntimeError("wake bench: the node did not get there in %g world s; "
                               "statuses %r" % (timeout_s, [
                                   (s.power_state, s.state_change_t_ms)
                                   for _, s in tap.statuses(1)]))

    def asleep_since(t_s):
        return any(s.power_state == motion.POWER_SLEEP and s.state_change_t_ms >= t_s * 1e3
                   for _, s in tap.statuses(1))

    onsets = []
    try:
        node.start()
        wait_for(lambda: tap.batches(1))
        still_from = sim.now() + 1.5
        person.moving = ((0.0, still_from),)
        for _ in range(wakes):
            wait_for(lambda: asleep_since(still_from))
            t0 = sim.now() + 2.0
            onsets.append(t0)
            person.moving += ((t0, t0 + 3.0),)
            still_from = t0 + 3.0
            tap.run_until(still_from, node)
        tap.run_until(still_from + 1.0, node)
        alive = node.alive
        tail = node.stderr_tail
    finally:
        _stop_rig(node, tap, net, sim)
    return {"person": person, "onsets": onsets, "statuses": tap.statuses(1),
            "accel_batches": tap.accel_batches(1),
            "samples": [r for r in tap.records if isinstance(r, ImuSample) and r.node_id == 1],
            "stats": tap.coordinator.stats()["nodes"].get(1, {}), "alive": alive,
            "tail": tail}


def _stop_rig(node, tap, net, sim):
    """Stop a bench rig, the node first so it sends nothing into a closed network."""
    node.stop()
    tap.close()
    net.stop()
    sim.stop()


def wake_latencies_ms(statuses, t0_s):
    """The wake latency the node reported for the wake that followed ``t0_s``."""
    from actimap.protocol import motion

    for _, status in statuses:
        if (status.power_state == motion.POWER_ACTIVE
                and status.prev_power_state == motion.POWER_WAKING
                and status.state_change_t_ms >= t0_s * 1000.0):
            return status.wake_latency_ms
    return None


def measure_wake(wakes):
    from actimap.tools.emulators.node import find_micropython

    if not find_micropython():
        return [Figure("wake: onset-to-data gap", float("nan"), "ms",
                       "micropython not installed")]
    run = wake_rig(wakes)
    if not run["alive"]:
        raise RuntimeError("firmware died in the wake bench: %s" % run["tail"])
    period_ms = 50
    coverage = [onset_coverage(run["samples"], t0, period_ms) for t0 in run["onsets"]]
    latencies = [wake_latencies_ms(run["statuses"], t0) for t0 in run["onsets"]]
    if None in coverage or None in latencies:
        raise RuntimeError("a wake of the bench did not complete: %r %r" % (coverage,
                                                                          latencies))
    leads = [c["lead_ms"] for c in coverage]
    return [
        Figure("wake: onset-to-data gap", max(c["max_gap_ms"] for c in coverage), "ms",
               "worst of %d wakes at 20 Hz (%d ms period), t0 to the first VN-100 sample; "
               "data from %s ms before t0" % (
                   len(coverage), period_ms,
                   "-" if None in leads else "%.0f-%.0f" % (min(leads), max(leads)))),
        Figure("wake: latency to the first VN-100 sample", max(latencies), "ms",
               "node-reported INT1 -> first sample, worst of %d (VN-100 boot 1 s, [U]); "
               "onset -> first VN-100 sample %.0f-%.0f ms, the gap without the FIFO" % (
                   len(latencies), min(c["vn_ms"] for c in coverage),
                   max(c["vn_ms"] for c in coverage))),
    ]


_HARNESS = """
import time
import hal, node
board = hal.Board()
n = node.Node(board, node.load_config())
n.start()
waited = [0]
wait = board.wait
def timed_wait(ms):
    t0 = time.ticks_us()
    r = wait(ms)
    waited[0] += time.ticks_diff(time.ticks_us(), t0)
    return r
board.wait = timed_wait
for _ in range(50):
    n.step()
s0 = n.samples
b0 = n.radio.tx_bytes
f0 = n.radio.tx_frames
t0w = board.ticks_ms()
best = 1e9
chunk = 100
while n.samples - s0 < %(samples)d:
    c0 = n.samples
    waited[0] = 0
    busy = 0
    while n.samples - c0 < chunk:
        t0 = time.ticks_us()
        n.step()
        busy += time.ticks_diff(time.ticks_us(), t0)
    per = (busy - waited[0]) / (n.samples - c0)
    if per < best:
        best = per
count = n.samples - s0
print("RESULT", best, count, n.radio.tx_bytes - b0, board.ticks_ms() - t0w,
      n.radio.tx_frames - f0)
"""


def _cpu_s(pid):
    try:
        with open("/proc/%d/stat" % pid) as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def measure_node(samples, speed=10.0):
    import tempfile
    from pathlib import Path

    from actimap.protocol import motion
    from actimap.tools.emulators.node import CoordinatorTap, FirmwareNode, find_micropython
    from actimap.tools.emulators.sim import Simulation
    from actimap.tools.emulators.xbee import XBeeNetworkEmulator

    if not find_micropython():
        return [Figure("node: sample path on the unix port", float("nan"), "µs/sample",
                       "micropython not installed")]
    sim = Simulation(seed=1, speed=speed)
    net = XBeeNetworkEmulator(sim, nodes=[1], sleep_sockets=True).start()
    tap = CoordinatorTap(sim, net)
    with tempfile.TemporaryDirectory(prefix="actimap-bench-fw-") as tmp:
        script = Path(tmp) / "harness.py"
        script.write_text(_HARNESS % {"samples": samples})
        node = FirmwareNode(sim, 1, "waist", net, entry=script, workdir=Path(tmp) / "work",
                            config={"inactivity_s": 3600, "heartbeat_s": 10})
        try:
            node.start()
            cpu = 0.0
            while node.alive:
                tap.poll()
                cpu = max(cpu, _cpu_s(node.process.pid))
            out = (node.workdir / "stdout.txt").read_text()
            tail = node.stderr_tail
        finally:
            _stop_rig(node, tap, net, sim)
    words = out.split()
    if "RESULT" not in words:
        raise RuntimeError("firmware bench harness failed: %s" % tail)
    k = words.index("RESULT")
    us, count, uart_bytes, world_ms, frames = (float(w) for w in words[k + 1:k + 6])
    air = 0
    air_frames = 0
    got = 0
    for _, payload in tap.payloads:
        if payload.node_id != 1:
            continue
        air += len(payload.encode()) + 17 + 11
        air_frames += 1
        if isinstance(payload, motion.MotionBatch):
            got += payload.count
    return [
        Figure("node: sample path on the unix port", us, "µs/sample",
               "real node loop on the emulators, best 100-sample stretch of %d, excluding "
               "waits" % count),
        Figure("node: firmware process CPU per sample", 1e6 * cpu / max(got, 1), "µs/sample",
               "whole process incl. start-up and idle polling, rig at %gx" % speed),
        Figure("node: bytes on air per sample", air / max(got, 1), "bytes",
               "802.15.4 PHY+MAC+ACK, motion batches and statuses"),
        Figure("node: UART bytes per sample", uart_bytes / count, "bytes", "API-2 escaped"),
        Figure("node: frames per second", frames / (world_ms / 1000.0), "frames/s",
               "world time, 20 Hz, 3 samples per batch, heartbeat 10 s"),
    ]


def keeps_up(speed, world_s=20.0, devices_process=True):
    """Three nodes at ``speed``x on one network, over ``world_s`` of streaming.

    Returns (forwarded, emitted, lost, recoveries, alive): ``forwarded`` the worst node's
    samples at the host / sentences its VN-100 emulator sent in the window (the firmware
    keeping up), ``emitted`` the worst emulator's sentences / the 20 Hz due (the CPython
    emulators keeping up), ``lost`` batches lost by sequence gaps, ``recoveries`` VN-100
    re-initialisations the firmware made (it saw a silent sensor).
    """
    from actimap.tools.emulators.node import CoordinatorTap, FirmwareNode
    from actimap.tools.emulators.sim import Simulation
    from actimap.tools.emulators.xbee import XBeeNetworkEmulator

    sim = Simulation(seed=2, speed=speed)
    net = XBeeNetworkEmulator(sim, nodes=[1, 2, 3], sleep_sockets=True).start()
    tap = CoordinatorTap(sim, net)
    nodes = [FirmwareNode(sim, i, loc, net, config={"inactivity_s": 3600, "heartbeat_s": 10},
                          devices_process=devices_process)
             for i, loc in ((1, "waist"), (2, "thigh"), (3, "hand"))]
    try:
        for node in nodes:
            node.start()
        deadline = sim.now() + 60.0 * max(1.0, speed / 20.0)
        while sim.now() < deadline and not all(tap.batches(i) for i in (1, 2, 3)):
            tap.poll()
        tap.run_until(sim.now() + 1.0)
        c0 = [node.vn100_counters() for node in nodes]
        tap.run_until(sim.now() + world_s)
        c1 = [node.vn100_counters() for node in nodes]
        sent = [b["async_sent"] - a["async_sent"] for a, b in zip(c0, c1)]
        recoveries = sum(b["lines"] - a["lines"] for a, b in zip(c0, c1))
        tap.run_until(sim.now() + 0.5)              # frames still on their way
        forwarded = emitted = 1.0
        for node, count, a, b in zip(nodes, sent, c0, c1):
            # samples stamped (node clock = world time) while the counters advanced
            got = sum(batch.count for _, batch in tap.batches(node.node_id)
                      if a["t"] <= batch.node_t_ms / 1000.0 < b["t"])
            forwarded = min(forwarded, got / max(count, 1))
            emitted = min(emitted, count / (20.0 * (b["t"] - a["t"])))
        stats = tap.coordinator.stats()["nodes"]
        lost = sum(s["lost_batches"] for s in stats.values())
        alive = all(node.alive for node in nodes)
    finally:
        for node in nodes:
            node.stop()
        tap.close()
        net.stop()
        sim.stop()
    return forwarded, emitted, lost, recoveries, alive


def measure_speed(speeds):
    best = 0.0
    notes = []
    for speed in speeds:
        forwarded, emitted, lost, recoveries, alive = keeps_up(speed)
        ok = alive and forwarded >= 0.97 and lost == 0 and recoveries == 0
        notes.append("%gx: fw %.0f%% of sent, emulators %.0f%% of 20 Hz%s%s" % (
            speed, 100 * forwarded, 100 * emitted, ", lost %d" % lost if lost else "",
            ", VN-100 recoveries" if recoveries else ""))
        if not ok:
            break
        best = speed
    return [Figure("rig: max speed 3 firmware nodes keep up with", best, "x world time",
                   "; ".join(notes))]


def measure(quick=False):
    figures = measure_node(300 if quick else 3000)
    figures += measure_wake(1 if quick else 5)
    figures += measure_speed((20.0,) if quick else (20.0, 40.0, 60.0, 80.0, 120.0))
    return figures
