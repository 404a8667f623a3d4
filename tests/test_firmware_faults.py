"""Bad input at the node: counted in its status, retried with bounds, never a crash loop.

Real byte streams: garbage and corrupt sentences are written into the VN-100's pty between
the emulator's own sentences; a VN-100 that never finishes booting; a lossy radio link
(TX status 1 = no ACK).  The firmware is the real one on ``micropython``.
"""

import pytest

from actimap.protocol import vn100
from tests.scripted_person import scripted_simulation
from actimap.tools.emulators.node import CoordinatorTap, FirmwareNode
from actimap.tools.emulators.xbee import XBeeNetworkEmulator

#: The firmware on micropython over ptys, on the wall clock: alone under pytest-xdist
#: (tests/parallel.py).
pytestmark = pytest.mark.wall_clock


@pytest.fixture
def rig():
    made = []

    def build(loss=0.0, **node_kw):
        sim = scripted_simulation(speed=20.0, moving=[(0.0, 1e6)])
        net = XBeeNetworkEmulator(sim, nodes=[1], sleep_sockets=True, loss=loss,
                                  seed=5).start()
        tap = CoordinatorTap(sim, net)
        # in-process emulators: the tests write into the VN-100's pty themselves
        node = FirmwareNode(sim, 1, "waist", net, devices_process=False,
                            config={"inactivity_s": 600, "heartbeat_s": 2}, **node_kw).start()
        made.append((sim, net, tap, node))
        return sim, net, tap, node

    yield build
    for sim, net, tap, node in made:
        node.stop()
        tap.close()
        net.stop()
        sim.stop()


def _wait_streaming(sim, tap, node, until_s=20.0):
    while sim.now() < until_s and node.alive and not tap.batches(1):
        tap.poll()
    assert tap.batches(1), node.stderr_tail


def test_garbage_and_corrupt_sentences_on_the_vn100_line_are_counted(rig):
    sim, net, tap, node = rig()
    _wait_streaming(sim, tap, node)
    tap.run_until(sim.now() + 2.0, node)
    before = tap.statuses(1)[-1][1]
    good = vn100.ymr_sentence((10.0, 1.0, 2.0), (0.2, 0.0, 0.4), (0.0, 0.0, -9.8),
                              (0.0, 0.0, 0.0))
    corrupt = good[:-5] + b"00\r\n"           # wrong checksum
    garbage = bytes(range(0x30, 0x30 + 40)) # no '$' in it: all skipped
    injected = 0
    for _ in range(30):
        node.vn100.link.write(garbage)
        node.vn100.link.write(corrupt)
        injected += len(garbage)
        tap.run_until(sim.now() + 0.2, node)
    tap.run_until(sim.now() + 3.0, node)
    assert node.alive, node.stderr_tail
    after = tap.statuses(1)[-1][1]
    assert after.vn100_garbage - before.vn100_garbage >= injected
    assert after.vn100_bad - before.vn100_bad >= 25     # a corrupt line may split one sample
    # streaming went on, sequence numbers continuous
    seqs = [b.seq for _, b in tap.batches(1)]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    late = [b for _, b in tap.batches(1) if b.node_t_ms > after.node_t_ms - 2000]
    assert len(late) >= 5


def test_a_vn100_that_never_answers_is_retried_with_bounds(rig):
    sim, net, tap, node = rig(vn100_options={"boot_s": 1e9})
    tap.run_until(70.0, node)
    assert node.alive, node.stderr_tail
    statuses = [s for _, s in tap.statuses(1)]
    assert not tap.batches(1)
    assert len(statuses) >= 4                        # it keeps reporting
    bad = [s.vn100_bad for s in statuses]
    assert bad[-1] > 0 and bad == sorted(bad)
    # bounded: power cycles of 3 x 3 s, then a 30 s hold -- a few dozen counts, not thousands
    assert bad[-1] < 60, bad
    assert node.vn100.counters["lines"] == 0


def test_tx_failures_are_counted_and_retried(rig):
    sim, net, tap, node = rig(loss=0.3)
    _wait_streaming(sim, tap, node, until_s=30.0)
    tap.run_until(sim.now() + 20.0, node)
    assert node.alive, node.stderr_tail
    last = tap.statuses(1)[-1][1]
    assert last.tx_failures > 10
    assert 0.5 * last.tx_failures <= last.tx_retries <= last.tx_failures
    stats = tap.coordinator.stats()["nodes"][1]
    # 30 % loss per attempt, two retries: about 3 % of batches lost, not 30 %
    assert stats["batches"] > 100
    assert stats["lost_batches"] < 0.1 * stats["batches"]
    # A retry is sent when its first try's failure status reaches the node; on a busy
    # machine that can be after the next batch went out, so the retry lands late: counted
    # as late (not lost, not delivered), never as a copy: the node sends no copies.
    assert stats["duplicates"] == 0
    assert stats["lost_batches"] + stats["late_batches"] < 0.1 * stats["batches"]
