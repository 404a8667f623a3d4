"""World files and robot configs built from their schema, then mutated (issue 19).

``test_hostile_inputs`` mutates one value of the shipped documents; here hypothesis first
builds documents of every shape the schema admits — any number of furniture pieces of any
type, scripts of any length, walls, start poses; configs with any subset of device tables
and nodes — then mutates them several places at once: a hostile value at any leaf, a key
dropped or added, a table where a list belongs, and, once written out, bytes flipped or cut
(non-UTF-8 text included).  Every outcome must be a loaded document or one InputError line,
within the time and memory bounds of ``test_hostile_inputs``.
"""

import json

from hypothesis import given, settings
from hypothesis import strategies as st

from actimap.host.config import load_config
from actimap.tools.emulators.world import World
from actimap.vocabulary import DAILY_ACTIVITIES, FURNITURE_TYPES, LOCATIONS
from test_hostile_inputs import FUZZ, HOSTILE_VALUES, _paths, _toml_document, bounded

#: A world check costs ~30 ms (its geometry); fewer examples than the one-value fuzz,
#: each mutating several places.
FUZZ_DOCS = settings(FUZZ, max_examples=60)

_metres = st.floats(0.2, 3.0)
_yaw = st.sampled_from([0, 90, -90, 180, 45.5])


@st.composite
def worlds(draw):
    """A world document as the schema describes it (DESIGN §4.2, docs/worlds.md)."""
    width, depth = draw(st.floats(3.0, 15.0)), draw(st.floats(3.0, 15.0))
    x, y = st.floats(0.3, width - 0.3), st.floats(0.3, depth - 0.3)
    furniture = [{"name": f"piece{i}", "type": draw(st.sampled_from(FURNITURE_TYPES)),
                  "x": draw(x), "y": draw(y), "yaw": draw(_yaw), "width": draw(_metres),
                  "depth": draw(_metres)}
                 for i in range(draw(st.integers(1, 6)))]
    script = [{"activity": draw(st.sampled_from(DAILY_ACTIVITIES)),
               "furniture": draw(st.one_of(st.integers(0, len(furniture) - 1),
                                           st.sampled_from([f["name"] for f in furniture]))),
               "duration_s": draw(st.floats(1.0, 120.0))}
              for _ in range(draw(st.integers(1, 5)))]
    walls = draw(st.lists(st.tuples(st.tuples(x, y), st.tuples(x, y)), max_size=3))
    return {"name": draw(st.text(max_size=30)),
            "room": {"width": width, "depth": depth,
                     "walls": [[list(a), list(b)] for a, b in walls]},
            "person": {"start": {"x": draw(x), "y": draw(y), "yaw": draw(_yaw)}},
            "robot": {"start": {"x": draw(x), "y": draw(y), "yaw": draw(_yaw)}},
            "furniture": furniture, "script": script}


_port = st.sampled_from(["/dev/ttyUSB0", "socket://127.0.0.1:10940", "loop://", "0"])


@st.composite
def configs(draw):
    """A robot config as docs/robot.example.toml and docs/limits.md describe it."""
    tables = {
        "agent": {"id": draw(st.from_regex(r"[a-z][a-z0-9_-]{0,20}", fullmatch=True)),
                  "status_port": draw(st.integers(0, 65535))},
        "follower": {"distance_m": draw(st.floats(0.3, 5.0))},
        "xbee": {"port": draw(_port), "baud": draw(st.sampled_from([9600, 57600, 115200])),
                 "nodes": [{"node_id": node_id, "location": draw(st.sampled_from(
                     LOCATIONS))} for node_id in draw(st.sets(st.integers(1, 254),
                                                                    min_size=1, max_size=4))]},
        "hokuyo": {"port": draw(_port)},
        "create": {"port": draw(_port), "model": draw(st.sampled_from(["create1", "create2"]))},
        "camera": {"port": draw(_port), "hfov_deg": draw(st.floats(1.0, 180.0)),
                   "width": draw(st.integers(16, 4096)), "height": draw(st.integers(16, 4096))},
    }
    # every device needs its port; the other tables may be left out
    chosen = draw(st.sets(st.sampled_from(["agent", "follower"]))) | {"xbee", "hokuyo",
                                                                      "create", "camera"}
    return {name: table for name, table in tables.items() if name in chosen}


def _mutations(draw, document):
    """``document`` changed at 1 to 4 places: a leaf to a hostile value, a key dropped or
    added, a table or list replaced by the other kind."""
    document = json.loads(json.dumps(document))
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(document)
        if not paths:
            return document
        path = draw(st.sampled_from(paths))
        parent = document
        for key in path[:-1]:
            parent = parent[key]
        change = draw(st.sampled_from(["value", "drop", "add", "swap"]))
        key = path[-1]
        if change == "value":
            parent[key] = draw(HOSTILE_VALUES)
        elif change == "drop":
            del parent[key]
        elif change == "add" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=12))] = draw(HOSTILE_VALUES)
        elif change == "swap":
            child = parent[key]
            parent[key] = ([child] if isinstance(child, dict) else
                           {"0": child} if isinstance(child, list) else {"value": child})
    return document


def _damaged_bytes(draw, text):
    """The document's bytes with a few bits flipped (non-UTF-8 on the way) and maybe cut."""
    raw = bytearray(text.encode("utf-8", "surrogatepass"))
    for _ in range(draw(st.integers(0, 3))):
        at = draw(st.integers(0, len(raw) - 1))
        raw[at] ^= 1 << draw(st.integers(0, 7))
    return bytes(raw[:draw(st.integers(0, len(raw)))])


@FUZZ_DOCS
@given(world=worlds(), data=st.data())
def test_fuzz_schema_built_worlds_mutated(world, data):
    bounded(lambda: World.from_dict(_mutations(data.draw, world), source="fuzz.toml"))


@FUZZ_DOCS
@given(world=worlds(), data=st.data())
def test_fuzz_schema_built_world_files_damaged(tmp_path, world, data):
    path = tmp_path / "world.toml"
    path.write_bytes(_damaged_bytes(data.draw, _toml_document(world)))
    bounded(lambda: World.load(path))


@FUZZ_DOCS
@given(config=configs(), data=st.data())
def test_fuzz_schema_built_configs_mutated_and_damaged(tmp_path, config, data):
    path = tmp_path / "robot.toml"
    document = _mutations(data.draw, config) if data.draw(st.booleans()) else config
    text = _toml_document(document)
    path.write_bytes(_damaged_bytes(data.draw, text) if data.draw(st.booleans())
                     else text.encode("utf-8", "surrogatepass"))
    bounded(lambda: load_config(path))


@FUZZ_DOCS
@given(config=configs())
def test_schema_built_configs_load(tmp_path, config):
    """The unmutated documents are valid: the fuzz starts from the schema, not from noise."""
    path = tmp_path / "robot.toml"
    path.write_text(_toml_document(config))
    load_config(path)
