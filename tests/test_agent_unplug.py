"""The agent keeps running while its devices are unplugged and plugged back in.

The robot's real drivers (RobotDevices: XBee coordinator, URG-04LX, Create, camera) and the
agent's pipeline thread, against the emulators on real ptys and a real HTTP stream.  Midway
the laser's, the base's and the coordinator's cables are pulled and the camera goes off the
network; after a while everything comes back.  The agent must not stop: its drivers report
the loss, reopen with backoff, and scans, odometry and frames flow again into the same run.
"""

import threading
import time

import pytest

from actimap.host.agent import Agent
from actimap.host.config import CameraConfig, CreateConfig, DeviceConfig, RobotConfig
from actimap.host.devices import RobotDevices
from actimap.host.pipeline import Pipeline
from actimap.tools.emulators.camera import CameraEmulator
from actimap.tools.emulators.create import CreateEmulator
from actimap.tools.emulators.hokuyo import UrgEmulator
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World
from actimap.tools.emulators.xbee import XBeeNetworkEmulator

CAMERA = {"width": 320, "height": 240, "hfov_deg": 90.0}
SPEED = 2.0


def wait_for(condition, wall_s, what, extra=None):
    """Poll ``condition`` for up to ``wall_s``; on time-out say what, with ``extra()``."""
    deadline = time.monotonic() + wall_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}: {extra() if extra else ''}")
        time.sleep(0.05)


@pytest.fixture
def robot(tmp_path):
    sim = Simulation(World.default(), seed=0, speed=SPEED)
    # Symlinked ports, as udev's /dev/serial/by-id names are: a replugged pty (like a
    # re-enumerated USB device) may come back under another device's old number.
    emulators = {"xbee": XBeeNetworkEmulator(sim, nodes=[1, 2, 3], seed=0,
                                             coordinator_link=str(tmp_path / "ttyUSB0")),
                 "hokuyo": UrgEmulator(sim, seed=0, link=str(tmp_path / "ttyACM0")),
                 "create": CreateEmulator(sim, model="create2", link=str(tmp_path / "ttyUSB1")),
                 "camera": CameraEmulator(sim, port=0, seed=0, height_m=1.0, rate_hz=5.0,
                                          **CAMERA)}
    for emulator in emulators.values():
        emulator.start()
    config = RobotConfig(
        xbee=DeviceConfig(port=emulators["xbee"].endpoint, baud=115200),
        hokuyo=DeviceConfig(port=emulators["hokuyo"].url, baud=115200),
        create=CreateConfig(port=emulators["create"].endpoint, model="create2", baud=115200),
        camera=CameraConfig(port=emulators["camera"].url, **CAMERA))
    log = []
    holder = {}
    out = tmp_path / "out"
    out.mkdir()
    devices = RobotDevices(config, sim.clock.now, lambda m: holder["agent"].post(m),
                           log=log.append)
    agent = Agent(Pipeline(), str(out), sim.clock.now, drive=devices.drive,
                  extra_status=devices.status, write_period_s=1.0)
    holder["agent"] = agent
    devices.start()
    runner = threading.Thread(target=agent.run, name="agent-under-test", daemon=True)
    runner.start()
    yield sim, emulators, devices, agent, runner, log
    agent.stop()
    runner.join(timeout=30)
    devices.stop()
    for emulator in emulators.values():
        emulator.stop()
    sim.stop()


def test_the_agent_runs_on_through_unplugged_devices_and_picks_them_up_again(robot):
    sim, emulators, devices, agent, runner, log = robot
    posted = agent.inbox.posted
    wait_for(lambda: posted["scan"] >= 5 and posted["odometry"] >= 50 and posted["frame"] >= 2,
             20.0, "the first scans, odometry and frames")
    assert devices.xbee.identity.get("AP") == 2

    emulators["hokuyo"].unplug()
    emulators["create"].unplug()
    emulators["xbee"].coordinator.link.unplug()
    camera_port = emulators["camera"].port
    emulators["camera"].stop()
    wait_for(lambda: (devices.laser.port.disconnects and devices.base.port.disconnects
                      and devices.xbee.port.disconnects and devices.camera.disconnects),
             10.0, "every driver to notice its device gone")
    before = dict(posted)
    time.sleep(1.0)
    assert runner.is_alive() and not agent.stopping
    # Nothing new arrives while the cables are out (a message or two was in flight).
    assert posted["scan"] - before["scan"] <= 1 and posted["frame"] - before["frame"] <= 1

    emulators["hokuyo"].replug()
    emulators["create"].replug()
    emulators["xbee"].coordinator.link.replug()
    emulators["camera"] = CameraEmulator(sim, port=camera_port, seed=0, height_m=1.0,
                                         rate_hz=5.0, **CAMERA).start()
    back = dict(posted)
    wait_for(lambda: (posted["scan"] >= back["scan"] + 5
                      and posted["odometry"] >= back["odometry"] + 50
                      and posted["frame"] >= back["frame"] + 2),
             30.0, "scans, odometry and frames after the replug",
             lambda: (dict(posted), back, devices.status(), log))
    wait_for(lambda: devices.xbee.connected and devices.xbee.port.reconnects == 1, 10.0,
             "the coordinator to reopen")
    assert runner.is_alive() and not agent.stopping

    status = agent.status()
    for device in ("hokuyo", "create", "camera"):
        assert status[device]["disconnects"] == 1 and status[device]["reconnects"] == 1, device
    assert status["xbee"]["disconnects"] == 1 and status["xbee"]["reconnects"] == 1
    assert any("hokuyo" in line and "lost" in line for line in log), log
    assert any("reconnected" in line for line in log), log
    # The pipeline took the new scans into the same map: SLAM counted them.
    wait_for(lambda: agent.status()["counts"].get("scans", 0) >= back["scan"] + 3, 10.0,
             "the pipeline to process the new scans")
