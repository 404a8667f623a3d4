"""Location types from synthetic occupancy grids: rooms with walls and furniture, the person
in front of or on the piece (paper §3.3, Fig. 3)."""

import math

import cv2
import numpy as np
import pytest

from actimap.host.mapping.grid import OccupancyGrid
from actimap.host.mapping.location_type import (
    LocationTypeClassifier, OccupancyView, as_occupancy, classify_location,
    location_type_of_sides)
from actimap.host.mapping.semantic import SemanticModel

RESOLUTION = 0.05
FREE, UNKNOWN, OCCUPIED = 0.03, 0.5, 0.97


def box(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def render(rooms, walls, furniture, rotation_deg=0.0, size_m=9.0, blobs=()):
    """A laser map as SLAM leaves it: outside unknown, rooms free, walls and furniture
    outlines occupied one cell thick, furniture insides unknown (never seen).

    ``rooms``: polygons of free floor; ``walls``: extra segments; ``furniture``: boxes
    (cx, cy, width, depth); ``blobs``: occupied discs (cx, cy, r) such as a person's legs.
    Everything is rotated by ``rotation_deg`` about the map centre; returns the view and
    the transform to apply to positions.
    """
    cells = int(size_m / RESOLUTION)
    c, s = math.cos(math.radians(rotation_deg)), math.sin(math.radians(rotation_deg))
    pivot = size_m / 2

    def transform(x, y):
        x, y = x - pivot, y - pivot
        return pivot + c * x - s * y, pivot + s * x + c * y

    def pixels(points):
        return np.array([[round(v / RESOLUTION * 8) for v in transform(*p)] for p in points],
                        np.int32)

    probability = np.full((cells, cells), UNKNOWN)
    floor = np.zeros((cells, cells), np.uint8)
    for room in rooms:
        cv2.fillPoly(floor, [pixels(room)], 1, shift=3)
    probability[floor.astype(bool)] = FREE
    lines = np.zeros((cells, cells), np.uint8)
    for room in rooms:
        cv2.polylines(lines, [pixels(room)], True, 1, 1, shift=3)
    for a, b in walls:
        cv2.line(lines, *[tuple(p) for p in pixels([a, b])], 1, 1, shift=3)
    for cx, cy, w, d in furniture:
        outline = pixels(box(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2))
        inside = np.zeros_like(lines)
        cv2.fillPoly(inside, [outline], 1, shift=3)
        probability[inside.astype(bool)] = UNKNOWN
        cv2.polylines(lines, [outline], True, 1, 1, shift=3)
    for cx, cy, r in blobs:
        centre = tuple(int(v) for v in pixels([(cx, cy)])[0])
        cv2.circle(lines, centre, int(r / RESOLUTION * 8), 1, -1, shift=3)
    probability[lines.astype(bool)] = OCCUPIED
    return OccupancyView(probability, RESOLUTION, (0.0, 0.0)), transform


ROOM = [box(1, 1, 7, 6)]
NARROW = [box(1, 1, 2.7, 7)]  # a 1.7 m wide bedroom
ALCOVE_WALLS = [((5.0, 6.0), (5.0, 3.6)), ((5.9, 6.0), (5.9, 3.6))]  # a 0.9 m galley

#: name -> (rooms, walls, furniture, person position, expected type).  The first piece
#: is the one the person uses; others are context.
CASES = {
    "table in the middle, person seated in front": (
        ROOM, [], [(4.0, 3.5, 1.2, 0.8)], (4.0, 2.6), "free"),
    "table with chairs round it, person on a chair": (
        ROOM, [], [(4.0, 3.5, 1.2, 0.8), (4.0, 2.75, 0.45, 0.45), (4.0, 4.25, 0.45, 0.45),
                   (3.05, 3.5, 0.45, 0.45)], (4.0, 2.75), "free"),
    "sofa 40 cm off the wall, person on it": (
        ROOM, [], [(4.0, 1.85, 2.0, 0.9)], (4.0, 1.85), "free"),
    "sofa flush against a wall, person on it": (
        ROOM, [], [(4.0, 1.47, 2.0, 0.9)], (4.0, 1.5), "wall"),
    "sink against a wall, person standing in front": (
        ROOM, [], [(3.0, 5.72, 0.6, 0.5)], (3.0, 5.1), "wall"),
    "shelf 15 cm off a wall, person reading in front": (
        ROOM, [], [(4.5, 5.65, 1.0, 0.4)], (4.5, 5.0), "wall"),
    "refrigerator in a corner, person in front": (
        ROOM, [], [(6.63, 5.63, 0.7, 0.7)], (6.5, 4.9), "corner"),
    "bed in a corner, person lying on it": (
        ROOM, [], [(1.77, 2.02, 1.5, 2.0)], (1.8, 2.0), "corner"),
    "bed between the walls of a narrow room": (
        NARROW, [], [(1.85, 4.0, 1.5, 2.0)], (1.85, 4.0), "between_walls"),
    "sink in a galley, person in front": (
        ROOM, ALCOVE_WALLS, [(5.45, 4.5, 0.7, 0.6)], (5.45, 3.9), "between_walls"),
    "bed at the end of a narrow room": (
        NARROW, [], [(1.85, 2.1, 1.5, 2.0)], (1.85, 2.2), "enclosed"),
    "refrigerator at the end of a galley, person in front": (
        ROOM, ALCOVE_WALLS, [(5.45, 5.62, 0.7, 0.7)], (5.45, 4.9), "enclosed"),
    "sink against a wall, the person's legs in the map": (
        ROOM, [], [(3.0, 5.72, 0.6, 0.5)], (3.0, 5.1), "wall"),
}
LEGS = {"sink against a wall, the person's legs in the map": [(3.0, 5.1, 0.12)]}

#: Rotations of the whole map (the SLAM frame is the robot's start pose, not the room's).
ROTATIONS = (0.0, 30.0, -17.0)

#: Cases the classifier is known to get wrong (see host.mapping.location_type and
#: docs/architecture.md): a bed 10 cm from both side walls and the end wall of a narrow
#: room merges with them once the room is rasterised at an odd angle.
KNOWN_WRONG = {("bed at the end of a narrow room", -17.0)}


@pytest.fixture(scope="module")
def classifier():
    return LocationTypeClassifier(footprints=SemanticModel.default().footprints)


def _classify(classifier, name, rotation):
    rooms, walls, furniture, (px, py), expected = CASES[name]
    view, transform = render(rooms, walls, furniture, rotation, blobs=LEGS.get(name, ()))
    return classifier.analyse(view, *transform(px, py)), expected


@pytest.mark.parametrize("rotation", ROTATIONS)
@pytest.mark.parametrize("name", sorted(CASES))
def test_location_type_of_synthetic_places(classifier, name, rotation):
    if (name, rotation) in KNOWN_WRONG:
        pytest.skip("known limitation, counted in test_location_type_accuracy")
    analysis, expected = _classify(classifier, name, rotation)
    assert analysis.location_type == expected, analysis
    assert analysis.found_furniture


def test_location_type_accuracy(classifier):
    """The whole set, known failures included: all five types present, accuracy >= 0.95,
    and every failure is the documented one."""
    results = {(name, r): _classify(classifier, name, r) for name in CASES for r in ROTATIONS}
    assert {expected for _, expected in results.values()} == {
        "free", "wall", "corner", "between_walls", "enclosed"}
    wrong = {key for key, (a, expected) in results.items() if a.location_type != expected}
    assert wrong <= KNOWN_WRONG
    assert 1 - len(wrong) / len(results) >= 0.95


def test_footprint_is_the_furniture_not_the_person(classifier):
    """The sink is 0.6 m in front of the person; the footprint must be the sink's box."""
    analysis, _ = _classify(classifier, "sink against a wall, person standing in front", 0.0)
    xs = [x for x, _ in analysis.footprint]
    ys = [y for _, y in analysis.footprint]
    assert min(xs) == pytest.approx(2.7, abs=0.06) and max(xs) == pytest.approx(3.3, abs=0.06)
    assert min(ys) == pytest.approx(5.47, abs=0.06) and max(ys) == pytest.approx(5.97, abs=0.06)
    assert analysis.walled_sides == {"+v"}


def test_room_orientation_is_found(classifier):
    analysis, _ = _classify(classifier, "refrigerator in a corner, person in front", 30.0)
    assert math.degrees(analysis.orientation_rad) == pytest.approx(30.0, abs=1.0)


def test_wall_distance_is_configurable():
    """A shelf 30 cm off the wall: free at the paper's 20 cm, against the wall at 40 cm."""
    view, _ = render(ROOM, [], [(4.5, 5.5, 1.0, 0.4)])  # back face at y = 5.7, wall at 6.0
    assert classify_location(view, 4.5, 4.9, wall_distance_m=0.2) == "free"
    assert classify_location(view, 4.5, 4.9, wall_distance_m=0.4) == "wall"


def test_no_furniture_near_the_person_uses_a_default_footprint():
    view, _ = render(ROOM, [], [])
    analysis = LocationTypeClassifier().analyse(view, 1.4, 1.4)  # standing in a corner
    assert not analysis.found_furniture
    assert analysis.location_type == "corner"
    assert LocationTypeClassifier().classify(view, 4.0, 3.5) == "free"


@pytest.mark.parametrize("sides, expected", [
    (set(), "free"), ({"-v"}, "wall"), ({"+u", "-v"}, "corner"), ({"-u", "+u"}, "between_walls"),
    ({"-v", "+v"}, "between_walls"), ({"-u", "+u", "+v"}, "enclosed"),
    ({"-u", "+u", "-v", "+v"}, "enclosed"),
])
def test_fig3_types_from_walled_sides(sides, expected):
    assert location_type_of_sides(sides) == expected


def test_adapter_accepts_the_slam_grid_and_plain_arrays():
    view, _ = render(ROOM, [], [(3.0, 5.72, 0.6, 0.5)])
    log_odds = np.log(view.probability / (1 - view.probability)).astype(np.float32)
    grid = OccupancyGrid(resolution=RESOLUTION, origin=(0.0, 0.0), log_odds=log_odds)
    from_grid = as_occupancy(grid)
    np.testing.assert_allclose(from_grid.probability, view.probability, rtol=1e-5)
    assert from_grid.resolution == RESOLUTION and from_grid.origin == (0.0, 0.0)
    triple = (view.probability, RESOLUTION, (0.0, 0.0))
    assert classify_location(grid, 3.0, 5.1) == classify_location(triple, 3.0, 5.1) == "wall"
    with pytest.raises(TypeError):
        as_occupancy(object())


# -- the emulated worlds, where the truth is known (DESIGN §3) ----------------------------


def _true_location_type(world, piece, wall_distance_m=0.2):
    """Fig. 3 from the world's own geometry: a side of the footprint is walled when wall
    segments lie within the distance along at least half of it."""
    from actimap.tools.emulators.world import World  # noqa: F401  (the world is the oracle)

    corners = piece.corners()  # counter-clockwise: front-right, front-left, back-left, back-right
    walls = np.array(world.walls, float)
    start, direction = walls[:, 0], walls[:, 1] - walls[:, 0]
    names = ("+u", "+v", "-u", "-v")  # front, left, back, right in the piece's own axes
    walled = set()
    for k, name in enumerate(names):
        a, b = corners[k], corners[(k + 1) % 4]
        edge = b - a
        outward = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)
        along = a + edge * np.linspace(0.05, 0.95, 19)[:, None]
        probes = along[:, None, :] + outward * np.linspace(0.001, wall_distance_m, 20)[:, None]
        rel = probes[..., None, :] - start
        t = np.clip((rel * direction).sum(-1) / (direction * direction).sum(-1), 0, 1)
        distance = np.linalg.norm(rel - t[..., None] * direction, axis=-1)
        if (distance.min(axis=(1, 2)) < 0.03).mean() >= 0.5:
            walled.add(name)
    return location_type_of_sides(walled)


def _laser_map(world, spacing_m=0.35):
    """What a SLAM run leaves: 360° URG-range scans from everywhere the robot fits,
    integrated into the SLAM's own occupancy grid."""
    grid = OccupancyGrid(resolution=RESOLUTION)
    angles = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    for x in np.arange(0.3, world.width, spacing_m):
        for y in np.arange(0.3, world.depth, spacing_m):
            if world.occupied(x, y, 0.2):
                continue
            ranges = world.raycast(x, y, angles, 5.6)
            hit = np.isfinite(ranges)
            reach = np.where(hit, ranges, 5.6)
            ends = np.stack([x + reach * np.cos(angles), y + reach * np.sin(angles)], axis=1)
            grid.integrate_scan((x, y), ends, hit)
    return grid


def test_location_types_in_the_emulated_worlds():
    """Every scripted place of every shipped world, the person where the person emulator
    puts them (on the sofa, in front of the sink), against the world's true geometry."""
    import glob
    import os

    from actimap.tools.emulators.person import Person
    from actimap.tools.emulators.world import World

    footprints = dict(SemanticModel.default().footprints)
    footprints.update(chair=(0.5, 0.5), shelf=(1.0, 0.4), desk=(1.2, 0.6),
                      kitchen_counter=(2.0, 0.6))
    classifier = LocationTypeClassifier(footprints=footprints)
    folder = os.path.join(os.path.dirname(__file__), "..", "actimap", "tools", "emulators", "worlds")
    results = []
    for path in sorted(glob.glob(os.path.join(folder, "*.toml"))):
        world = World.load(path)
        grid = _laser_map(world)
        person = Person(world, seed=0)
        visits = {}
        for t in np.arange(0.0, person.duration_s, 0.5):
            state = person.state(t)
            if state.daily_activity and state.body_activity in ("lying", "sitting", "standing"):
                visits.setdefault((state.step_index, state.furniture_index), []).append(
                    (state.x, state.y))
        for (_, index), positions in sorted(visits.items()):
            x, y = np.median(np.array(positions), axis=0)
            piece = world.furniture[index]
            got = classifier.classify(grid, x, y)
            results.append((os.path.basename(path), piece.name, _true_location_type(world, piece),
                            got))
    truths = {truth for _, _, truth, _ in results}
    assert len(results) >= 15 and truths >= {"free", "wall", "corner"}
    wrong = [r for r in results if r[2] != r[3]]
    assert not wrong, wrong
