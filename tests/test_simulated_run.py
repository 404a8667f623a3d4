"""``actimap run`` in simulated time (DESIGN §5.1): the same seed gives the same run, byte for
byte, whatever the interpreter's hash seed or the machine's load; the outcome is exact."""

import json
import os
import subprocess
import sys

import pytest

FILES = ("semantic.json", "map.pgm", "map.yaml", "status.json")


def _run(out, hash_seed, *extra):
    env = dict(os.environ, PYTHONHASHSEED=str(hash_seed))
    proc = subprocess.run(
        [sys.executable, "-m", "actimap.host.cli", "run", "--duration", "45", "--seed", "3",
         "--out", str(out), "--no-advertise", "--quiet", *extra],
        capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("sim")
    first = _run(base / "a", 1, "--record", str(base / "a.jsonl"))
    second = _run(base / "b", 4242)
    return base, first, second


def test_two_runs_of_one_seed_write_identical_outputs(two_runs):
    base, first, second = two_runs
    for name in FILES:
        assert (base / "a" / name).read_bytes() == (base / "b" / name).read_bytes(), name
    assert first["counts"] == second["counts"]
    assert first["places"] == second["places"]


def test_a_simulated_run_drops_nothing_and_hears_every_node(two_runs):
    """World time does not race the CPU: no inbox drops, every stream at its rate."""
    base, first, _ = two_runs
    assert all(n == 0 for n in first["dropped"].values())
    counts = first["counts"]
    assert counts["scans"] >= 0.9 * 45 * 10           # the URG's 10 Hz, after its set-up
    assert counts["frames"] >= 0.9 * 45 * 5           # the rig camera's 5 Hz
    status = json.loads((base / "a" / "status.json").read_text())
    assert status["rig"]["simulated"] is True
    nodes = status["xbee"]["nodes"]
    assert sorted(int(n) for n in nodes) == [1, 2, 3]
    assert all(node["lost_batches"] == 0 for node in nodes.values())


def test_replay_of_a_simulated_run_gives_its_semantic_map(two_runs, tmp_path):
    base, _, _ = two_runs
    proc = subprocess.run([sys.executable, "-m", "actimap.host.cli", "replay",
                           str(base / "a.jsonl"), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "semantic.json").read_bytes() == (base / "a" / "semantic.json").read_bytes()
