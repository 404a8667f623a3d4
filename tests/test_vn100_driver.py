"""Host VN-100 driver and ``actimap probe vn100`` against the emulator over a real pty."""

import io
import time

import pytest
import serial

from actimap.host.cli import main
from actimap.host.drivers.vn100 import Vn100, probe
from actimap.host.errors import DeviceError
from actimap.protocol import vn100 as codec
from scripted_person import scripted_simulation
from actimap.tools.emulators.vn100 import Vn100Emulator


@pytest.fixture
def emu():
    sim = scripted_simulation(speed=10.0)
    emulator = Vn100Emulator(sim, "waist", boot_s=0.2, check_baud=True).start()
    while not emulator.ready():  # booting: input is ignored until then
        time.sleep(0.002)
    yield sim, emulator
    emulator.stop()
    sim.stop()


def save_baud(emulator, baud):
    """Configure the sensor as a user would: new baud, then WNV at that baud."""
    port = serial.Serial(emulator.endpoint, 115200, timeout=0.2)
    port.write(codec.command("VNWRG,05,%d" % baud))
    time.sleep(0.05)
    port.baudrate = baud
    port.reset_input_buffer()
    port.write(codec.command("VNWNV"))
    time.sleep(0.05)
    port.close()


def test_probe_prints_identity_and_readings_in_si(emu):
    _, emulator = emu
    out = io.StringIO()
    probe(emulator.endpoint, out)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("vn100 on %s at 115200 baud: VN-100T" % emulator.endpoint)
    assert "firmware 2.1.0.0" in lines[0] and len(lines) == 4
    assert "yaw  +60.00°" in lines[1]  # NED yaw 30° is 60° counter-clockwise from east
    assert ", +9.8" in lines[1]  # REP-103: z up reads +g at rest


def test_ymr_reading_is_converted_to_rep103(emu):
    _, emulator = emu
    sensor = Vn100(emulator.endpoint).open()
    try:
        attitude, accel, gyro, mag = sensor.read_ymr()
        assert accel == pytest.approx((0.0, 0.0, 9.805), abs=0.01)
        assert mag == pytest.approx((0.21e-4, -0.05e-4, -0.42e-4), abs=1e-8)
        assert attitude[1] == pytest.approx(-0.02618, abs=1e-3)  # pitch 1.5° NED → −1.5°
    finally:
        sensor.close()


def test_probe_finds_a_sensor_saved_at_another_baud(emu):
    _, emulator = emu
    save_baud(emulator, 57600)
    emulator.power(False)
    emulator.power(True)
    while not emulator.ready():
        time.sleep(0.002)
    out = io.StringIO()
    probe(emulator.endpoint, out, readings=1)
    assert "at 57600 baud (not the default 115200" in out.getvalue()
    with pytest.raises(DeviceError) as err:
        probe(emulator.endpoint, io.StringIO(), baudrate=115200)
    assert "115200" in str(err.value) and emulator.endpoint in str(err.value)


def test_probe_cli_exit_status_for_silent_and_missing_devices(emu, capsys):
    _, emulator = emu
    assert main(["probe", "vn100", emulator.endpoint]) == 0
    emulator.power(False)
    assert main(["probe", "vn100", emulator.endpoint, "--baud", "115200"]) == 1
    assert "no answer" in capsys.readouterr().err
    assert main(["probe", "vn100", "/dev/no-such-vn100"]) == 1
    err = capsys.readouterr().err
    assert "/dev/no-such-vn100" in err and len(err.strip().splitlines()) == 1
