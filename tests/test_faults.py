"""Fault files (docs/faults.md, DESIGN §5.2): the parser turns every bad file into one
InputError line, and on the simulated rig every kind of fault shows its effect in the
status counters against a fault-free run of the same seed; a faulted run reproduces
byte for byte.

The runs are short (12 world s: the nodes stream from about 4 s) and in this process, but
for the second run of the reproduction test.
"""

import json
import math
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from actimap.host.cli import main
from actimap.host.errors import InputError
from actimap.tools.emulators.xbee import BurstLoss
from actimap.tools.simtime.faults import MAX_FAULTS, FaultPlan

DURATION_S = "12"
EXAMPLE = Path(__file__).parent.parent / "actimap" / "tools" / "simtime" / "faults.example.toml"
OUTPUTS = ("semantic.json", "map.pgm", "status.json")


def toml(*faults, **top):
    """A fault file's text: ``[[fault]]`` tables of scalars (and top-level keys)."""
    lines = [f"{key} = {_value(value)}" for key, value in top.items()]
    for fault in faults:
        lines.append("[[fault]]")
        lines += [f"{key} = {_value(value)}" for key, value in fault.items()]
    return "\n".join(lines) + "\n"


def _value(value):
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return json.dumps(value)


# ------------------------------------------------------------------------------ the parser

VALID = [
    {"kind": "radio_loss", "node": 2, "probability": 0.3, "burst": 8, "t0": 5, "t1": 25},
    {"kind": "radio_loss", "probability": 0.1},
    {"kind": "corrupt", "link": "vn100", "bytes_per_s": 40, "t0": 1.5},
    {"kind": "unplug", "device": "camera", "t0": 4, "t1": 9},
    {"kind": "reboot", "node": 3, "t0": 6, "off_s": 0.5},
    {"kind": "camera_drop", "fraction": 0.25},
    {"kind": "node_loss", "node": 2, "t0": 8},
    {"kind": "pipeline_stall", "seconds": 1, "every": 4, "t0": 3},
]


def test_valid_faults_load_with_their_defaults(tmp_path):
    path = tmp_path / "faults.toml"
    path.write_text(toml(*VALID))
    plan = FaultPlan.load(path)
    assert [f.kind for f in plan.faults] == [v["kind"] for v in VALID]
    loss, every_node = plan.faults[0], plan.faults[1]
    assert (loss.t0, loss.t1, loss.params) == (5.0, 25.0, {"node": 2, "probability": 0.3,
                                                           "burst": 8.0})
    assert (every_node.t0, every_node.t1, every_node.params["node"]) == (0.0, math.inf, None)
    assert plan.faults[4].t1 == 6.5                   # a reboot's window is its power-off
    assert FaultPlan.loads("").faults == ()
    assert plan.faults[6].t1 == math.inf              # a lost node stays lost
    thigh_loss, = FaultPlan.load(EXAMPLE.with_name("faults.thigh-loss.toml")).faults
    assert (thigh_loss.kind, thigh_loss.params, thigh_loss.t0) == ("node_loss", {"node": 2}, 170)
    assert len(FaultPlan.load(EXAMPLE).faults) == 7
    assert sorted({f.kind for f in FaultPlan.load(EXAMPLE).faults}) == sorted(
        {v["kind"] for v in VALID})


def test_windows_that_touch_are_not_an_overlap():
    plan = FaultPlan.loads(toml({"kind": "unplug", "device": "xbee", "t0": 5, "t1": 10},
                                {"kind": "unplug", "device": "xbee", "t0": 10, "t1": 12},
                                {"kind": "unplug", "device": "create", "t0": 6, "t1": 11}))
    assert len(plan.faults) == 3


BAD = [
    ({"kind": "meteor"}, "fault[0]: unknown kind 'meteor'"),
    ({"node": 1}, "fault[0]: needs a kind"),
    ({"kind": 3}, "unknown kind 3"),
    ({"kind": "unplug", "device": "hokuyo", "when": 3}, "unknown key 'when'"),
    ({"kind": "reboot", "node": 1, "t1": 9}, "a reboot lasts off_s"),
    ({"kind": "node_loss", "node": 2, "t1": 9}, "a lost node stays lost"),
    ({"kind": "corrupt", "link": "xbee"}, "'corrupt': needs bytes_per_s"),
    ({"kind": "camera_drop", "fraction": "half"}, "fraction: expected a number, got 'half'"),
    ({"kind": "camera_drop", "fraction": True}, "fraction: expected a number, got True"),
    ({"kind": "camera_drop", "fraction": math.nan}, "fraction: must be a finite number"),
    ({"kind": "radio_loss", "probability": 1.5}, "probability: must be >= 0 and <= 1"),
    ({"kind": "radio_loss", "probability": 0.2, "burst": 0.5}, "burst: must be >= 1"),
    ({"kind": "radio_loss", "probability": 0.9, "burst": 2}, "at most 0.6667"),
    ({"kind": "radio_loss", "probability": 0.2, "node": 7}, "node: expected a node id of"),
    ({"kind": "reboot", "node": 1.0}, "node: expected a whole number"),
    ({"kind": "corrupt", "link": "usb", "bytes_per_s": 1}, "link: expected one of xbee, "),
    ({"kind": "corrupt", "link": "xbee", "bytes_per_s": 0}, "bytes_per_s: must be > 0"),
    ({"kind": "unplug", "device": "vn100"}, "device: expected one of xbee, hokuyo, create"),
    ({"kind": "reboot", "node": 1, "off_s": -1}, "off_s: must be > 0"),
    ({"kind": "unplug", "device": "xbee", "t0": 5, "t1": 3}, "t1 (3) is not after t0 (5)"),
    ({"kind": "unplug", "device": "xbee", "t0": 5, "t1": 5}, "t1 (5) is not after t0 (5)"),
    ({"kind": "camera_drop", "fraction": 0.1, "t0": -1}, "t0: must be >= 0"),
    ({"kind": "camera_drop", "fraction": 0.1, "t1": 1e9}, "t1: must be >= 0 and <= 604800"),
    ({"kind": "camera_drop", "fraction": 0.1, "t0": "10"}, "t0: expected a number"),
    ({"kind": "pipeline_stall", "seconds": 4, "every": 4}, "make seconds < every"),
    ({"kind": "pipeline_stall", "seconds": 1}, "needs every"),
]


@pytest.mark.parametrize("fault, expected", BAD, ids=[e for _, e in BAD])
def test_each_bad_fault_is_one_input_error_line_naming_the_file_and_the_fault(
        tmp_path, fault, expected):
    path = tmp_path / "faults.toml"
    path.write_text(toml(VALID[0], fault))
    message = _input_error(path)
    assert message.startswith(f"{path}: fault[1]"), message
    assert expected.replace("fault[0]", "fault[1]") in message, message


@pytest.mark.parametrize("text, expected", [
    (toml({"kind": "camera_drop", "fraction": 0.1}, speed=3), "unknown top-level key 'speed'"),
    ("[fault]\nkind = 'camera_drop'\nfraction = 0.1\n", "a single [fault] table"),
    ("fault = 3\n", "fault: expected [[fault]] tables, got 3"),
    ("fault = [1]\n", "fault[0]: expected a [[fault]] table with a kind, got 1"),
    ("[[fault]]\nkind = \n", "not valid TOML"),
    ("\n".join(["[[fault]]\nkind = 'camera_drop'\nfraction = 0.1"] * (MAX_FAULTS + 1)),
     f"holds at most {MAX_FAULTS}"),
    (toml({"kind": "unplug", "device": "hokuyo", "t0": 5, "t1": 20},
          {"kind": "unplug", "device": "hokuyo", "t0": 8, "t1": 9}),
     "fault[1] 'unplug': overlaps fault[0] 'unplug' on device 'hokuyo'"),
    (toml({"kind": "reboot", "node": 2, "t0": 5, "off_s": 3},
          {"kind": "reboot", "node": 2, "t0": 7}), "overlaps fault[0] 'reboot' on node 2"),
    (toml({"kind": "camera_drop", "fraction": 0.1},
          {"kind": "camera_drop", "fraction": 0.2, "t0": 50}), "overlaps fault[0]"),
    (toml({"kind": "meteor"}, {"kind": "comet"}),
     ("unknown kind 'meteor' (kinds: radio_loss, corrupt, unplug, reboot, node_loss, "
      "camera_drop, pipeline_stall) (and 1 more problem after it)")),
], ids=["top-level", "single table", "not a list", "not a table", "bad toml", "too many",
        "overlap", "reboot overlap", "drop overlap", "more"])
def test_file_level_problems_are_one_input_error_line(tmp_path, text, expected):
    path = tmp_path / "faults.toml"
    path.write_text(text)
    assert expected in _input_error(path)


def test_unreadable_fault_files_are_one_input_error_line(tmp_path):
    binary = tmp_path / "latin1.toml"
    binary.write_bytes(b"[[fault]]\nkind = 'camera_drop' # caf\xe9\nfraction = 0.1\n")
    assert "line 2: byte 0xe9 is not UTF-8" in _input_error(binary)
    assert "it is a directory" in _input_error(tmp_path)
    assert "no such fault file" in _input_error(tmp_path / "missing.toml")
    big = tmp_path / "big.toml"
    big.write_text("#" * (300 * 1024))
    assert "larger than 256 KiB" in _input_error(big)


def _input_error(path):
    with pytest.raises(InputError) as caught:
        FaultPlan.load(path)
    message = str(caught.value)
    assert "\n" not in message and message.startswith(str(path)), message
    return message


SCALARS = (st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
           | st.datetimes() | st.dates())
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=3)
                      | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=6)
KEYS = st.sampled_from(["kind", "node", "probability", "burst", "link", "bytes_per_s",
                        "device", "off_s", "fraction", "seconds", "every", "t0", "t1"]) | st.text(
    max_size=6)


@st.composite
def mutated_documents(draw):
    """A valid document with some keys removed, replaced or added, in any mix."""
    faults = [dict(f) for f in draw(st.lists(st.sampled_from(VALID), max_size=5))]
    for fault in faults:
        for _ in range(draw(st.integers(0, 3))):
            key = draw(KEYS)
            if draw(st.booleans()):
                fault.pop(key, None)
            else:
                fault[key] = draw(VALUES | st.sampled_from(["hokuyo", "xbee", "reboot"]))
    doc = {"fault": faults}
    if draw(st.integers(0, 9)) == 0:
        doc = draw(st.dictionaries(st.text(max_size=5), VALUES, max_size=2)) | doc
    if draw(st.integers(0, 9)) == 0:
        doc["fault"] = draw(VALUES)
    return doc


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_documents())
def test_mutated_documents_load_or_are_one_input_error_line(doc):
    try:
        plan = FaultPlan.from_dict(doc, "mutated.toml")
    except InputError as err:
        assert str(err).startswith("mutated.toml: ") and "\n" not in str(err)
    else:
        assert len(plan.faults) == len(doc["fault"])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 3),
                          st.sampled_from(["", "=", "[", "]", "\"", "'", "\n", "-1", "1e400",
                                           "nan", "[[fault]]", "kind", "x", "\x00", "é"])),
                max_size=6))
def test_mutated_text_loads_or_is_one_input_error_line(edits):
    text = EXAMPLE.read_text()
    for at, cut, insert in edits:
        at %= len(text) + 1
        text = text[:at] + insert + text[at + cut:]
    try:
        FaultPlan.loads(text, "mutated.toml")
    except InputError as err:
        assert str(err).startswith("mutated.toml: ") and "\n" not in str(err)


@pytest.mark.parametrize("probability, burst", [(0.3, 8.0), (0.05, 3.0), (0.5, None),
                                                (0.6, 1.5)])
def test_burst_loss_has_the_asked_loss_rate_and_mean_burst(probability, burst):
    model = BurstLoss(probability, burst, random.Random(7))
    draws = [model.lost() for _ in range(200_000)]
    bursts, run = [], 0
    for lost in draws:
        if lost:
            run += 1
        elif run:
            bursts.append(run)
            run = 0
    mean_burst = burst if burst is not None else 1.0 / (1.0 - probability)
    assert sum(draws) / len(draws) == pytest.approx(probability, rel=0.05)
    assert sum(bursts) / len(bursts) == pytest.approx(mean_burst, rel=0.05)
    assert all(BurstLoss(1.0, None, random.Random(1)).lost() for _ in range(100))


def test_faults_are_refused_on_the_live_and_the_real_robot_and_checked_before_a_sweep(
        tmp_path, capsys):
    good, bad = tmp_path / "good.toml", tmp_path / "bad.toml"
    good.write_text(toml(VALID[5]))
    bad.write_text(toml({"kind": "meteor"}))
    config = tmp_path / "robot.toml"
    config.write_text("")
    capsys.readouterr()
    for argv in (["run", "--faults", str(good), "--live"],
                 ["run", "--faults", str(good), "--config", str(config)]):
        assert main([*argv, "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err
        assert "--faults is for the emulated rig" in err and err.count("\n") == 1
    assert main(["run", "--faults", str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert f"{bad}: fault[0]: unknown kind 'meteor'" in capsys.readouterr().err
    assert main(["sweep", "--seeds", "0..3", "--faults", str(bad)]) == 2
    assert f"{bad}: fault[0]" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_sweep_passes_the_fault_file_to_each_run_and_names_it(tmp_path, monkeypatch):
    from actimap.host.commands import run as run_command
    from actimap.tools import sweep
    from actimap.tools.emulators.world import DEFAULT_WORLD

    seen = []

    def simulate(args, world, say):
        seen.append(args.faults)
        return {"truth": {"correct": 1, "total": 5, "pieces": []}, "world_s": 1.0,
                "visits": {}}

    monkeypatch.setattr(run_command, "simulate", simulate)
    record = sweep._one_run((str(DEFAULT_WORLD), 4, 0.0, str(tmp_path / "my-faults.toml"),
                             str(tmp_path / "out")))
    assert seen == [str(tmp_path / "my-faults.toml")]
    assert record["faults"] == "my-faults.toml" and record["seed"] == 4


# ------------------------------------------------------------------------ simulated runs

def _run(out, faults_file=None):
    """A simulated run (seed 0, DURATION_S world s) into ``out``; its status document."""
    argv = ["run", "--duration", DURATION_S, "--out", str(out), "--quiet", "--no-advertise"]
    if faults_file is not None:
        argv += ["--faults", str(faults_file)]
    assert main(argv) == 0
    return json.loads((out / "status.json").read_text())


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """The fault-free run every faulted one is compared with."""
    return _run(tmp_path_factory.mktemp("base") / "out")


@pytest.fixture
def run(tmp_path):
    """A run with these faults."""
    def run(*faults):
        path = tmp_path / "faults.toml"
        path.write_text(toml(*faults))
        return _run(tmp_path / "out", path)
    return run


def test_radio_loss_loses_frames_in_bursts_on_its_node_only(base, run):
    status = run({"kind": "radio_loss", "node": 2, "probability": 0.4, "burst": 10, "t0": 5})
    radio, nodes = status["rig"]["radio"], status["xbee"]["nodes"]
    assert base["rig"]["radio"]["lost"] == base["rig"]["radio"]["burst_lost"] == 0
    assert radio["burst_lost"] > 20 and radio["lost"] == radio["burst_lost"]
    assert radio["sent"] > base["rig"]["radio"]["sent"]         # the firmware retried
    assert all(node["lost_batches"] == 0 for node in base["xbee"]["nodes"].values())
    assert nodes["2"]["lost_batches"] > 0
    assert nodes["1"]["lost_batches"] == nodes["3"]["lost_batches"] == 0
    assert status["rig"]["faults"]["applied"] == [{"kind": "radio_loss", "events": 1}]


def test_corrupt_flips_bytes_on_every_link_it_names(base, run):
    links = {"xbee": 100, "hokuyo": 200, "create": 20, "camera": 1000, "vn100": 20,
             "node_xbee": 20}
    status = run(*({"kind": "corrupt", "link": link, "bytes_per_s": rate, "t0": 3}
                   for link, rate in links.items()))
    for link in links:
        assert base["rig"]["links"][link]["bytes_corrupted"] == 0, link
        assert status["rig"]["links"][link]["bytes_corrupted"] > 0, link
    assert base["hokuyo"]["bad_blocks"] == 0 < status["hokuyo"]["bad_blocks"]
    coordinator = ("garbage_bytes", "bad_checksum", "bad_length")
    assert sum(base["xbee"][k] for k in coordinator) == 0
    assert sum(status["xbee"][k] for k in coordinator) > 0


def test_unplug_disconnects_each_device_and_its_driver_reconnects(base, run):
    devices = ("xbee", "hokuyo", "create", "camera")
    status = run(*({"kind": "unplug", "device": device, "t0": 4 + i, "t1": 7 + i}
                   for i, device in enumerate(devices)))
    for device in devices:
        assert (base[device]["disconnects"], base[device]["reconnects"]) == (0, 0), device
        assert (status[device]["disconnects"], status[device]["reconnects"]) == (1, 1), device
    for device in ("xbee", "create", "camera"):                # written into a pulled cable
        assert base["rig"]["links"][device]["bytes_dropped"] == 0
        assert status["rig"]["links"][device]["bytes_dropped"] > 0, device
    assert status["hokuyo"]["restarts"] == base["hokuyo"]["restarts"] + 1
    assert status["hokuyo"]["scans"] < base["hokuyo"]["scans"]
    assert [f["events"] for f in status["rig"]["faults"]["applied"]] == [2, 2, 2, 2]


def test_a_rebooted_node_restarts_and_is_heard_again(base, run):
    status = run({"kind": "reboot", "node": 3, "t0": 6, "off_s": 1})
    assert [n["restarts"] for n in base["xbee"]["nodes"].values()] == [0, 0, 0]
    assert [n["restarts"] for n in status["xbee"]["nodes"].values()] == [0, 0, 1]
    assert status["xbee"]["nodes"]["3"]["statuses"] == base["xbee"]["nodes"]["3"]["statuses"] + 1
    assert status["xbee"]["nodes"]["3"]["lost_batches"] == 0
    assert status["rig"]["nodes_alive"] == [True, True, True]
    assert status["rig"]["faults"]["applied"] == [{"kind": "reboot", "events": 2}]


def test_a_lost_node_is_never_heard_again_and_recognition_carries_on(base, run):
    status = run({"kind": "node_loss", "node": 2, "t0": 6})
    assert base["rig"]["nodes_alive"] == [True, True, True]
    assert status["rig"]["nodes_alive"] == [True, False, True]
    assert status["xbee"]["nodes"]["2"]["restarts"] == 0
    assert status["recognizer"]["nodes"]["thigh"] == "silent"
    assert status["recognizer"]["mode"] == "waist+hand"
    assert status["rig"]["faults"]["applied"] == [{"kind": "node_loss", "events": 1}]


def test_camera_drop_never_sends_the_dropped_frames(base, run):
    status = run({"kind": "camera_drop", "fraction": 0.5, "t0": 3})
    camera, before = status["rig"]["camera"], base["rig"]["camera"]
    assert before["frames_dropped"] == 0 and camera["frames_dropped"] > 10
    assert abs(camera["frames_served"] + camera["frames_dropped"] - before["frames_served"]) <= 1
    assert status["camera"]["frames"] == camera["frames_served"]
    assert status["counts"]["frames"] < base["counts"]["frames"] - 10


def test_pipeline_stalls_fill_the_inbox_which_drops_by_its_rules(base, run):
    status = run({"kind": "pipeline_stall", "seconds": 1, "every": 4, "t0": 3})
    assert (base["agent"]["stalls"], base["agent"]["stalled_s"]) == (0, 0.0)
    assert (status["agent"]["stalls"], status["agent"]["stalled_s"]) == (3, 3.0)  # 3, 7, 11 s
    assert all(n == 0 for n in base["inbox"]["dropped"].values())
    dropped = status["inbox"]["dropped"]
    assert dropped["scan"] > 0 and dropped["frame"] > 0
    assert dropped["imu"] == dropped["odometry"] == 0             # a second fits their queues
    assert status["create"]["watchdog_stops"] > base["create"]["watchdog_stops"]


ALL_KINDS = (
    {"kind": "radio_loss", "node": 1, "probability": 0.3, "burst": 5, "t0": 5},
    {"kind": "corrupt", "link": "hokuyo", "bytes_per_s": 200, "t0": 2},
    {"kind": "unplug", "device": "create", "t0": 6, "t1": 8},
    {"kind": "reboot", "node": 2, "t0": 7},
    {"kind": "camera_drop", "fraction": 0.3},
    {"kind": "pipeline_stall", "seconds": 0.8, "every": 3, "t0": 4},
)


def test_a_faulted_run_reproduces_byte_for_byte(tmp_path):
    """Once here, once in a fresh interpreter under another hash seed: the same bytes."""
    faults = tmp_path / "faults.toml"
    faults.write_text(toml(*ALL_KINDS))
    status = _run(tmp_path / "a", faults)
    proc = subprocess.run(
        [sys.executable, "-m", "actimap.host.cli", "run", "--duration", DURATION_S,
         "--out", str(tmp_path / "b"), "--quiet", "--no-advertise", "--faults", str(faults)],
        capture_output=True, text=True, timeout=300, check=False,
        env=dict(os.environ, PYTHONHASHSEED="4242"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert all(f["events"] > 0 for f in status["rig"]["faults"]["applied"])
    for name in OUTPUTS:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
