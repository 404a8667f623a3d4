"""Robot config files: the shipped example loads; typos are errors naming file and key."""

from pathlib import Path

import pytest

from actimap.host.config import load_config
from actimap.host.errors import InputError

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "robot.example.toml"


def test_no_file_is_the_emulated_rig():
    config = load_config(None)
    assert config.fully_emulated
    assert [(n.node_id, n.location) for n in config.nodes] == [(1, "waist"), (2, "thigh"),
                                                               (3, "hand")]


def test_shipped_example_loads():
    config = load_config(EXAMPLE)
    assert config.hokuyo.port == "/dev/ttyACM0"
    assert config.create.model == "create1" and config.create.baud == 57600
    assert not config.fully_emulated
    assert config.agent.id == "asccbot"


@pytest.mark.parametrize("text, needle", [
    ('[hokuyo]\nprot = "/dev/ttyACM0"\n', "unknown key 'prot' in [hokuyo]"),
    ('[laser]\nport = "x"\n', "unknown key 'laser'"),
    ('[xbee]\nnodes = [{node_id = 1, location = "knee"}]\n', "location must be one of"),
    ('[xbee]\nnodes = [{node_id = 1, location = "waist"}, {node_id = 1, location = "hand"}]\n',
     "appears twice"),
    ("[xbee\n", "not valid TOML"),
])
def test_bad_configs_name_the_file_and_item(tmp_path, text, needle):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        load_config(path)
    assert str(path) in str(err.value) and needle in str(err.value)
