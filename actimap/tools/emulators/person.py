"""The simulated person: a script of daily activities turned into a timed day.

``Person(world, seed)`` plans everything at construction — walking paths between furniture
(A* on a grid of the floor that keeps clear of walls and furniture, then straightened),
turns, sitting down and getting up, lying down, and the activity itself with its hand
gestures — so the whole day is a pure function of world time.  It answers two kinds of
question: what the sensors read (``imu``, ``imu_block``, ``accel_g``; see
:mod:`tools.emulators.motion`) and the ground truth the system is scored on
(``steps``: per script step the furniture, the daily activity, the time span and where the
person was; ``body_segments``: the body activity over time; ``state(t)``).

Where the person does an activity: lying, or sitting on a bed, sofa or chair happens *on*
it (the pelvis inside its footprint); everything else happens at an approach point in front
of the furniture's front side, standing (sink, refrigerator, worktop, shelf) or sitting on
an implied chair (table, desk).
"""

from __future__ import annotations

import heapq
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.errors import InputError
from actimap.host.geometry import wrap_mod
from actimap.tools.emulators import gestures
from actimap.tools.emulators.motion import (
    N_CHANNELS,
    PX,
    PY,
    TRUNK_PITCH,
    YAW,
    Hold,
    ImuBlock,
    ImuReading,
    MotionConfig,
    Movement,
    Subject,
    Sway,
    Transition,
    Turn,
    Walk,
    adxl_readings,
    posture_pose,
    sensor_readings,
)
from actimap.tools.emulators.world import WORLDS_DIR, ScriptStep, World
from actimap.vocabulary import DAILY_ACTIVITIES

#: The posture each daily activity is done in (on a seat, "standing" becomes sitting).
ACTIVITY_POSTURE = {
    "lying": "lying",
    "using_sink": "standing",
    "opening_fridge": "standing",
    "eating": "sitting",
    "sitting_on_sofa": "sitting",
    "sitting_on_chair": "sitting",
    "cooking": "standing",
    "reading": "standing",
    "using_computer": "sitting",
}
#: The furniture a random subject does each activity at.
ACTIVITY_FURNITURE = {
    "lying": "bed",
    "using_sink": "bath_sink",
    "opening_fridge": "refrigerator",
    "eating": "table",
    "sitting_on_sofa": "sofa",
    "sitting_on_chair": "chair",
    "cooking": "kitchen_counter",
    "reading": "shelf",
    "using_computer": "desk",
}
SEATS = frozenset(("bed", "sofa", "chair"))
POSTURE_LABEL = {
    "standing": "standing",
    "sitting": "sitting",
    "sitting_reclined": "sitting",
    "lying": "lying",
}

BODY_RADIUS_M = 0.20  # a walking person's centre keeps at least this far from obstacles
PLAN_CLEARANCE_M = 0.28  # the planner's grid keeps this far, leaving room for smoothing
GRID_CELL_M = 0.1
STAND_OFF_M = 0.38  # body centre in front of a sink, refrigerator, worktop, shelf
TABLE_STAND_M = 0.50  # standing at a table or desk before sitting down
TABLE_SEAT_M = 0.42  # sitting at a table or desk (on an implied chair)
SEAT_STAND_M = 0.35  # standing in front of a seat before sitting on it
LEAN_RAD = math.radians(32)  # forward trunk lean at mid sit-to-stand
SETTLE_S = 0.8  # sitting on the bed's edge between sitting down and lying down
HOUSEHOLD_WORLD = WORLDS_DIR / "household.toml"
#: ``imu(t)`` and ``accel_g(t)`` read a grid of this step (200 Hz, the VN-100's fastest
#: output rate; every VN-100 and ADXL362 rate up to 200 Hz lands on it), computed a block
#: at a time so an emulator asking for one sample at a time stays cheap.
TICK_S = 0.005
TICKS_PER_BLOCK = 200


@dataclass(frozen=True)
class PersonState:
    """Where the person is and what they do at one instant (map frame, radians)."""

    x: float
    y: float
    yaw: float
    body_activity: str
    daily_activity: str | None
    furniture_index: int | None
    step_index: int | None


@dataclass(frozen=True)
class StepTruth:
    """Ground truth of one script step.

    The person leaves the previous place at ``t_depart``, arrives in front of the furniture
    at ``t_arrive``, performs ``activity`` over [``t_start``, ``t_end``) at ``place`` (the
    pelvis position, map frame — on the sofa, in front of the sink) and is standing again at
    ``t_leave``.
    """

    index: int
    activity: str
    furniture_index: int
    furniture_type: str
    furniture_name: str
    posture: str
    place: tuple
    t_depart: float
    t_arrive: float
    t_start: float
    t_end: float
    t_leave: float


@dataclass(frozen=True)
class BodySegment:
    t0: float
    t1: float
    label: str


@dataclass(frozen=True)
class _Phase:
    t0: float
    movement: Movement


class FloorPlan:
    """Walking paths through a world: A* over free grid cells, then straightened."""

    def __init__(
        self, world: World, cell: float = GRID_CELL_M, clearance: float = PLAN_CLEARANCE_M
    ) -> None:
        self.world = world
        self.cell = cell
        self.clearance = clearance
        self.nx = max(int(world.width / cell), 1)
        self.ny = max(int(world.depth / cell), 1)
        xs = (np.arange(self.nx) + 0.5) * world.width / self.nx
        ys = (np.arange(self.ny) + 0.5) * world.depth / self.ny
        self.xs, self.ys = xs, ys
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        self.room = world.clearance(np.stack([gx, gy], -1), body="person")
        self.free = self.room >= clearance

    def _cell_of(self, point):
        i = int(np.clip(point[0] / self.world.width * self.nx, 0, self.nx - 1))
        j = int(np.clip(point[1] / self.world.depth * self.ny, 0, self.ny - 1))
        return i, j

    def _centre(self, cell):
        return (float(self.xs[cell[0]]), float(self.ys[cell[1]]))

    def line_clear(
        self, a: Sequence[float], b: Sequence[float], clearance: float = BODY_RADIUS_M
    ) -> bool:
        """True if a body of ``clearance`` radius can move straight from a to b."""
        length = math.dist(a, b)
        n = max(int(length / 0.04) + 2, 2)
        pts = np.linspace(a, b, n)
        return bool((self.world.clearance(pts, body="person") >= clearance).all())

    def _snap(self, point):
        """The free cell nearest ``point`` that a body can reach from it in a straight line."""
        ci, cj = self._cell_of(point)
        best = None
        reach = int(math.ceil(0.8 / self.cell))
        for i in range(max(ci - reach, 0), min(ci + reach + 1, self.nx)):
            for j in range(max(cj - reach, 0), min(cj + reach + 1, self.ny)):
                if not self.free[i, j]:
                    continue
                d = math.dist(point, self._centre((i, j)))
                if best is None or d < best[0]:
                    if self.line_clear(point, self._centre((i, j))):
                        best = (d, (i, j))
        return None if best is None else best[1]

    def path(self, start: Sequence[float], goal: Sequence[float]) -> list[tuple[float, ...]] | None:
        """A polyline [(x, y), ...] from start to goal, or None if no way exists."""
        start, goal = tuple(map(float, start)), tuple(map(float, goal))
        if self.line_clear(start, goal, self.clearance) or (
            math.dist(start, goal) < 0.6 and self.line_clear(start, goal)
        ):
            return [start, goal]
        a, b = self._snap(start), self._snap(goal)
        if a is None or b is None:
            return None
        cells = self._astar(a, b)
        if cells is None:
            return None
        points = [start] + [self._centre(c) for c in cells] + [goal]
        return self._straighten(points)

    def _astar(self, a, b):
        penalty = np.maximum(0.0, 0.6 - self.room) * 2.0  # prefer the middle of corridors
        steps = [
            (di, dj, math.hypot(di, dj) * self.cell)
            for di in (-1, 0, 1)
            for dj in (-1, 0, 1)
            if di or dj
        ]
        goal = self._centre(b)
        frontier = [(0.0, 0.0, a)]
        came = {a: None}
        cost = {a: 0.0}
        while frontier:
            _, g, cur = heapq.heappop(frontier)
            if cur == b:
                out = []
                while cur is not None:
                    out.append(cur)
                    cur = came[cur]
                return out[::-1]
            if g > cost[cur]:
                continue
            for di, dj, length in steps:
                nxt = (cur[0] + di, cur[1] + dj)
                if not (0 <= nxt[0] < self.nx and 0 <= nxt[1] < self.ny) or not self.free[nxt]:
                    continue
                if (
                    di
                    and dj
                    and not (self.free[cur[0] + di, cur[1]] and self.free[cur[0], cur[1] + dj])
                ):
                    continue  # no cutting corners between blocked cells
                new = g + length * (1.0 + penalty[nxt])
                if new < cost.get(nxt, math.inf):
                    cost[nxt] = new
                    came[nxt] = cur
                    h = math.dist(self._centre(nxt), goal)
                    heapq.heappush(frontier, (new + h, new, nxt))
        return None

    def _straighten(self, points):
        """Drop waypoints while the straight line to the next one stays clear."""
        out = [points[0]]
        anchor = 0
        i = 1
        while i < len(points) - 1:
            if not self.line_clear(points[anchor], points[i + 1], self.clearance - 0.02):
                out.append(points[i])
                anchor = i
            i += 1
        out.append(points[-1])
        return out


class Person:
    """One subject living through a script in a world; see the module docstring."""

    def __init__(
        self,
        world: World,
        seed: int = 0,
        script: Sequence[ScriptStep] | None = None,
        config: MotionConfig | None = None,
    ) -> None:
        self.world = world
        self.seed = int(seed)
        self.script = list(world.script if script is None else script)
        self.subject = Subject.draw(self.seed, config or MotionConfig())
        self._phases: list[_Phase] = []
        self._labels: list[BodySegment] = []
        self.steps: list[StepTruth] = []
        #: (kind, location, block start) -> (block, readings) of recent TICK_S blocks
        self._cache: dict[Any, tuple[Any, list[Any]]] = {}
        self._cache_lock = threading.Lock()
        # Each transition's own speed, vigour and twist (MotionConfig.real_bodies); a
        # stream of its own, so the other draws are the same with or without it.
        self._transition_rng = np.random.default_rng([self.seed, 0x7EA1])
        self._plan()
        self._starts = np.array([p.t0 for p in self._phases])
        self.body_segments = _merge(self._labels)
        self._seg_starts = np.array([s.t0 for s in self.body_segments])
        self._seg_labels = np.array([s.label for s in self.body_segments])

    # ----------------------------------------------------------------- construction

    @classmethod
    def random_subject(
        cls,
        seed: int,
        world: World | None = None,
        steps: int = 12,
        config: MotionConfig | None = None,
        duration_s: tuple[float, float] = (20.0, 90.0),
    ) -> Person:
        """A subject with a random script: first every activity the world's furniture
        allows, in random order, then random ones, never the same place twice running.

        Without ``world``, the household world, which has furniture for all nine daily
        activities.  Used to synthesise training data from many seeds.
        """
        world = world or World.load(HOUSEHOLD_WORLD)
        rng = np.random.default_rng([int(seed), 0x5C817])
        options = [
            (activity, i)
            for activity in DAILY_ACTIVITIES
            for i, item in enumerate(world.furniture)
            if item.type == ACTIVITY_FURNITURE[activity]
        ]
        if not options:
            raise InputError(f"{world.source}: no furniture for any daily activity")
        by_activity: dict[str, list[int]] = {}
        for activity, i in options:
            by_activity.setdefault(activity, []).append(i)
        order = list(rng.permutation(sorted(by_activity)))
        script: list[ScriptStep] = []
        while len(script) < steps:
            if order:
                activity = order.pop(0)
            else:
                activity = str(rng.choice(sorted(by_activity)))
            place = int(rng.choice(by_activity[activity]))
            if script and script[-1].furniture_index == place and len(options) > 1:
                continue
            script.append(
                ScriptStep(activity, place, float(rng.uniform(duration_s[0], duration_s[1])))
            )
        return cls(world, seed=seed, script=script, config=config)

    def _add(self, t, movement, label):
        """Append a movement at time t; ``label`` is a str or [(fraction, label), ...]."""
        self._phases.append(_Phase(t, movement))
        end = t + movement.duration
        if isinstance(label, str):
            self._labels.append(BodySegment(t, end, label))
        else:
            edges = [f for f, _ in label] + [1.0]
            for (f0, name), f1 in zip(label, edges[1:]):
                self._labels.append(
                    BodySegment(t + f0 * movement.duration, t + f1 * movement.duration, name)
                )
        return end

    def _placement(self, activity, item):
        """(posture, on_furniture, stand (x, y, yaw), seat (x, y, yaw) or None)."""
        posture = ACTIVITY_POSTURE[activity]
        if posture == "standing" and item.type in SEATS:
            posture = "sitting"
        if posture == "sitting" and item.type == "sofa":
            posture = "sitting_reclined"
        on = item.type in SEATS and posture != "standing"
        facing_in = wrap_mod(item.yaw + math.pi)
        if posture == "standing":
            return posture, on, (*item.front_point(STAND_OFF_M), facing_in), None
        if not on:
            return (
                posture,
                on,
                (*item.front_point(TABLE_STAND_M), facing_in),
                (*item.front_point(TABLE_SEAT_M), facing_in),
            )
        edge_in = min(0.3, item.depth / 2)  # sit this far inside the front edge
        seat = item.front_point(-edge_in) if item.type != "chair" else (item.x, item.y)
        return posture, on, (*item.front_point(SEAT_STAND_M), item.yaw), (*seat, item.yaw)

    def _plan(self):
        sub = self.subject
        world = self.world
        floor = FloorPlan(world)
        x, y, yaw = world.person_start
        pose = posture_pose(sub, "standing", x, y, yaw)
        rng = np.random.default_rng([self.seed, 0xDA7])
        t = self._add(0.0, Hold(pose, 2.0, sway=Sway(rng, 2.0, {TRUNK_PITCH: 0.01})), "standing")
        for index, step in enumerate(self.script):
            item = world.furniture[step.furniture_index]
            step_rng = np.random.default_rng([self.seed, index, 0x57E9])
            posture, on, stand, seat = self._placement(step.activity, item)
            t_depart = t
            if math.dist(pose[[PX, PY]], stand[:2]) > 0.05:
                path = floor.path(tuple(pose[[PX, PY]]), stand[:2])
                if path is None:
                    raise InputError(
                        f"{world.source}: script[{index}]: no walking path to "
                        f"{item.name!r} (its front at ({stand[0]:.2f}, {stand[1]:.2f}) is "
                        "blocked or unreachable); move the furniture or turn it"
                    )
                walk = Walk(sub, path, pose)
                t = self._turn(t, pose, walk.start_yaw)
                pose = self._phases[-1].movement.end_pose
                t = self._add(t, walk, "walking")
                pose = walk.end_pose
            t = self._turn(t, pose, stand[2])
            pose = posture_pose(sub, "standing", *stand)
            t_arrive = t
            t, seated = self._sit_down(t, posture, on, item, stand, seat, pose)
            t_start = t
            held = gestures.hold(
                step.activity,
                sub,
                seated,
                step.duration_s,
                step_rng,
                standing=posture == "standing",
            )
            t = self._add(t, held, POSTURE_LABEL[posture])
            t_end = t
            t = self._get_up(t, posture, on, item, stand, seat, seated)
            self.steps.append(
                StepTruth(
                    index=index,
                    activity=step.activity,
                    furniture_index=step.furniture_index,
                    furniture_type=item.type,
                    furniture_name=item.name,
                    posture=posture,
                    place=(float(seated[PX]), float(seated[PY])),
                    t_depart=t_depart,
                    t_arrive=t_arrive,
                    t_start=t_start,
                    t_end=t_end,
                    t_leave=t,
                )
            )
        self.duration_s = t
        self._add(t, Hold(pose, 1e9), "standing")

    def _turn(self, t, pose, yaw_to):
        if abs(wrap_mod(yaw_to - pose[YAW])) < math.radians(3):
            return t
        return self._add(t, Turn(pose, yaw_to), "standing")

    def _transition(self, start, end, duration_s, lean=0.0):
        """A posture transition of the subject's ``duration_s`` and ``lean``, each varied
        per transition as the config's spread, vigour and twist say (real people do not
        stand up the same way twice)."""
        cfg = self.subject.config
        rng = self._transition_rng
        spread, vigour = rng.uniform(*cfg.transition_spread), rng.uniform(*cfg.transition_vigour)
        twist = math.radians(cfg.transition_twist_deg) * rng.uniform(-1.0, 1.0)
        return Transition(start, end, duration_s * spread, lean * vigour, twist)

    def _sit_down(self, t, posture, on, item, stand, seat, standing_pose):
        """Transitions from standing at ``stand`` into ``posture``; returns (t, held pose)."""
        sub = self.subject
        if posture == "standing":
            return t, standing_pose
        if posture != "lying":
            seated = posture_pose(sub, posture, *seat)
            t = self._add(
                t,
                self._transition(standing_pose, seated, sub.transition_s, LEAN_RAD),
                "stand_to_sit",
            )
            return t, seated
        edge = posture_pose(sub, "sitting", *seat)
        t = self._add(
            t, self._transition(standing_pose, edge, sub.transition_s, LEAN_RAD), "stand_to_sit"
        )
        t = self._add(t, Hold(edge, SETTLE_S), "sitting")
        lying = posture_pose(sub, "lying", *self._lying_spot(item, on, seat))
        t = self._add(
            t,
            self._transition(edge, lying, sub.lie_transition_s),
            [(0.0, "sitting"), (0.5, "lying")],
        )
        return t, lying

    def _get_up(self, t, posture, on, item, stand, seat, held_pose):
        sub = self.subject
        standing = posture_pose(sub, "standing", *stand)
        if posture == "standing":
            return t
        if posture == "lying":
            edge = posture_pose(sub, "sitting", *seat)
            t = self._add(
                t,
                self._transition(held_pose, edge, sub.lie_transition_s),
                [(0.0, "lying"), (0.5, "sitting")],
            )
            t = self._add(t, Hold(edge, SETTLE_S), "sitting")
            held_pose = edge
        return self._add(
            t, self._transition(held_pose, standing, sub.transition_s, LEAN_RAD), "sit_to_stand"
        )

    @staticmethod
    def _lying_spot(item, on, seat):
        """Lying: pelvis mid-furniture, feet toward its local -y (head at its +y end)."""
        if on:
            return item.x, item.y, wrap_mod(item.yaw - math.pi / 2)
        return seat[0], seat[1], wrap_mod(item.yaw - math.pi / 2)

    # ----------------------------------------------------------------- kinematics

    def channels(self, times: ArrayLike) -> np.ndarray:
        """Body channels (n, 13) at world ``times`` (see :mod:`tools.emulators.motion`)."""
        t = np.asarray(times, float)
        idx = np.minimum(
            np.maximum(np.searchsorted(self._starts, t, side="right") - 1, 0), len(self._phases) - 1
        )
        if len(t) == 1:  # the emulators' one-instant questions: no grouping by phase
            phase = self._phases[idx[0]]
            out = phase.movement.channels(np.maximum(t - phase.t0, 0.0))
        else:
            out = np.empty((len(t), N_CHANNELS))
            for k in np.unique(idx):
                sel = idx == k
                phase = self._phases[k]
                out[sel] = phase.movement.channels(np.maximum(t[sel] - phase.t0, 0.0))
        amplitude, freq_hz, phase0 = self.subject.breathing
        if amplitude:  # breathing rocks the trunk all day, whatever else it does
            out[:, TRUNK_PITCH] += amplitude * np.sin(2 * np.pi * freq_hz * t + phase0)
        return out

    def floor_xy(self, t: float) -> tuple[float, float]:
        """Pelvis (x, y) on the floor (m, map) at world time ``t``: ``channels``' PX, PY."""
        t = float(t)
        k = min(
            max(int(np.searchsorted(self._starts, t, side="right")) - 1, 0), len(self._phases) - 1
        )
        phase = self._phases[k]
        return phase.movement.floor_xy(max(t - phase.t0, 0.0))

    def imu_at(self, times: ArrayLike, location: str) -> ImuBlock:
        """VN-100 readings at arbitrary world times (an ImuBlock of arrays)."""
        return sensor_readings(self.channels, times, self.subject, self.seed, location)

    def imu_block(self, t0: float, n: int, period_s: float, location: str) -> ImuBlock:
        """``n`` VN-100 readings from ``t0`` every ``period_s``: an ImuBlock of arrays."""
        return self.imu_at(t0 + np.arange(int(n)) * float(period_s), location)

    def _tick_sample(self, kind, t, location):
        """Row ``t`` (rounded to TICK_S) of a cached block of ``kind`` readings."""
        tick = int(round(float(t) / TICK_S))
        block, row = divmod(tick, TICKS_PER_BLOCK)
        key = (kind, location)
        with self._cache_lock:
            entry = self._cache.get(key)
        if entry is None or entry[0] != block:
            # Computed outside the lock: the other sensors' samples must not wait for it.
            times = (block * TICKS_PER_BLOCK + np.arange(TICKS_PER_BLOCK)) * TICK_S
            if kind == "imu":
                b = self.imu_at(times, location)
                data = [
                    ImuReading(*r)
                    for r in zip(
                        b.yaw_deg.tolist(),
                        b.pitch_deg.tolist(),
                        b.roll_deg.tolist(),
                        map(tuple, b.mag_gauss.tolist()),
                        map(tuple, b.accel_mps2.tolist()),
                        map(tuple, b.gyro_rps.tolist()),
                    )
                ]
            else:
                data = [tuple(r) for r in self.accel_g_at(times, location).tolist()]
            entry = (block, data)
            with self._cache_lock:
                self._cache[key] = entry
        return entry[1], row

    def imu(self, t: float, location: str) -> ImuReading:
        """One VN-100 reading (floats and 3-tuples) at world time ``t`` on the TICK_S grid."""
        readings, i = self._tick_sample("imu", t, location)
        return readings[i]

    def accel_g_at(self, times: ArrayLike, location: str) -> np.ndarray:
        """The node's ADXL362 view (n, 3) in g at world times (its own axes: z up)."""
        return adxl_readings(self.channels, times, self.subject, self.seed, location)

    def accel_g_block(self, t0: float, n: int, period_s: float, location: str) -> np.ndarray:
        """``n`` ADXL362 readings (n, 3) in g from ``t0`` every ``period_s``."""
        return self.accel_g_at(t0 + np.arange(int(n)) * float(period_s), location)

    def accel_g(self, t: float, location: str) -> tuple[float, float, float]:
        """The ADXL362's (x, y, z) in g at world time ``t`` on the TICK_S grid."""
        rows, i = self._tick_sample("adxl", t, location)
        return rows[i]

    # ----------------------------------------------------------------- ground truth

    def body_activities(self, times: ArrayLike) -> np.ndarray:
        """Body activity label at each world time (numpy array of str)."""
        t = np.asarray(times, float)
        idx = np.minimum(
            np.maximum(np.searchsorted(self._seg_starts, t, side="right") - 1, 0),
            len(self.body_segments) - 1,
        )
        return self._seg_labels[idx]

    def daily_activities(self, times: ArrayLike) -> np.ndarray:
        """Daily activity at each world time ('' outside the activity holds)."""
        t = np.asarray(times, float)
        out = np.full(len(t), "", dtype=object)
        for step in self.steps:
            out[(t >= step.t_start) & (t < step.t_end)] = step.activity
        return out.astype(str)

    def step_at(self, t: float) -> StepTruth | None:
        """The script step under way at ``t`` (walking to it or doing it), or None."""
        for step in self.steps:
            if step.t_depart <= t < step.t_leave:
                return step
        return None

    def state(self, t: float) -> PersonState:
        """Where the person is and what they do at world time ``t``."""
        ch = self.channels(np.array([float(t)]))[0]
        step = self.step_at(t)
        daily = step.activity if step is not None and step.t_start <= t < step.t_end else None
        return PersonState(
            x=float(ch[PX]),
            y=float(ch[PY]),
            yaw=float(wrap_mod(ch[YAW])),
            body_activity=str(self.body_activities(np.array([float(t)]))[0]),
            daily_activity=daily,
            furniture_index=None if step is None else step.furniture_index,
            step_index=None if step is None else step.index,
        )

    def walks(self) -> list[tuple[float, float, Walk]]:
        """(t0, t1, Walk) of every walking phase, for checks and plots."""
        return [
            (p.t0, p.t0 + p.movement.duration, p.movement)
            for p in self._phases
            if isinstance(p.movement, Walk)
        ]


def _merge(segments):
    """Join neighbouring body segments with the same label."""
    out = []
    for seg in segments:
        if seg.t1 <= seg.t0:
            continue
        if out and out[-1].label == seg.label:
            out[-1] = BodySegment(out[-1].t0, seg.t1, seg.label)
        else:
            out.append(seg)
    return out
