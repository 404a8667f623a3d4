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

import os
from collections.abc import Iterable

from actimap.tools.bench import Figure
from actimap.tools.firmware_wake import onset_coverage, stop_rig, wake_latencies_ms, wake_rig


def measure_wake(wakes: int) -> list[Figure]:
    """Wake figures over ``wakes`` sleep/wake cycles of one node on the real firmware."""
    from actimap.tools.emulators.node import find_micropython

    if not find_micropython():
        return [Figure("wake: onset-to-data gap", float("nan"), "ms", "micropython not installed")]
    run = wake_rig(wakes)
    if not run["alive"]:
        raise RuntimeError("firmware died in the wake bench: %s" % run["tail"])
    period_ms = 50
    coverage = [onset_coverage(run["samples"], t0, period_ms) for t0 in run["onsets"]]
    latencies = [wake_latencies_ms(run["statuses"], t0) for t0 in run["onsets"]]
    if None in coverage or None in latencies:
        raise RuntimeError("a wake of the bench did not complete: %r %r" % (coverage, latencies))
    coverage_done = [c for c in coverage if c is not None]  # every one, after the check
    latencies_ms = [lat for lat in latencies if lat is not None]
    leads = [c["lead_ms"] for c in coverage_done]
    return [
        Figure(
            "wake: onset-to-data gap",
            max(c["max_gap_ms"] for c in coverage_done),
            "ms",
            "worst of %d wakes at 20 Hz (%d ms period), t0 to the first VN-100 sample; "
            "data from %s ms before t0"
            % (
                len(coverage_done),
                period_ms,
                "-" if None in leads else "%.0f-%.0f" % (min(leads), max(leads)),
            ),
        ),
        Figure(
            "wake: latency to the first VN-100 sample",
            max(latencies_ms),
            "ms",
            "node-reported INT1 -> first sample, worst of %d (VN-100 boot 1 s, [U]); "
            "onset -> first VN-100 sample %.0f-%.0f ms, the gap without the FIFO"
            % (
                len(latencies_ms),
                min(c["vn_ms"] for c in coverage_done),
                max(c["vn_ms"] for c in coverage_done),
            ),
        ),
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


def measure_node(samples: int, speed: float = 10.0) -> list[Figure]:
    import tempfile
    from pathlib import Path

    from actimap.protocol import motion
    from actimap.tools.emulators.node import CoordinatorTap, FirmwareNode, find_micropython
    from actimap.tools.emulators.sim import Simulation
    from actimap.tools.emulators.xbee import XBeeNetworkEmulator

    if not find_micropython():
        return [
            Figure(
                "node: sample path on the unix port",
                float("nan"),
                "µs/sample",
                "micropython not installed",
            )
        ]
    sim = Simulation(seed=1, speed=speed)
    net = XBeeNetworkEmulator(sim, nodes=[1], sleep_sockets=True).start()
    tap = CoordinatorTap(sim, net)
    with tempfile.TemporaryDirectory(prefix="actimap-bench-fw-") as tmp:
        script = Path(tmp) / "harness.py"
        script.write_text(_HARNESS % {"samples": samples})
        node = FirmwareNode(
            sim,
            1,
            "waist",
            net,
            entry=script,
            workdir=Path(tmp) / "work",
            config={"inactivity_s": 3600, "heartbeat_s": 10},
        )
        try:
            node.start()
            assert node.process is not None and node.workdir is not None, "a started node"
            cpu = 0.0
            while node.alive:
                tap.poll()
                cpu = max(cpu, _cpu_s(node.process.pid))
            out = (node.workdir / "stdout.txt").read_text()
            tail = node.stderr_tail
        finally:
            stop_rig(node, tap, net, sim)
    words = out.split()
    if "RESULT" not in words:
        raise RuntimeError("firmware bench harness failed: %s" % tail)
    k = words.index("RESULT")
    us, count, uart_bytes, world_ms, frames = (float(w) for w in words[k + 1 : k + 6])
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
        Figure(
            "node: sample path on the unix port",
            us,
            "µs/sample",
            "real node loop on the emulators, best 100-sample stretch of %d, excluding "
            "waits" % count,
        ),
        Figure(
            "node: firmware process CPU per sample",
            1e6 * cpu / max(got, 1),
            "µs/sample",
            "whole process incl. start-up and idle polling, rig at %gx" % speed,
        ),
        Figure(
            "node: bytes on air per sample",
            air / max(got, 1),
            "bytes",
            "802.15.4 PHY+MAC+ACK, motion batches and statuses",
        ),
        Figure("node: UART bytes per sample", uart_bytes / count, "bytes", "API-2 escaped"),
        Figure(
            "node: frames per second",
            frames / (world_ms / 1000.0),
            "frames/s",
            "world time, 20 Hz, 3 samples per batch, heartbeat 10 s",
        ),
    ]


def keeps_up(
    speed: float, world_s: float = 20.0, devices_process: bool = True
) -> tuple[float, float, int, int, bool]:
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
    nodes = [
        FirmwareNode(
            sim,
            i,
            loc,
            net,
            config={"inactivity_s": 3600, "heartbeat_s": 10},
            devices_process=devices_process,
        )
        for i, loc in ((1, "waist"), (2, "thigh"), (3, "hand"))
    ]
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
        tap.run_until(sim.now() + 0.5)  # frames still on their way
        forwarded = emitted = 1.0
        for node, count, a, b in zip(nodes, sent, c0, c1):
            # samples stamped (node clock = world time) while the counters advanced
            got = sum(
                batch.count
                for _, batch in tap.batches(node.node_id)
                if a["t"] <= batch.node_t_ms / 1000.0 < b["t"]
            )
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


def measure_speed(speeds: Iterable[float]) -> list[Figure]:
    """The fastest of ``speeds`` (x world time) three firmware nodes keep up with."""
    best = 0.0
    notes = []
    for speed in speeds:
        forwarded, emitted, lost, recoveries, alive = keeps_up(speed)
        ok = alive and forwarded >= 0.97 and lost == 0 and recoveries == 0
        notes.append(
            "%gx: fw %.0f%% of sent, emulators %.0f%% of 20 Hz%s%s"
            % (
                speed,
                100 * forwarded,
                100 * emitted,
                ", lost %d" % lost if lost else "",
                ", VN-100 recoveries" if recoveries else "",
            )
        )
        if not ok:
            break
        best = speed
    return [
        Figure(
            "rig: max speed 3 firmware nodes keep up with", best, "x world time", "; ".join(notes)
        )
    ]


def measure(quick: bool = False) -> list[Figure]:
    figures = measure_node(300 if quick else 3000)
    figures += measure_wake(1 if quick else 5)
    figures += measure_speed((20.0,) if quick else (20.0, 40.0, 60.0, 80.0, 120.0))
    return figures
