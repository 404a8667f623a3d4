"""Generated homes: a random but plausible world file from a seed (docs/worlds.md).

One algorithm, in the order a home is furnished:

1. **Floor plan.**  A living area spans the whole width along the south; the other rooms
   (bedroom, bathroom, study, kitchen, second bedroom, in that order as ``rooms`` grows)
   stand side by side north of it, each with one door (0.9–1.1 m) into the living area.
   Every room is reached through the living area, so the plan is connected by construction
   and no door is narrower than the person's planner and the robot (≈ 0.34 m) need.
2. **Furniture**, as homes have it: every piece except tables and chairs stands with its
   back flush against a wall of its room (beds, sofas, shelves, desks; refrigerators and
   counters in the kitchen — a room of its own from five rooms, else the living area's
   east half; the sink in the bathroom); tables stand free, ≥ 0.9 m from every wall; each
   chair stands at an end of a table or desk, facing it.  Pieces keep 0.3 m apart, an
   0.8 m access strip in front of each stays free, and nothing blocks a door.
3. **Start poses** in the living area, well clear of everything.
4. **Script**: every piece 1–3 times (mostly once, so a run stays short), never the same
   piece twice running, each visit an activity drawn from the ``habits`` population
   ``P(activity | furniture type)``, 20–45 s long.

The result is checked the way a user's file is: ``World.loads`` must accept it and the
person's planner (``Person``) must reach every furniture front.  A layout that fails
(rare: random sampling can box a front in) is drawn again from the next sub-seed, a bounded
number of times, so the same (seed, rooms, habits) always gives the same bytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from actimap.host.errors import ActimapError, InputError
from actimap.tools.emulators.world import Furniture, World

if TYPE_CHECKING:
    from actimap.tools.emulators.person import Person

#: ``P(activity | furniture type)`` of each habit population.  ``default`` is the typical
#: activity of each type (the pairs of the shipped semantic model and worlds); the others
#: change one type's habit, for learning models from homes whose people differ (issue 17).
HABITS: dict[str, dict[str, dict[str, float]]] = {
    "default": {
        "bed": {"lying": 1.0},
        "bath_sink": {"using_sink": 1.0},
        "refrigerator": {"opening_fridge": 1.0},
        "table": {"eating": 1.0},
        "sofa": {"sitting_on_sofa": 1.0},
        "chair": {"sitting_on_chair": 1.0},
        "shelf": {"reading": 1.0},
        "desk": {"using_computer": 1.0},
        "kitchen_counter": {"cooking": 1.0},
    },
}
HABITS["reading_in_bed"] = {**HABITS["default"], "bed": {"lying": 0.5, "reading": 0.5}}
HABITS["lying_on_sofa"] = {**HABITS["default"], "sofa": {"sitting_on_sofa": 0.5, "lying": 0.5}}
#: A population unlike the shipped model on several types at once, the homes a fleet learns
#: ``P(A|F)`` from (docs/fleet.md): reading in bed, lying and eating on the sofa, working and
#: reading at the dining table, eating at the kitchen counter.  Each borrowed activity is
#: another type's typical one, so the shipped model reads such a visit as that other type.
HABITS["relaxed"] = {
    **HABITS["default"],
    "bed": {"lying": 0.6, "reading": 0.4},
    "sofa": {"sitting_on_sofa": 0.5, "lying": 0.3, "eating": 0.2},
    "table": {"eating": 0.5, "using_computer": 0.3, "reading": 0.2},
    "kitchen_counter": {"cooking": 0.7, "eating": 0.3},
}

MIN_ROOMS, MAX_ROOMS = 2, 6
#: Layouts drawn per file before giving up (failures are rare; see the module docstring).
MAX_TRIES = 20

#: The rooms north of the living area, in the order ``rooms`` adds them.
ROOM_ORDER = ("bedroom", "bathroom", "study", "kitchen", "bedroom_2")
#: Width (x) range of each such room, metres.
ROOM_WIDTH = {
    "bedroom": (3.0, 3.8),
    "bathroom": (2.0, 2.6),
    "study": (2.6, 3.2),
    "kitchen": (2.8, 3.4),
    "bedroom_2": (3.0, 3.6),
}
#: (width, depth) ranges of each type, metres; width side to side, depth front to back.
SIZES = {
    "bed": ((1.9, 2.1), (1.4, 1.8)),
    "sofa": ((1.8, 2.2), (0.85, 0.95)),
    "table": ((1.0, 1.4), (0.7, 0.9)),
    "chair": ((0.45, 0.5), (0.45, 0.5)),
    "refrigerator": ((0.6, 0.8), (0.65, 0.7)),
    "kitchen_counter": ((1.4, 2.2), (0.6, 0.6)),
    "bath_sink": ((0.5, 0.7), (0.45, 0.55)),
    "shelf": ((0.8, 1.4), (0.3, 0.4)),
    "desk": ((1.0, 1.4), (0.6, 0.75)),
}
DOOR_M = (0.9, 1.1)
#: Free strip in front of each piece (the person stands 0.38–0.5 m out, body radius 0.2).
ACCESS_M = 0.8
#: Gap kept between pieces, so the planner (0.28 m clearance) can walk round them.
SPACING_M = 0.3
#: A table keeps this far from every wall: free-standing (location type ``free``).
TABLE_WALL_M = 0.9
#: A chair stands this far from the table or desk end it faces: the person stands between.
CHAIR_GAP_M = 0.65
#: Doors stay clear this far into each room they join.
DOOR_CLEAR_M = 1.0
#: Clearance of the start poses (the world requires 0.2 m; the robot is 0.34 m across).
START_CLEAR_M = 0.6
DURATION_S = (20, 45)
#: P(1, 2, 3 visits) of each piece.
VISITS_P = (0.6, 0.3, 0.1)

_SIDES = {"S": 90.0, "N": -90.0, "W": 0.0, "E": 180.0}  # wall side -> yaw facing inward


@dataclass(frozen=True)
class Box:
    """An axis-aligned rectangle ``[x0, x1] x [y0, y1]`` (every generated yaw is a multiple
    of 90°, so footprints are axis-aligned and overlap tests are interval tests)."""

    x0: float
    y0: float
    x1: float
    y1: float

    def grow(self, m: float) -> Box:
        return Box(self.x0 - m, self.y0 - m, self.x1 + m, self.y1 + m)

    def overlaps(self, other: Box) -> bool:
        return (
            self.x0 < other.x1 - 1e-9
            and other.x0 < self.x1 - 1e-9
            and self.y0 < other.y1 - 1e-9
            and other.y0 < self.y1 - 1e-9
        )

    def within(self, other: Box) -> bool:
        return (
            self.x0 >= other.x0 - 1e-9
            and self.x1 <= other.x1 + 1e-9
            and self.y0 >= other.y0 - 1e-9
            and self.y1 <= other.y1 + 1e-9
        )


@dataclass(frozen=True)
class Zone:
    """Where pieces may go: a rectangle, the sides of it that are walls, and the room it
    is part of (a piece's access strip may reach across the room, not beyond it)."""

    box: Box
    walls: str
    room: Box


@dataclass(frozen=True)
class Piece:
    type: str
    x: float
    y: float
    yaw_deg: float
    width: float
    depth: float

    def footprint(self) -> Box:
        along_x = round(self.yaw_deg) % 180 == 0  # front faces ±x: depth along x
        hx, hy = (self.depth, self.width) if along_x else (self.width, self.depth)
        return Box(self.x - hx / 2, self.y - hy / 2, self.x + hx / 2, self.y + hy / 2)

    def access(self) -> Box:
        """The strip in front of the piece a person needs to use it."""
        f = self.footprint()
        yaw = round(self.yaw_deg) % 360
        if yaw == 0:
            return Box(f.x1, f.y0, f.x1 + ACCESS_M, f.y1)
        if yaw == 180:
            return Box(f.x0 - ACCESS_M, f.y0, f.x0, f.y1)
        if yaw == 90:
            return Box(f.x0, f.y1, f.x1, f.y1 + ACCESS_M)
        return Box(f.x0, f.y0 - ACCESS_M, f.x1, f.y0)


class _Failed(Exception):
    """This draw found no place for a piece; the caller draws the next layout."""


class _Home:
    """One draw of a home: the plan, then pieces placed one at a time by rejection."""

    def __init__(self, rng: np.random.Generator, rooms: int) -> None:
        self.rng = rng
        self.pieces: list[Piece] = []
        self.keep_clear: list[Box] = []
        self._plan(rooms)

    def _u(self, low: float, high: float, digits: int = 2) -> float:
        return round(float(self.rng.uniform(low, high)), digits)

    def _plan(self, rooms: int) -> None:
        """Living area along the south, ``rooms - 1`` rooms side by side north of it."""
        names = ROOM_ORDER[: rooms - 1]
        widths = [self._u(*ROOM_WIDTH[n]) for n in names]
        if sum(widths) < 7.0:  # the living area needs room for its own furniture
            widths = [round(w * 7.0 / sum(widths), 2) for w in widths]
        self.width = round(sum(widths), 2)
        self.living_depth = self._u(3.8, 4.6)
        self.depth = round(self.living_depth + self._u(3.2, 3.8), 2)
        y = self.living_depth
        self.walls: list[tuple[tuple[float, float], tuple[float, float]]] = []
        self.rooms: dict[str, Zone] = {}
        x = 0.0
        for name, w in zip(names, widths):
            x1 = round(x + w, 2)
            door = self._u(*DOOR_M)
            d0 = self._u(x + 0.15, x1 - 0.15 - door)
            d1 = round(d0 + door, 2)
            self.walls += [((x, y), (d0, y)), ((d1, y), (x1, y))]
            if x1 < self.width:
                self.walls.append(((x1, y), (x1, self.depth)))
            self.keep_clear.append(Box(d0 - 0.15, y - DOOR_CLEAR_M, d1 + 0.15, y + DOOR_CLEAR_M))
            box = Box(x, y, x1, self.depth)
            self.rooms[name] = Zone(box, "NSEW", box)
            x = x1
        living = Box(0.0, 0.0, self.width, y)
        half = round(self.width / 2, 2)
        self.rooms["living"] = Zone(living, "NSEW", living)
        self.rooms["lounge"] = Zone(Box(0.0, 0.0, half, y), "NSW", living)
        self.rooms["kitchen_area"] = Zone(Box(half, 0.0, self.width, y), "NSE", living)

    def furnish(self) -> None:
        """Every room's pieces, biggest first (free floor for tables goes last)."""
        names = set(self.rooms)
        kitchen = "kitchen" if "kitchen" in names else "kitchen_area"
        study = "study" if "study" in names else "bedroom"
        self.against_wall("sofa", "lounge")
        for name in ("bedroom", "bedroom_2"):
            if name in names:
                self.against_wall("bed", name)
        self.with_chair(lambda: self.against_wall("desk", study), study)
        for name in ("bedroom", "bedroom_2"):
            if name in names:
                self.against_wall("shelf", name)
        self.against_wall("kitchen_counter", kitchen)
        self.against_wall("refrigerator", kitchen)
        if "bathroom" in names:
            self.against_wall("bath_sink", "bathroom")
        self.against_wall("shelf", "study" if "study" in names else "living")
        self.with_chair(lambda: self.free_standing("table", "living"), "living")

    def with_chair(self, place_host, room: str, tries: int = 20) -> None:
        """A table or desk (``place_host()``) and its chair, the host drawn again while
        the chair finds no room beside it."""
        for _ in range(tries):
            host = place_host()
            try:
                self.chair_at(host, room)
                return
            except _Failed:
                self.pieces.remove(host)
        raise _Failed(f"no room in the {room} for a {host.type} and its chair")

    def _fits(self, piece: Piece, zone: Zone, host: Piece | None = None) -> bool:
        """Inside the zone, off the doors, spaced from every piece (but the ``host`` a
        chair faces), fronts kept free."""
        f, a = piece.footprint(), piece.access()
        if not (f.within(zone.box) and a.within(zone.room)):
            return False
        if any(f.overlaps(k) for k in self.keep_clear):
            return False
        for other in self.pieces:
            if other is host:
                continue
            g = other.footprint()
            if f.grow(SPACING_M).overlaps(g) or a.overlaps(g) or other.access().overlaps(f):
                return False
        return True

    def _size(self, kind: str) -> tuple[float, float]:
        (w0, w1), (d0, d1) = SIZES[kind]
        return self._u(w0, w1), self._u(d0, d1)

    def against_wall(self, kind: str, room: str, tries: int = 60) -> Piece:
        """A piece with its back flush against one of the room's walls, facing in."""
        zone = self.rooms[room]
        b = zone.box
        w, d = self._size(kind)
        for _ in range(tries):
            side = str(self.rng.choice(list(zone.walls)))
            if side in "SN":
                x = self._u(b.x0 + w / 2, b.x1 - w / 2, 3)
                y = b.y0 + d / 2 if side == "S" else b.y1 - d / 2
            else:
                y = self._u(b.y0 + w / 2, b.y1 - w / 2, 3)
                x = b.x0 + d / 2 if side == "W" else b.x1 - d / 2
            piece = Piece(kind, round(x, 3), round(y, 3), _SIDES[side], w, d)
            if self._fits(piece, zone):
                self.pieces.append(piece)
                return piece
        raise _Failed(f"no wall in the {room} for a {kind}")

    def free_standing(self, kind: str, room: str, tries: int = 80) -> Piece:
        """A piece at least TABLE_WALL_M from every wall, facing any of the four ways."""
        b = self.rooms[room].box.grow(-TABLE_WALL_M)
        w, d = self._size(kind)
        for _ in range(tries):
            yaw = float(self.rng.choice([0.0, 90.0, 180.0, -90.0]))
            piece = Piece(kind, self._u(b.x0, b.x1, 3), self._u(b.y0, b.y1, 3), yaw, w, d)
            if piece.footprint().within(b) and self._fits(piece, self.rooms[room]):
                self.pieces.append(piece)
                return piece
        raise _Failed(f"no free floor in the {room} for a {kind}")

    def chair_at(self, host: Piece, room: str) -> Piece:
        """A chair at one end of ``host`` (a table or desk), facing it across CHAIR_GAP_M:
        the person stands in the gap to sit down, the host's front stays free."""
        w, d = self._size("chair")
        yaw = math.radians(host.yaw_deg)
        lateral = (-math.sin(yaw), math.cos(yaw))  # the host's +y (left) side
        for sign in self.rng.permutation([1.0, -1.0]):
            reach = host.width / 2 + CHAIR_GAP_M + d / 2
            x = round(host.x + sign * reach * lateral[0], 3)
            y = round(host.y + sign * reach * lateral[1], 3)
            facing = (host.yaw_deg - 90.0 * sign) % 360.0  # toward the host
            piece = Piece("chair", x, y, facing - 360.0 if facing > 180 else facing, w, d)
            if self._fits(piece, self.rooms[room], host=host):
                self.pieces.append(piece)
                return piece
        raise _Failed("no room for a chair at a " + host.type)


def _names(pieces: list[Piece]) -> list[str]:
    """Unique names: the type, then ``type_2``, ``type_3`` for further pieces of it."""
    seen: dict[str, int] = {}
    names = []
    for piece in pieces:
        seen[piece.type] = seen.get(piece.type, 0) + 1
        names.append(piece.type if seen[piece.type] == 1 else f"{piece.type}_{seen[piece.type]}")
    return names


def _script(
    rng: np.random.Generator, pieces: list[Piece], habits: dict[str, dict[str, float]]
) -> list[tuple[str, int, int]]:
    """(activity, piece index, duration_s) steps: every piece 1–3 times, never twice running.

    Each step picks among the pieces with visits left (other than the last one), in
    proportion to the visits left; the visits a piece might still have when it is the only
    one left are dropped (it has had one already), so the count stays within 1–3.
    """
    left = [int(rng.choice([1, 2, 3], p=VISITS_P)) for _ in pieces]
    steps: list[tuple[str, int, int]] = []
    last = None
    while True:
        weights = np.array([n if i != last else 0 for i, n in enumerate(left)], dtype=float)
        if weights.sum() == 0:
            return steps
        last = int(rng.choice(len(pieces), p=weights / weights.sum()))
        left[last] -= 1
        table = habits[pieces[last].type]
        activities = sorted(table)
        activity = str(rng.choice(activities, p=[table[a] for a in activities]))
        steps.append((activity, last, int(rng.integers(DURATION_S[0], DURATION_S[1] + 1))))


def _starts(rng: np.random.Generator, home: _Home) -> tuple[tuple[float, float], ...]:
    """Person and robot start points in the living area: clear of everything by
    START_CLEAR_M, at least 1 m apart."""
    furniture = [
        Furniture(p.type, p.x, p.y, math.radians(p.yaw_deg), p.width, p.depth, str(i))
        for i, p in enumerate(home.pieces)
    ]
    outline = [
        ((0.0, 0.0), (home.width, 0.0)),
        ((home.width, 0.0), (home.width, home.depth)),
        ((home.width, home.depth), (0.0, home.depth)),
        ((0.0, home.depth), (0.0, 0.0)),
    ]
    world = World(
        home.width,
        home.depth,
        outline + home.walls,
        furniture,
        [],
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
    )
    b = home.rooms["living"].box
    xs, ys = np.meshgrid(
        np.arange(b.x0 + 0.5, b.x1 - 0.4, 0.1),
        np.arange(b.y0 + 0.5, b.y1 - 0.4, 0.1),
        indexing="ij",
    )
    grid = np.round(np.stack([xs.ravel(), ys.ravel()], -1), 2)
    free = grid[world.clearance(grid, body="person") >= START_CLEAR_M]
    if len(free) < 2:
        raise _Failed("no free floor to start on")
    person = free[rng.integers(len(free))]
    apart = free[np.hypot(*(free - person).T) >= 1.0]
    if not len(apart):
        raise _Failed("no free floor for the robot's start")
    robot = apart[rng.integers(len(apart))]
    return (float(person[0]), float(person[1])), (float(robot[0]), float(robot[1]))


def _num(value: float) -> str:
    """A number as TOML writes it, short and exact to the centimetre's tenth."""
    text = f"{round(value, 3):.3f}".rstrip("0").rstrip(".")
    return "0" if text == "-0" else text


def _toml(home: _Home, script: list[tuple[str, int, int]], starts: tuple, title: str) -> str:
    names = _names(home.pieces)
    (px, py), (rx, ry) = starts
    walls = ",\n".join(
        f"    [[{_num(a[0])}, {_num(a[1])}], [{_num(b[0])}, {_num(b[1])}]]" for a, b in home.walls
    )
    out = [
        f"# A generated home: actimap world random {title} (docs/worlds.md).",
        "# Units: metres; yaw in degrees, counter-clockwise from +x, the way the front faces.",
        f'name = "generated home ({title})"',
        "",
        "[room]",
        f"width = {_num(home.width)}",
        f"depth = {_num(home.depth)}",
        f"walls = [\n{walls},\n]",
        "",
        "[person]",
        f"start = {{ x = {_num(px)}, y = {_num(py)}, yaw = 0 }}",
        "",
        "[robot]",
        f"start = {{ x = {_num(rx)}, y = {_num(ry)}, yaw = 0 }}",
    ]
    for name, p in zip(names, home.pieces):
        out += [
            "",
            "[[furniture]]",
            f'name = "{name}"',
            f'type = "{p.type}"',
            f"x = {_num(p.x)}",
            f"y = {_num(p.y)}",
            f"yaw = {_num(p.yaw_deg)}",
            f"width = {_num(p.width)}",
            f"depth = {_num(p.depth)}",
        ]
    for activity, index, duration in script:
        out += [
            "",
            "[[script]]",
            f'activity = "{activity}"',
            f'furniture = "{names[index]}"',
            f"duration_s = {duration}",
        ]
    return "\n".join(out) + "\n"


def _draw(seed: int, rooms: int, habits: str, attempt: int) -> str:
    """One draw.  The home comes from (seed, rooms, attempt) alone and the person's script
    from its own stream, so the habits change what is done, not the furniture."""
    rng = np.random.default_rng([seed, rooms, attempt])
    home = _Home(rng, rooms)
    home.furnish()
    starts = _starts(rng, home)
    script_rng = np.random.default_rng([seed, rooms, attempt, sorted(HABITS).index(habits)])
    script = _script(script_rng, home.pieces, HABITS[habits])
    return _toml(home, script, starts, f"--seed {seed} --rooms {rooms} --habits {habits}")


@dataclass(frozen=True)
class GeneratedHome:
    """A generated world file, the world it loads as and the person whose day was planned
    on it (the proof that every furniture front is reachable)."""

    text: str
    world: World
    person: Person


def generate(seed: int, rooms: int = 3, habits: str = "default") -> GeneratedHome:
    """The home (seed, rooms, habits); the same arguments always give the same text.

    InputError for arguments out of range; ActimapError if no draw passes (not seen in
    practice; MAX_TRIES draws are tried).
    """
    if not MIN_ROOMS <= rooms <= MAX_ROOMS:
        raise InputError(f"--rooms must be {MIN_ROOMS} to {MAX_ROOMS}, got {rooms}")
    if habits not in HABITS:
        raise InputError(f"--habits {habits!r} is not known (known: {', '.join(sorted(HABITS))})")
    if seed < 0:
        raise InputError(f"--seed must be 0 or more, got {seed}")
    # the person's planner, imported only when generating (not for `actimap --help`)
    from actimap.tools.emulators.person import Person

    for attempt in range(MAX_TRIES):
        try:
            text = _draw(seed, rooms, habits, attempt)
            world = World.loads(text, source="<generated>")
            return GeneratedHome(text, world, Person(world, seed=0))
        except (_Failed, InputError):
            continue
    raise ActimapError(f"no valid home for --seed {seed} --rooms {rooms} in {MAX_TRIES} draws")
