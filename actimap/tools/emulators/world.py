"""The simulated world every emulator senses: floor plan, furniture and the person's script.

A world is read from a TOML file (DESIGN §4.2).  The geometry is 2-D, in metres, in the map
frame (REP-103: x east, y north, yaw counter-clockwise from +x).  The room's outline
``[0, width] x [0, depth]`` is always walled; ``walls`` adds the interior walls as segments.
Angles in the *file* are degrees (people write 90, not 1.5708); in Python they are radians.

Furniture is a rectangle centred on ``(x, y)``.  Its *front* (the side a person uses: the
side of the bed one gets in from, the door of the refrigerator) faces ``yaw``; ``depth`` is
measured front to back and ``width`` side to side.  A person's body cannot cross any
footprint, but the laser and the robot only meet the legs of tables, desks and chairs: the
URG-04LX scans below a table top, and the Create fits between its legs.

Every problem in a world file is a :class:`host.errors.InputError` naming the file and the
item, so ``actimap emulate --world FILE`` exits 2 with a line the user can act on.
"""

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from actimap.host.errors import InputError

#: Canonical names (DESIGN §3); world files, model files and semantic.json use these.
FURNITURE_TYPES = ("bed", "bath_sink", "refrigerator", "table", "sofa", "chair", "shelf",
                   "desk", "kitchen_counter")
DAILY_ACTIVITIES = ("lying", "using_sink", "opening_fridge", "eating", "sitting_on_sofa",
                    "sitting_on_chair", "cooking", "reading", "using_computer")
BODY_ACTIVITIES = ("lying", "sitting", "standing", "walking", "sit_to_stand", "stand_to_sit")
LOCATION_TYPES = ("free", "wall", "corner", "between_walls", "enclosed")

#: Furniture the laser and the robot see only by its legs (square, side LEG_SIZE_M, inset).
LEGGED_TYPES = frozenset(("table", "desk", "chair"))
LEG_SIZE_M = 0.04
LEG_INSET_M = 0.03

WORLDS_DIR = Path(__file__).with_name("worlds")
DEFAULT_WORLD = WORLDS_DIR / "apartment.toml"

#: Geometry closer than this counts as touching, not crossing: furniture may stand flush
#: against a wall or against other furniture.
TOUCH_TOLERANCE_M = 1e-3
#: A start pose needs this much room around it (the Create is 0.34 m across).
START_CLEARANCE_M = 0.2

_TOP_KEYS = {"name", "description", "room", "furniture", "script", "person", "robot"}
_ROOM_KEYS = {"width", "depth", "walls"}
_FURNITURE_KEYS = {"name", "type", "x", "y", "yaw", "width", "depth"}
_STEP_KEYS = {"activity", "furniture", "duration_s"}
_AGENT_KEYS = {"start"}
_POSE_KEYS = {"x", "y", "yaw"}


@dataclass(frozen=True)
class Furniture:
    """One piece of furniture; ``yaw`` (rad) is the direction its front faces."""

    type: str
    x: float
    y: float
    yaw: float
    width: float
    depth: float
    name: str

    def to_map(self, local_xy):
        """Map-frame points of furniture-frame points (x toward the front, y to its left)."""
        local = np.asarray(local_xy, dtype=float)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.stack([self.x + c * local[..., 0] - s * local[..., 1],
                         self.y + s * local[..., 0] + c * local[..., 1]], axis=-1)

    def corners(self):
        """Footprint polygon (4, 2), counter-clockwise, starting front-right."""
        d, w = self.depth / 2, self.width / 2
        return self.to_map([(d, -w), (d, w), (-d, w), (-d, -w)])

    def front_point(self, distance_m, lateral_m=0.0):
        """Map point ``distance_m`` in front of the front edge's middle, ``lateral_m`` left."""
        return tuple(self.to_map((self.depth / 2 + distance_m, lateral_m)))

    def contains(self, points, margin_m=0.0):
        """Boolean array: which (..., 2) points lie inside the footprint grown by margin."""
        pts = np.asarray(points, dtype=float)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = pts[..., 0] - self.x, pts[..., 1] - self.y
        u, v = c * dx + s * dy, -s * dx + c * dy
        return (np.abs(u) <= self.depth / 2 + margin_m) & (np.abs(v) <= self.width / 2 + margin_m)

    def leg_polygons(self):
        """The four leg squares (each (4, 2)) of a table, desk or chair."""
        d = self.depth / 2 - LEG_INSET_M - LEG_SIZE_M / 2
        w = self.width / 2 - LEG_INSET_M - LEG_SIZE_M / 2
        h = LEG_SIZE_M / 2
        square = np.array([(h, -h), (h, h), (-h, h), (-h, -h)])
        return [self.to_map(square + (sx * d, sy * w)) for sx in (1, -1) for sy in (1, -1)]

    @property
    def legged(self):
        return self.type in LEGGED_TYPES


@dataclass(frozen=True)
class ScriptStep:
    """One step of the person's script: do ``activity`` at ``furniture_index`` for a while."""

    activity: str
    furniture_index: int
    duration_s: float


def _edges(polygon):
    poly = np.asarray(polygon, dtype=float)
    return [(tuple(poly[i]), tuple(poly[(i + 1) % len(poly)])) for i in range(len(poly))]


@dataclass
class World:
    """Floor plan, furniture, script and start poses; see the module docstring for frames."""

    width: float
    depth: float
    walls: list
    furniture: list
    script: list
    person_start: tuple
    robot_start: tuple
    name: str = ""
    source: str = "<world>"
    _segments: dict = field(init=False, repr=False)
    _polygons: dict = field(init=False, repr=False)
    _recent: dict = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self):
        robot_polys, person_polys = [], []
        for item in self.furniture:
            person_polys.append(item.corners())
            robot_polys.extend(item.leg_polygons() if item.legged else [item.corners()])
        self._polygons = {"robot": np.array(robot_polys, dtype=float).reshape(-1, 4, 2),
                          "person": np.array(person_polys, dtype=float).reshape(-1, 4, 2)}
        self._segments = {}
        for body, polys in self._polygons.items():
            edges = list(self.walls) + [e for poly in polys for e in _edges(poly)]
            self._segments[body] = np.array(edges, dtype=float).reshape(-1, 2, 2)

    # ----------------------------------------------------------------- loading

    @classmethod
    def load(cls, path):
        """Read and check a world file; every problem is an InputError naming file and item."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise InputError(f"{path}: cannot read world file ({err.strerror}); "
                             "check the --world path") from None
        return cls.loads(text, source=str(path))

    @classmethod
    def loads(cls, text, source="<world>"):
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise InputError(f"{source}: not valid TOML: {err}") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def default(cls):
        """The paper's apartment (Fig. 9) with its activity script a1 a2 a3 a4 a5 a3 a5."""
        return cls.load(DEFAULT_WORLD)

    @classmethod
    def from_dict(cls, data, source="<world>"):
        return _Parser(source).world(data)

    # ----------------------------------------------------------------- geometry

    def segments(self, body="robot"):
        """(M, 2, 2) obstacle segments as ``body`` meets them.

        ``"robot"`` (also what the laser sees): walls, solid furniture, legs of tables, desks
        and chairs.  ``"person"``: walls and every furniture footprint.
        """
        try:
            return self._segments[body]
        except KeyError:
            raise ValueError(f"body must be 'robot' or 'person', got {body!r}") from None

    def raycast(self, x, y, angles_rad, max_range_m=5.6, circles=()):
        """Distance (m) along each map-frame bearing to the first wall or furniture edge.

        ``inf`` where nothing lies within ``max_range_m``.  ``circles`` adds round obstacles
        ``(cx, cy, radius)`` — a person's legs — that are not part of the static world.
        """
        angles = np.atleast_1d(np.asarray(angles_rad, dtype=float))
        dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
        dist = self._last("raycast", (float(x), float(y), angles.shape, angles.tobytes()),
                          lambda: segment_distances(self._segments["robot"], x, y, angles))
        for cx, cy, radius in circles:
            ox, oy = cx - x, cy - y
            along = ox * dx[:, 0] + oy * dy[:, 0]
            miss2 = ox * ox + oy * oy - along * along
            inside = radius * radius - miss2
            with np.errstate(invalid="ignore"):
                near = along - np.sqrt(inside)
            ok = (inside >= 0) & (near >= 0)
            dist = np.where(ok & (near < dist), near, dist)
        return np.where(dist <= max_range_m, dist, np.inf)

    def nearest(self, points, body="robot"):
        """(distance (...), closest obstacle point (..., 2)) for each (..., 2) point.

        The distance is 0 inside furniture and outside the room, so ``distance > radius``
        means a disc of that radius fits there; the closest point lies on a wall or
        furniture edge (for the robot's bumpers: which side the contact is on).
        """
        pts = np.asarray(points, dtype=float)
        dist, closest = self._last(("nearest", body), (pts.shape, pts.tobytes()),
                                   lambda: self._nearest(pts, body))
        return dist.copy(), closest.copy()

    def _nearest(self, pts, body):
        flat = pts.reshape(-1, 2)
        seg = self.segments(body)
        a, b = seg[:, 0], seg[:, 1]
        ab = b - a
        rel = flat[:, None, :] - a[None]
        frac = np.clip((rel * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
        closest = a[None] + frac[..., None] * ab[None]
        dist_all = np.sqrt(((flat[:, None, :] - closest) ** 2).sum(-1))
        which = dist_all.argmin(axis=1)
        rows = np.arange(len(flat))
        dist = dist_all[rows, which]
        inside = ~((flat[:, 0] > 0) & (flat[:, 0] < self.width)
                   & (flat[:, 1] > 0) & (flat[:, 1] < self.depth))
        inside |= _inside_any(self._polygons[body], flat)
        dist = np.where(inside, 0.0, dist)
        return dist.reshape(pts.shape[:-1]), closest[rows, which].reshape(pts.shape)

    def _last(self, query, key, compute):
        """``compute()``, or its result for the same ``key`` if that was ``query``'s last one.

        The static world answers a question about one point the same way every time, and a
        robot standing still asks the same one at every sensor output (its bumpers every
        15 ms, the laser every scan).  One entry per query; the tuple swap is atomic, so
        emulator threads can share it.  Results are not to be changed in place.
        """
        last = self._recent.get(query)
        if last is not None and last[0] == key:
            return last[1]
        value = compute()
        self._recent[query] = (key, value)
        return value

    def clearance(self, points, body="robot"):
        """Distance (m) from each (..., 2) point to the nearest obstacle; 0 inside furniture
        or outside the room, so ``clearance > radius`` means a disc of that radius fits."""
        return self.nearest(points, body)[0]

    def occupied(self, x, y, radius, body="robot"):
        """True if a disc of ``radius`` (m) at (x, y) touches a wall or furniture."""
        return bool(self.clearance((x, y), body) < radius)

    def furniture_index(self, name):
        for i, item in enumerate(self.furniture):
            if item.name == name:
                return i
        raise KeyError(name)


def _inside_any(polygons, points):
    """Which (N, 2) points lie inside any of the (P, 4, 2) counter-clockwise rectangles."""
    if len(polygons) == 0:
        return np.zeros(len(points), dtype=bool)
    a = polygons                                   # (P, 4, 2)
    e = np.roll(polygons, -1, axis=1) - a          # edges
    rel = points[:, None, None, :] - a[None]       # (N, P, 4, 2)
    cross = e[None, ..., 0] * rel[..., 1] - e[None, ..., 1] * rel[..., 0]
    return (cross >= 0).all(axis=2).any(axis=1)


def _segments_cross(p1, p2, q1, q2, tol=TOUCH_TOLERANCE_M):
    """True if two segments cross or overlap by more than ``tol`` (touching is allowed)."""
    p1, p2, q1, q2 = (np.asarray(v, dtype=float) for v in (p1, p2, q1, q2))
    d, e = p2 - p1, q2 - q1
    denom = d[0] * e[1] - d[1] * e[0]
    r = q1 - p1
    if abs(denom) < 1e-12:
        return False  # parallel: flush contact, never a crossing
    t = (r[0] * e[1] - r[1] * e[0]) / denom
    s = (r[0] * d[1] - r[1] * d[0]) / denom
    tol_t = tol / max(np.hypot(*d), 1e-12)
    tol_s = tol / max(np.hypot(*e), 1e-12)
    return tol_t < t < 1 - tol_t and tol_s < s < 1 - tol_s


def _polygon_crosses_segment(polygon, a, b):
    """A segment that crosses an edge, or lies inside the polygon, goes through it."""
    if any(_segments_cross(p, q, a, b) for p, q in _edges(polygon)):
        return True
    mid = (np.asarray(a, dtype=float) + np.asarray(b, dtype=float)) / 2
    return bool(_shrunk_contains(polygon, mid[None])[0])


def _shrunk_contains(polygon, points, tol=TOUCH_TOLERANCE_M):
    """Strictly-inside test: the polygon shrunk by ``tol`` (CCW convex polygon)."""
    poly = np.asarray(polygon, dtype=float)
    inside = np.ones(len(points), dtype=bool)
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        edge = b - a
        length = np.hypot(*edge)
        cross = (edge[0] * (points[:, 1] - a[1]) - edge[1] * (points[:, 0] - a[0])) / length
        inside &= cross > tol
    return inside


def _rectangles_overlap(p, q, tol=TOUCH_TOLERANCE_M):
    """Separating-axis test for two convex polygons; flush contact is not overlap."""
    for poly in (p, q):
        for a, b in _edges(poly):
            normal = np.array([b[1] - a[1], a[0] - b[0]])
            normal /= np.hypot(*normal)
            pp, qq = np.asarray(p) @ normal, np.asarray(q) @ normal
            if pp.max() <= qq.min() + tol or qq.max() <= pp.min() + tol:
                return False
    return True


class _Parser:
    """Checks a decoded world file item by item; errors name ``source`` and the item."""

    def __init__(self, source):
        self.source = source

    def fail(self, item, problem):
        raise InputError(f"{self.source}: {item}: {problem}")

    def keys(self, item, table, allowed, required=()):
        if not isinstance(table, dict):
            self.fail(item, f"expected a table, got {type(table).__name__}")
        for key in table:
            if key not in allowed:
                self.fail(item, f"unknown key {key!r} (known: {', '.join(sorted(allowed))})")
        for key in required:
            if key not in table:
                self.fail(item, f"missing key {key!r}")

    def number(self, item, value, positive=False):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(item, f"expected a number, got {value!r}")
        if positive and value <= 0:
            self.fail(item, f"must be > 0, got {value!r}")
        return float(value)

    def point(self, item, value):
        if not isinstance(value, list) or len(value) != 2:
            self.fail(item, f"expected [x, y] in metres, got {value!r}")
        return tuple(self.number(item, v) for v in value)

    def world(self, data):
        self.keys("top level", data, _TOP_KEYS, required=("room", "furniture", "script"))
        name = data.get("name", "")
        if not isinstance(name, str):
            self.fail("name", "expected a string")
        width, depth, interior = self.room(data["room"])
        outline = [((0.0, 0.0), (width, 0.0)), ((width, 0.0), (width, depth)),
                   ((width, depth), (0.0, depth)), ((0.0, depth), (0.0, 0.0))]
        furniture = self.furniture(data["furniture"], width, depth, interior)
        script = self.script(data["script"], furniture)
        person_start = self.start("person", data.get("person"), width, depth,
                                  default=(width / 2, depth / 2, 0.0))
        robot_start = self.start("robot", data.get("robot"), width, depth,
                                 default=(width / 2, depth / 2, 0.0))
        world = World(width=width, depth=depth, walls=outline + interior, furniture=furniture,
                      script=script, person_start=person_start, robot_start=robot_start,
                      name=name, source=self.source)
        for who, pose in (("person", person_start), ("robot", robot_start)):
            if world.clearance(pose[:2], body=who) < START_CLEARANCE_M:
                self.fail(f"[{who}] start", f"({pose[0]}, {pose[1]}) is inside or within "
                                            f"{START_CLEARANCE_M} m of a wall or furniture")
        return world

    def room(self, room):
        self.keys("[room]", room, _ROOM_KEYS, required=("width", "depth"))
        width = self.number("[room] width", room["width"], positive=True)
        depth = self.number("[room] depth", room["depth"], positive=True)
        walls = []
        raw = room.get("walls", [])
        if not isinstance(raw, list):
            self.fail("[room] walls", "expected a list of [[x1, y1], [x2, y2]] segments")
        for i, wall in enumerate(raw):
            item = f"[room] walls[{i}]"
            if not isinstance(wall, list) or len(wall) != 2:
                self.fail(item, f"expected [[x1, y1], [x2, y2]], got {wall!r}")
            a, b = self.point(item, wall[0]), self.point(item, wall[1])
            for x, y in (a, b):
                if not (0 <= x <= width and 0 <= y <= depth):
                    self.fail(item, f"end ({x}, {y}) lies outside the {width} x {depth} m room")
            if math.dist(a, b) < 1e-6:
                self.fail(item, "has zero length")
            walls.append((a, b))
        return width, depth, walls

    def furniture(self, raw, width, depth, walls):
        if not isinstance(raw, list) or not raw:
            self.fail("furniture", "expected at least one [[furniture]] table")
        items = []
        for i, table in enumerate(raw):
            label = f"furniture[{i}]"
            self.keys(label, table, _FURNITURE_KEYS,
                      required=("type", "x", "y", "width", "depth"))
            kind = table["type"]
            if kind not in FURNITURE_TYPES:
                self.fail(label, f"unknown furniture type {kind!r} "
                                 f"(known: {', '.join(FURNITURE_TYPES)})")
            name = table.get("name", kind)
            if not isinstance(name, str) or not name:
                self.fail(label, "name must be a non-empty string")
            label = f"furniture[{i}] {name!r}"
            if any(other.name == name for other in items):
                self.fail(label, "name used twice; give each piece its own name")
            item = Furniture(type=kind, name=name,
                             x=self.number(f"{label} x", table["x"]),
                             y=self.number(f"{label} y", table["y"]),
                             yaw=math.radians(self.number(f"{label} yaw", table.get("yaw", 0.0))),
                             width=self.number(f"{label} width", table["width"], positive=True),
                             depth=self.number(f"{label} depth", table["depth"], positive=True))
            corners = item.corners()
            tol = TOUCH_TOLERANCE_M
            if (corners[:, 0].min() < -tol or corners[:, 1].min() < -tol
                    or corners[:, 0].max() > width + tol or corners[:, 1].max() > depth + tol):
                self.fail(label, f"footprint reaches outside the {width} x {depth} m room")
            for j, (a, b) in enumerate(walls):
                if _polygon_crosses_segment(corners, a, b):
                    self.fail(label, f"goes through wall [room] walls[{j}] {a}-{b}")
            for other in items:
                if _rectangles_overlap(corners, other.corners()):
                    self.fail(label, f"overlaps furniture {other.name!r}")
            items.append(item)
        return items

    def script(self, raw, furniture):
        if not isinstance(raw, list) or not raw:
            self.fail("script", "expected at least one [[script]] step")
        steps = []
        for i, table in enumerate(raw):
            label = f"script[{i}]"
            self.keys(label, table, _STEP_KEYS, required=("activity", "furniture", "duration_s"))
            activity = table["activity"]
            if activity not in DAILY_ACTIVITIES:
                self.fail(label, f"unknown activity {activity!r} "
                                 f"(known: {', '.join(DAILY_ACTIVITIES)})")
            ref = table["furniture"]
            if isinstance(ref, bool) or not isinstance(ref, (int, str)):
                self.fail(label, f"furniture must be an index or a name, got {ref!r}")
            if isinstance(ref, int):
                if not 0 <= ref < len(furniture):
                    self.fail(label, f"furniture index {ref} does not exist "
                                     f"(there are {len(furniture)} pieces, 0-{len(furniture) - 1})")
                index = ref
            else:
                names = [item.name for item in furniture]
                if ref not in names:
                    self.fail(label, f"furniture {ref!r} does not exist "
                                     f"(known: {', '.join(names)})")
                index = names.index(ref)
            duration = self.number(f"{label} duration_s", table["duration_s"], positive=True)
            steps.append(ScriptStep(activity=activity, furniture_index=index, duration_s=duration))
        return steps

    def start(self, who, table, width, depth, default):
        if table is None:
            return default
        self.keys(f"[{who}]", table, _AGENT_KEYS)
        if "start" not in table:
            return default
        pose = table["start"]
        item = f"[{who}] start"
        self.keys(item, pose, _POSE_KEYS, required=("x", "y"))
        x, y = self.number(f"{item} x", pose["x"]), self.number(f"{item} y", pose["y"])
        yaw = math.radians(self.number(f"{item} yaw", pose.get("yaw", 0.0)))
        if not (0 < x < width and 0 < y < depth):
            self.fail(item, f"({x}, {y}) lies outside the {width} x {depth} m room")
        return (x, y, yaw)


def segment_distances(segments, x, y, angles_rad):
    """Distance (m) from (x, y) along each map bearing to the first of ``segments``
    ((n, 2, 2) array of end points), ``inf`` where a ray meets none."""
    angles = np.atleast_1d(np.asarray(angles_rad, dtype=float))
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    seg = np.asarray(segments, dtype=float)
    ax, ay = seg[:, 0, 0] - x, seg[:, 0, 1] - y
    ex, ey = seg[:, 1, 0] - seg[:, 0, 0], seg[:, 1, 1] - seg[:, 0, 1]
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ax * ey - ay * ex) / denom
        s = (ax * dy - ay * dx) / denom
    hit = (np.abs(denom) > 1e-12) & (t >= 0) & (s >= 0) & (s <= 1)
    return np.where(hit, t, np.inf).min(axis=1)
