"""The SCIP 2.0 driver against the URG-04LX emulator over a real pty and real TCP."""

import math
import threading
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from actimap.host.cli import main
from actimap.host.drivers.scip import ScipDriver, ScanGeometry
from actimap.host.errors import DeviceError
from actimap.tools.emulators.hokuyo import UrgEmulator, Urg04lx, range_sigma_mm
from actimap.tools.emulators.pty_link import PtyLink
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World

#: The URG emulator on the wall clock over a pty or TCP: alone under pytest-xdist
#: (tests/parallel.py).
pytestmark = pytest.mark.wall_clock


SPEED = 4.0


def wait_for(condition, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return False


def simulation():
    return Simulation(World.default(), seed=1, speed=SPEED)


@pytest.fixture(params=["pty", "tcp"])
def rig(request, tmp_path):
    sim = simulation()
    if request.param == "pty":
        emu = UrgEmulator(sim, link=str(tmp_path / "ttyACM0"), seed=4)
    else:
        emu = UrgEmulator(sim, port=0, seed=4)
    emu.start()
    scans = []
    driver = ScipDriver(emu.url, clock=sim.clock.now, on_scan=scans.append,
                        log=lambda line: None)
    yield sim, emu, driver, scans
    driver.close()
    emu.stop()


def test_geometry_from_pp_and_ranges_in_metres_match_the_world(rig):
    sim, emu, driver, scans = rig
    driver.open().start()
    assert wait_for(lambda: len(scans) >= 3)
    g = driver.geometry
    assert (g.amin, g.amax, g.afrt, g.ares, g.dmin_mm, g.dmax_mm) == (44, 725, 384, 1024, 20, 5600)
    assert driver.identity["PROT"] == "SCIP 2.0"
    scan = scans[-1]
    assert len(scan.ranges) == 682
    assert scan.angle_min == pytest.approx((44 - 384) * 2 * math.pi / 1024)
    assert scan.angle_increment == pytest.approx(2 * math.pi / 1024)
    assert scan.scan_time == pytest.approx(0.1)
    assert (scan.range_min, scan.range_max) == (0.02, 5.6)
    # The stamp is the first ray's time, and ray i follows it by i time increments.
    truth = sim.scan(scan.angles, 5.6, scan.t, time_increment_s=scan.time_increment)
    hit = np.isfinite(truth) & np.isfinite(scan.ranges)
    assert hit.sum() > 600
    close = np.abs(scan.ranges[hit] - truth[hit]) <= (5 * range_sigma_mm(truth[hit] * 1000) + 1) / 1000
    assert close.mean() > 0.99  # all but a ray or two at a moving leg's edge
    assert np.mean(np.isposinf(scan.ranges[~np.isfinite(truth)])) > 0.99


def test_scan_time_is_the_first_ray_on_the_host_clock(rig):
    sim, emu, driver, scans = rig
    driver.open().start()
    assert wait_for(lambda: len(scans) >= 3)
    boot = emu.sensor.boot_t
    for scan in scans:
        revolutions = (scan.t - 44 * 0.1 / 1024 - boot) / 0.1
        assert abs(revolutions - round(revolutions)) < 0.05  # within 5 ms of a scan start
        assert scan.t < sim.clock.now()


def test_rep117_special_values():
    g = ScanGeometry({"DMIN": "20", "DMAX": "5600", "ARES": "1024", "AMIN": "44",
                      "AMAX": "725", "AFRT": "384", "SCAN": "600"})
    ranges = g.ranges_m([1500, 0, 1, 2, 7, 19, 20, 5600, 6000])
    assert ranges[0] == 1.5 and ranges[6] == 0.02 and ranges[7] == 5.6
    assert np.all(np.isposinf(ranges[[1, 2, 3, 8]]))  # no return
    assert np.all(np.isnan(ranges[[4, 5]]))  # invalid readings


def test_single_gd_scan(rig):
    sim, emu, driver, scans = rig
    driver.open()
    scan = driver.single_scan()
    assert scan is not None and len(scan.ranges) == 682
    assert np.isfinite(scan.ranges).sum() > 600


def test_connect_recovers_from_scip11_and_from_time_adjust_mode(tmp_path):
    sim = simulation()
    with UrgEmulator(sim, link=str(tmp_path / "tty"), boot_scip1=True) as emu:
        driver = ScipDriver(emu.url, clock=sim.clock.now)
        driver.open()
        assert emu.sensor.scip2 and driver.geometry.amax == 725
        driver.close()
        emu.feed(b"TM0\n")  # left in time-adjust mode by an earlier client
        assert emu.sensor.time_adjust
        driver = ScipDriver(emu.url, clock=sim.clock.now)
        driver.open()
        assert not emu.sensor.time_adjust and driver.geometry.afrt == 384
        driver.close()


GARBAGE = [
    b"\x00\xff\x13\x11garbage",                   # glued in front of the next echo
    b"noise\n\nmore noise\n\n",                   # blocks of their own
    b"MD0044072501000\n99b\nZZZZ\nbroken\n\n",    # looks like a scan, fails its sums
    bytes(np.random.default_rng(7).integers(0, 256, 300, dtype=np.uint8)),
]


def test_garbage_is_skipped_and_counted_and_no_scan_is_lost(rig):
    sim, emu, driver, scans = rig
    driver.open().start()
    assert wait_for(lambda: len(scans) >= 2)
    assert wait_for(lambda: driver.scans == emu.sensor.scans_sent)  # in step (between scans)
    start = driver.scans
    for junk in GARBAGE * 3:
        emu.inject(junk)
        time.sleep(0.03)
    assert wait_for(lambda: emu.sensor.scans_sent >= start + 8)
    assert driver.restarts == 0
    assert wait_for(lambda: driver.scans == emu.sensor.scans_sent)  # every real scan arrived
    assert driver.garbage_bytes > 300
    assert driver.bad_blocks == 3  # the three look-alike scans


def test_a_stalled_stream_is_restarted(rig):
    sim, emu, driver, scans = rig
    driver.open().start()
    assert wait_for(lambda: len(scans) >= 2)
    emu.feed(b"QT\n")  # the stream stops as if the sensor had hit an error
    count = len(scans)
    assert wait_for(lambda: driver.restarts >= 1 and len(scans) > count + 2)


def test_unplug_is_reported_and_the_driver_reconnects_with_backoff(rig):
    sim, emu, driver, scans = rig
    lines = []
    driver._log = lines.append
    driver.port._log = lines.append
    driver.open().start()
    assert wait_for(lambda: len(scans) >= 2)
    emu.unplug()
    assert wait_for(lambda: driver.port.disconnects >= 1)
    assert any("lost" in line for line in lines)
    time.sleep(0.3)  # a few failed reopen attempts while the cable is out
    count = len(scans)
    emu.replug()
    assert wait_for(lambda: len(scans) > count + 2, timeout_s=10)
    assert driver.port.reconnects >= 1


def run_probe(capsys, url):
    status = main(["probe", "hokuyo", url])
    out = capsys.readouterr()
    return status, out.out, out.err


def test_probe_prints_identity_and_a_live_scan(capsys, tmp_path):
    sim = simulation()
    for emu in (UrgEmulator(sim, link=str(tmp_path / "ttyACM0")), UrgEmulator(sim, port=0)):
        with emu:
            status, out, _ = run_probe(capsys, emu.url)
        assert status == 0
        assert "URG-04LX" in out and "682 steps" in out and "valid ranges" in out


def test_probe_of_a_missing_port_or_silent_device_is_one_line_and_exit_1(capsys, tmp_path):
    status, out, err = run_probe(capsys, str(tmp_path / "ttyACM9"))
    assert status == 1 and len(err.strip().splitlines()) == 1 and "ttyACM9" in err
    with PtyLink(str(tmp_path / "silent")) as silent:
        status, out, err = run_probe(capsys, silent.name)
    assert status == 1 and len(err.strip().splitlines()) == 1
    assert "no reply" in err and "silent" in err


_URG_PP = {"DMIN": "20", "DMAX": "5600", "ARES": "1024", "AMIN": "44", "AMAX": "725",
           "AFRT": "384", "SCAN": "600"}


@settings(max_examples=200, deadline=None)
@given(st.fixed_dictionaries({key: st.integers(-10**12, 10**12) | st.sampled_from([0, 1, -1])
                              for key in _URG_PP}))
def test_pp_figures_give_a_valid_geometry_or_a_value_error(values):
    try:
        g = ScanGeometry({key: str(value) for key, value in values.items()})
    except ValueError as err:
        assert "PP reply" in str(err)
        return
    assert 0 < g.scan_time_s < math.inf and 0 <= g.amin <= g.amax
    assert math.isfinite(g.angle_rad(g.amin)) and math.isfinite(g.angle_rad(g.amax))
    assert g.ranges_m([g.dmin_mm, g.dmax_mm]).shape == (2,)


@pytest.mark.parametrize("field, figures", [("SCAN", {"scan_rpm": 0}), ("ARES", {"ares": 0}),
                                            ("AMIN", {"amin": 700, "amax": 100})])
def test_absurd_pp_reply_is_a_device_error_naming_port_and_field(tmp_path, field, figures):
    class Lying(Urg04lx):
        scan_period_s = 0.1          # the emulator's own clock stays sane; PP lies

    for name, value in figures.items():
        setattr(Lying, name, value)
    sim = simulation()
    with UrgEmulator(sim, link=str(tmp_path / "ttyACM0"), seed=4) as emu:
        emu.sensor.spec = Lying()
        driver = ScipDriver(emu.url, clock=sim.clock.now)
        with pytest.raises(DeviceError) as failed:
            driver.open()
        driver.close()
    assert emu.url in str(failed.value) and field in str(failed.value)
