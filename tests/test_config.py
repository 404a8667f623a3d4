"""Robot config files: the shipped example loads; typos are errors naming file and key."""

import dataclasses
import re
from pathlib import Path

import pytest

from actimap.host import tuning
from actimap.host.config import load_config
from actimap.host.control.follower import FollowerConfig
from actimap.host.errors import InputError
from actimap.host.mapping.semantic import SemanticConfig
from actimap.host.mapping.slam import SlamConfig
from actimap.host.perception.person_tracker import TrackerConfig
from actimap.host.recognition.recognizer import RecognitionConfig

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "robot.example.toml"
STAGES = {"slam": SlamConfig, "follower": FollowerConfig, "tracker": TrackerConfig,
          "recognition": RecognitionConfig, "semantic": SemanticConfig}


PORTS = ('[xbee]\nport = "/dev/ttyUSB0"\n[hokuyo]\nport = "/dev/ttyACM0"\n'
         '[create]\nport = "/dev/ttyUSB1"\n[camera]\nport = "0"\n')


def test_ports_alone_give_the_default_nodes_and_stage_tuning(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(PORTS)
    config = load_config(path)
    assert [(n.node_id, n.location) for n in config.nodes] == [(1, "waist"), (2, "thigh"),
                                                               (3, "hand")]
    assert (config.slam, config.follower, config.tracker, config.recognition,
            config.semantic) == (SlamConfig(), FollowerConfig(), TrackerConfig(),
                                 RecognitionConfig(), SemanticConfig())


def test_shipped_example_loads():
    config = load_config(EXAMPLE)
    assert config.hokuyo.port == "/dev/ttyACM0"
    assert config.create.model == "create1" and config.create.baud == 57600
    assert config.camera.port == "0"
    assert config.agent.id == "asccbot"


def test_the_example_documents_every_stage_key_at_its_default(tmp_path):
    """Each stage table of the example lists every field of the stage's config, commented
    out at its default with a unit and its limits: uncommented, it loads as the defaults
    (to the 6 digits shown), and every number shown as a limit is the field's."""
    text = EXAMPLE.read_text()
    shown = re.compile(r"^# (\w+) = (.*?)\s+# .*\[(.*)\]$|^# (\w+) = (true|false)\s+# ")
    table, keys = None, {}
    for line in text.splitlines():
        if line.startswith("["):
            table = line.strip("[]")
        elif table in STAGES and (match := shown.match(line)):
            name = match.group(1) or match.group(4)
            keys.setdefault(table, []).append(name)
            limits = match.group(3)
            spec = {f.name: f for f in dataclasses.fields(STAGES[table])}[name]
            if limits and tuning.RANGE in spec.metadata:
                low, high = (float(v) for v in limits.split(".."))
                assert (low, high) == pytest.approx(spec.metadata[tuning.RANGE], rel=1e-5)
    for table, cls in STAGES.items():
        assert keys[table] == [f.name for f in dataclasses.fields(cls)], table
    path = tmp_path / "robot.toml"
    path.write_text(re.sub(r"^# (\w+ = )", r"\1", text, flags=re.M))
    config = load_config(path)
    for table, cls in STAGES.items():
        loaded = dataclasses.astuple(getattr(config, table))
        for got, want in zip(loaded, dataclasses.astuple(cls()), strict=True):
            if isinstance(want, str | bool):
                assert got == want, table
            else:
                assert got == pytest.approx(want, rel=1e-5), table


def test_a_stage_table_sets_its_stage(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(PORTS + "[follower]\ndistance_m = 1.5\nrequire_scan = false\n"
                    "[slam]\ntruncation_m = [0.4, 0.2, 0.1]\nlaser_pose = [0.1, 0, 0]\n"
                    "iterations_per_stage = 6\n[semantic]\nevidence = \"hard\"\n")
    config = load_config(path)
    assert config.follower == FollowerConfig(distance_m=1.5, require_scan=False)
    assert config.slam.truncation_m == (0.4, 0.2, 0.1)
    assert config.slam.laser_pose == (0.1, 0.0, 0.0)
    assert config.slam.iterations_per_stage == 6
    assert config.semantic.evidence == "hard"


@pytest.mark.parametrize("text, needle", [
    ('[hokuyo]\nprot = "/dev/ttyACM0"\n', "unknown key 'prot' in [hokuyo]"),
    ('[laser]\nport = "x"\n', "unknown key 'laser'"),
    ('[xbee]\nnodes = [{node_id = 1, location = "knee"}]\n', "location must be one of"),
    ('[xbee]\nnodes = [{node_id = 1, location = "waist"}, {node_id = 1, location = "hand"}]\n',
     "appears twice"),
    ("[xbee\n", "not valid TOML"),
    ('[xbee]\nbaud = 115200\n', "[xbee] port: missing; give the device's port"),
    ("", "[xbee] port: missing"),
    ("[agent]\nfollow_distance_m = 1.0\n", "[agent] follow_distance_m: moved to [follower] "
                                           "distance_m"),
    ("[follower]\ndistance_m = 50\n", "[follower] distance_m: must be >= 0.3 and <= 5"),
    ("[follower]\nrequire_scan = 1\n", "[follower] require_scan: expected true or false"),
    ("[follower]\npress_on_times = 1.5\n", "[follower] press_on_times: expected a whole number"),
    ("[follower]\ndistanse_m = 1.0\n", "unknown key 'distanse_m' in [follower]"),
    ('[tracker]\nreset_chi2 = "40"\n', "[tracker] reset_chi2: expected a number"),
    ("[slam]\nlaser_pose = [0.1, 0.0]\n", "[slam] laser_pose: expected a list of 3 numbers"),
    ("[slam]\ntruncation_m = []\n", "[slam] truncation_m: expected a list of one or more"),
    ("[recognition]\nwindow_s = inf\n", "[recognition] window_s: must be a finite number"),
    ('[semantic]\nevidence = "fuzzy"\n', "[semantic] evidence: expected one of soft, hard"),
])
def test_bad_configs_name_the_file_and_item(tmp_path, text, needle):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        load_config(path)
    assert str(path) in str(err.value) and needle in str(err.value)
