"""The agent keeps running while its devices are unplugged and plugged back in.

The robot's real drivers (RobotDevices: XBee coordinator, URG-04LX, Create, camera) and the
agent, against the emulators, in simulated time (DESIGN §5.1): the same driver code, SCIP,
OI, XBee API and MJPEG-over-HTTP bytes as on the live rig, on simulated cables.  A fault
file pulls all four cables at once at 5 s (the laser and the base lose power with them;
the camera drops off its network) and puts them back at 9 s.  The agent must not stop:
every driver reports the loss, reopens with backoff, and scans, odometry, frames and motion
samples flow again into the same run.  The run is a function of its inputs, so the test
asserts exactly when each kind of message stopped and came back, and how many arrived.

Each driver's own unplug test over a real pty or TCP socket stays in its test file
(test_scip_driver, test_create_driver, test_xbee_driver, test_camera): those prove the
wall-clock path, the OS's errors on a vanished device included; this one proves the agent
rides through all of them at once.  (It ran on the live rig: ~20 s of wall time, with
waits sized for a loaded machine; this is one 14-world-second simulated run, about 5 s of
CPU with its imports.)
"""

import argparse

import pytest

from actimap.host.commands import run as run_command
from actimap.tools.emulators.world import World

PULLED_S, BACK_S, DURATION_S = 5.0, 9.0, 14.0
DEVICES = ("xbee", "hokuyo", "create", "camera")
#: world time of the last post before the pull and the first after the replug, per kind,
#: and how many posts came after it
#: (each comes back when its driver's reconnect backoff next tries the port; the laser then
#: runs its connect sequence and time sync before it streams again)
EXPECTED = {
    "LaserScan": (4.901781, 12.201781, 20),
    "Odometry": (4.987292, 11.75, 170),
    "CameraFrame": (4.880831, 9.081319, 26),
    "ImuSample": (4.882437, 11.616066, 153),
}


@pytest.fixture(scope="module")
def unplugged(tmp_path_factory):
    """A seed-0 simulated run with every cable out from PULLED_S to BACK_S: the summary,
    the world time of every message posted to the agent (by kind) and the log lines."""
    folder = tmp_path_factory.mktemp("unplug")
    faults = folder / "faults.toml"
    faults.write_text("".join(f'[[fault]]\nkind = "unplug"\ndevice = "{device}"\n'
                              f"t0 = {PULLED_S}\nt1 = {BACK_S}\n" for device in DEVICES))
    parser = argparse.ArgumentParser()
    run_command.add_arguments(parser)
    args = parser.parse_args(["--out", str(folder / "out"), "--no-advertise", "--seed", "0",
                              "--duration", str(DURATION_S), "--faults", str(faults)])
    posted = {}
    log = []

    def on_rig(rig):
        attach = rig.attach_agent

        def attach_agent(agent):
            post = agent.post

            def noted(message):
                posted.setdefault(type(message).__name__, []).append(rig.kernel.now)
                post(message)

            agent.post = noted
            attach(agent)

        rig.attach_agent = attach_agent
        holder["rig"] = rig

    holder = {}
    summary = run_command.simulate(args, World.default(), log.append, on_rig=on_rig)
    return summary, holder["rig"].agent.status(), posted, log


def test_every_driver_loses_its_device_once_and_reopens_it_once(unplugged):
    summary, status, posted, log = unplugged
    for device in DEVICES:
        assert (status[device]["disconnects"], status[device]["reconnects"]) == (1, 1), device
    assert status["rig"]["faults"]["applied"] == [{"kind": "unplug", "events": 2}] * 4
    assert summary["world_s"] == pytest.approx(DURATION_S, abs=0.2)    # it ran to the end
    assert any(line.startswith("hokuyo: lost") for line in log), log
    assert {line.split(":")[0] for line in log if "reconnected" in line} == set(DEVICES), log


def test_nothing_arrives_while_the_cables_are_out_and_everything_comes_back(unplugged):
    summary, status, posted, log = unplugged
    seen = {}
    for kind in EXPECTED:
        times = posted[kind]
        before = [t for t in times if t < PULLED_S]
        after = [t for t in times if t >= BACK_S]
        assert len(before) + len(after) == len(times), (kind, "posted while unplugged")
        seen[kind] = (round(before[-1], 6), round(after[0], 6), len(after))
    assert seen == EXPECTED
    # The pipeline took the new scans into the same map: SLAM counted the 48 from before
    # the pull and 19 of the 20 after (the last was posted as the run reached its end).
    assert len(posted["LaserScan"]) == 68 and summary["counts"]["scans"] == 67
