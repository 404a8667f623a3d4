"""Three sensor nodes' firmware in simulated time, read by the real host driver.

The firmware source (``firmware/lib``) runs in this process on the simulation board
(``tools.simtime.board``), one private copy per node, against the VN-100 and XBee network
emulators on simulated lines; the host side is ``host.drivers.xbee.XBeeCoordinator`` on
a ``sim://`` pyserial port, as a kernel process.  Nothing here depends on the machine:
the assertions are exact, and two runs of one seed must be the same run.
"""

import itertools
import time
from pathlib import Path

import pytest

from actimap.host.drivers.xbee import XBeeCoordinator
from actimap.host.messages import ImuSample, NodeStatus
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World
from actimap.tools.emulators.xbee import XBeeNetworkEmulator
from actimap.tools.simtime import board, install
from actimap.tools.simtime.firmware_loader import LIB, load_firmware
from actimap.tools.simtime.kernel import ORDER, Kernel, SimRuntime
from actimap.tools.simtime.node import SimNode

NODES = {1: "waist", 2: "thigh", 3: "hand"}
WORLD_S = 30.0
PERIOD_MS = 50          # the firmware's default 20 Hz


def run_rig(seed=1, world_s=WORLD_S, where=NODES, config=None, script=(), host_script=()):
    """Network, the nodes ``where`` (id -> location) with ``config`` and the host driver
    for ``world_s``, doing ``script``'s ``(world t, action(nodes))`` on the way; what the
    host got and the nodes' counters."""
    install()
    kernel = Kernel()
    sim = Simulation(World.default(), seed=seed, kernel=kernel)
    network = XBeeNetworkEmulator(sim, nodes=tuple(where)).start()
    nodes = [SimNode(sim, network, node_id, location, config).start()
             for node_id, location in where.items()]
    records = []
    arrivals = []
    host = {}

    def received(message):
        records.append(message)
        arrivals.append(kernel.now)

    def read_coordinator():
        coordinator = XBeeCoordinator(network.coordinator.link.name, nodes=where,
                                      runtime=SimRuntime(kernel), on_message=received)
        host["coordinator"] = coordinator.open()
        while True:
            coordinator.poll()

    kernel.spawn(read_coordinator, "host xbee", ORDER["driver"])
    wall0 = time.perf_counter()
    try:
        for t, action in sorted([(t, lambda a=a: a(nodes)) for t, a in script]
                                + [(t, lambda a=a: a(host["coordinator"]))
                                   for t, a in host_script], key=lambda item: item[0]):
            kernel.run(until_s=t)
            action()
        kernel.run(until_s=world_s)
        wall_s = time.perf_counter() - wall0
        alive = [node.alive for node in nodes]
    finally:
        kernel.close()
    print("\n%d nodes, %.0f world s in %.2f wall s (%d events, %d process switches)"
          % (len(nodes), world_s, wall_s, kernel.events_run, kernel.switches))
    return {"records": records, "arrivals": arrivals, "stats": host["coordinator"].stats(),
            "counters": {node.node_id: node.counters() for node in nodes},
            "radio": dict(network.stats), "alive": alive,
            "wake_t": {node.node_id: node.node.wake_t for node in nodes}}


@pytest.fixture(scope="module")
def runs():
    return run_rig(), run_rig()


def _samples(run, node_id):
    return [r for r in run["records"] if isinstance(r, ImuSample) and r.node_id == node_id]


def _batch_seqs(samples):
    """The sequence number of each batch, in arrival order (a batch's samples share it)."""
    return [seq for seq, _ in itertools.groupby(s.seq for s in samples)]


@pytest.mark.parametrize("node_id", sorted(NODES))
def test_every_node_streams_continuously_at_20_hz(runs, node_id):
    run = runs[0]
    samples = _samples(run, node_id)
    stats = run["stats"]["nodes"][node_id]
    counters = run["counters"][node_id]
    assert {s.location for s in samples} == {NODES[node_id]}
    assert not any(s.accel_only for s in samples)          # no sleep, no wake in 30 s
    # batch sequence numbers from the first on, none missing, none twice
    seqs = _batch_seqs(samples)
    assert seqs == list(range(len(seqs)))
    assert (stats["lost_batches"], stats["late_batches"], stats["duplicates"],
            stats["bad_frames"]) == (0, 0, 0, 0)
    # every batch sent reached the host but the last, which may still be on its way;
    # only a partial batch is still on the node
    assert stats["batches"] == len(seqs) and 0 <= counters["batches"] - len(seqs) <= 1
    assert 0 <= counters["samples"] - len(samples) < 3 * (1 + counters["batches"] - len(seqs))
    assert counters["tx_failures"] == counters["tx_dropped"] == 0
    assert counters["vn100_overruns"] == counters["xbee_overruns"] == 0
    # 20 Hz on the node clock, from the end of start-up (radio set-up, VN-100 boot) on
    steps = {b.node_t_ms - a.node_t_ms for a, b in zip(samples, samples[1:])}
    assert steps == {PERIOD_MS}
    assert samples[0].t < 6.0 and len(samples) > 20 * (WORLD_S - 6.0)
    assert [r.power_state for r in run["records"]
            if isinstance(r, NodeStatus) and r.node_id == node_id][-1] == "active"


def test_only_the_three_nodes_are_heard(runs):
    run = runs[0]
    assert run["alive"] == [True, True, True]
    assert run["stats"]["unknown_senders"] == 0
    assert {r.node_id for r in run["records"]} == set(NODES)
    # each factory radio's first API probe goes out once as transparent data
    # (docs/firmware.md, XBee driver)
    assert run["stats"]["bad_payloads"] == len(NODES)


def test_same_seed_same_run(runs):
    first, second = runs
    assert len(first["records"]) > 1000
    assert first["records"] == second["records"]
    assert first["stats"] == second["stats"]
    assert first["counters"] == second["counters"]
    assert first["radio"] == second["radio"]


def test_sleep_and_wake_in_simulated_time():
    """The person lies in bed from t = 12 s to 72 s: with 4 s of inactivity the waist
    node sleeps (INT1 falls), wakes on INT1 at the getting-up and covers the VN-100's boot
    with the ADXL362 FIFO's accelerometer-only samples (docs/firmware.md, "Wake")."""
    run = run_rig(world_s=76.0, where={1: "waist"}, config={"inactivity_s": 4,
                                                            "heartbeat_s": 3})
    counters = run["counters"][1]
    assert (counters["sleeps"], counters["wakes"], counters["vn_failures"]) == (1, 1, 0)
    states = [r for r in run["records"] if isinstance(r, NodeStatus)]
    assert [r.power_state for r in states][-2:] == ["waking", "active"]
    assert "sleep" in [r.power_state for r in states]
    # interrupt -> first VN-100 sample: its 1 s boot, then its first output
    assert 1000 < states[-1].wake_latency_ms <= 1100
    samples = _samples(run, 1)
    seqs = _batch_seqs(samples)
    assert seqs == list(range(len(seqs)))           # one sequence over both kinds
    assert run["stats"]["nodes"][1]["lost_batches"] == 0
    wake_t = run["wake_t"][1]
    woken = [s for s in samples if s.node_t_ms >= wake_t - 1000]
    accel = [s for s in woken if s.accel_only]
    assert accel[0].node_t_ms == wake_t - 1000      # the FIFO's pre-roll
    assert len(accel) > 20 and woken[:len(accel)] == accel
    steps = [b.node_t_ms - a.node_t_ms for a, b in zip(woken, woken[1:len(accel) + 1])]
    assert set(steps[:-1]) == {PERIOD_MS} and 0 < steps[-1] <= PERIOD_MS   # no gap


def test_a_rebooted_node_starts_afresh():
    """Supply cut at 8 s, back at 9 s: the firmware starts from scratch (its clock and
    sequence from 0; the radio kept its saved API settings), and the host sees one restart,
    nothing lost, nothing doubled."""
    run = run_rig(world_s=20.0, where={1: "waist"}, script=(
        (8.0, lambda nodes: nodes[0].stop()), (9.0, lambda nodes: nodes[0].start())))
    assert run["alive"] == [True]
    stats = run["stats"]["nodes"][1]
    assert (stats["restarts"], stats["lost_batches"], stats["duplicates"]) == (1, 0, 0)
    seqs = _batch_seqs(_samples(run, 1))
    restart = seqs.index(0, 1)
    assert seqs == list(range(restart)) + list(range(len(seqs) - restart))
    assert 0 <= run["counters"][1]["batches"] - (len(seqs) - restart) <= 1


def test_each_node_has_its_own_firmware_modules():
    a, b = load_firmware(board), load_firmware(board)
    for mine, other in zip(a, b):
        assert mine is not other and mine.__dict__ is not other.__dict__
        assert Path(mine.__file__).parent == LIB
    assert a.node.vn100_drv is a.vn100_drv and a.node.vn100_drv is not b.vn100_drv
    assert a.node.hal is board


def test_simulation_board_has_the_firmware_hal_interface():
    """Every public name of the unix HAL's Board, and its READY_* bits."""
    unix = {}
    exec(compile((LIB / "board_unix.py").read_text(), "board_unix", "exec"), unix)
    names = {n for n in vars(unix["Board"]) if not n.startswith("_")} - {"world_us"}
    assert names <= set(vars(board.SimBoard))
    for name in ("READY_VN100", "READY_XBEE", "READY_INT1"):
        assert getattr(board, name) == unix[name]


def test_ten_minutes_duty_cycled_lose_nothing_and_stay_prompt():
    """Issue 16's acceptance run: ten simulated minutes of the waist node with the radio
    dozing between batches and the MCU napping between samples.  Every batch arrives (one
    sequence, none lost), a sample reaches the host within 300 ms (p99), and a unicast
    configuration sent at 300 s — held by the coordinator until the radio's next poll —
    is in force on the node within 1 s."""
    from actimap.protocol import motion

    applied = {}

    def send(coordinator):
        coordinator.send_config(motion.NodeConfig(node_id=1, seq=7, sample_rate_hz=20,
                                                  inactivity_s=60, heartbeat_s=5), dest16=1)

    def check(nodes):
        applied["seq"] = nodes[0].node.status.config_seq
        applied["heartbeat_ms"] = nodes[0].node.heartbeat_ms

    run = run_rig(world_s=600.0, where={1: "waist"}, host_script=[(300.0, send)],
                  script=[(301.0, check)])
    assert applied == {"seq": 7, "heartbeat_ms": 5000}
    counters = run["counters"][1]
    assert counters["tx_dropped"] == 0 and counters["wake_failures"] == 0
    samples = [(r, t) for r, t in zip(run["records"], run["arrivals"])
               if isinstance(r, ImuSample)]
    seqs = _batch_seqs([r for r, _ in samples])
    assert seqs == list(range(len(seqs)))
    assert run["stats"]["nodes"][1]["lost_batches"] == 0
    latency_ms = sorted(1000 * t - r.node_t_ms for r, t in samples)
    p99 = latency_ms[int(0.99 * (len(latency_ms) - 1))]
    print("samples %d, latency p50 %.0f ms p99 %.0f ms max %.0f ms"
          % (len(latency_ms), latency_ms[len(latency_ms) // 2], p99, latency_ms[-1]))
    assert 0 < latency_ms[0] and p99 <= 300
    # the radio dozed between batches: it woke about once a batch; the MCU napped between
    # samples and was up for every byte
    assert counters["batches"] <= counters["radio_wakes"] <= counters["tx_frames"]
    assert (counters["vn100_napped"], counters["xbee_napped"]) == (0, 0)
    # the sampling schedule: batch to batch, the first samples' reads are 3 periods apart
    firsts = {}
    for r, _ in samples:
        if not r.accel_only:
            firsts.setdefault(r.seq, r.node_t_ms)
    jitter_ms = [b - a - 3 * PERIOD_MS for (s, a), (u, b) in zip(sorted(firsts.items()),
                                                               sorted(firsts.items())[1:])
                 if u == s + 1]
    late = sorted(j for j in jitter_ms if j)
    print("batch-to-batch jitter: %d pairs, %d off the 150 ms grid: %s ms"
          % (len(jitter_ms), len(late), late))
    # on the grid to the millisecond but around the wakes (the VN-100 re-configured while
    # its samples flow): the same as without naps (a 120 s run with mcu_nap 0 has the
    # same one outlier as with it)
    assert len(jitter_ms) > 2000 and len(late) <= 5 and min(jitter_ms) >= 0


def test_batch_frames_trades_wakes_for_latency():
    """``batch_frames`` 2: two motion frames per radio wake, none lost; half the wakes."""
    one = run_rig(world_s=12.0, where={1: "waist"})["counters"][1]
    run = run_rig(world_s=12.0, where={1: "waist"}, config={"batch_frames": 2})
    two = run["counters"][1]
    seqs = _batch_seqs(_samples(run, 1))
    assert seqs == list(range(len(seqs))) and two["tx_dropped"] == 0
    assert two["radio_wakes"] < 0.6 * one["radio_wakes"]
