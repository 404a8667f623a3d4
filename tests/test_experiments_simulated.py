"""The paper's experiments 1 and 2 (§6.3) closed loop in simulated time: the robot follows
the person through the whole script and labels every piece.  Simulated time makes the
outcome a function of the seed, so the assertion is exact, not a rate over lucky runs."""

import argparse

import pytest

from actimap.host.commands import run as run_command
from actimap.tools.emulators.world import WORLDS_DIR, World

#: world file → every piece's label, as the person's script visits them (seed 0)
EXPECTED = {
    "experiment1.toml": {"bench": "bed", "chair_right": "chair", "bookshelf": "shelf",
                         "chair_left": "chair"},
    "experiment2.toml": {"table": "table", "bench": "bed", "kitchen_counter": "kitchen_counter",
                         "bookshelf": "shelf", "chair": "chair", "computer_desk": "desk"},
}
UNPLACED = {"experiment1.toml": 0, "experiment2.toml": 0}


@pytest.mark.parametrize("world_file", sorted(EXPECTED))
def test_the_experiment_labels_every_piece(world_file, tmp_path):
    parser = argparse.ArgumentParser()
    run_command.add_arguments(parser)
    args = parser.parse_args(["--out", str(tmp_path), "--quiet", "--no-advertise",
                              "--seed", "0"])
    summary = run_command.simulate(args, World.load(WORLDS_DIR / world_file),
                                   lambda line: None)
    pieces = summary["truth"]["pieces"]
    assert {p["furniture"]: p["label"] for p in pieces} == EXPECTED[world_file]
    assert all(p["error_m"] is not None and p["error_m"] < 1.0 for p in pieces)
    # every bout placed: the follower no longer stands 'seeking' where it lost sight at
    # experiment 1's chairs (it gives up an unreachable goal and goes to a viewpoint) —
    # exact, as all here
    assert summary["visits"]["unplaced"] == UNPLACED[world_file]
    assert all(n == 0 for n in summary["dropped"].values())
