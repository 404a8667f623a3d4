"""``actimap run`` on the emulated rig: every device emulated, the agent writing its outputs,
the status endpoint answering on loopback.  The first test is the live rig (``--live``: the
node firmware on the real ``micropython``, threads over ptys on the wall clock); the rest run
in simulated time, the default."""

import json
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import yaml
from PIL import Image

from actimap.host.cli import main


def test_run_on_the_emulated_rig_writes_every_output(tmp_path):
    out = tmp_path / "out"
    record = tmp_path / "session.jsonl"
    proc = subprocess.run(
        [sys.executable, "-m", "actimap.host.cli", "run", "--live", "--duration", "60",
         "--out", str(out), "--record", str(record), "--no-advertise"],
        capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "nodes on micropython" in proc.stderr        # the real interpreter ran the firmware
    assert "status: http://127.0.0.1:" in proc.stderr    # loopback only by default
    assert "t=" in proc.stderr and "robot=(" in proc.stderr   # progress lines
    # Three nodes at 20 Hz; the person lies down after ~12 s and the still nodes sleep.
    assert summary["counts"]["imu"] > 12 * 20 * 3 * 0.8
    assert summary["counts"]["scans"] > 100 and summary["counts"]["fixes"] > 0
    meta = yaml.safe_load((out / "map.yaml").read_text())
    assert meta["image"] == "map.pgm" and meta["resolution"] > 0
    with Image.open(out / "map.pgm") as pgm:
        assert pgm.mode == "L"
    doc = json.loads((out / "semantic.json").read_text())
    assert doc["version"] == 1 and doc["map"] == "map.yaml"
    for name in ("map.png", "semantic.png"):
        with Image.open(out / name) as picture:
            picture.load()
    assert record.stat().st_size > 0
    status = json.loads((out / "status.json").read_text())
    assert status["rig"]["radio"]["lost"] == 0
    nodes = status["xbee"]["nodes"]
    assert sorted(int(n) for n in nodes) == [1, 2, 3]
    assert all(node["samples"] > 100 for node in nodes.values())


def test_radio_loss_is_counted_in_the_status(tmp_path):
    """30 % frame loss on every node: the run goes on and the loss shows per node."""
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "actimap.host.cli", "run", "--duration", "20",
         "--loss", "0.3", "--out", str(out), "--no-advertise", "--quiet"],
        capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    status = json.loads((out / "status.json").read_text())
    assert status["rig"]["radio"]["lost"] > 0
    lost = [node["lost_batches"] for node in status["xbee"]["nodes"].values()]
    assert len(lost) == 3 and all(n > 0 for n in lost)
    assert status["counts"]["imu"] > 0


def test_run_refuses_a_status_address_beyond_loopback_without_bind(tmp_path, capsys):
    from actimap.host.status_server import StatusServer

    try:
        StatusServer(lambda: {}, str(tmp_path), host="0.0.0.0")
    except Exception as err:
        assert "--bind" in str(err)
    else:
        raise AssertionError("binding 0.0.0.0 without --bind must be refused")


def test_run_rejects_bad_options_with_exit_2(tmp_path, capsys):
    assert main(["run", "--speed", "0", "--out", str(tmp_path)]) == 2
    assert "--speed" in capsys.readouterr().err
    assert main(["run", "--config", str(tmp_path / "missing.toml"),
                 "--out", str(tmp_path)]) == 2
