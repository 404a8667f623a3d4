"""Hostile input files (issue 19): never a traceback, never a hang, never gigabytes.

World files, robot configs, recordings and laser logs, each first as the concrete cases
the black-box attack found (through ``actimap.host.cli.main``, in-process: the exit status
and one line on stderr), then fuzzed with hypothesis from valid documents — mutated values
of the wrong type, out of range, NaN/inf, huge; non-UTF-8 bytes; truncation and bit flips.
Every outcome is success or a clean InputError, within a time and memory bound.
"""

import base64
import json
import math
import struct
import time
import tomllib
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from actimap.host import cli
from actimap.host.config import load_config
from actimap.host.errors import InputError
from actimap.host.mapping import grid
from actimap.host.mapping.logs import write_actimap_log
from actimap.host.messages import LaserScan, Odometry, Tick
from actimap.host.recording import Recorder, Recording
from actimap.tools.emulators.world import DEFAULT_WORLD, World

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_CONFIG = ROOT / "docs" / "robot.example.toml"
MINES_LOG = ROOT.parent / "shared" / "data" / "exp1.dat"

FUZZ = settings(max_examples=250, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
#: Each mapping run is a SLAM pass: fewer of them.
FUZZ_MAP = settings(FUZZ, max_examples=80)
#: Per fuzzed input: the most it may take (s) and allocate (bytes, numpy included).
TIME_BOUND_S = 10.0
MEMORY_BOUND = 256 << 20


def cli_error(capsys, argv, status=2, verb=None):
    """Run the CLI in-process; assert the exit status and one stderr line, return it."""
    assert cli.main([str(a) for a in argv]) == status
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith(f"actimap {verb or argv[0]}:")]
    assert len(lines) == 1, err
    if verb in (None, "emulate", "run", "replay"):   # verbs that print nothing else here
        assert err.count("\n") == 1, err
    return lines[0]


def bounded(action):
    """``action()`` (returning or raising InputError) within the time and memory bounds."""
    tracemalloc.start()
    started = time.monotonic()
    try:
        action()
    except InputError as err:
        assert "\n" not in str(err)
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert time.monotonic() - started < TIME_BOUND_S
    assert peak < MEMORY_BOUND, f"{peak >> 20} MiB"


# -- world files ---------------------------------------------------------------------------

APARTMENT = DEFAULT_WORLD.read_text()


def _world_file(tmp_path, text, name="world.toml"):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


@pytest.mark.parametrize("edit, needle", [
    (("width = 8.0", "width = 1000.0"), "[room] width: must be > 0 and <= 50"),
    (("width = 8.0", "width = 1e300"), "[room] width"),
    (("width = 8.0", "width = nan"), "must be a finite number"),
    (("width = 8.0", "width = inf"), "must be a finite number"),
    (("width = 8.0", 'width = "8"'), "expected a number, got '8'"),
    (("width = 8.0", "width = " + "9" * 5000), "not valid TOML"),
    (("duration_s = 60", "duration_s = 1e7"), "script[0] duration_s: must be > 0 and <= 3600"),
    (("width = 2.0", "width = 1e300"), "furniture[0] 'bed' width"),
    (("yaw = 0 ", "yaw = 1e300 "), "furniture[0] 'bed' yaw"),
])
def test_world_values_out_of_their_limits_are_one_line(tmp_path, capsys, edit, needle):
    assert edit[0] in APARTMENT
    path = _world_file(tmp_path, APARTMENT.replace(edit[0], edit[1], 1))
    line = cli_error(capsys, ["emulate", "create", "--world", path])
    assert str(path) in line and needle in line


def test_world_files_that_are_not_text_or_not_files_are_one_line(tmp_path, capsys):
    cases = {_world_file(tmp_path, b"\xff\xfe[room]\n", "latin.toml"): "is not UTF-8",
             tmp_path: "it is a directory",
             _world_file(tmp_path, "a = " + "[" * 100_000 + "]" * 100_000, "deep.toml"):
                 "nested too deeply",
             _world_file(tmp_path, "x" * (2 << 20), "huge.toml"): "larger than 1024 KiB"}
    for path, needle in cases.items():
        line = cli_error(capsys, ["emulate", "create", "--world", path])
        assert str(path) in line and needle in line


def test_world_counts_and_total_duration_are_bounded():
    data = tomllib.loads(APARTMENT)
    step = data["script"][0]
    long_day = dict(data, script=[dict(step, duration_s=3600.0)] * 25)
    with pytest.raises(InputError, match=r"script: the steps last 90000 s"):
        World.from_dict(long_day)
    with pytest.raises(InputError, match=r"script: 51 entries, the most .* is 50"):
        World.from_dict(dict(data, script=[step] * 51))
    walls = [[[0.5, 0.5], [0.5, 0.6]]] * 201
    with pytest.raises(InputError, match=r"\[room\] walls: 201 entries"):
        World.from_dict(dict(data, room=dict(data["room"], walls=walls)))


def test_a_world_at_the_room_limit_loads_and_answers_in_bounded_memory():
    data = tomllib.loads(APARTMENT)
    data["room"] = {"width": 50.0, "depth": 50.0, "walls": data["room"]["walls"]}
    world = World.from_dict(data)
    cells = np.stack(np.meshgrid(np.arange(0.05, 50, 0.1), np.arange(0.05, 50, 0.1)), -1)
    bounded(lambda: world.clearance(cells, body="person"))


#: Values a hostile file (or a careless one) puts where another belongs.
HOSTILE_VALUES = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0, -1, 0.0, 10 ** 30,
                     True, "", "8", "\udcff", [], {}, [1, 2, 3], {"x": 1}]),
    st.integers(), st.floats(), st.text(max_size=20),
    st.lists(st.integers(), max_size=3))


def _paths(value, prefix=()):
    """Every (path, leaf) in a decoded TOML document: where a mutation can go."""
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, list):
        items = enumerate(value)
    else:
        return [prefix]
    found = [prefix] if prefix else []
    for key, child in items:
        found.extend(_paths(child, prefix + (key,)))
    return found


def _mutated(document, path, value):
    copy = json.loads(json.dumps(document))
    target = copy
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return copy


def _toml(value):
    """A TOML spelling of a decoded value (json strings are valid TOML basic strings)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") \
            if math.isinf(value) else repr(value)
    if isinstance(value, (int, str)):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + "}"


def _toml_document(document):
    lines = []
    for name, table in document.items():
        lines.append(f"{json.dumps(name)} = {_toml(table)}")
    return "\n".join(lines) + "\n"


WORLD_DOC = tomllib.loads(APARTMENT)
WORLD_PATHS = _paths(WORLD_DOC)


@FUZZ
@given(path=st.sampled_from(WORLD_PATHS), value=HOSTILE_VALUES)
def test_fuzz_world_documents_with_a_hostile_value(path, value):
    bounded(lambda: World.from_dict(_mutated(WORLD_DOC, path, value), source="fuzz.toml"))


@FUZZ
@given(data=st.data())
def test_fuzz_world_files_truncated_and_bit_flipped(tmp_path, data):
    raw = bytearray(APARTMENT.encode())
    for _ in range(data.draw(st.integers(1, 8))):
        at = data.draw(st.integers(0, len(raw) - 1))
        raw[at] ^= 1 << data.draw(st.integers(0, 7))
    raw = raw[:data.draw(st.integers(0, len(raw)))]
    path = _world_file(tmp_path, bytes(raw))
    bounded(lambda: World.load(path))


# -- robot configs -------------------------------------------------------------------------

@pytest.mark.parametrize("text, needle", [
    ("agent = 5\n", "agent must be a table"),
    ('[agent]\nstatus_port = "http"\n', "[agent] status_port: expected a whole number"),
    ("[hokuyo]\nport = 5\n", "[hokuyo] port: expected a port name or URL in quotes"),
    ("[camera]\nhfov_deg = 0\n", "[camera] hfov_deg: must be > 0"),
    ('[create]\nmodel = "roomba9000"\n', "[create] model: expected one of create1, create2"),
    ("[xbee]\nbaud = 0\n", "[xbee] baud: must be >= 300"),
    ("[follower]\ndistance_m = nan\n", "[follower] distance_m: must be a finite"),
    ("[camera]\nwidth = -640\n", "[camera] width: must be >= 16"),
    ("[agent]\nstatus_port = 70000\n", "[agent] status_port: must be >= 0 and <= 65535"),
    ('[agent]\nid = "my robot.local"\n', "[agent] id: expected 1-48 letters"),
    ("[xbee]\nnodes = 5\n", "[xbee] nodes: expected a list"),
])
def test_config_values_of_the_wrong_type_or_range_are_one_line(tmp_path, capsys, monkeypatch,
                                                              text, needle):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "robot.toml"
    path.write_text(text)
    line = cli_error(capsys, ["run", "--config", path, "--no-advertise", "--quiet"])
    assert str(path) in line and needle in line


def test_the_whole_config_is_checked_before_any_port(tmp_path, capsys, monkeypatch):
    """[xbee] names a port that cannot open; the bad [create] model is what is reported."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "robot.toml"
    path.write_text('[xbee]\nport = "/dev/nonexistent-xbee"\n[create]\nmodel = "roomba9000"\n'
                    'baud = true\nport = "/dev/nonexistent-create"\n[hokuyo]\nport = "/dev/x"\n'
                    '[camera]\nport = "0"\n')
    line = cli_error(capsys, ["run", "--config", path, "--no-advertise", "--quiet"])
    assert "[create] model" in line and "(and 1 more problem after it)" in line


def test_config_files_that_are_not_text_or_not_files_are_one_line(tmp_path, capsys,
                                                                 monkeypatch):
    monkeypatch.chdir(tmp_path)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b'[agent]\nid = "caf\xe9"\n')
    for path, needle in ((latin, "line 2: byte 0xe9 is not UTF-8"),
                         (tmp_path, "it is a directory")):
        line = cli_error(capsys, ["run", "--config", path, "--no-advertise", "--quiet"])
        assert str(path) in line and needle in line


CONFIG_DOC = tomllib.loads(EXAMPLE_CONFIG.read_text())
CONFIG_PATHS = _paths(CONFIG_DOC)


@FUZZ
@given(path=st.sampled_from(CONFIG_PATHS), value=HOSTILE_VALUES)
def test_fuzz_config_documents_with_a_hostile_value(tmp_path, path, value):
    target = tmp_path / "robot.toml"
    try:
        text = _toml_document(_mutated(CONFIG_DOC, path, value))
        target.write_bytes(text.encode("utf-8", "surrogateescape"))
    except UnicodeEncodeError:
        target.write_bytes(b"[agent]\nid = \"\xff\"\n")
    bounded(lambda: load_config(target))


@FUZZ
@given(data=st.data())
def test_fuzz_config_files_truncated_and_bit_flipped(tmp_path, data):
    raw = bytearray(EXAMPLE_CONFIG.read_bytes())
    for _ in range(data.draw(st.integers(1, 8))):
        raw[data.draw(st.integers(0, len(raw) - 1))] ^= 1 << data.draw(st.integers(0, 7))
    path = tmp_path / "robot.toml"
    path.write_bytes(bytes(raw[:data.draw(st.integers(0, len(raw)))]))
    bounded(lambda: load_config(path))


# -- recordings ----------------------------------------------------------------------------

def _scan(t):
    ranges = np.full(181, 2.0, np.float32)
    ranges[::7] = np.inf
    return LaserScan(t, -math.pi / 2, math.pi / 180, 1e-4, 0.1, 0.02, 5.6, ranges)


def _recording(path, seconds=3.0):
    with Recorder(path, {"world": "test"}) as recorder:
        for i in range(int(seconds * 10)):
            t = i / 10
            recorder.write(Odometry(t, 0.01 * i, 0.0, 0.0, v_mps=0.1))
            recorder.write(_scan(t + 0.01))
            recorder.write(Tick(t + 0.02))
    return path


def _append_line(path, record):
    with open(path, "a", encoding="utf-8") as handle:
        handle.write(json.dumps(record) + "\n")


def test_a_truncated_recording_replays_what_it_has_and_says_truncated(tmp_path, capsys):
    path = _recording(tmp_path / "session.jsonl")
    data = path.read_bytes()
    last = data.splitlines(keepends=True)[-1]
    path.write_bytes(data[: len(data) - len(last) // 2])      # the last of 90 messages torn
    assert cli.main(["replay", str(path), "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    assert f"replay: {path} is truncated" in captured.err
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert summary["truncated"] is True and summary["messages"] == 89


def test_outputs_where_no_folder_can_be_made_are_one_line(tmp_path, capsys):
    """/proc takes no new folder (ENOENT): a bag there, an export or a map written there
    were internal errors (FileNotFoundError); a file in the way was one too for export."""
    path = _recording(tmp_path / "session.jsonl", seconds=0.2)
    (tmp_path / "file").write_text("a file where a folder belongs\n")
    nowhere = "/proc/actimap-nowhere"
    assert "cannot record there (No such file or directory)" in cli_error(
        capsys, ["export", path, "--ros2", f"{nowhere}/x.mcap"])
    assert "cannot make the file" in cli_error(
        capsys, ["export", path, "--ros2", tmp_path / "file" / "x.mcap"])
    assert "cannot record there" in cli_error(
        capsys, ["run", "--record", f"{nowhere}/r.mcap", "--duration", "1", "--quiet",
                 "--no-advertise", "--out", tmp_path / "out"])
    assert cli.main(["map", str(path), "--out", nowhere]) == 1
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"actimap map: cannot write the map to {nowhere} (No such file or directory)")
    assert "exists and is not a folder" in cli_error(
        capsys, ["replay", path, "--out", tmp_path / "file"])


def test_a_replay_paced_slower_than_the_limit_is_one_line(tmp_path, capsys):
    """--speed 1e-300 asked to sleep past the end of time: OverflowError."""
    path = _recording(tmp_path / "session.jsonl", seconds=0.2)
    line = cli_error(capsys, ["replay", path, "--speed", "1e-300", "--out", tmp_path / "o"])
    assert "--speed must be a number from 0.01 (a world second in 100 s) up" in line


def test_damaged_recordings_are_one_line_naming_the_line(tmp_path, capsys):
    base = _recording(tmp_path / "base.jsonl", seconds=0.5)
    deep = tmp_path / "deep.jsonl"
    deep.write_bytes(base.read_bytes() + b"[" * 100_000 + b"]" * 100_000 + b"\n")
    latin = tmp_path / "latin.jsonl"
    latin.write_bytes(base.read_bytes() + b'{"type": "Tick", "t": 1.0, "x": "\xff"}\n')
    # A PNG header claiming 100 000 x 100 000 pixels: refused before anything is decoded.
    header = b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR" + struct.pack(">II", 10 ** 5, 10 ** 5)
    huge = tmp_path / "huge.jsonl"
    huge.write_bytes(base.read_bytes())
    _append_line(huge, {"type": "CameraFrame", "t": 1.0,
                        "image": {"png": base64.b64encode(header + b"\0" * 64).decode()}})
    wrong = tmp_path / "wrong.jsonl"
    wrong.write_bytes(base.read_bytes())
    _append_line(wrong, {"type": "Odometry", "t": 1.0, "x": "far", "y": 0.0, "yaw": 0.0})
    far = tmp_path / "far.jsonl"
    far.write_bytes(base.read_bytes())
    _append_line(far, {"type": "Odometry", "t": 0.55, "x": 1e12, "y": 0.0, "yaw": 0.0})
    for i in range(3):
        _append_line(far, json.loads(_scan_line(0.56 + i / 10)))
    shaped = {}
    for name, record in {
            "grey": {"type": "CameraFrame", "t": 1.0,
                     "image": {"nd": "|u1", "shape": [2, 2], "b64": "AAAAAA=="}},
            "rows": {"type": "LaserScan", "t": 1.0, "angle_min": 0.0, "angle_increment": 0.1,
                     "time_increment": 0.0, "scan_time": 0.1, "range_min": 0.0,
                     "range_max": 5.0, "ranges": {"nd": "<f4", "shape": [2, 1],
                                                  "b64": "AAAAQAAAAEA="}},
            "spin": {"type": "Odometry", "t": 1.0, "x": 0.0, "y": 0.0, "yaw": math.inf}}.items():
        shaped[name] = tmp_path / f"{name}.jsonl"
        shaped[name].write_bytes(base.read_bytes())
        _append_line(shaped[name], record)
    cases = {deep: "line 17 is damaged (nested too deeply)",
             shaped["grey"]: "line 17 is damaged (CameraFrame.image is uint8 of shape (2, 2), "
                             "not a colour image",
             shaped["rows"]: "line 17 is damaged (LaserScan.ranges has shape (2, 1), not one row)",
             shaped["spin"]: "line 17 is damaged (Odometry.yaw is not finite)",
             latin: "line 17: byte 0xff is not UTF-8",
             huge: "100000 x 100000 pixels is larger",
             wrong: "Odometry.x is not a float",
             far: "the map would grow",
             tmp_path: "it is a directory"}
    for path, needle in cases.items():
        line = cli_error(capsys, ["replay", path, "--out", tmp_path / "out"], verb="replay")
        assert str(path) in line and needle in line, line


def test_a_recording_whose_scans_never_return_replays_without_a_map(tmp_path, capsys):
    """Scans with no return (a laser in the open, or capped) leave a grid of no cells:
    writing its image was an internal error (cannot write empty image), in a replay and in
    a run's output writer alike."""
    path = tmp_path / "open.jsonl"
    with Recorder(path, {"world": "test"}) as recorder:
        for i in range(5):
            recorder.write(Odometry(i / 10, 0.0, 0.0, 0.0))
            recorder.write(LaserScan(i / 10 + 0.01, -math.pi / 2, math.pi / 180, 1e-4, 0.1,
                                     0.02, 5.6, np.full(181, np.inf, np.float32)))
    assert cli.main(["replay", str(path), "--out", str(tmp_path / "out")]) == 0
    assert "Traceback" not in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["semantic.json",
                                                                    "semantic.png"]


def _scan_line(t):
    from actimap.host.recording import encode_message

    return encode_message(_scan(t))


def test_recording_lines_are_read_no_further_than_the_limit(tmp_path, monkeypatch):
    from actimap.host import recording

    monkeypatch.setattr(recording, "MAX_LINE_BYTES", 1000)
    path = _recording(tmp_path / "session.jsonl", seconds=0.2)
    with pytest.raises(InputError, match="line 3 is longer than"):
        list(Recording(path))


RECORDING_BYTES = None


def _base_recording(tmp_path_factory):
    global RECORDING_BYTES
    if RECORDING_BYTES is None:
        folder = tmp_path_factory.mktemp("recording")
        RECORDING_BYTES = _recording(folder / "base.jsonl", seconds=1.0).read_bytes()
    return RECORDING_BYTES


@FUZZ
@given(data=st.data())
def test_fuzz_recordings_truncated_and_bit_flipped(tmp_path, tmp_path_factory, data):
    raw = bytearray(_base_recording(tmp_path_factory))
    for _ in range(data.draw(st.integers(0, 6))):
        raw[data.draw(st.integers(0, len(raw) - 1))] ^= 1 << data.draw(st.integers(0, 7))
    path = tmp_path / "fuzz.jsonl"
    path.write_bytes(bytes(raw[:data.draw(st.integers(0, len(raw)))]))
    bounded(lambda: list(Recording(path)))


# -- laser logs and `actimap map` ---------------------------------------------------------

def _mines_lines(count):
    if MINES_LOG.is_file():
        with open(MINES_LOG) as handle:
            return [next(handle) for _ in range(count)]
    # A stand-in with the format's shape: a 4 m circle of walls, the robot still.
    ranges = " ".join(["4000"] * 683)
    return [f"{i * 100000} 0 0 0 " + " ".join(["0"] * 20) + f" {ranges}\n" for i in range(count)]


def test_map_refuses_a_resolution_too_fine(tmp_path, capsys):
    log = tmp_path / "log.dat"
    log.write_text("".join(_mines_lines(3)))
    line = cli_error(capsys, ["map", log, "--resolution", "1e-4", "--out", tmp_path / "o"])
    assert "--resolution must be 0.01 to 1 metres a cell" in line


def test_map_of_an_encoder_jump_is_one_line_not_gigabytes(tmp_path, capsys):
    lines = _mines_lines(12)
    tokens = lines[8].split()
    tokens[2] = str(int(tokens[2]) + 10 ** 9)
    lines[8:] = [" ".join(tokens) + "\n"] + lines[9:]
    log = tmp_path / "jump.dat"
    log.write_text("".join(lines))
    started = time.monotonic()
    line = cli_error(capsys, ["map", log, "--out", tmp_path / "o"], verb="map")
    assert time.monotonic() - started < 30
    assert f"{log}: scan 9: the map would grow" in line and "odometry jumps" in line


def test_map_of_scans_with_no_returns_says_so(tmp_path, capsys):
    empty = []
    for line in _mines_lines(5):
        tokens = line.split()
        empty.append(" ".join(tokens[:24] + ["0"] * 683) + "\n")
    log = tmp_path / "empty.dat"
    log.write_text("".join(empty))
    line = cli_error(capsys, ["map", log, "--out", tmp_path / "o"], verb="map")
    assert "none of the 5 scans has a valid return" in line


def test_map_of_a_directory_or_a_huge_line_is_one_line(tmp_path, capsys):
    line = cli_error(capsys, ["map", tmp_path, "--out", tmp_path / "o"])
    assert "it is a directory" in line
    log = tmp_path / "huge.jsonl"
    log.write_text('{"type": "header", "version": 1}\n' + "[" * (2 << 20) + "\n")
    line = cli_error(capsys, ["map", log, "--out", tmp_path / "o"], verb="map")
    assert f"{log}:2: longer than" in line


def test_the_grid_refuses_to_grow_past_its_cell_limit():
    cells = grid.OccupancyGrid(0.05)
    cells.grow_to_include(0, 0, 10, 10)
    with pytest.raises(grid.MapTooLarge, match="more than the 10000000"):
        cells.grow_to_include(0, 0, 1e6, 10)
    with pytest.raises(grid.MapTooLarge, match="no finite position"):
        cells.grow_to_include(0, 0, math.nan, 10)
    assert cells.width * cells.height < grid.MAX_CELLS


@FUZZ_MAP
@given(data=st.data())
def test_fuzz_mines_logs_truncated_and_bit_flipped(tmp_path, capsys, data):
    raw = bytearray("".join(_mines_lines(10)).encode())
    for _ in range(data.draw(st.integers(1, 6))):
        raw[data.draw(st.integers(0, len(raw) - 1))] ^= 1 << data.draw(st.integers(0, 7))
    log = tmp_path / "fuzz.dat"
    log.write_bytes(bytes(raw[:data.draw(st.integers(1, len(raw)))]))
    started = time.monotonic()
    status = cli.main(["map", str(log), "--out", str(tmp_path / "o")])
    assert time.monotonic() - started < TIME_BOUND_S
    assert status in (0, 2) and "Traceback" not in capsys.readouterr().err


@FUZZ_MAP
@given(data=st.data())
def test_fuzz_actimap_logs_truncated_and_bit_flipped(tmp_path, capsys, data):
    path = tmp_path / "base.jsonl"
    messages = []
    for i in range(8):
        messages += [Odometry(i / 10, 0.02 * i, 0.0, 0.01 * i), _scan(i / 10 + 0.01)]
    write_actimap_log(path, messages)
    raw = bytearray(path.read_bytes())
    for _ in range(data.draw(st.integers(1, 6))):
        raw[data.draw(st.integers(0, len(raw) - 1))] ^= 1 << data.draw(st.integers(0, 7))
    path.write_bytes(bytes(raw[:data.draw(st.integers(1, len(raw)))]))
    started = time.monotonic()
    status = cli.main(["map", str(path), "--format", "actimap", "--out", str(tmp_path / "o")])
    assert time.monotonic() - started < TIME_BOUND_S
    assert status in (0, 2) and "Traceback" not in capsys.readouterr().err


# -- command-line flags --------------------------------------------------------------------

@pytest.mark.parametrize("flags, needle", [
    (["--speed", "inf"], "--speed must be a number from 0.01 (a world second in 100 s) up, "
                         "and finite, got inf"),
    (["--speed", "1e-300"], "--speed must be a number from 0.01"),   # OverflowError sleeping
    (["--status-port", "70000"], "--status-port must be 0-65535 (0: any free port), got 70000"),
    (["--duration", "inf"], "--duration must be a positive number of seconds, got inf"),
    (["--duration", "nan"], "--duration must be a positive number of seconds, got nan"),
    (["--out", "{file}"], "exists and is not a folder; name a folder for the outputs"),
    (["--out", "{file}/below/more"], "cannot make the folder ({file} is a file)"),
    (["--record", "{folder}"], "is a folder; name the file to write"),
    (["--record", "{file}/session.jsonl"], "cannot make the file ({file} is a file)"),
])
def test_run_flags_out_of_their_range_are_one_line(tmp_path, capsys, flags, needle):
    (tmp_path / "file").write_text("a file where a folder belongs\n")
    flags = [f.format(file=tmp_path / "file", folder=tmp_path) for f in flags]
    argv = ["run", "--out", tmp_path / "out", "--duration", "1", "--quiet",
            "--no-advertise", *flags]
    assert needle.format(file=tmp_path / "file") in cli_error(capsys, argv)
    assert not (tmp_path / "out").exists()             # bad input leaves nothing behind


@pytest.mark.parametrize("flags, needle", [
    (["--speed", "inf"], "--speed must be > 0 and finite, got inf"),
    (["--speed", "nan"], "--speed must be > 0 and finite, got nan"),
    (["--duration", "nan"], "--duration must be > 0 and finite, got nan"),
])
def test_emulate_flags_out_of_their_range_are_one_line(capsys, flags, needle):
    assert needle in cli_error(capsys, ["emulate", "xbee", *flags])


@pytest.mark.parametrize("flags, needle", [
    (["--timeout", "nan"], "--timeout must be > 0 and <= 600 s, got nan"),
    (["--interface", "notanaddress"], "--interface 'notanaddress' is not an IP address"),
    (["--timeout", "0.1", "--interface", "203.0.113.7"], "cannot browse on 203.0.113.7 (No "
                                                         "such device)"),
])
def test_discover_flags_out_of_their_range_are_one_line(capsys, flags, needle):
    assert needle in cli_error(capsys, ["discover", *flags])


def test_a_camera_that_cannot_be_opened_is_one_line_without_opencvs_warnings(capfd):
    """OpenCV wrote its own two warnings straight onto the terminal beside our line."""
    assert cli.main(["probe", "camera", "99"]) == 1
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and err.startswith("actimap probe: camera: cannot open 99")


@pytest.mark.parametrize("flags, needle", [
    (["--capacity-mah", "nan"], "capacity, heartbeat and inactivity must be positive, finite"),
    (["--heartbeat-s", "inf"], "capacity, heartbeat and inactivity must be positive, finite"),
    (["--fidget-s", "-5"], "--fidget-s must be > 0 s (inf: never), got -5.0"),   # hung
    (["--fidget-s", "nan"], "--fidget-s must be > 0 s (inf: never), got nan"),
])
def test_power_flags_out_of_their_range_are_one_line(capsys, flags, needle):
    assert needle in cli_error(capsys, ["power", "--analytic", *flags])


def test_a_power_trace_that_is_not_text_or_not_a_file_is_one_line(tmp_path, capsys):
    trace = tmp_path / "trace.csv"
    trace.write_bytes(b"walking,60\n\xff\xfe,1\n")
    assert cli_error(capsys, ["power", "--trace", trace]).endswith(
        "line 2: byte 0xff is not UTF-8 text; save the trace as UTF-8")
    assert "(it is a directory)" in cli_error(capsys, ["power", "--trace", tmp_path])


@pytest.mark.parametrize("flags", [["--trials", "1000000000000"], ["--visits", "1000"]])
def test_paper_simulations_larger_than_their_limit_are_refused(capsys, flags):
    with pytest.raises(SystemExit) as stop:
        cli.main(["paper", "table5", *flags])
    assert stop.value.code == 2
    assert "is not a whole number from 1 to" in capsys.readouterr().err


def test_status_endpoints_that_cannot_be_served_are_one_line(tmp_path):
    from actimap.host.status_server import StatusServer

    with pytest.raises(InputError, match=r"port 70000 is not 0-65535"):
        StatusServer(dict, str(tmp_path), port=70000)
    with pytest.raises(InputError, match=r"cannot listen on 203\.0\.113\.7:0 \(Cannot "
                                         r"assign requested address\); choose another --bind"):
        StatusServer(dict, str(tmp_path), host="203.0.113.7", allow_remote=True)
    with StatusServer(dict, str(tmp_path)) as taken:
        with pytest.raises(InputError, match=r"Address already in use"):
            StatusServer(dict, str(tmp_path), port=taken.address[1])


# -- the CLI's last resort -----------------------------------------------------------------

def test_an_unexpected_error_is_one_line_with_the_traceback_saved(tmp_path, capsys,
                                                                 monkeypatch):
    from actimap.host.commands import replay

    monkeypatch.setenv("ACTIMAP_CRASH_DIR", str(tmp_path))

    def defect(args):
        raise ZeroDivisionError("division by zero\nsecond line")

    monkeypatch.setattr(replay, "run", defect)
    line = cli_error(capsys, ["replay", "x.jsonl"], status=1)
    assert "internal error (ZeroDivisionError: division by zero second line)" in line
    assert "please report" in line
    saved = Path(line.rsplit(" ", 1)[-1])
    assert saved.parent == tmp_path
    text = saved.read_text()
    assert "Traceback" in text and "ZeroDivisionError" in text and "x.jsonl" in text


def test_crash_reports_go_to_the_state_folder_else_the_temp_folder(tmp_path, capsys,
                                                                   monkeypatch):
    """They went to /tmp, where nobody looks and the suite left dozens."""
    from actimap.host.commands import replay

    def defect(args):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(replay, "run", defect)
    monkeypatch.delenv("ACTIMAP_CRASH_DIR")
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    line = cli_error(capsys, ["replay", "x.jsonl"], status=1)
    assert Path(line.rsplit(" ", 1)[-1]).parent == tmp_path / "state" / "actimap" / "crashes"
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "in-the-way"))
    (tmp_path / "in-the-way").write_text("a file where the folder would go")
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    line = cli_error(capsys, ["replay", "x.jsonl"], status=1)
    assert Path(line.rsplit(" ", 1)[-1]).parent == tmp_path / "tmp"


def test_a_defect_in_a_thread_is_one_line_with_the_traceback_saved(tmp_path, capsys,
                                                                  monkeypatch):
    import threading

    from actimap.host.commands import replay

    monkeypatch.setenv("ACTIMAP_CRASH_DIR", str(tmp_path))

    def run_with_a_failing_thread(args):
        def reader():
            raise KeyError("no such field")
        thread = threading.Thread(target=reader, name="create-driver")
        thread.start()
        thread.join()
        return 0

    monkeypatch.setattr(replay, "run", run_with_a_failing_thread)
    hook = threading.excepthook
    line = cli_error(capsys, ["replay", "x.jsonl"], status=0)
    assert threading.excepthook is hook                # put back after the verb
    assert "internal error in thread create-driver (KeyError: 'no such field')" in line
    saved = Path(line.rsplit(" ", 1)[-1])
    assert saved.parent == tmp_path and "KeyError" in saved.read_text()
