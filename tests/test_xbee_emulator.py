"""XBee network emulator over real ptys, with digi-xbee as the independent oracle."""

import socket
import struct
import time

import pytest
import serial
from digi.xbee.devices import XBeeDevice
from digi.xbee.models.mode import OperatingMode
from digi.xbee.packets.base import XBeePacket
from digi.xbee.packets.factory import build_frame
from hypothesis import HealthCheck, given, settings, strategies as st

from actimap.protocol import xbee as codec
from scripted_person import ScriptedPerson, scripted_simulation
from actimap.tools.emulators.xbee import XBeeNetworkEmulator

SPEED = 20.0  # world seconds per wall second: guard times of 1 s take 50 ms


class Uart:
    """A pyserial port on one radio's pty, reading whole API-2 frames."""

    def __init__(self, path, baud=115200, escaped=True, oracle=True):
        self.port = serial.Serial(path, baud, timeout=0.05)
        self.oracle = oracle and escaped
        self.reader = codec.FrameReader(escaped=escaped)
        self.wire = bytearray()  # every byte received, for the digi-xbee oracle
        self.frames = []
        self.modem_statuses = []  # start-up frames, kept apart so counts stay simple

    def send(self, frame_data, escaped=True):
        self.port.write(codec.encode(frame_data, escaped=escaped))

    def pump(self, wall_s):
        deadline = time.monotonic() + wall_s
        while time.monotonic() < deadline:
            data = self.port.read(4096)
            self.wire += data
            for frame_data in self.reader.feed(data):
                frame = codec.decode(frame_data)
                if frame.frame_type == codec.MODEM_STATUS:
                    self.modem_statuses.append(frame)
                else:
                    self.frames.append(frame)

    def wait_frames(self, n, wall_s=2.0):
        deadline = time.monotonic() + wall_s
        while len(self.frames) < n and time.monotonic() < deadline:
            self.pump(0.02)
        return self.frames

    def text(self, data, wall_s=1.0, expect=b"\r"):
        self.port.write(data)
        got = b""
        deadline = time.monotonic() + wall_s
        while time.monotonic() < deadline and not got.endswith(expect):
            got += self.port.read(64)
        return got

    def close(self):
        """Close, first having digi-xbee parse every API-2 frame this port received."""
        self.port.close()
        if self.oracle:
            packets = oracle_parse(self.wire)
            assert len(packets) == len(self.frames) + len(self.modem_statuses)


@pytest.fixture
def net():
    sim = scripted_simulation(speed=SPEED)
    network = XBeeNetworkEmulator(sim, nodes=[1, {"node_id": 2, "AP": 2, "MY": 2}],
                                  sleep_sockets=True).start()
    yield sim, network
    network.stop()
    sim.stop()


def enter_command_mode(sim, uart):
    time.sleep(sim.clock.wall_seconds(1.1))
    assert uart.text(b"+++", wall_s=sim.clock.wall_seconds(3.0)) == b"OK\r"


def configure_api2(sim, uart, my, sm=0):
    enter_command_mode(sim, uart)
    reply = uart.text(b"ATAP2,MY%X,SM%d,WR,CN\r" % (my, sm), expect=b"OK\rOK\rOK\rOK\rOK\r")
    assert reply == b"OK\rOK\rOK\rOK\rOK\r"


def oracle_parse(wire):
    """Every API-2 frame in ``wire``, parsed by digi-xbee (which needs unescaped input)."""
    packets = []
    for chunk in bytes(wire).split(b"\x7e")[1:]:
        raw = XBeePacket.unescape_data(b"\x7e" + chunk)
        packets.append(build_frame(bytearray(raw), OperatingMode.ESCAPED_API_MODE))
    return packets


def test_digi_xbee_opens_the_coordinator_and_reads_its_identity(net):
    _, network = net
    device = XBeeDevice(network.endpoint, 115200)
    device.open()
    try:
        assert str(device.get_64bit_addr()) == "0013A20040B00000"
        assert device.get_node_id() == "COORDINATOR"
        assert device.get_protocol().description == "802.15.4"
        assert device.operating_mode == OperatingMode.ESCAPED_API_MODE
        assert device.get_parameter("NP") == bytearray(b"\x00\x64")
    finally:
        device.close()


def test_factory_radio_enters_command_mode_only_between_guard_times(net):
    sim, network = net
    node = Uart(network.radios[1].endpoint, baud=9600, oracle=False)
    try:
        assert node.text(b"x+++", wall_s=sim.clock.wall_seconds(2.5)) == b""  # no guard before
        enter_command_mode(sim, node)
        assert node.text(b"ATSH\r") == b"13A200\r"
        assert node.text(b"ATSL\r") == b"40B00001\r"
        assert node.text(b"ATAP\r") == b"0\r"  # factory: transparent
        assert node.text(b"ATNP\r") == b"64\r"
        assert node.text(b"ATZZ\r") == b"ERROR\r"
        assert node.text(b"ATCH5\r") == b"ERROR\r"  # channels are 0x0B..0x1A
        assert node.text(b"ATAP2,MY1,SM1,WR,CN\r", expect=b"OK\r" * 5) == b"OK\r" * 5
        assert network.radios[1].settings["AP"] == 2
        assert network.radios[1].saved["MY"] == 1
    finally:
        node.close()


def test_transparent_bytes_reach_the_coordinator_as_rx16(net):
    sim, network = net
    node = Uart(network.radios[1].endpoint, baud=9600, oracle=False)
    host = Uart(network.endpoint)
    try:
        node.port.write(b"hello")
        frames = host.wait_frames(1)
        rx = [f for f in frames if f.frame_type == codec.RX16]
        assert rx and rx[0].src16 == 0 and rx[0].data == b"hello"
    finally:
        node.close()
        host.close()


def test_api2_tx16_tx64_and_0x10_arrive_with_source_rssi_and_status(net):
    sim, network = net
    node = Uart(network.radios[2].endpoint)
    host = Uart(network.endpoint)
    tricky = bytes([0x7E, 0x7D, 0x11, 0x13, 0x00, 0xFF])  # every byte API 2 escapes
    try:
        node.send(codec.tx16(0x11, 0x0000, b"A" + tricky))
        node.send(codec.tx64(0x12, network.coordinator.address64, b"B" + tricky))
        node.send(codec.transmit_request(0x13, network.coordinator.address64, b"C"))
        host.wait_frames(3)
        statuses = node.wait_frames(3)
        rx = [f for f in host.frames if f.frame_type in (codec.RX16, codec.RECEIVE_PACKET)]
        assert [f.data for f in rx] == [b"A" + tricky, b"B" + tricky, b"C"]
        assert rx[0].src16 == 2 and rx[1].src16 == 2  # sender has a 16-bit MY
        assert -60 <= rx[0].rssi_dbm <= -40
        assert rx[2].src64 == network.radios[2].address64 and rx[2].src16 == 2
        assert sorted((s.frame_type, s.frame_id) for s in statuses) == [
            (codec.TX_STATUS, 0x11), (codec.TX_STATUS, 0x12), (codec.TRANSMIT_STATUS, 0x13)]
        assert all(getattr(s, "status", getattr(s, "delivery_status", None)) == 0
                   for s in statuses)
        # the independent oracle parses every frame the emulator emitted
        for wire in (host.wire, node.wire):
            uart = host if wire is host.wire else node
            packets = oracle_parse(wire)
            assert len(packets) == len(uart.frames) + len(uart.modem_statuses)
        rx16 = [p for p in oracle_parse(host.wire) if p.get_frame_type().code == 0x81][0]
        assert bytes(rx16.rf_data) == b"A" + tricky and rx16.rssi == -rx[0].rssi_dbm
    finally:
        node.close()
        host.close()


def test_sixty_four_bit_addressing_gives_rx64(net):
    sim, network = net
    node = Uart(network.radios[2].endpoint)
    host = Uart(network.endpoint)
    try:
        node.send(codec.at_command(1, "MY", b"\xff\xfe"))
        node.send(codec.tx16(2, 0, b"long"))
        frames = host.wait_frames(1)
        assert frames[-1].frame_type == codec.RX64
        assert frames[-1].src64 == network.radios[2].address64
    finally:
        node.close()
        host.close()


def test_api1_radio_reads_unescaped_frames():
    sim = scripted_simulation(speed=SPEED)
    with XBeeNetworkEmulator(sim, nodes=[{"node_id": 5, "AP": 1, "MY": 5}],
                             coordinator={"AP": 1}) as network:
        node = Uart(network.radios[5].endpoint, escaped=False)
        host = Uart(network.endpoint, escaped=False)
        node.send(codec.tx16(7, 0, b"\x7e\x7d"), escaped=False)
        frames = host.wait_frames(1)
        assert frames[-1].data == b"\x7e\x7d" and frames[-1].src16 == 5
        assert node.wait_frames(1)[-1] == codec.TxStatus(7, 0)
        node.close()
        host.close()
    sim.stop()


def test_pin_sleep_loses_frames_both_ways_until_woken(net):
    sim, network = net
    node = Uart(network.radios[2].endpoint)
    host = Uart(network.endpoint)
    try:
        node.send(codec.at_command(1, "SM", b"\x01"))
        assert node.wait_frames(1)[-1] == codec.AtResponse(1, b"SM", 0, b"")
        host.send(codec.at_command(9, "SP", b"\x00\x00"))     # direct messaging only
        assert host.wait_frames(1)[-1] == codec.AtResponse(9, b"SP", 0, b"")
        pin = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        pin.connect(network.sleep_socket(2))
        pin.sendall(b"1")  # SLEEP_RQ high: hibernate
        time.sleep(0.05)
        node.send(codec.tx16(2, 0, b"while asleep"))
        host.send(codec.tx16(3, 2, b"to a sleeper"))
        host.wait_frames(2)
        host.pump(0.1)
        assert [f for f in host.frames if f.frame_type == codec.RX16] == []
        assert host.frames[-1] == codec.TxStatus(3, codec.TX_STATUS_NO_ACK)
        assert len(node.frames) == 1  # the sleeper neither sent nor heard anything
        pin.sendall(b"0")
        time.sleep(0.05)
        node.send(codec.tx16(4, 0, b"awake"))
        host.wait_frames(3)
        assert host.frames[-1].data == b"awake"
        assert network.stats["lost_asleep"] == 1
        pin.close()
    finally:
        node.close()
        host.close()


def test_loss_rate_is_seeded_and_reported_as_no_ack():
    sim = scripted_simulation(speed=SPEED)
    with XBeeNetworkEmulator(sim, nodes=[{"node_id": 1, "AP": 2, "MY": 1}],
                             loss=0.3, seed=7) as network:
        node = Uart(network.radios[1].endpoint)
        host = Uart(network.endpoint)
        n = 300
        for i in range(n):
            node.send(codec.tx16(1 + i % 255, 0, struct.pack("<H", i)))
            if i % 50 == 49:
                node.pump(0.02)
        node.wait_frames(n, wall_s=5.0)
        host.pump(0.2)
        received = [f for f in host.frames if f.frame_type == codec.RX16]
        no_ack = [f for f in node.frames if f.status == codec.TX_STATUS_NO_ACK]
        assert len(node.frames) == n
        assert len(received) + len(no_ack) == n
        assert 0.22 < len(no_ack) / n < 0.38
        assert network.stats["lost"] == len(no_ack)
        node.close()
        host.close()
    sim.stop()


def test_at_errors_oversize_payload_and_other_channels(net):
    sim, network = net
    node = Uart(network.radios[2].endpoint)
    try:
        node.send(codec.at_command(1, "ZZ"))
        node.send(codec.at_command(2, "AP", b"\x07"))
        node.send(codec.at_command(3, "SH", b"\x00\x00\x00\x01"))
        node.send(codec.tx16(4, 0, bytes(101)))
        node.send(codec.at_command(5, "CH", b"\x0f"))
        node.send(codec.tx16(6, 0, b"nobody on channel 0x0F"))
        by_id = {f.frame_id: f for f in node.wait_frames(6)}
        assert [by_id[i].status for i in (1, 2, 3, 5)] == [2, 3, 3, 0]
        assert by_id[4] == codec.TxStatus(4, 0x74)
        assert by_id[6] == codec.TxStatus(6, codec.TX_STATUS_NO_ACK)
    finally:
        node.close()


def test_coordinator_at_the_wrong_baud_hears_garbage(net):
    _, network = net
    host = Uart(network.endpoint, baud=9600, oracle=False)
    try:
        host.send(codec.at_command(1, "SH"))
        host.pump(0.2)
        assert host.frames == []
        assert network.coordinator.counters["baud_garbled_bytes"] > 0
    finally:
        host.close()


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # one network on purpose
@given(garbage=st.binary(min_size=1, max_size=300))
def test_garbage_never_stops_a_radio(net, garbage):
    _, network = net
    host = Uart(network.endpoint, oracle=False)  # garbage may hold "+++": text replies
    try:
        host.port.write(garbage)
        deadline = time.monotonic() + 3.0
        resend = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= resend:  # garbage may hold "+++": command mode ends by CT
                host.send(codec.at_command(0x42, "SL"))
                resend = time.monotonic() + 0.6
            host.pump(0.02)
            if any(f == codec.AtResponse(0x42, b"SL", 0, b"\x40\xb0\x00\x00")
                   for f in host.frames):
                break
        else:
            pytest.fail("AT SL after garbage was not answered")
    finally:
        host.close()


class SimUart:
    """One radio's UART in simulated time (the host end of its line), API 2 frames."""

    def __init__(self, radio):
        from actimap.tools.simtime.line import HostEnd

        radio.link.line.host_baud = radio.baud     # the UART opened at the radio's BD
        self.end = HostEnd(radio.link.line)
        self.reader = codec.FrameReader(escaped=True)

    def send(self, frame_data):
        self.end.write(codec.encode(frame_data))

    def frames(self):
        buf = bytearray(512)
        n = self.end.read_into(buf, len(buf))
        return [codec.decode(f) for f in self.reader.feed(bytes(buf[:n]))]


def _sim_network(**coordinator):
    from actimap.tools.emulators.sim import Simulation
    from actimap.tools.simtime import install
    from actimap.tools.simtime.kernel import Kernel

    install()
    kernel = Kernel()
    sim = Simulation(kernel=kernel, person=ScriptedPerson())
    network = XBeeNetworkEmulator(sim, nodes=[{"node_id": 2, "AP": 2, "MY": 2, "SM": 2,
                                               "A1": 8}], coordinator=coordinator).start()
    return kernel, network


def test_indirect_messaging_holds_for_the_poll_and_purges_after_2_5_sp():
    """A unicast to a dozing end device waits at the coordinator (no TX status yet); the
    device's pin wake polls and gets it (TX status 0); a third held frame pushes out the
    oldest (status 3); an unpolled one is purged after 2.5 × SP (status 3).  Meanwhile the
    radio's meter counts its doze, its wake-ups and its awake time exactly."""
    kernel, network = _sim_network(SP=0x64)          # 1 s: held for 2.5 s
    radio = network.radios[2]
    node, host = SimUart(radio), SimUart(network.coordinator)
    try:
        kernel.run(until_s=0.5)
        node.frames(), host.frames()                  # modem statuses at start
        network.set_sleep_rq(2, True)
        host.send(codec.tx16(1, 2, b"config"))
        kernel.run(until_s=1.0)
        assert host.frames() == [] and radio.counters["held"] == 1
        network.set_sleep_rq(2, False)                # pin wake at 1.0 s: poll at +2.6 ms
        kernel.run(until_s=1.1)
        assert [f.data for f in node.frames()] == [b"config"]
        assert host.frames() == [codec.TxStatus(1, codec.TX_STATUS_SUCCESS)]
        network.set_sleep_rq(2, True)
        for frame_id in (2, 3, 4):
            host.send(codec.tx16(frame_id, 2, b"#%d" % frame_id))
        kernel.run(until_s=1.5)
        assert host.frames() == [codec.TxStatus(2, 3)]      # two held at most
        kernel.run(until_s=4.2)                             # 2.5 × SP after they came
        assert host.frames() == [codec.TxStatus(3, 3), codec.TxStatus(4, 3)]
        assert node.frames() == [] and radio.counters["purged"] == 3
        seconds = radio.meter.seconds(4.2)
        assert seconds["waking"] == pytest.approx(0.0026)
        assert seconds["doze"] == pytest.approx(0.5 + 3.1, abs=0.01)
        assert sum(seconds.values()) == pytest.approx(4.2)
    finally:
        kernel.close()
        network.stop()


def test_a_direct_coordinator_loses_frames_to_a_dozing_radio():
    """SP = 0 (XCTU's default): no holding, the frame is lost and the host told so."""
    kernel, network = _sim_network(SP=0)
    node, host = SimUart(network.radios[2]), SimUart(network.coordinator)
    try:
        kernel.run(until_s=0.5)
        node.frames(), host.frames()
        network.set_sleep_rq(2, True)
        host.send(codec.tx16(1, 2, b"config"))
        kernel.run(until_s=1.0)
        assert host.frames() == [codec.TxStatus(1, codec.TX_STATUS_NO_ACK)]
        network.set_sleep_rq(2, False)
        kernel.run(until_s=1.1)
        assert node.frames() == [] and network.stats["lost_asleep"] == 1
    finally:
        kernel.close()
        network.stop()
