"""The host agent: bounded inboxes, record → replay identity, atomic outputs under SIGKILL."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from actimap.host.agent import Agent, Inbox
from actimap.host.cli import main
from actimap.host.errors import OutputError
from actimap.host.messages import CameraFrame, ImuSample, LaserScan, Tick
from actimap.host.pipeline import Pipeline
from actimap.host.recording import Recorder, Recording
from actimap.tools.emulators.feed import SimFeed


REPO = Path(__file__).resolve().parents[1]


def imu(t):
    return ImuSample(t=t, node_id=1, location="waist", accel_mps2=(0.0, 0.0, 9.81),
                     gyro_rps=(0.0, 0.0, 0.0), mag_t=(0.0, 0.0, 0.0),
                     attitude_rad=(0.0, 0.0, 0.0))


def test_inbox_drops_the_oldest_of_a_full_kind_and_counts_it():
    inbox = Inbox({"imu": 3, "status": 1, "odometry": 1, "scan": 1, "frame": 1, "tick": 2})
    for k in range(5):
        inbox.post(imu(float(k)))
    inbox.post(Tick(t=1.5))
    assert inbox.dropped["imu"] == 2 and inbox.posted["imu"] == 5
    taken = [inbox.take(0.0) for _ in range(5)]
    # oldest first across kinds; samples 0 and 1 were the ones dropped
    assert [m.t for m in taken[:4]] == [1.5, 2.0, 3.0, 4.0]
    assert isinstance(taken[0], Tick)
    assert taken[4] is None


def test_a_lagging_pipeline_still_gets_the_frames_and_scans():
    """Behind on motion samples (a backlog of seconds), the frame and the scan that came in
    meanwhile are taken first: taken oldest-first, the frame would be replaced by the next
    before its turn and the follower would never see the person."""
    inbox = Inbox()
    for k in range(100):
        inbox.post(imu(k * 0.05))
    inbox.post(Tick(t=1.0))
    frame = CameraFrame(t=4.9, image=np.zeros((2, 2, 3), np.uint8))
    inbox.post(frame)
    scan = LaserScan(t=4.8, angle_min=0.0, angle_increment=0.01, time_increment=0.0,
                     scan_time=0.1, range_min=0.02, range_max=5.6, ranges=np.ones(10))
    inbox.post(scan)
    assert inbox.take(0.0) is scan and inbox.take(0.0) is frame
    rest = [inbox.take(0.0) for _ in range(101)]
    assert [m.t for m in rest] == sorted(m.t for m in rest)     # then oldest first
    assert inbox.take(0.0) is None


class FeedThread(threading.Thread):
    """Posts a SimFeed session into an agent, never faster than the inbox drains, so the
    test is about the pipeline and not about the drop policy."""

    def __init__(self, agent, feed, t0, t1):
        super().__init__(daemon=True)
        self.agent, self.feed, self.t0, self.t1 = agent, feed, t0, t1
        self.t = t0
        self.done = threading.Event()

    def run(self):
        limits = self.agent.inbox.limits
        kinds = {CameraFrame: "frame", LaserScan: "scan"}
        for message in self.feed.messages(self.t0, self.t1):
            kind = kinds.get(type(message))
            while kind and self.agent.inbox.backlog()[kind] >= limits[kind]:
                time.sleep(0.0005)
            self.agent.post(message)
            self.t = message.t
        while any(self.agent.inbox.backlog().values()):
            time.sleep(0.01)
        self.done.set()
        self.agent.stop()


def run_agent(out_dir, record=None, t1=75.0, write_period_s=5.0):
    feed = SimFeed(seed=4)
    recorder = Recorder(record, metadata={"camera": {"width": 320, "height": 240,
                                                     "hfov_deg": 90.0}}) if record else None
    holder = {}
    agent = Agent(Pipeline(), str(out_dir), clock=lambda: holder["feed"].t,
                  recorder=recorder, write_period_s=write_period_s)
    feeder = FeedThread(agent, feed, 0.0, t1)
    holder["feed"] = feeder
    feeder.start()
    agent.run()
    assert feeder.done.is_set()
    return agent


def test_replay_of_a_recording_gives_an_identical_semantic_json(tmp_path, capsys):
    live = tmp_path / "live"
    record = tmp_path / "session.jsonl"
    agent = run_agent(live, record=str(record))
    places = agent.pipeline.semantic_map.places
    assert places, "the person lay on the bed in view of the robot: one place at least"
    assert agent.pipeline.counts["fixes"] > 0 and agent.pipeline.counts["scans"] > 0
    for name in ("map.pgm", "map.yaml", "map.png", "semantic.json", "semantic.png"):
        assert (live / name).exists(), name

    assert main(["replay", str(record), "--out", str(tmp_path / "again")]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["messages"] == sum(1 for _ in Recording(record))
    assert (tmp_path / "again" / "semantic.json").read_bytes() == \
        (live / "semantic.json").read_bytes()
    assert (tmp_path / "again" / "map.pgm").read_bytes() == (live / "map.pgm").read_bytes()


def test_a_recording_cut_off_mid_line_replays_up_to_the_cut(tmp_path, capsys):
    record = tmp_path / "session.jsonl"
    run_agent(tmp_path / "live", record=str(record), t1=20.0)
    data = record.read_bytes()
    torn = tmp_path / "torn.jsonl"
    torn.write_bytes(data[: int(len(data) * 0.6)])   # a kill mid-line
    assert main(["replay", str(torn), "--out", str(tmp_path / "out")]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    full = sum(1 for _ in Recording(record))
    assert 0 < summary["messages"] < full


KILL_SCRIPT = """
import sys, time
sys.path.insert(0, {tests!r})
from test_agent import run_agent
run_agent({out!r}, t1=400.0, write_period_s=0.0)
"""


def _complete(path):
    """A complete output file of its kind (raises if torn)."""
    if path.suffix == ".json":
        json.loads(path.read_text())
    elif path.suffix == ".yaml":
        assert "resolution" in yaml.safe_load(path.read_text())
    else:
        with Image.open(path) as image:
            image.load()


@pytest.mark.parametrize("delay_s", [2.5, 4.0, 6.5])
def test_sigkill_never_leaves_a_torn_output(tmp_path, delay_s):
    """Outputs rewritten continuously (every loop turn), the agent killed at some moment:
    each file is absent or complete, and no temporary file is left looking like an output."""
    out = tmp_path / "out"
    script = KILL_SCRIPT.format(tests=str(REPO / "tests"), out=str(out))
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=REPO)
    try:
        deadline = time.monotonic() + 60
        while not (out / "semantic.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(delay_s)
        assert proc.poll() is None, "the agent should still be running"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    for name in ("map.pgm", "map.yaml", "map.png", "semantic.json", "semantic.png"):
        path = out / name
        if path.exists():
            _complete(path)
    assert (out / "semantic.json").exists()


def test_outputs_get_the_mode_a_plain_file_would(tmp_path):
    """Atomic writes go through mkstemp (0600); a map is for sharing: 0666 less the umask."""
    from actimap.host.atomic import _UMASK, write_text

    target = tmp_path / "map.yaml"
    write_text(target, "image: map.pgm\n")
    assert target.stat().st_mode & 0o777 == 0o666 & ~_UMASK
    assert target.read_text() == "image: map.pgm\n"


def test_an_output_folder_that_cannot_be_written_is_counted_not_fatal_until_the_end(tmp_path):
    """The writer thread counts a failed write and keeps the pipeline going; the final write
    at shutdown says what failed."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the output folder should be\n")
    holder = {}
    agent = Agent(Pipeline(), str(blocker / "out"), clock=lambda: holder["feed"].t,
                  write_period_s=0.05)
    holder["feed"] = feeder = FeedThread(agent, SimFeed(seed=4), 0.0, 12.0)
    feeder.start()
    with pytest.raises(OutputError, match="not-a-folder"):
        agent.run()
    assert feeder.done.is_set()                       # the pipeline took the whole session
    assert agent.write_errors > 0 and "not-a-folder" in agent.last_write_error


def test_the_writer_thread_writes_while_the_pipeline_runs(tmp_path):
    agent = run_agent(tmp_path / "out", t1=20.0, write_period_s=0.05)
    status = json.loads((tmp_path / "out" / "status.json").read_text())
    # periodic snapshots came from the writer thread, then the final one
    assert agent.outputs_written >= 3 and status["agent"]["write_errors"] == 0
    assert status["counts"]["imu"] == agent.pipeline.counts["imu"]   # the final state
