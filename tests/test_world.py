"""The world file format, its checks, and the geometry the laser and the robot rely on."""

import copy
import math
import tomllib

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from actimap.host.errors import InputError
from actimap.tools.emulators.world import WORLDS_DIR, World
from actimap.vocabulary import DAILY_ACTIVITIES, FURNITURE_TYPES

SHIPPED = sorted(WORLDS_DIR.glob("*.toml"))

BASE = {
    "name": "test room",
    "room": {"width": 4.0, "depth": 3.0, "walls": [[[2.0, 0.0], [2.0, 1.0]]]},
    "person": {"start": {"x": 1.0, "y": 2.0, "yaw": 0}},
    "robot": {"start": {"x": 3.0, "y": 2.0, "yaw": 90}},
    "furniture": [
        {"name": "fridge", "type": "refrigerator", "x": 3.65, "y": 0.35, "yaw": 90,
         "width": 0.7, "depth": 0.7},
        {"type": "table", "x": 1.0, "y": 0.6, "yaw": 90, "width": 1.2, "depth": 0.8},
    ],
    "script": [
        {"activity": "opening_fridge", "furniture": "fridge", "duration_s": 10},
        {"activity": "eating", "furniture": 1, "duration_s": 20},
    ],
}


def world_with(change):
    data = copy.deepcopy(BASE)
    change(data)
    return World.from_dict(data, source="room.toml")


def test_shipped_worlds_load_and_use_the_canonical_vocabulary():
    names = {path.stem for path in SHIPPED}
    assert {"apartment", "experiment1", "experiment2"} <= names
    for path in SHIPPED:
        world = World.load(path)
        assert world.source == str(path)
        assert all(item.type in FURNITURE_TYPES for item in world.furniture)
        assert all(step.activity in DAILY_ACTIVITIES for step in world.script)


def test_default_world_is_the_papers_apartment_and_script():
    world = World.default()
    types = [item.type for item in world.furniture]
    assert types == ["bed", "bath_sink", "refrigerator", "table", "sofa"]
    # a1(f1) -> a2(f2) -> a3(f3) -> a4(f4) -> a5(f5) -> a3(f3) -> a5(f5)
    order = [(step.activity, types[step.furniture_index]) for step in world.script]
    a = {"bed": "lying", "bath_sink": "using_sink", "refrigerator": "opening_fridge",
         "table": "eating", "sofa": "sitting_on_sofa"}
    expected_f = ["bed", "bath_sink", "refrigerator", "table", "sofa", "refrigerator", "sofa"]
    assert order == [(a[f], f) for f in expected_f]


def test_experiment_worlds_follow_section_6_3():
    one = World.load(WORLDS_DIR / "experiment1.toml")
    assert sorted(item.type for item in one.furniture) == ["bed", "chair", "chair", "shelf"]
    visits = [one.furniture[s.furniture_index].name for s in one.script]
    assert visits[1] == visits[4]                       # "Chair -> returned"
    assert visits[2] == visits[5]                       # "Shelf -> returned"
    two = World.load(WORLDS_DIR / "experiment2.toml")
    assert sorted(item.type for item in two.furniture) == sorted(
        ["table", "bed", "kitchen_counter", "shelf", "chair", "desk"])
    assert sorted(s.activity for s in two.script) == sorted(
        ["eating", "lying", "cooking", "reading", "sitting_on_chair", "using_computer"])


def test_file_angles_are_degrees_and_names_default_to_the_type():
    world = World.from_dict(BASE)
    assert world.furniture[0].yaw == pytest.approx(math.pi / 2)
    assert world.robot_start[2] == pytest.approx(math.pi / 2)
    assert world.furniture[1].name == "table"
    assert world.script[0].furniture_index == 0 and world.script[1].furniture_index == 1
    assert len(world.walls) == 5                        # outline + one interior wall


def test_flush_contact_with_walls_and_furniture_is_allowed():
    def flush(data):
        # a shelf standing against the fridge's side and the room's south wall
        data["furniture"].append({"type": "shelf", "x": 3.1, "y": 0.2, "yaw": 90,
                                  "width": 0.4, "depth": 0.4})
    world = world_with(flush)
    assert len(world.furniture) == 3


def _set(path, value):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return change


def _delete(path):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]
    return change


def _append_furniture(**item):
    return lambda data: data["furniture"].append(item)


BAD = {
    "unknown top key": (_set(["colour"], "red"), "top level", "unknown key 'colour'"),
    "unknown room key": (_set(["room", "height"], 2.5), "[room]", "unknown key 'height'"),
    "unknown furniture key": (_set(["furniture", 0, "colour"], "white"), "furniture[0]",
                              "unknown key 'colour'"),
    "unknown script key": (_set(["script", 0, "mood"], "happy"), "script[0]", "unknown key"),
    "unknown start key": (_set(["robot", "start", "z"], 1.0), "[robot] start", "unknown key"),
    "missing furniture key": (_delete(["furniture", 1, "depth"]), "furniture[1]",
                              "missing key 'depth'"),
    "unknown furniture type": (_set(["furniture", 1, "type"], "piano"), "furniture[1]",
                               "unknown furniture type 'piano'"),
    "furniture through a wall": (_append_furniture(name="bench", type="bed", x=2.0, y=0.5,
                                                   yaw=0, width=0.6, depth=1.0),
                                 "furniture[2] 'bench'", "goes through wall"),
    "furniture outside the room": (_set(["furniture", 1, "x"], 0.2), "furniture[1] 'table'",
                                   "outside"),
    "overlapping furniture": (_append_furniture(name="sofa", type="sofa", x=1.0, y=1.1,
                                                width=1.5, depth=0.8),
                              "furniture[2] 'sofa'", "overlaps furniture 'table'"),
    "duplicate name": (_append_furniture(name="fridge", type="chair", x=3.0, y=2.5,
                                         width=0.4, depth=0.4),
                       "furniture[2] 'fridge'", "name used twice"),
    "script names missing furniture": (_set(["script", 0, "furniture"], "freezer"),
                                       "script[0]", "furniture 'freezer' does not exist"),
    "script index out of range": (_set(["script", 1, "furniture"], 5), "script[1]",
                                  "furniture index 5 does not exist"),
    "activity not in the vocabulary": (_set(["script", 1, "activity"], "dancing"),
                                       "script[1]", "unknown activity 'dancing'"),
    "negative duration": (_set(["script", 1, "duration_s"], -3), "script[1] duration_s",
                          "must be > 0"),
    "non-numeric coordinate": (_set(["furniture", 0, "x"], "left"), "furniture[0] 'fridge' x",
                               "expected a number"),
    "wall outside the room": (_set(["room", "walls"], [[[0.0, 1.0], [5.0, 1.0]]]),
                              "[room] walls[0]", "outside"),
    "start inside furniture": (_set(["person", "start"], {"x": 1.0, "y": 0.6}),
                               "[person] start", "inside"),
    "empty script": (_set(["script"], []), "script", "at least one"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_invalid_world_names_file_and_item(case):
    change, item, problem = BAD[case]
    with pytest.raises(InputError) as err:
        world_with(change)
    message = str(err.value)
    assert message.startswith("room.toml: ")
    assert item in message and problem in message
    assert err.value.exit_status == 2


def test_bad_toml_and_missing_file_are_input_errors(tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text("[room\nwidth = 3\n")
    with pytest.raises(InputError, match="broken.toml: not valid TOML"):
        World.load(broken)
    with pytest.raises(InputError, match="nowhere.toml: cannot read world file"):
        World.load(tmp_path / "nowhere.toml")


def test_world_file_round_trip(tmp_path):
    text = (WORLDS_DIR / "apartment.toml").read_text()
    path = tmp_path / "copy.toml"
    path.write_text(text)
    assert World.load(path).furniture == World.default().furniture
    assert tomllib.loads(text)["room"]["width"] == World.default().width


# ------------------------------------------------------------------ geometry

def box_world():
    """A 4 x 3 m room with one 1 x 0.5 m shelf (solid) and one table (legs only)."""
    return World.from_dict({
        "room": {"width": 4.0, "depth": 3.0},
        "furniture": [
            {"type": "shelf", "x": 3.0, "y": 1.5, "yaw": 0, "width": 1.0, "depth": 0.5},
            {"type": "table", "x": 1.0, "y": 2.4, "yaw": 0, "width": 1.0, "depth": 1.0},
        ],
        "script": [{"activity": "reading", "furniture": 0, "duration_s": 5}],
        "person": {"start": {"x": 1.0, "y": 0.5}}, "robot": {"start": {"x": 1.0, "y": 1.0}},
    })


def test_raycast_from_a_known_pose_equals_hand_geometry():
    world = box_world()
    # From (1, 1): east hits the shelf's west face at x = 2.75; south the wall at y = 0;
    # west the wall at x = 0; north-east at 45 deg reaches the shelf corner region.
    angles = np.radians([0, -90, 180])
    assert world.raycast(1.0, 1.0, angles, 5.6) == pytest.approx([1.75, 1.0, 1.0], abs=1e-9)
    # The shelf's front face (x = 3.25) from (3.8, 1.5) looking west.
    assert world.raycast(3.8, 1.5, [math.pi], 5.6)[0] == pytest.approx(0.55, abs=1e-9)
    # Out of range -> inf.
    assert world.raycast(1.0, 1.0, [0.0], 1.0)[0] == math.inf
    # A diagonal to the room's south-west corner.
    assert world.raycast(1.0, 1.0, [math.radians(-135)], 5.6)[0] == pytest.approx(math.sqrt(2))


def test_laser_sees_table_legs_not_the_table_top():
    world = box_world()
    # The table spans x 0.5..1.5, y 1.9..2.9; its legs are 4 cm squares 3 cm inside the
    # corners.  Straight up the middle passes under the top to the north wall.
    assert world.raycast(1.0, 1.0, [math.pi / 2], 5.6)[0] == pytest.approx(2.0)
    # Up through the south-west leg column (x = 0.55): stops at the leg's south face.
    assert world.raycast(0.55, 1.0, [math.pi / 2], 5.6)[0] == pytest.approx(1.93 - 1.0)
    # A walking person meets the whole footprint; the robot only the legs.
    assert world.occupied(1.0, 2.4, 0.1, body="person")
    assert not world.occupied(1.0, 2.4, 0.1, body="robot")


def test_raycast_meets_circles():
    world = box_world()
    ranges = world.raycast(1.0, 1.0, [0.0, math.pi / 2], 5.6, circles=[(2.0, 1.0, 0.1)])
    assert ranges == pytest.approx([0.9, 2.0])


@settings(max_examples=60, deadline=None)
@given(st.floats(0.1, 3.9), st.floats(0.1, 2.9), st.floats(-math.pi, math.pi))
def test_raycast_in_an_empty_room_matches_the_rectangle(x, y, angle):
    world = World.from_dict({"room": {"width": 4.0, "depth": 3.0},
                             "furniture": [{"type": "chair", "x": 3.7, "y": 2.7,
                                            "width": 0.01, "depth": 0.01}],
                             "script": [{"activity": "sitting_on_chair", "furniture": 0,
                                         "duration_s": 1}]})
    c, s = math.cos(angle), math.sin(angle)
    candidates = []
    for wall, d in ((4.0 - x, c), (-x, c)):
        if d and wall / d > 0:
            candidates.append(wall / d)
    for wall, d in ((3.0 - y, s), (-y, s)):
        if d and wall / d > 0:
            candidates.append(wall / d)
    expected = min(candidates)
    # The script needs a piece of furniture; rays passing near it (a chair's 4 cm legs, out
    # to 0.065 m each way from its centre) or starting among its legs meet it, so they are
    # not rays of an empty room.
    px, py = 3.7 - x, 2.7 - y
    along = px * c + py * s
    assume(math.hypot(px, py) > 0.1 and (along < 0 or abs(px * s - py * c) > 0.1))
    assert world.raycast(x, y, [angle], 10.0)[0] == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_clearance_and_nearest_point():
    world = box_world()
    dist, point = world.nearest((2.5, 1.5))
    assert dist == pytest.approx(0.25)                  # to the shelf's west face x = 2.75
    assert tuple(point) == pytest.approx((2.75, 1.5))
    assert world.clearance((3.0, 1.5)) == 0.0           # inside the shelf
    assert world.clearance((-1.0, 1.0)) == 0.0          # outside the room
    assert world.occupied(0.1, 1.0, 0.17) and not world.occupied(1.0, 1.0, 0.17)
