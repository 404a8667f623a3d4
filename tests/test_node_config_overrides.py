"""``--node-config KEY=VALUE``: one firmware setting for every emulated node of a run or a
sweep (how the duty-cycled radio is compared with ``radio_duty=0`` on the same seeds)."""

import pytest

from actimap.host.cli import main
from actimap.tools.simtime.rig import SimulatedRig


@pytest.mark.parametrize("argv, says", [
    (["sweep", "--seeds", "0..1", "--node-config", "radio=0"], "want KEY=VALUE with KEY one of"),
    (["sweep", "--seeds", "0..1", "--node-config", "node_id=4"], "want KEY=VALUE"),
    (["run", "--node-config", "radio_duty"], "want KEY=VALUE"),
    (["run", "--node-config", "radio_duty=off"], "the value must be an integer"),
])
def test_a_bad_setting_is_one_line_and_exit_2(argv, says, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0] and "--node-config" in err[0]


def test_every_simulated_node_runs_with_the_setting():
    rig = SimulatedRig(seed=0, node_config={"radio_duty": 0, "batch_frames": 2}).start()
    try:
        configs = [node.config for node in rig.devices.nodes]
        assert [(c["node_id"], c["radio_duty"], c["batch_frames"]) for c in configs] == [
            (1, 0, 2), (2, 0, 2), (3, 0, 2)]
        radios = [node.node.radio for node in rig.devices.nodes]     # the firmware's own
        assert [(r.duty, r.batch_frames) for r in radios] == [(False, 2)] * 3
    finally:
        rig.stop()
