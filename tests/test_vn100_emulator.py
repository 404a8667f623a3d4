"""VN-100 emulator over a real pty: vectornav-vn200 as the independent client."""

import socket
import time

import pytest
import serial
from hypothesis import HealthCheck, given, settings, strategies as st
from vectornav import VN200, VN200Error

from actimap.protocol import vn100 as codec
from scripted_person import scripted_simulation
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.vn100 import Vn100Emulator

#: Emulators on the wall clock over ptys: alone under pytest-xdist (tests/parallel.py).
pytestmark = pytest.mark.wall_clock

SPEED = 10.0


class Port:
    """pyserial on the emulator's pty, split into checked sentences and binary packets."""

    def __init__(self, path, baud=115200):
        self.serial = serial.Serial(path, baud, timeout=0.02)
        self.lines = codec.SentenceReader()
        self.binary = codec.BinaryReader()
        self.sentences = []
        self.packets = []
        self.bad_lines = 0  # "$...\n" spans cut out of binary packets

    def pump(self, wall_s):
        deadline = time.monotonic() + wall_s
        while time.monotonic() < deadline:
            data = self.serial.read(4096)
            for line in self.lines.feed(data):
                try:
                    self.sentences.append(codec.parse(line))
                except codec.Vn100Error:
                    self.bad_lines += 1
            self.packets += self.binary.feed(data)

    def ask(self, body, mode=codec.CHECKSUM8, raw=None, wall_s=1.0):
        """Send a command; return the first non-async sentence that comes back."""
        self.sentences.clear()
        self.serial.write(raw if raw is not None else codec.command(body, mode))
        deadline = time.monotonic() + wall_s
        while time.monotonic() < deadline:
            self.pump(0.02)
            for sentence in self.sentences:
                if sentence.header not in ("VNYMR", "VNYPR"):
                    return sentence
        return None

    def close(self):
        self.serial.close()


@pytest.fixture
def emu():
    sim = scripted_simulation(speed=SPEED, moving=((0.0, 1e9),))
    emulator = Vn100Emulator(sim, "waist", node_seed=4, boot_s=1.0).start()
    while not emulator.ready():  # booting: input is ignored until then
        time.sleep(0.002)
    yield sim, emulator
    emulator.stop()
    sim.stop()


def test_vectornav_vn200_reads_register_27_and_identity(emu):
    sim, emulator = emu
    vn = VN200(emulator.endpoint)
    vn.connect()  # sends $VNASY,0
    try:
        t0 = sim.clock.now()
        ymr = vn.read_ypr_mag_accel_gyro()
        t1 = sim.clock.now()
        # the person is shaking: the reading is the truth at some instant of the request
        truths = [sim.person.imu(t0 + (t1 - t0) * k / 200, "waist") for k in range(201)]
        assert min(abs(ymr["yaw"] - r.yaw_deg) for r in truths) < 0.05
        assert ymr["mag_z"] == pytest.approx(0.42)
        assert min(abs(ymr["accel_z"] - r.accel_mps2[2]) for r in truths) < 0.05
        assert vn.read_model_number() == "VN-100T"
        assert vn.read_firmware_version() == "2.1.0.0"
        assert vn.read_serial_number() == 100004
        assert vn.read_hardware_revision() == 2
        with pytest.raises(VN200Error) as err:
            vn.read_mag()  # register 17 is not modelled
        assert err.value.code == 8
    finally:
        vn.disconnect()


def test_vectornav_vn200_reads_the_apartment_persons_motion():
    """Register 27 read by vectornav-vn200 equals the simulated person's IMU at that time."""
    sim = Simulation(seed=2, speed=5.0)
    emulator = Vn100Emulator(sim, "thigh", boot_s=0.0).start()
    vn = VN200(emulator.endpoint)
    try:
        vn.connect()
        for _ in range(3):
            t0 = sim.clock.now()
            ymr = vn.read_ypr_mag_accel_gyro()
            t1 = sim.clock.now()
            grid = [t0 + 0.005 * k for k in range(int((t1 - t0) / 0.005) + 2)]
            truths = [sim.person.imu(t, "thigh") for t in grid]
            best = min(truths, key=lambda r: abs(r.yaw_deg - ymr["yaw"]))
            assert ymr["yaw"] == pytest.approx(best.yaw_deg, abs=0.001)
            assert ymr["pitch"] == pytest.approx(best.pitch_deg, abs=0.001)
            assert (ymr["accel_x"], ymr["accel_y"], ymr["accel_z"]) == pytest.approx(
                best.accel_mps2, abs=0.001)
            assert (ymr["gyro_x"], ymr["gyro_y"], ymr["gyro_z"]) == pytest.approx(
                best.gyro_rps, abs=1e-6)
            assert (ymr["mag_x"], ymr["mag_y"], ymr["mag_z"]) == pytest.approx(
                best.mag_gauss, abs=1e-4)
    finally:
        vn.disconnect()
        emulator.stop()
        sim.stop()


def test_async_ymr_at_the_configured_rate_with_person_motion(emu):
    sim, emulator = emu
    port = Port(emulator.endpoint)
    try:
        assert port.ask("VNWRG,07,20").fields == ["07", "20"]
        port.sentences.clear()
        t0 = sim.clock.now()
        port.pump(sim.clock.wall_seconds(2.0))
        elapsed = sim.clock.now() - t0
        ymr = [s for s in port.sentences if s.header == "VNYMR"]
        assert abs(len(ymr) - 20 * elapsed) <= 3
        yaws = [codec.ymr_values(s)[0][0] for s in ymr]
        assert max(yaws) - min(yaws) > 5  # the person moves: yaw swings ±10°
        assert all(s.check_mode == codec.CHECKSUM8 for s in ymr)
    finally:
        port.close()


@pytest.mark.parametrize("raw, code", [
    (b"$VNRRG,27*00\r\n", 3),                      # wrong checksum
    (b"$VNRRG,27\r\n", 3),                         # no checksum field
    (b"$VNXYZ,1*XX\r\n", 4),                       # unknown command
    (b"$VNRRG,99*XX\r\n", 8),                      # unknown register
    (b"$VNRRG*XX\r\n", 5),                         # register missing
    (b"$VNRRG,27,1*XX\r\n", 6),                    # too many parameters
    (b"$VNWRG,07,33*XX\r\n", 7),                   # not an output rate
    (b"$VNWRG,06,99*XX\r\n", 7),                   # not an output type
    (b"$VNWRG,27,1*XX\r\n", 9),                    # read-only register
    (b"$VNWRG,30,0,0*XX\r\n", 5),
    (b"$VNWRG,75,1,16,01*XX\r\n", 5),              # group 1 selected, no field mask
    (b"$VNWRG,75,1,16,08,0001*XX\r\n", 7),         # group 4 (GPS) is not on a VN-100
    (b"$VN" + b"A" * 300 + b"\r\n", 2),            # over the 256-character buffer
])
def test_bad_commands_get_the_documented_error(emu, raw, code):
    _, emulator = emu
    port = Port(emulator.endpoint)
    try:
        reply = port.ask(None, raw=raw)
        assert reply is not None and reply.header == "VNERR"
        assert codec.error_code(reply) == code
        if code == 3:
            assert codec.command("VNERR,03") == b"$VNERR,03*72\r\n"  # hardware.md's example
    finally:
        port.close()


def test_error_mode_zero_is_silent_and_crc_mode_signs_replies(emu):
    _, emulator = emu
    port = Port(emulator.endpoint)
    try:
        assert port.ask("VNASY,0").header == "VNASY"
        assert port.ask("VNWRG,30,0,0,0,0,2,1,1").header == "VNWRG"
        reply = port.ask("VNRRG,30", mode=codec.CRC16)
        assert reply.fields == ["30", "0", "0", "0", "0", "2", "1", "1"]
        assert reply.check_mode == codec.CRC16
        port.ask("VNWRG,30,0,0,0,0,1,1,0")
        assert port.ask(None, raw=b"$VNRRG,27*00\r\n", wall_s=0.3) is None
    finally:
        port.close()


def test_binary_output_register_75_at_800_over_divisor(emu):
    sim, emulator = emu
    port = Port(emulator.endpoint)
    try:
        port.ask("VNWRG,06,0")  # ASCII off: only binary on the line
        body = codec.binary_output_body(75, 1, 16, {"common": [
            "time_startup", "yaw_pitch_roll", "angular_rate", "accel"]})
        assert port.ask(body).fields[:4] == ["75", "1", "16", "01"]
        port.packets.clear()
        t0 = sim.clock.now()
        port.pump(sim.clock.wall_seconds(1.0))
        rate = len(port.packets) / (sim.clock.now() - t0)
        assert 45 <= rate <= 55  # 800 Hz / 16
        assert all(len(p) == 50 for p in port.packets)  # hardware.md: 44-byte payload
        common = codec.decode_binary(port.packets[-1])["common"]
        assert common["accel"][2] == pytest.approx(-9.80665, abs=4.0)
        times = [codec.decode_binary(p)["common"]["time_startup"] for p in port.packets]
        assert all(b > a for a, b in zip(times, times[1:]))
        packet = port.ask("VNBOM,1")  # polled output is binary, not a sentence
        assert packet is None or packet.header == "VNBOM"
    finally:
        port.close()


def test_power_cycle_boots_into_the_saved_settings(emu):
    sim, emulator = emu
    port = Port(emulator.endpoint)
    try:
        port.ask("VNWRG,07,10")
        assert port.ask("VNWNV").header == "VNWNV"
        port.ask("VNWRG,07,50")  # not saved
        emulator.power(False)
        port.pump(sim.clock.wall_seconds(0.05))   # what was on the wire as the supply went
        port.sentences.clear()
        port.serial.write(codec.command("VNRRG,01"))
        port.pump(sim.clock.wall_seconds(0.5))
        assert port.sentences == []  # off: silent, input ignored
        emulator.power(True)
        t_on = sim.clock.now()
        while not port.sentences and sim.clock.now() < t_on + 3.0:
            port.pump(0.005)
        assert sim.clock.now() >= t_on + emulator.boot_s  # nothing until booted
        assert port.sentences[0].header == "VNYMR"
        assert port.ask("VNRRG,07").fields == ["07", "10"]
        port.ask("VNRFS")
        sim.clock.sleep(1.1)
        assert port.ask("VNRRG,07").fields == ["07", "40"]  # factory default
    finally:
        port.close()


def test_supply_pin_over_its_socket():
    """The firmware's unix HAL drives the power-gate pin through a LineSocket."""
    sim = scripted_simulation(speed=SPEED)
    emulator = Vn100Emulator(sim, "hand", boot_s=0.5, powered=False, power_socket=True)
    emulator.start()
    pin = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        pin.connect(emulator.power_socket)
        port = Port(emulator.endpoint)
        port.pump(sim.clock.wall_seconds(0.5))
        assert port.sentences == [] and not emulator.powered
        pin.sendall(b"1")
        t_on = sim.clock.now()
        while not port.sentences and sim.clock.now() < t_on + 3.0:
            port.pump(0.005)
        assert emulator.powered and port.sentences[0].header == "VNYMR"
        pin.sendall(b"0")
        time.sleep(0.05)
        assert not emulator.powered
        port.close()
    finally:
        pin.close()
        emulator.stop()
        sim.stop()


def test_baud_change_replies_at_the_old_rate_then_switches():
    sim = scripted_simulation(speed=SPEED)
    emulator = Vn100Emulator(sim, "thigh", boot_s=0.0, check_baud=True).start()
    try:
        port = Port(emulator.endpoint)
        port.ask("VNASY,0")
        assert port.ask("VNWRG,05,57600").fields == ["05", "57600"]
        assert port.ask("VNRRG,05", wall_s=0.3) is None  # 115200 now reads garbage
        port.serial.baudrate = 57600
        port.lines = codec.SentenceReader()
        assert port.ask("VNRRG,05").fields == ["05", "57600"]
        port.close()
    finally:
        emulator.stop()
        sim.stop()


def test_async_pause_and_resume(emu):
    sim, emulator = emu
    port = Port(emulator.endpoint)
    try:
        port.ask("VNASY,0")
        port.pump(0.02)
        port.sentences.clear()
        port.pump(sim.clock.wall_seconds(0.5))
        assert port.sentences == []
        port.ask("VNASY,1")
        port.pump(sim.clock.wall_seconds(0.5))
        assert any(s.header == "VNYMR" for s in port.sentences)
    finally:
        port.close()


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # one sensor on purpose
@given(garbage=st.lists(st.one_of(st.binary(max_size=80),
                                  st.text(alphabet="$VNRGWASY,*0123456789XF\r\n", max_size=40)
                                  .map(str.encode)), max_size=6))
def test_garbage_never_stops_the_sensor(emu, garbage):
    _, emulator = emu
    port = Port(emulator.endpoint)
    try:
        for chunk in garbage:
            port.serial.write(chunk)
        port.serial.write(b"\r\n")  # end whatever line the garbage left open
        reply = None
        for _ in range(3):
            reply = port.ask("VNRRG,01", wall_s=0.5)
            if reply is not None and reply.header == "VNRRG":
                break
        assert reply is not None and reply.fields == ["01", "VN-100T"]
    finally:
        port.close()
