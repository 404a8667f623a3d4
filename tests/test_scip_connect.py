"""The SCIP connect sequence's sans-I/O core answered by the URG emulator's command core:
no port, no thread, no clock but the test's — the decisions alone (hardware.md §2)."""

import itertools

import pytest

from actimap.host.drivers.scip import ScanGeometry
from actimap.host.drivers.scip_connect import (Command, ConnectError, Drain, HostTime, Write,
                                               connect_sequence, drive)
from actimap.protocol.scip import LF, scip_sum
from actimap.tools.emulators.hokuyo import UrgSensor
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World
from actimap.tools.simtime.kernel import Kernel


@pytest.fixture(scope="module")
def sim():
    return Simulation(World.default(), seed=0, kernel=Kernel())


def performer(sensor, steps, host_times, override=None):
    """Each step's answer: a Command's reply lines from the sensor (as the driver splits
    them), a HostTime from ``host_times``."""
    def perform(step):
        steps.append(step)
        if isinstance(step, Command):
            if override and step.line in override:
                return override[step.line]
            block = sensor.handle_line(step.line)
            return block[:-2].split(LF) if block.endswith(LF + LF) else None
        if isinstance(step, HostTime):
            return next(host_times)
        return None
    return perform


def test_a_scip2_sensor_is_read_then_time_synced_by_the_shortest_round_trip(sim):
    steps = []
    # three TM1 round trips of 4, 2 and 3 ms: the 2 ms one sets the offset
    times = iter([10.0, 10.004, 10.1, 10.102, 10.2, 10.203])
    connected = drive(connect_sequence(3, ScanGeometry),
                      performer(UrgSensor(sim), steps, times))
    commands = [s.line for s in steps if isinstance(s, Command)]
    assert steps[:2] == [Write(LF), Drain(0.05)]
    assert commands == [b"QT", b"VV", b"PP", b"TM0", b"TM1", b"TM1", b"TM1", b"TM2"]
    assert sum(isinstance(s, HostTime) for s in steps) == 6
    g = connected.geometry
    assert (g.ares, g.amin, g.amax, g.afrt, g.dmax_mm) == (1024, 44, 725, 384, 5600)
    assert connected.identity["PROT"].startswith("SCIP 2.0")
    # the emulated timer reads 0 ms (world time 0): the offset is the best trip's midpoint
    assert connected.time_offset_s == pytest.approx(10.101)


def test_a_scip11_boot_is_switched_to_scip2_before_anything_else(sim):
    steps = []
    drive(connect_sequence(1, ScanGeometry),
          performer(UrgSensor(sim, boot_scip1=True), steps, itertools.count()))
    commands = [s.line for s in steps if isinstance(s, Command)]
    assert commands[:3] == [b"QT", b"SCIP2.0", b"VV"]


def test_time_adjust_mode_is_left_with_tm2(sim):
    steps = []
    sensor = UrgSensor(sim)
    sensor.handle_line(b"TM0")          # a driver that died mid time sync left it so
    drive(connect_sequence(1, ScanGeometry), performer(sensor, steps, itertools.count()))
    commands = [s.line for s in steps if isinstance(s, Command)]
    assert commands[:3] == [b"QT", b"TM2", b"VV"]


def test_silence_and_absurd_figures_are_one_line_naming_the_port(sim):
    silent = performer(UrgSensor(sim), [], itertools.count(), override={b"QT": None})
    with pytest.raises(ConnectError) as err:
        drive(connect_sequence(1, ScanGeometry), silent)
    assert err.value.line("/dev/ttyACM0").startswith("hokuyo: no reply from /dev/ttyACM0 to QT")
    body = b"ARES:0;"
    pp = [b"PP", b"00P", body + scip_sum(body)]
    absurd = performer(UrgSensor(sim), [], itertools.count(), override={b"PP": pp})
    with pytest.raises(ConnectError) as err:
        drive(connect_sequence(1, ScanGeometry), absurd)
    assert err.value.line("socket://urg:10940").startswith("hokuyo: socket://urg:10940: PP reply")


def test_no_valid_tm1_is_an_error_after_tm2_ends_the_time_adjust_mode(sim):
    steps = []
    garbled = performer(UrgSensor(sim), steps, itertools.count(),
                        override={b"TM1": [b"TM1", b"00P", b"####x"]})
    with pytest.raises(ConnectError, match="no valid TM1"):
        drive(connect_sequence(2, ScanGeometry), garbled)
    assert steps[-1] == Command(b"TM2")
