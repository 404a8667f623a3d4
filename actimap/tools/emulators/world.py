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
item, so ``actimap emulate --world FILE`` exits 2 with a line the user can act on.  Sizes
are bounded up front (docs/limits.md): everything downstream — the person's floor plan,
their day, the emulators' clocks — grows with the room and the script, and a world within
the limits is planned in seconds and tens of megabytes.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from actimap.host import validate
from actimap.host.errors import InputError
from actimap.host.geometry import to_frame, to_parent
from actimap.vocabulary import DAILY_ACTIVITIES, FURNITURE_TYPES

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
#: Limits (docs/limits.md).  The person's day is planned before anything runs: a 10 cm
#: floor-plan grid of the room and an A* walk per script step over it.  At these limits
#: (a 50 m square room is 250 000 cells) a step that crosses the whole room plans in under
#: a second, and the worst world in about a minute; a 1000 m room would be 10^8 cells.
MAX_ROOM_M = 50.0
MAX_WALLS = 200
MAX_FURNITURE = 100
#: Furniture sides (m): no piece of household furniture is 20 m across.
MAX_FURNITURE_M = 20.0
#: The script: a day at most, an hour per step at most (the emulators run the whole day).
MAX_SCRIPT_STEPS = 50
MAX_STEP_S = 3600.0
MAX_SCRIPT_S = 86400.0
#: Angles in files are degrees; a yaw beyond a full turn either way is a typo.
MAX_YAW_DEG = 360.0
MAX_NAME_CHARS = 200
MAX_WORLD_BYTES = 1 << 20

#: Points ``World.nearest`` takes at a time (near one another when they come in order).
_NEAREST_BLOCK = 256
#: Queries of at most this many points compare every point with every edge directly.
_SMALL_QUERY = 16
#: Side (m) of the cells a one-point ``World.nearest`` query looks up its candidates in.
_CELL_M = 0.25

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

    def to_map(self, local_xy: ArrayLike) -> np.ndarray:
        """Map-frame points of furniture-frame points (x toward the front, y to its left)."""
        local = np.asarray(local_xy, dtype=float)
        x, y = to_parent((self.x, self.y, self.yaw), local[..., 0], local[..., 1])
        return np.stack([x, y], axis=-1)

    def corners(self) -> np.ndarray:
        """Footprint polygon (4, 2), counter-clockwise, starting front-right."""
        d, w = self.depth / 2, self.width / 2
        return self.to_map([(d, -w), (d, w), (-d, w), (-d, -w)])

    def front_point(self, distance_m: float, lateral_m: float = 0.0) -> tuple[float, ...]:
        """Map point ``distance_m`` in front of the front edge's middle, ``lateral_m`` left."""
        return tuple(self.to_map((self.depth / 2 + distance_m, lateral_m)))

    def contains(self, points: ArrayLike, margin_m: float = 0.0) -> np.ndarray:
        """Boolean array: which (..., 2) points lie inside the footprint grown by margin."""
        pts = np.asarray(points, dtype=float)
        u, v = to_frame((self.x, self.y, self.yaw), pts[..., 0], pts[..., 1])
        return (np.abs(u) <= self.depth / 2 + margin_m) & (np.abs(v) <= self.width / 2 + margin_m)

    def leg_polygons(self) -> list[np.ndarray]:
        """The four leg squares (each (4, 2)) of a table, desk or chair."""
        d = self.depth / 2 - LEG_INSET_M - LEG_SIZE_M / 2
        w = self.width / 2 - LEG_INSET_M - LEG_SIZE_M / 2
        h = LEG_SIZE_M / 2
        square = np.array([(h, -h), (h, h), (-h, h), (-h, -h)])
        return [self.to_map(square + (sx * d, sy * w)) for sx in (1, -1) for sy in (1, -1)]

    @property
    def legged(self) -> bool:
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
    #: (body, cell column, cell row) -> the edges and rectangles a point there may meet
    _cells: dict = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self):
        robot_polys, person_polys = [], []
        for item in self.furniture:
            person_polys.append(item.corners())
            robot_polys.extend(item.leg_polygons() if item.legged else [item.corners()])
        self._polygons = {
            "robot": np.array(robot_polys, dtype=float).reshape(-1, 4, 2),
            "person": np.array(person_polys, dtype=float).reshape(-1, 4, 2),
        }
        self._segments = {}
        for body, polys in self._polygons.items():
            edges = list(self.walls) + [e for poly in polys for e in _edges(poly)]
            self._segments[body] = np.array(edges, dtype=float).reshape(-1, 2, 2)

    # ----------------------------------------------------------------- loading

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> World:
        """Read and check a world file; every problem is an InputError naming file and item."""
        text = validate.read_text(path, "world file", "check the --world path", MAX_WORLD_BYTES)
        return cls.loads(text, source=str(path))

    @classmethod
    def loads(cls, text: str, source: str = "<world>") -> World:
        """A world from TOML ``text`` (``source`` names it in errors)."""
        return cls.from_dict(validate.parse_toml(text, source), source=source)

    @classmethod
    def default(cls) -> World:
        """The paper's apartment (Fig. 9) with its activity script a1 a2 a3 a4 a5 a3 a5."""
        return cls.load(DEFAULT_WORLD)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<world>") -> World:
        """A world from parsed TOML tables, checked item by item."""
        return _Parser(source).world(data)

    # ----------------------------------------------------------------- geometry

    def segments(self, body: str = "robot") -> np.ndarray:
        """(M, 2, 2) obstacle segments as ``body`` meets them.

        ``"robot"`` (also what the laser sees): walls, solid furniture, legs of tables, desks
        and chairs.  ``"person"``: walls and every furniture footprint.
        """
        try:
            return self._segments[body]
        except KeyError:
            raise ValueError(f"body must be 'robot' or 'person', got {body!r}") from None

    def raycast(
        self,
        x: float | np.ndarray,
        y: float | np.ndarray,
        angles_rad: ArrayLike,
        max_range_m: float = 5.6,
        circles: Iterable[tuple[float, float, float]] = (),
    ) -> np.ndarray:
        """Distance (m) along each map-frame bearing to the first wall or furniture edge.

        ``inf`` where nothing lies within ``max_range_m``.  ``circles`` adds round obstacles
        ``(cx, cy, radius)`` — a person's legs — that are not part of the static world.
        ``x`` and ``y`` may also be arrays, one origin per bearing (a sweeping laser on a
        moving robot casts its rays from where the robot was as each left).
        """
        angles = np.atleast_1d(np.asarray(angles_rad, dtype=float))
        dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
        key: tuple[object, ...]  # the origin's bytes or floats, then the bearings'
        if np.ndim(x) or np.ndim(y):
            x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            key = (x.tobytes(), y.tobytes(), angles.shape, angles.tobytes())
        else:
            x, y = float(x), float(y)
            key = (x, y, angles.shape, angles.tobytes())
        dist = self._last(
            "raycast", key, lambda: segment_distances(self._segments["robot"], x, y, angles)
        )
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

    def nearest(self, points: ArrayLike, body: str = "robot") -> tuple[np.ndarray, np.ndarray]:
        """(distance (...), closest obstacle point (..., 2)) for each (..., 2) point.

        The distance is 0 inside furniture and outside the room, so ``distance > radius``
        means a disc of that radius fits there; the closest point lies on a wall or
        furniture edge (for the robot's bumpers: which side the contact is on).
        """
        pts = np.asarray(points, dtype=float)
        if pts.shape == (2,) and 0.0 < pts[0] < self.width and 0.0 < pts[1] < self.depth:
            dist, cx, cy = self._nearest_point(float(pts[0]), float(pts[1]), body)
            return np.array(dist), np.array([cx, cy])
        dist, closest = self._last(
            ("nearest", body), (pts.shape, pts.tobytes()), lambda: self._nearest(pts, body)
        )
        return dist.copy(), closest.copy()

    def _nearest_point(self, px, py, body):
        """``nearest`` for one point inside the room, in plain floats: the robot asks it at
        every substep (its bumpers), where numpy's per-call cost is most of the work.

        Only the edges and rectangles of the point's cell (:func:`_candidates` over the
        cell's corners: every point of the cell lies within the reach that function
        assumes) are compared, in their order, with the same arithmetic as
        :meth:`_nearest_block`, so the answer is the same float for float.
        """
        col, row = int(px // _CELL_M), int(py // _CELL_M)
        key = (body, col, row)
        cell = self._cells.get(key)
        if cell is None:
            cell = self._cells[key] = self._cell(body, col, row)
        edges, rectangles = cell
        best, cx, cy = math.inf, 0.0, 0.0
        for ax, ay, abx, aby, length2 in edges:
            frac = ((px - ax) * abx + (py - ay) * aby) / length2
            frac = 0.0 if frac < 0.0 else (1.0 if frac > 1.0 else frac)
            qx, qy = ax + frac * abx, ay + frac * aby
            dx, dy = px - qx, py - qy
            dist = math.sqrt(dx * dx + dy * dy)
            if dist < best:
                best, cx, cy = dist, qx, qy
        for rectangle in rectangles:
            if all(ex * (py - ay) - ey * (px - ax) >= 0 for ax, ay, ex, ey in rectangle):
                return 0.0, cx, cy
        return best, cx, cy

    def _cell(self, body, col, row):
        """The candidates of one cell: (edges as (ax, ay, abx, aby, max(|ab|^2, 1e-18)),
        rectangles as their four (ax, ay, ex, ey) edges), floats from the same arrays
        :meth:`_nearest_block` computes with."""
        seg, polygons = self.segments(body), self._polygons[body]
        x0, y0 = col * _CELL_M, row * _CELL_M
        corners = np.array([[x0, y0], [x0 + _CELL_M, y0 + _CELL_M]])
        near_seg, near_poly = _candidates(seg, polygons, corners)
        ax, ay = seg[:, 0, 0], seg[:, 0, 1]
        abx, aby = seg[:, 1, 0] - ax, seg[:, 1, 1] - ay
        length2 = np.maximum(abx * abx + aby * aby, 1e-18)
        edges = [
            (float(ax[i]), float(ay[i]), float(abx[i]), float(aby[i]), float(length2[i]))
            for i in np.nonzero(near_seg)[0]
        ]
        rectangles = []
        for poly in polygons[near_poly]:
            k = poly.shape[0]
            rectangles.append(
                [
                    (
                        float(poly[j, 0]),
                        float(poly[j, 1]),
                        float(poly[(j + 1) % k, 0] - poly[j, 0]),
                        float(poly[(j + 1) % k, 1] - poly[j, 1]),
                    )
                    for j in range(k)
                ]
            )
        return edges, rectangles

    def _nearest(self, pts, body):
        flat = pts.reshape(-1, 2)
        seg = self.segments(body)
        polygons = self._polygons[body]
        # A block of nearby points at a time, against only the segments that can be nearest
        # to some point of the block and the rectangles that can hold one: a person's
        # floor plan of a large room (10^6 cells, hundreds of edges) stays within seconds
        # and megabytes.  The answer is the same as comparing every point with everything.
        if len(flat) <= _SMALL_QUERY:
            # a handful of points (the robot's bumpers, every Create tick): pruning costs
            # more than it saves there
            dist, closest = self._nearest_block(flat, seg, polygons)
            return dist.reshape(pts.shape[:-1]), closest.reshape(pts.shape)
        dist, closest = np.empty(len(flat)), np.empty((len(flat), 2))
        for start in range(0, len(flat), _NEAREST_BLOCK):
            part = slice(start, start + _NEAREST_BLOCK)
            near_seg, near_poly = _candidates(seg, polygons, flat[part])
            dist[part], closest[part] = self._nearest_block(
                flat[part], seg[near_seg], polygons[near_poly]
            )
        return dist.reshape(pts.shape[:-1]), closest.reshape(pts.shape)

    def _nearest_block(self, flat, seg, polygons):
        # x and y as separate (N, M) arrays: the same arithmetic as on (N, M, 2) stacks,
        # without the slow reductions over a last axis of two.
        ax, ay = seg[:, 0, 0], seg[:, 0, 1]
        abx, aby = seg[:, 1, 0] - ax, seg[:, 1, 1] - ay
        px, py = flat[:, 0:1], flat[:, 1:2]
        frac = np.clip(
            ((px - ax) * abx + (py - ay) * aby) / np.maximum(abx * abx + aby * aby, 1e-18), 0.0, 1.0
        )
        cx, cy = ax + frac * abx, ay + frac * aby
        dx, dy = px - cx, py - cy
        dist_all = np.sqrt(dx * dx + dy * dy)
        which = dist_all.argmin(axis=1)
        rows = np.arange(len(flat))
        dist = dist_all[rows, which]
        closest = np.stack([cx[rows, which], cy[rows, which]], axis=-1)
        inside = ~(
            (flat[:, 0] > 0)
            & (flat[:, 0] < self.width)
            & (flat[:, 1] > 0)
            & (flat[:, 1] < self.depth)
        )
        inside |= _inside_any(polygons, flat)
        return np.where(inside, 0.0, dist), closest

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

    def clearance(self, points: ArrayLike, body: str = "robot") -> np.ndarray:
        """Distance (m) from each (..., 2) point to the nearest obstacle; 0 inside furniture
        or outside the room, so ``clearance > radius`` means a disc of that radius fits."""
        return self.nearest(points, body)[0]

    def occupied(self, x: float, y: float, radius: float, body: str = "robot") -> bool:
        """True if a disc of ``radius`` (m) at (x, y) touches a wall or furniture."""
        return bool(self.clearance((x, y), body) < radius)

    def furniture_index(self, name: str) -> int:
        """Index of the furniture called ``name`` (KeyError if there is none)."""
        for i, item in enumerate(self.furniture):
            if item.name == name:
                return i
        raise KeyError(name)


def _candidates(segments, polygons, points):
    """Masks of the (M, 2, 2) segments that may be nearest to one of the (N, 2) points, and
    of the (P, 4, 2) rectangles that may contain one.

    Every point lies within ``r`` (half the points' bounding-box diagonal) of the box's
    centre ``c``, so no point's nearest segment is farther from the box than
    ``d(c, nearest) + r``; a segment whose bounding box is farther than that is never the
    nearest (nor tied with it: kept segments keep their order, so argmin picks the same one).
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, reach = (lo + hi) / 2, math.hypot(*(hi - lo)) / 2
    a, ab = segments[:, 0], segments[:, 1] - segments[:, 0]
    frac = np.clip(((centre - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0, 1)
    from_centre = np.hypot(*(centre - a - frac[:, None] * ab).T)
    gap = np.maximum(0.0, np.maximum(segments.min(axis=1) - hi, lo - segments.max(axis=1)))
    # The margin covers rounding: keeping a segment too many never changes the answer.
    near = np.hypot(gap[:, 0], gap[:, 1]) <= from_centre.min() + reach + 1e-9
    holds = ((polygons.min(axis=1) <= hi) & (polygons.max(axis=1) >= lo)).all(axis=1)
    return near, holds


def _inside_any(polygons, points):
    """Which (N, 2) points lie inside any of the (P, 4, 2) counter-clockwise rectangles."""
    if len(polygons) == 0:
        return np.zeros(len(points), dtype=bool)
    px, py = points[:, 0:1], points[:, 1:2]
    inside = np.ones((len(points), len(polygons)), dtype=bool)
    for k in range(polygons.shape[1]):  # one edge of every rectangle at a time
        a = polygons[:, k]
        e = polygons[:, (k + 1) % polygons.shape[1]] - a
        inside &= e[:, 0] * (py - a[:, 1]) - e[:, 1] * (px - a[:, 0]) >= 0
    return inside.any(axis=1)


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

    def number(self, item, value, low=-MAX_ROOM_M, high=MAX_ROOM_M, above_low=False):
        """A finite number in ``[low, high]`` (metres unless said otherwise) as a float."""
        try:
            return float(validate.number(value, low, high, above_low=above_low))
        except validate.Invalid as err:
            self.fail(item, str(err))

    def text(self, item, value, empty=False):
        try:
            return validate.text(value, MAX_NAME_CHARS, empty=empty)
        except validate.Invalid as err:
            self.fail(item, str(err))

    def count(self, item, items, most):
        if len(items) > most:
            self.fail(
                item, f"{len(items)} entries, the most a world may have is {most} (docs/limits.md)"
            )

    def yaw(self, item, value):
        return math.radians(self.number(item, value, -MAX_YAW_DEG, MAX_YAW_DEG))

    def point(self, item, value):
        if not isinstance(value, list) or len(value) != 2:
            self.fail(item, f"expected [x, y] in metres, got {validate.show(value)}")
        return tuple(self.number(item, v) for v in value)

    def world(self, data):
        self.keys("top level", data, _TOP_KEYS, required=("room", "furniture", "script"))
        name = self.text("name", data.get("name", ""), empty=True)
        if not isinstance(data.get("description", ""), str):
            self.fail("description", "expected a string")
        width, depth, interior = self.room(data["room"])
        outline = [
            ((0.0, 0.0), (width, 0.0)),
            ((width, 0.0), (width, depth)),
            ((width, depth), (0.0, depth)),
            ((0.0, depth), (0.0, 0.0)),
        ]
        furniture = self.furniture(data["furniture"], width, depth, interior)
        script = self.script(data["script"], furniture)
        person_start = self.start(
            "person", data.get("person"), width, depth, default=(width / 2, depth / 2, 0.0)
        )
        robot_start = self.start(
            "robot", data.get("robot"), width, depth, default=(width / 2, depth / 2, 0.0)
        )
        world = World(
            width=width,
            depth=depth,
            walls=outline + interior,
            furniture=furniture,
            script=script,
            person_start=person_start,
            robot_start=robot_start,
            name=name,
            source=self.source,
        )
        for who, pose in (("person", person_start), ("robot", robot_start)):
            if world.clearance(pose[:2], body=who) < START_CLEARANCE_M:
                self.fail(
                    f"[{who}] start",
                    f"({pose[0]}, {pose[1]}) is inside or within "
                    f"{START_CLEARANCE_M} m of a wall or furniture",
                )
        return world

    def room(self, room):
        self.keys("[room]", room, _ROOM_KEYS, required=("width", "depth"))
        width = self.number("[room] width", room["width"], 0.0, MAX_ROOM_M, above_low=True)
        depth = self.number("[room] depth", room["depth"], 0.0, MAX_ROOM_M, above_low=True)
        walls = []
        raw = room.get("walls", [])
        if not isinstance(raw, list):
            self.fail("[room] walls", "expected a list of [[x1, y1], [x2, y2]] segments")
        self.count("[room] walls", raw, MAX_WALLS)
        for i, wall in enumerate(raw):
            item = f"[room] walls[{i}]"
            if not isinstance(wall, list) or len(wall) != 2:
                self.fail(item, f"expected [[x1, y1], [x2, y2]], got {validate.show(wall)}")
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
        self.count("furniture", raw, MAX_FURNITURE)
        items = []
        for i, table in enumerate(raw):
            label = f"furniture[{i}]"
            self.keys(label, table, _FURNITURE_KEYS, required=("type", "x", "y", "width", "depth"))
            kind = table["type"]
            if not isinstance(kind, str) or kind not in FURNITURE_TYPES:
                self.fail(
                    label,
                    f"unknown furniture type {validate.show(kind)} "
                    f"(known: {', '.join(FURNITURE_TYPES)})",
                )
            name = self.text(f"{label} name", table.get("name", kind))
            label = f"furniture[{i}] {name!r}"
            if any(other.name == name for other in items):
                self.fail(label, "name used twice; give each piece its own name")
            item = Furniture(
                type=kind,
                name=name,
                x=self.number(f"{label} x", table["x"]),
                y=self.number(f"{label} y", table["y"]),
                yaw=self.yaw(f"{label} yaw", table.get("yaw", 0.0)),
                width=self.number(
                    f"{label} width", table["width"], 0.0, MAX_FURNITURE_M, above_low=True
                ),
                depth=self.number(
                    f"{label} depth", table["depth"], 0.0, MAX_FURNITURE_M, above_low=True
                ),
            )
            corners = item.corners()
            tol = TOUCH_TOLERANCE_M
            if (
                corners[:, 0].min() < -tol
                or corners[:, 1].min() < -tol
                or corners[:, 0].max() > width + tol
                or corners[:, 1].max() > depth + tol
            ):
                self.fail(label, f"footprint reaches outside the {width} x {depth} m room")
            lo, hi = corners.min(axis=0) - tol, corners.max(axis=0) + tol
            for j, (a, b) in enumerate(walls):
                if (
                    max(a[0], b[0]) < lo[0]
                    or min(a[0], b[0]) > hi[0]
                    or max(a[1], b[1]) < lo[1]
                    or min(a[1], b[1]) > hi[1]
                ):
                    continue  # the wall's box misses the footprint's: it cannot cross it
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
        self.count("script", raw, MAX_SCRIPT_STEPS)
        steps = []
        for i, table in enumerate(raw):
            label = f"script[{i}]"
            self.keys(label, table, _STEP_KEYS, required=("activity", "furniture", "duration_s"))
            activity = table["activity"]
            if not isinstance(activity, str) or activity not in DAILY_ACTIVITIES:
                self.fail(
                    label,
                    f"unknown activity {validate.show(activity)} "
                    f"(known: {', '.join(DAILY_ACTIVITIES)})",
                )
            ref = table["furniture"]
            if isinstance(ref, bool) or not isinstance(ref, (int, str)):
                self.fail(label, f"furniture must be an index or a name, got {validate.show(ref)}")
            if isinstance(ref, int):
                if not 0 <= ref < len(furniture):
                    self.fail(
                        label,
                        f"furniture index {ref} does not exist "
                        f"(there are {len(furniture)} pieces, 0-{len(furniture) - 1})",
                    )
                index = ref
            else:
                names = [item.name for item in furniture]
                if ref not in names:
                    self.fail(
                        label, f"furniture {ref!r} does not exist (known: {', '.join(names)})"
                    )
                index = names.index(ref)
            duration = self.number(
                f"{label} duration_s", table["duration_s"], 0.0, MAX_STEP_S, above_low=True
            )
            steps.append(ScriptStep(activity=activity, furniture_index=index, duration_s=duration))
        total = sum(step.duration_s for step in steps)
        if total > MAX_SCRIPT_S:
            self.fail(
                "script",
                f"the steps last {total:g} s in all, more than the "
                f"{MAX_SCRIPT_S:g} s (a day) a script may last; shorten them",
            )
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
        yaw = self.yaw(f"{item} yaw", pose.get("yaw", 0.0))
        if not (0 < x < width and 0 < y < depth):
            self.fail(item, f"({x}, {y}) lies outside the {width} x {depth} m room")
        return (x, y, yaw)


def segment_distances(
    segments: np.ndarray, x: float | np.ndarray, y: float | np.ndarray, angles_rad: ArrayLike
) -> np.ndarray:
    """Distance (m) from (x, y) along each map bearing to the first of ``segments``
    ((n, 2, 2) array of end points), ``inf`` where a ray meets none.  ``x`` and ``y`` are
    one origin for every ray, or arrays of one per ray."""
    angles = np.atleast_1d(np.asarray(angles_rad, dtype=float))
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    seg = np.asarray(segments, dtype=float)
    if np.ndim(x) or np.ndim(y):
        x = np.broadcast_to(np.asarray(x, dtype=float), angles.shape)[:, None]
        y = np.broadcast_to(np.asarray(y, dtype=float), angles.shape)[:, None]
    ax, ay = seg[:, 0, 0] - x, seg[:, 0, 1] - y
    ex, ey = seg[:, 1, 0] - seg[:, 0, 0], seg[:, 1, 1] - seg[:, 0, 1]
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ax * ey - ay * ex) / denom
        s = (ax * dy - ay * dx) / denom
    hit = (np.abs(denom) > 1e-12) & (t >= 0) & (s >= 0) & (s <= 1)
    return np.where(hit, t, np.inf).min(axis=1)
