"""SLEEP_RQ over its socket keeps its place among the UART bytes (the live rig's ordering).

The firmware's unix HAL drives the pin over a unix socket and writes the UART over a pty:
two channels, read by two emulator threads.  The emulator answers each level once it has
applied it, after taking whatever the UART held; a client that waits for the answer
before its next UART write gets the order of a board's wires.  Real bytes on the radio's
pty, a raw socket client; wall clock at 20x (about 1 s).
"""

import socket
import time

import pytest
import serial

from actimap.protocol import xbee as codec
from actimap.tools.emulators.xbee import XBeeNetworkEmulator
from tests.scripted_person import scripted_simulation

#: On the wall clock (emulators on ptys, racing it): alone under pytest-xdist
#: (tests/parallel.py).
pytestmark = pytest.mark.wall_clock

SPEED = 20.0
ROUNDS = 40


@pytest.fixture
def dozing_node():
    sim = scripted_simulation(speed=SPEED)
    network = XBeeNetworkEmulator(sim, nodes=[{"node_id": 2, "AP": 2, "MY": 2, "SM": 2}],
                                  sleep_sockets=True).start()
    port = serial.Serial(network.radios[2].endpoint, 115200, timeout=0)
    pin = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    pin.connect(network.sleep_socket(2))
    pin.settimeout(2.0)

    def level(high):
        """Write SLEEP_RQ and wait for the emulator's answer (the HAL's ``_drive``)."""
        byte = b"1" if high else b"0"
        pin.sendall(byte)
        assert pin.recv(1) == byte

    yield sim, network, port, level
    pin.close()
    port.close()
    network.stop()
    sim.stop()


def _statuses(port, n, sim, wall_s=2.0):
    """The TX statuses the radio wrote, until ``n`` of them or ``wall_s`` have passed."""
    reader = codec.FrameReader(escaped=True)
    got = []
    deadline = time.monotonic() + wall_s
    while len(got) < n and time.monotonic() < deadline:
        for frame_data in reader.feed(port.read(4096)):
            frame = codec.decode(frame_data)
            if frame.frame_type == codec.TX_STATUS:
                got.append(frame)
        time.sleep(sim.clock.wall_seconds(0.005))
    return got


def test_a_doze_right_after_a_frame_lets_the_frame_go_first(dozing_node):
    """Each frame is written, then SLEEP_RQ raised at once: the radio sends every one (it
    finishes what its UART received), then sleeps; woken, it takes the next."""
    sim, network, port, level = dozing_node
    for k in range(1, ROUNDS + 1):
        port.write(codec.encode(codec.tx16(k, 0, b"batch %d" % k), escaped=True))
        level(True)
        level(False)
        time.sleep(sim.clock.wall_seconds(0.003))      # pin doze wakes in 2.6 ms
    statuses = _statuses(port, ROUNDS, sim)
    assert [(s.frame_id, s.status) for s in statuses] == [
        (k, codec.TX_STATUS_SUCCESS) for k in range(1, ROUNDS + 1)]
    assert network.radios[2].counters["lost_asleep_uart_bytes"] == 0
    assert network.radios[2].counters["tx"] == ROUNDS


def test_bytes_written_while_asleep_are_lost_even_when_read_after_the_wake(dozing_node):
    """A frame written between the doze's answer and the wake is input to a sleeping
    radio: discarded, however late the radio's UART thread reads it."""
    sim, network, port, level = dozing_node
    wire = [codec.encode(codec.tx16(k, 0, b"asleep"), escaped=True)
            for k in range(1, ROUNDS + 1)]
    for frame in wire:
        level(True)
        port.write(frame)
        level(False)
    assert _statuses(port, 1, sim, wall_s=sim.clock.wall_seconds(2.0)) == []
    assert network.radios[2].counters["lost_asleep_uart_bytes"] == sum(map(len, wire))
    assert network.radios[2].counters["tx"] == 0
