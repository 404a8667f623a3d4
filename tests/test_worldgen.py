"""Generated homes (actimap/tools/worldgen.py, docs/worlds.md): every file loads, every
piece is reachable, pieces stand where homes have them, the same seed gives the same bytes,
and a generated home runs closed-loop."""

from collections import Counter

import numpy as np
import pytest

from actimap.host.cli import main
from actimap.tools import worldgen
from actimap.tools.emulators.world import World
from actimap.vocabulary import FURNITURE_TYPES

SEEDS = range(20)
ROOMS = (2, 3, 4)
AGAINST_WALL = {"bed", "sofa", "refrigerator", "kitchen_counter", "bath_sink", "shelf", "desk"}


@pytest.fixture(scope="module")
def homes():
    """(seed, rooms) -> GeneratedHome, generated once for the module (the generator plans
    the person's day on each: that is most of the time)."""
    return {(s, r): worldgen.generate(s, r) for s in SEEDS for r in ROOMS}


def _segment_distance(points, a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip(((points - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.hypot(*(points - (a + t[:, None] * ab)).T)


def _edge_points(item, n=20):
    corners = item.corners()
    return np.concatenate([np.linspace(corners[i], corners[(i + 1) % 4], n) for i in range(4)])


def test_every_home_loads_and_every_piece_is_reached(homes):
    for (seed, rooms), home in homes.items():
        world = World.loads(home.text, source=f"seed {seed} rooms {rooms}")
        assert (world.furniture, world.script, world.walls) == (
            home.world.furniture, home.world.script, home.world.walls)
        visited = Counter(step.furniture_index for step in world.script)
        assert set(visited) == set(range(len(world.furniture)))
        assert all(1 <= n <= 3 for n in visited.values())
        assert len(world.script) <= 50
        assert all(20 <= step.duration_s <= 60 for step in world.script)
        assert all(a.furniture_index != b.furniture_index
                   for a, b in zip(world.script, world.script[1:]))
        # the person's planner walked to every front (it raises InputError otherwise)
        reached = {truth.furniture_index for truth in home.person.steps}
        assert reached == set(range(len(world.furniture)))


def test_all_nine_types_from_three_rooms(homes):
    for (seed, rooms), home in homes.items():
        types = {item.type for item in home.world.furniture}
        if rooms >= 3:
            assert types == set(FURNITURE_TYPES), (seed, rooms)
        else:
            assert types == set(FURNITURE_TYPES) - {"bath_sink"}, (seed, rooms)


def test_pieces_stand_where_homes_have_them(homes):
    for home in homes.values():
        world = home.world
        for item in world.furniture:
            edge = _edge_points(item)
            if item.type in AGAINST_WALL:
                # its back edge lies on the walls (a wall may end, a door-side wall
                # begin, behind it)
                back = np.linspace(*item.corners()[2:], 9)
                near = np.min([_segment_distance(back, a, b) for a, b in world.walls], axis=0)
                assert (near <= 0.05).all(), item
            elif item.type == "table":
                nearest = min(_segment_distance(edge, a, b).min() for a, b in world.walls)
                assert nearest >= worldgen.TABLE_WALL_M - 1e-6, item
            else:   # a chair faces a table or desk end, close by
                hosts = [h for h in world.furniture if h.type in ("table", "desk")]
                ahead = item.front_point(0.5)
                assert any(h.contains(np.array([ahead]), margin_m=0.3)[0]
                           for h in hosts), item


def test_same_seed_same_bytes_and_seeds_differ(homes):
    assert worldgen.generate(7, 3).text == homes[(7, 3)].text
    assert homes[(7, 3)].text != homes[(8, 3)].text


def _pairs(world):
    return [(world.furniture[s.furniture_index].type, s.activity) for s in world.script]


def test_habits_draw_each_visit_from_their_population(homes):
    assert all(set(table) == set(FURNITURE_TYPES) for table in worldgen.HABITS.values())
    for home in homes.values():
        assert all(worldgen.HABITS["default"][kind] == {activity: 1.0}
                   for kind, activity in _pairs(home.world))
    for habits, kind, changed in (("reading_in_bed", "bed", "reading"),
                                  ("lying_on_sofa", "sofa", "lying")):
        pairs = _pairs(worldgen.generate(0, 2, habits).world)
        assert all(activity in worldgen.HABITS[habits][k] for k, activity in pairs)
        assert (kind, changed) in pairs
        assert all(activity == next(iter(worldgen.HABITS["default"][k]))
                   for k, activity in pairs if k != kind)


def test_the_relaxed_population_borrows_on_four_types_at_once():
    """The fleet's learning homes (docs/fleet.md): every visit drawn from the population,
    and each borrowed pair done somewhere in a few homes."""
    population = worldgen.HABITS["relaxed"]
    pairs = [pair for seed in range(4)
             for pair in _pairs(worldgen.generate(seed, 3, "relaxed").world)]
    assert all(activity in population[kind] for kind, activity in pairs)
    borrowed = {(kind, a) for kind, table in population.items() for a in table
                if table != worldgen.HABITS["default"][kind]
                and a not in worldgen.HABITS["default"][kind]}
    assert len({kind for kind, _ in borrowed}) == 4
    assert len(borrowed & set(pairs)) >= 4


def test_cli_writes_a_file_and_refuses_bad_options(tmp_path, capsys, homes):
    out = tmp_path / "home.toml"
    assert main(["world", "random", "--seed", "3", "--rooms", "2", "--out", str(out)]) == 0
    assert out.read_text() == homes[(3, 2)].text
    assert World.load(out).furniture
    capsys.readouterr()
    assert main(["world", "random", "--seed", "3", "--out", str(tmp_path)]) == 2
    assert main(["world", "random", "--seed", "3", "--out", "/proc/no/home.toml"]) == 2
    assert main(["world", "random", "--seed", "3", "--rooms", "9", "--out", str(out)]) == 2
    assert main(["world", "random", "--seed", "-1", "--out", str(out)]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 4 and all(line.startswith("actimap world: --") for line in errors)
    with pytest.raises(SystemExit) as refused:
        main(["world", "random", "--seed", "3", "--habits", "nonsense", "--out", str(out)])
    assert refused.value.code == 2


def test_a_generated_home_runs_closed_loop(tmp_path, homes):
    world_file = tmp_path / "home.toml"
    world_file.write_text(homes[(0, 3)].text)
    assert main(["run", "--world", str(world_file), "--duration", "60",
                 "--out", str(tmp_path / "out"), "--quiet", "--no-advertise"]) == 0
    assert (tmp_path / "out" / "semantic.json").exists()
