"""A disk that fills up mid-run (issue 19): the previous complete outputs stay, the failure
is counted and shown in the progress line and the status, the run goes on, the recording
stays readable up to the failure, and the next write that succeeds replaces the outputs.

The agent runs in simulated time on a kernel of its own, fed a parked-robot session
(``SimFeed``), and the disk is :func:`actimap.host.atomic.write_fd`, where every output
and recording byte goes: between world times ``FULL_FROM_S`` and ``FULL_UNTIL_S`` it takes
half of what it is given and then fails with ENOSPC, as a file system does when it fills.
"""

import errno
import json
import os

import pytest

from actimap.host import atomic
from actimap.host.agent import Agent
from actimap.host.errors import OutputError
from actimap.host.pipeline import Pipeline
from actimap.host.recording import Recorder, Recording
from actimap.tools.emulators.feed import SimFeed
from actimap.tools.simtime.kernel import ORDER, Kernel, SimRuntime, SimulationError

RUN_S = 9.0
WRITE_PERIOD_S = 2.0
FULL_FROM_S, FULL_UNTIL_S = 3.0, 7.0
OUTPUTS = ("map.pgm", "map.yaml", "map.png", "semantic.json", "semantic.png", "status.json")


@pytest.fixture(scope="module")
def feed():
    return SimFeed(seed=4)


def _run(feed, out_dir, monkeypatch, record=None):
    """One simulated run with the disk full in the window: what the probes saw, the
    agent, the OutputError its end raised (or None) and the progress lines printed."""
    kernel = Kernel()
    real_write_fd = atomic.write_fd

    def disk(fd, data, sync=True):
        if FULL_FROM_S <= kernel.now < FULL_UNTIL_S:
            real_write_fd(fd, data[:len(data) // 2], sync=False)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_write_fd(fd, data, sync)

    monkeypatch.setattr(atomic, "write_fd", disk)
    lines = []
    recorder = Recorder(record, flush_s=0.0) if record else None
    agent = Agent(Pipeline(), str(out_dir), clock=lambda: kernel.now, recorder=recorder,
                  write_period_s=WRITE_PERIOD_S, progress=lines.append,
                  progress_period_s=1.0, runtime=SimRuntime(kernel, ORDER["agent"]))
    seen = {}

    def feeder():
        for message in feed.messages(0.0, RUN_S):
            kernel.sleep_until(message.t)
            agent.post(message)

    def probe():
        """Just before the disk fills, at its fullest, and just after it frees."""
        for t in (FULL_FROM_S - 0.01, FULL_UNTIL_S - 0.01, FULL_UNTIL_S + WRITE_PERIOD_S):
            kernel.sleep_until(t)
            seen[t] = {"files": {name: (out_dir / name).read_bytes() for name in OUTPUTS},
                       "listing": sorted(os.listdir(out_dir)),
                       "status": agent.status()["agent"],
                       "progress": agent.progress_line()}

    kernel.spawn(feeder, "feed", ORDER["driver"])
    kernel.spawn(probe, "probe", ORDER["world"])
    kernel.spawn(lambda: agent.run(until=lambda t: t >= RUN_S), "agent", ORDER["agent"])
    raised = None
    try:
        kernel.run()
    except SimulationError as err:
        raised = err.__cause__
        assert isinstance(raised, OutputError), err
    kernel.close()
    return seen, agent, raised, lines


def test_outputs_on_a_full_disk_are_kept_reported_and_replaced(feed, tmp_path, monkeypatch):
    out = tmp_path / "out"
    seen, agent, raised, lines = _run(feed, out, monkeypatch)
    before, full, after = (seen[t] for t in sorted(seen))
    assert raised is None                      # the final write found room: exit 0
    # while full: the files are, byte for byte, those written before it filled; no temp
    # file is left; the status and the progress line say so
    assert full["files"] == before["files"]
    assert full["listing"] == sorted(OUTPUTS)
    status = full["status"]
    assert status["write_errors"] == 2 and status["outputs_current"] is False
    assert status["last_write_error"] == (f"cannot write the outputs to {out} (No space "
                                          "left on device); the previous outputs there are "
                                          "kept")
    assert status["outputs_written"] == before["status"]["outputs_written"] == 2
    assert full["progress"].endswith(" | outputs: 2 write(s) failed, kept from the last good "
                                     "one (No space left on device)")
    assert any("write(s) failed" in line for line in lines)   # printed while it lasted
    # the pipeline went on meanwhile
    assert json.loads(full["files"]["status.json"])["counts"]["scans"] < \
        agent.pipeline.counts["scans"]
    # the first write after the disk freed replaced them all
    assert after["status"]["outputs_current"] is True and after["status"]["write_errors"] == 2
    written = json.loads(after["files"]["status.json"])
    assert written["counts"]["scans"] > json.loads(before["files"]["status.json"])["counts"][
        "scans"]
    assert written["agent"]["write_errors"] == 2        # the snapshot knew of the failures
    assert after["progress"].endswith(" | outputs: 2 write(s) failed, the latest succeeded")
    final = json.loads((out / "status.json").read_text())
    assert final["agent"]["write_errors"] == 2 and final["counts"] == agent.pipeline.counts


def test_a_recording_on_a_full_disk_replays_up_to_the_failure(feed, tmp_path, monkeypatch):
    record = tmp_path / "session.jsonl"
    seen, agent, raised, _ = _run(feed, tmp_path / "out", monkeypatch, record=record)
    # the run finished (final outputs written), then said the recording is partial: exit 1
    assert str(raised) == (f"recording to {record} stopped (No space left on device); it "
                           "replays up to there")
    assert seen[FULL_UNTIL_S - 0.01]["status"]["recording_error"] == str(raised)
    assert seen[FULL_UNTIL_S - 0.01]["progress"].endswith(
        " | recording stopped (No space left on device)")
    assert json.loads((tmp_path / "out" / "status.json").read_text())["agent"][
        "write_errors"] == 2
    recording = Recording(record)
    messages = list(recording)
    assert recording.truncated                  # the half-written line the disk took
    assert messages and max(m.t for m in messages) < FULL_FROM_S
    assert agent.recorder.count == len(messages)
    handed_in = sum(agent.inbox.posted.values()) - sum(agent.inbox.dropped.values())
    assert agent.recorder.lost == handed_in - len(messages)


def test_a_write_that_hangs_does_not_hold_up_the_end_of_the_run(tmp_path, monkeypatch):
    """A disk that stops answering (a pulled USB stick, a hung network share): the run
    ends WRITER_STOP_S after it is asked to and says the outputs are not the final ones.
    (On the wall clock: a write that never returns would hold up a simulated kernel.)"""
    import threading

    from actimap.host import agent as agent_module
    from test_agent import FeedThread

    monkeypatch.setattr(agent_module, "WRITER_STOP_S", 0.3)
    release = threading.Event()
    real_write_fd = atomic.write_fd
    writes = []

    def hanging_disk(fd, data, sync=True):
        writes.append(len(data))
        if len(writes) > 3:              # the first snapshot's files land, then it hangs
            release.wait(10)
        real_write_fd(fd, data, sync)

    monkeypatch.setattr(atomic, "write_fd", hanging_disk)
    holder = {}
    agent = Agent(Pipeline(), str(tmp_path / "out"), clock=lambda: holder["feed"].t,
                  write_period_s=0.05)
    holder["feed"] = FeedThread(agent, SimFeed(seed=4), 0.0, 2.0)
    holder["feed"].start()
    with pytest.raises(OutputError, match=r"a write there has not finished in 0\.3 s"):
        agent.run()
    release.set()
    assert agent.outputs_current is False and agent.write_errors == 1


def test_a_bag_recorder_whose_disk_fails_stops_the_recording_not_the_run(feed, tmp_path,
                                                                          monkeypatch):
    """A ROS 2 bag recorder is an observer as well (its derived topics): an OSError from
    any of its calls stops the recording, once, and the run and its outputs go on."""
    calls = []

    class FailingBag:
        path = str(tmp_path / "session.mcap")

        def _disk(self, name):
            calls.append(name)
            if len(calls) > 5:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        def write(self, message):
            self._disk("write")

        def on_record(self, message, records):
            self._disk("on_record")

        def on_finish(self, records):
            self._disk("on_finish")

        def close(self):
            self._disk("close")

    bag = FailingBag()
    kernel = Kernel()
    agent = Agent(Pipeline(), str(tmp_path / "out"), clock=lambda: kernel.now, recorder=bag,
                  observers=[bag], runtime=SimRuntime(kernel, ORDER["agent"]))

    def feeder():
        for message in feed.messages(0.0, 2.0):
            kernel.sleep_until(message.t)
            agent.post(message)

    kernel.spawn(feeder, "feed", ORDER["driver"])
    kernel.spawn(lambda: agent.run(until=lambda t: t >= 2.0), "agent", ORDER["agent"])
    with pytest.raises(SimulationError) as failed:
        kernel.run()
    kernel.close()
    assert str(failed.value.__cause__) == "recording stopped (No space left on device)"
    assert calls[-1] == "close" and "on_finish" in calls     # every call made, none fatal
    assert json.loads((tmp_path / "out" / "status.json").read_text())["agent"][
        "recording_error"] == "recording stopped (No space left on device)"
