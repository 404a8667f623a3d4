"""The person follower: keep the person a set distance ahead, safely (paper §6.1).

A pure state machine: feed it the tracker's :class:`PersonFix` records and the laser's
:class:`LaserScan` records as they arrive, and ask :meth:`Follower.command` for the body
velocity to drive now (``v_mps`` forward, ``w_rps`` counter-clockwise).  Nothing here reads
a clock: time is the ``t`` of the messages and of the call, so a recorded session replays
to the same commands.

- **Following.**  Turn toward the person (``w = gain_w * bearing``) and close the range
  error (``v = gain_v * (range - distance_m)``), plus the speed at which the person walks
  away (from the range rate of successive fixes and the robot's own speed, smoothed over
  ``speed_smoothing_s``) so a walking person is followed without a standing lag; drive
  forward less the further off-axis the person is, so the robot turns before it drives.
  Backing away (slowly) is allowed only when the person comes closer than
  ``distance_m - back_off_m``.
- **Bounds.**  ``|v| <= v_max_mps``, ``|w| <= w_max_rps``; both change by at most
  ``a_max_mps2 * dt`` and ``alpha_max_rps2 * dt`` per call, except that a safety stop
  cuts forward speed at once (the base then brakes as hard as it can).
- **Watching.**  Only weak fixes lately (a person lying down shows a wide, low blob; one
  half out of the frame is cut off): turn to keep them centred, and close in only when they
  are more than ``watch_chase_m`` beyond the set distance; no reason to search.
- **Lost.**  No fix with ``confidence >= min_confidence`` for ``lost_after_s``: with the
  robot's map pose known (:meth:`on_pose`), drive to where the person was last seen, led on
  by up to ``lead_m`` along their way (state ``seeking``: they went round a corner or
  through a door; with a ``planner``, round the walls), then turn in place toward the
  side they were last seen on (``searching``, one turn); not there, press on
  ``press_on_m`` further along their way and search again (``press_on_times``), then turn at
  half that
  rate (``scanning``) until they walk into view; without a pose, ramp down to a stop and
  wait (``lost``).  While lost, leg-sized clusters in the laser scan near the person's
  last position (gated by walking speed) move that goal onto them.  With the wearer's
  dead-reckoned position (:meth:`on_wearer`, from the waist node), the goal follows it for
  as long as they walk on out of view, and legs are looked for near it; once it says they
  stopped there the robot faces that point and, not seeing them from where it stands, goes
  to a spot the map gives a line of sight from (``viewpoint``) instead of turning full
  circle.  A goal it cannot reach (the plan ends short of it, or its time budget runs
  out) is given up, and nose to an obstacle it turns out: nothing is waited on forever.
- **Obstacles.**  From the newest scan: the free travel ahead of the round base (radius
  ``robot_radius_m``) before it would touch a scan point.  Closer than
  ``stop_clearance_m``: no forward motion (state ``blocked``); turning in place is still
  allowed, since a round base sweeps no new floor when it spins.  Between stop and
  ``slow_clearance_m`` forward speed is scaled down.  Points near the front on either side
  steer the robot away from them.  With ``require_scan`` and no scan newer than
  ``scan_max_age_s``, the robot is blind and does not drive forward either.
- **First look.**  Before the camera has ever seen the person, the robot turns toward the
  nearest leg-sized cluster of the scan within ``first_look_m`` (not on a mapped wall) at
  the search rate — the laser sees 240°, the camera 60° — and only with none turns round
  slowly (``scanning``).  Turning one fixed way round, a generated home's robot took 24 s
  to face a person 60° to its right, by which time they had gone into the bathroom.
- **Detour.**  Following a person seen beyond an obstacle (across a table, past a chair)
  turns the robot toward them, and a blocked robot may only turn: it stood facing the
  table's leg for a whole activity, 6 m from the sofa the person sat on, where the laser
  cannot range them and the camera's apparent size is a metre out.  Blocked for
  ``detour_after_s`` with the person more than ``detour_m`` beyond the set distance, the
  robot follows the planner's path to them (state ``detouring``) for ``detour_hold_s``,
  renewed while it is still blocked or still far; round the obstacle, the chase resumes.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from actimap.host.geometry import to_parent, wrap
from actimap.host.perception.legs import leg_clusters, scan_points
from actimap.host.tuning import tunable

Point = tuple[float, float]
#: ``planner(start, goal)``: a path of map points round the walls, or None (no way there)
Planner = Callable[[Point, Point], list[Point] | None]
#: ``viewpoint(robot, person, tried, approach)``: a reachable spot that sees the person,
#: or None; ``approach`` a point the person walked over on their way there, or None
Viewpoint = Callable[[Point, Point, tuple[Point, ...], Point | None], Point | None]
#: ``wall_at(x, y)``: the map holds a wall at that map point
WallAt = Callable[[float, float], bool]


class DriveCommand(NamedTuple):
    """Body velocity to command: forward m/s, counter-clockwise rad/s, and why."""

    v_mps: float
    w_rps: float
    state: str  # idle | following | lost | blocked


@dataclass(frozen=True)
class FollowerConfig:
    """Tuning of :class:`Follower` (the module docstring says what each rule does with it).

    Lengths in metres, speeds in m/s and rad/s, times in seconds.  A robot config's
    ``[follower]`` table may set any field (docs/robot.example.toml).  Turns are gentle
    (``w_max_rps`` 1 rad/s, ``search_w_rps`` 0.4 rad/s): the URG-04LX sweeps for 0.1 s, and
    a base spinning fast smears scans and outruns odometry's heading.
    """

    distance_m: float = tunable(1.0, 0.3, 5.0)  # the camera and laser see to ~5.6 m
    v_max_mps: float = tunable(0.5, 0.01, 2.0)
    w_max_rps: float = tunable(1.0, 0.01, 6.0)
    a_max_mps2: float = tunable(0.8, 0.01, 10.0)
    alpha_max_rps2: float = tunable(6.0, 0.01, 50.0)
    gain_v: float = tunable(1.5, 0.0, 20.0)  # (m/s) per m of range error
    gain_w: float = tunable(2.5, 0.0, 20.0)  # (rad/s) per rad of bearing
    back_off_m: float = tunable(0.25, 0.0, 5.0)
    v_back_max_mps: float = tunable(0.15, 0.0, 2.0)
    min_confidence: float = tunable(0.3, 0.0, 1.0)
    lost_after_s: float = tunable(1.0, 0.05, 60.0)
    robot_radius_m: float = tunable(0.17, 0.05, 2.0)
    laser_x_m: float = tunable(0.0, -2.0, 2.0)  # the laser ahead of the base's centre
    stop_clearance_m: float = tunable(0.3, 0.0, 5.0)
    slow_clearance_m: float = tunable(0.7, 0.0, 10.0)
    avoid_radius_m: float = tunable(0.45, 0.05, 5.0)
    avoid_gain: float = tunable(1.5, 0.0, 20.0)  # rad/s at a point touching the base
    require_scan: bool = True
    scan_max_age_s: float = tunable(0.5, 0.01, 60.0)
    speed_smoothing_s: float = tunable(0.6, 0.0, 60.0)
    seek_reach_m: float = tunable(0.5, 0.05, 5.0)
    search_w_rps: float = tunable(0.4, 0.01, 6.0)
    # Replan the seek path this often; head for the point carrot_m along it
    # (carrot_near_m close to an obstacle).
    replan_s: float = tunable(1.0, 0.05, 60.0)
    carrot_m: float = tunable(0.5, 0.05, 5.0)
    carrot_near_m: float = tunable(0.2, 0.01, 5.0)
    # Where a person who vanished is looked for: lead_s of their speed on, at most lead_m.
    lead_s: float = tunable(1.5, 0.0, 60.0)
    lead_m: float = tunable(1.5, 0.0, 10.0)
    # Legs in the scan near the goal: within leg_gate_m plus walk_speed_mps per second
    # since, at most leg_gate_max_m, for leg_memory_s; once the camera is leg_after_s silent.
    leg_gate_m: float = tunable(0.5, 0.0, 5.0)
    leg_gate_max_m: float = tunable(2.5, 0.0, 20.0)
    walk_speed_mps: float = tunable(1.2, 0.0, 5.0)
    leg_memory_s: float = tunable(30.0, 0.0, 3600.0)
    press_on_m: float = tunable(1.5, 0.0, 10.0)
    press_on_times: int = tunable(2, 0, 100)
    watch_chase_m: float = tunable(1.0, 0.0, 10.0)
    leg_after_s: float = tunable(0.4, 0.0, 60.0)
    # Dead reckoning's drift per metre walked out of view (the leg gate grows by it).
    wearer_drift: float = tunable(0.1, 0.0, 1.0)
    #: A seek goal not reached within its straight-line distance at half speed plus
    #: ``seek_slack_s`` is given up (searched for from where the robot is), so a goal
    #: behind furniture is never waited on forever; a goal moving by more than
    #: ``goal_moved_m`` is a new goal with a fresh budget.
    seek_slack_s: float = tunable(10.0, 0.0, 3600.0)
    goal_moved_m: float = tunable(0.5, 0.0, 10.0)
    # Viewpoints tried per sighting lost, and facing where the person stopped within face_rad.
    viewpoint_tries: int = tunable(3, 0, 100)
    face_rad: float = tunable(0.25, 0.0, math.pi)
    # The viewpoint is chosen from where the person walked approach_m before they stopped.
    approach_m: float = tunable(0.4, 0.0, 5.0)
    # Blocked this long with the person detour_m beyond the set distance: follow the
    # planner's path to them for detour_hold_s.
    detour_after_s: float = tunable(2.0, 0.0, 60.0)
    detour_m: float = tunable(1.0, 0.0, 10.0)
    detour_hold_s: float = tunable(3.0, 0.0, 60.0)
    # Never seen yet: turn toward the nearest legs in the scan within first_look_m.
    first_look_m: float = tunable(4.0, 0.0, 10.0)


class Follower:
    """Keeps the person ``distance_m`` ahead; see the module docstring for the rules."""

    def __init__(
        self,
        config: FollowerConfig | None = None,
        *,
        planner: Planner | None = None,
        viewpoint: Viewpoint | None = None,
        wall_at: WallAt | None = None,
    ) -> None:
        self.config = config or FollowerConfig()
        #: ``planner((x, y), (gx, gy)) -> [(x, y), ...] | None`` (map frame): a path round
        #: walls when seeking; without one the robot heads straight for the goal.
        self.planner = planner
        self._path, self._path_t = None, None
        self._leg_goal, self._leg_t = None, None
        self._wearer = None  # newest WearerEstimate, or None
        #: ``wall_at(x, y) -> bool`` (map frame): the map holds a wall there, so a
        #: leg-sized cluster at that point is a door jamb or a corner, not the person.
        self.wall_at = wall_at
        self._goal_since = None  # (t, gx, gy, budget_s) of the current seek goal
        #: ``viewpoint((x, y) robot, (x, y) person, tried, approach) -> (x, y) | None``
        #: (map frame): a reachable spot with a line of sight to the person; once searching
        #: and pressing on have failed the robot goes there (up to ``viewpoint_tries``
        #: spots) rather than turning where it stands while the person sits out of view
        #: next door.  ``approach``: a point of floor the person walked over on their way
        #: there (``approach_m`` back along their dead-reckoned way) or None: it tells on
        #: which side of a wall beside them they are (planner.view_point).
        self.viewpoint = viewpoint
        self._blocked_since = None  # since when following has been blocked
        self._detour_until = None  # detouring (planned path to the person) until then
        self._detour_path, self._detour_path_t = None, None
        self._first_look = None  # robot-frame bearing of legs seen before any fix
        self._viewpoints: list[Point] = []  # spots tried since the person was last seen
        self._fix: Any = None  # newest strong PersonFix
        self._weak: Any = None  # newest weak fix
        self._last_seen: Point | None = None  # map point to seek: newest strong fix + lead
        self._last_seen_fix = None
        self._person_v = (0.0, 0.0)  # the person's map velocity, smoothed (m/s)
        self._heading = (0.0, 0.0)  # unit vector of their way when last seen walking
        self._pressed_on = 0
        self._pose: tuple[float, float, float] | None = None  # robot map pose (x, y, yaw)
        self._searched_rad = 0.0
        self._search_sign = None
        self.person_away_mps = 0.0  # how fast the person walks away from the robot
        self._scan_t = None
        self.clearance_m = math.inf  # free travel ahead, from the newest scan
        self._avoid_w = 0.0
        self._v = 0.0
        self._w = 0.0
        self._t: float | None = None

    # ------------------------------------------------------------------ inputs

    def on_person(self, fix: Any) -> None:
        """A tracker fix; weak ones (below ``min_confidence``) do not count as seeing."""
        if fix is None:
            return
        if fix.confidence < self.config.min_confidence:
            self._weak = fix
            return
        if fix.x is not None:
            prev = self._last_seen_fix
            if prev is not None and 0.0 < fix.t - prev.t <= self.config.lost_after_s:
                dt_fix = fix.t - prev.t
                vx, vy = (fix.x - prev.x) / dt_fix, (fix.y - prev.y) / dt_fix
                blend = dt_fix / (self.config.speed_smoothing_s + dt_fix)
                self._person_v = (
                    self._person_v[0] + blend * (vx - self._person_v[0]),
                    self._person_v[1] + blend * (vy - self._person_v[1]),
                )
            self._last_seen_fix = fix
            # Where to look for them if they vanish: a little on along their way (through
            # the door they were heading for), up to ``lead_m``.
            lead = min(math.hypot(*self._person_v) * self.config.lead_s, self.config.lead_m)
            speed = math.hypot(*self._person_v)
            ux, uy = (
                (self._person_v[0] / speed, self._person_v[1] / speed)
                if speed > 0.2
                else (0.0, 0.0)
            )
            self._last_seen = (fix.x + ux * lead, fix.y + uy * lead)
            self._heading = (ux, uy)
            self._pressed_on = 0
        self._searched_rad = 0.0
        self._search_sign = None
        self._path_t = None  # a fresh sighting: plan anew if it is lost again
        self._viewpoints = []
        self._leg_goal = None
        last = self._fix
        dt = fix.t - last.t if last is not None else 0.0
        if last is not None and 0.0 < dt <= self.config.lost_after_s:
            # Range rate = the person's speed away minus the robot's speed toward them.
            away = (fix.range_m - last.range_m) / dt + self._v * math.cos(fix.bearing_rad)
            blend = dt / (self.config.speed_smoothing_s + dt)
            self.person_away_mps += blend * (away - self.person_away_mps)
        elif last is None or dt > self.config.lost_after_s:
            self.person_away_mps = 0.0
        self._fix = fix

    def on_pose(self, x: float, y: float, yaw: float) -> None:
        """The robot's pose in the map (SLAM), so a lost person can be looked for."""
        self._pose = (x, y, yaw)

    def on_wearer(self, estimate: Any) -> None:
        """The wearer's dead-reckoned map position
        (:class:`~host.perception.wearer.WearerEstimate`) or None.  While they walk on out
        of view the seek goal goes with them; once they stop it stays where they stopped
        (and pressing on may move it from there)."""
        previous, self._wearer = self._wearer, estimate
        fix = self._last_seen_fix
        if estimate is None or fix is None or estimate.fix_t < fix.t or estimate.walked_m <= 0:
            return
        if (
            previous is not None
            and previous.fix_t == estimate.fix_t
            and previous.walked_m == estimate.walked_m
        ):
            return
        self._last_seen = (estimate.x, estimate.y)
        self._heading = (math.cos(estimate.heading_rad), math.sin(estimate.heading_rad))
        self._searched_rad, self._pressed_on = 0.0, 0

    def on_scan(self, scan: Any) -> None:
        """A laser scan (REP-117 ranges): updates the clearance ahead and the side push."""
        x, y = scan_points(scan)
        x = x + self.config.laser_x_m
        self.clearance_m = free_travel_m(x, y, self.config.robot_radius_m)
        self._avoid_w = self._side_push(x, y)
        self._scan_t = scan.t
        self._legs_in_scan(scan.t, x, y)
        if self._fix is None:
            self._first_look = self._nearest_legs(x, y)

    def _nearest_legs(self, x, y):
        """Robot-frame bearing of the nearest leg-sized cluster within ``first_look_m``
        that is not on a mapped wall, or None."""
        best, best_r = None, self.config.first_look_m
        for lx, ly in leg_clusters(x, y):
            r = math.hypot(lx, ly)
            if r < best_r and (
                self.wall_at is None
                or self._pose is None
                or not self.wall_at(*to_parent(self._pose, lx, ly))
            ):
                best, best_r = math.atan2(ly, lx), r
        return best

    def _legs_in_scan(self, t, x, y):
        """Out of the camera's view, find the person's legs in the scan near where they were
        last seen (gated by how far they can have walked since) and keep the seek goal on
        them: the laser sees 240°, round the door frame the camera lost them behind."""
        fix = self._last_seen_fix
        if self._pose is None or fix is None or fix.x is None:
            return
        since = t - fix.t
        if since <= self.config.leg_after_s or since > self.config.leg_memory_s:
            return
        wearer = self._wearer
        if self._leg_goal is not None and (wearer is None or t - self._leg_t <= 1.0):
            gx, gy = self._leg_goal
            gate = self.config.leg_gate_m + self.config.walk_speed_mps * min(t - self._leg_t, 2.0)
        elif wearer is not None and wearer.fix_t >= fix.t:
            # Dead reckoning drifts by a fraction of the distance walked out of view.
            gx, gy = wearer.x, wearer.y
            gate = self.config.leg_gate_m + self.config.wearer_drift * wearer.walked_m
        else:
            gx, gy = fix.x, fix.y
            gate = self.config.leg_gate_m + self.config.walk_speed_mps * since
        best, best_d = None, min(gate, self.config.leg_gate_max_m)
        for lx, ly in leg_clusters(x, y):
            mx, my = to_parent(self._pose, lx, ly)
            d = math.hypot(mx - gx, my - gy)
            if d < best_d and (self.wall_at is None or not self.wall_at(mx, my)):
                best, best_d = (mx, my), d
        if best is not None:
            self._leg_goal, self._leg_t = best, t
            self._last_seen = best
            self._searched_rad = 0.0

    def _side_push(self, x, y):
        """Turn rate away from points close beside the front half of the base."""
        r = self.config.robot_radius_m
        gap = np.hypot(x, y) - r
        near = (x > -0.05) & (gap < self.config.avoid_radius_m - r) & (np.abs(y) > 1e-3)
        if not near.any():
            return 0.0
        reach = self.config.avoid_radius_m - r
        push = (reach - np.maximum(gap[near], 0.02)) / reach  # 0 at the edge of reach, ~1 touching
        # A point on the left (y > 0) pushes clockwise (negative w), and vice versa.
        strongest_left = push[y[near] > 0].max(initial=0.0)
        strongest_right = push[y[near] < 0].max(initial=0.0)
        return self.config.avoid_gain * (strongest_right - strongest_left)

    # ------------------------------------------------------------------ output

    def command(self, t: float) -> DriveCommand:
        """The body velocity to drive at time ``t`` (s)."""
        dt = 0.0 if self._t is None else min(max(t - self._t, 0.0), 0.5)
        self._t = t
        fix = self._fix
        seen = fix is not None and t - fix.t <= self.config.lost_after_s
        weak = self._weak is not None and t - self._weak.t <= self.config.lost_after_s
        if seen:
            v_goal, w_goal = self._chase(fix)
            state = "following"
            detour = self._detour(t, fix, v_goal)
            if detour is not None:
                v_goal, w_goal = detour
                state = "detouring"
        elif weak:
            # Keep them in view (a cut-off blob turns strong again once centred); close in
            # only if they are well beyond the set distance — a lying person is not chased.
            v_goal, w_goal = self._chase(self._weak)
            if self._weak.range_m < self.config.distance_m + self.config.watch_chase_m:
                v_goal = 0.0
            state = "watching"
        elif fix is not None and self._pose is not None and self._last_seen is not None:
            v_goal, w_goal, state = self._seek(fix, t, dt)
        elif fix is None and self._pose is not None:
            # Never seen yet, and the robot can look: toward legs in the scan, else turn
            # round slowly until they show.
            if self._first_look is not None:
                turn = math.copysign(self.config.search_w_rps, self._first_look)
                v_goal, w_goal, state = 0.0, turn, "searching"
            else:
                v_goal, w_goal, state = 0.0, self.config.search_w_rps / 2.0, "scanning"
        else:
            v_goal, w_goal = 0.0, 0.0
            state = "idle" if fix is None else "lost"
        blind = self.config.require_scan and (
            self._scan_t is None or t - self._scan_t > self.config.scan_max_age_s
        )
        clearance = -math.inf if blind else self.clearance_m
        if (seen or state == "seeking") and not blind:
            w_goal += self._avoid_w
        if not seen:
            self._blocked_since = self._detour_until = self._detour_path_t = None
        if clearance < self.config.stop_clearance_m:
            if v_goal > 0 or self._v > 0:
                state = "blocked" if state == "following" else state
            v_goal = min(v_goal, 0.0)
            self._v = min(self._v, 0.0)  # safety stop: at once, not ramped
            if state == "seeking" and abs(w_goal) < self.config.search_w_rps:
                # Nose to an obstacle with the way on straight ahead: standing there would
                # wait forever, so turn out (away from the nearer side) until it is clear.
                w_goal = math.copysign(self.config.search_w_rps, w_goal or 1.0)
        elif clearance < self.config.slow_clearance_m:
            scale = (clearance - self.config.stop_clearance_m) / (
                self.config.slow_clearance_m - self.config.stop_clearance_m
            )
            v_goal = min(v_goal, self.config.v_max_mps * scale)
        w_goal = _clamp(w_goal, self.config.w_max_rps)
        self._v = self._v + _clamp(v_goal - self._v, self.config.a_max_mps2 * dt)
        self._w = self._w + _clamp(w_goal - self._w, self.config.alpha_max_rps2 * dt)
        return DriveCommand(self._v, self._w, state)

    def _seek(self, fix, t, dt):
        """Lost: to the last place the person was seen, then a turn toward their side."""
        x, y, yaw = self._pose
        gx, gy = self._last_seen
        range_m = math.hypot(gx - x, gy - y)
        # Close enough — or as close as the furniture in the way lets it get.
        walled_off = (
            self.clearance_m < self.config.slow_clearance_m
            and range_m < 2 * self.config.seek_reach_m
        )
        if (
            range_m > self.config.seek_reach_m
            and not walled_off
            and not self._overdue(t, gx, gy, range_m)
        ):
            carrot = self._carrot(t, x, y, gx, gy)
            if carrot is not None:
                cx, cy = carrot
                bearing = wrap(math.atan2(cy - y, cx - x) - yaw)
                facing = max(0.0, 1.0 - abs(bearing) / (math.pi / 3))
                v_goal = (
                    min(
                        self.config.gain_v * (range_m - self.config.seek_reach_m) + 0.1,
                        self.config.v_max_mps,
                    )
                    * facing
                )
                return v_goal, self.config.gain_w * bearing, "seeking"
        stopped = self._stopped_out_of_view()
        if (
            stopped is not None
            and self.viewpoint is not None
            and len(self._viewpoints) < self.config.viewpoint_tries
        ):
            # The waist node says where they stopped: face that, and if they are not in
            # view from here, look from a spot the map gives a line of sight from (round
            # the door frame of the bathroom they went into) rather than turn full circle.
            bearing = wrap(math.atan2(stopped[1] - y, stopped[0] - x) - yaw)
            if abs(bearing) > self.config.face_rad:
                return (
                    0.0,
                    _clamp(self.config.gain_w * bearing, self.config.search_w_rps),
                    "searching",
                )
            spot = self._next_viewpoint(x, y, here=True)
            if spot is not None:
                self._viewpoints.append(spot)
                self._new_goal(spot)
                return 0.0, 0.0, "seeking"
        self._searched_rad += abs(self._w) * dt
        if self._search_sign is None:
            # The way the robot was turning to keep them in view, else the side last seen.
            self._search_sign = math.copysign(
                1.0, self._w if abs(self._w) > 0.1 else (wrap(fix.bearing_rad) or 1.0)
            )
        turn = self._search_sign * self.config.search_w_rps
        if self._searched_rad < 2 * math.pi:
            return 0.0, turn, "searching"
        if self._pressed_on < self.config.press_on_times and self._heading != (0.0, 0.0):
            # Not here: they went on (through a door, round a corner); so does the robot.
            self._pressed_on += 1
            self._new_goal(
                (
                    gx + self._heading[0] * self.config.press_on_m,
                    gy + self._heading[1] * self.config.press_on_m,
                )
            )
            return 0.0, 0.0, "seeking"
        spot = self._next_viewpoint(x, y)
        if spot is not None:
            # Still not in view: go where the map gives a line of sight to where they are
            # thought to be (round the table, into the room they went into), and look again.
            self._viewpoints.append(spot)
            self._new_goal(spot)
            return 0.0, 0.0, "seeking"
        # Not found in a full turn: keep looking round, slowly, until they walk into view.
        return 0.0, turn / 2.0, "scanning"

    def _detour(self, t, fix, v_goal):
        """(v, w) along the planned path to the person seen beyond an obstacle, or None
        to chase them straight (see **Detour** in the module docstring)."""
        far = fix.range_m > self.config.distance_m + self.config.detour_m
        if self.clearance_m < self.config.stop_clearance_m and v_goal > 0.0 and far:
            if self._blocked_since is None:
                self._blocked_since = t
            if t - self._blocked_since >= self.config.detour_after_s:
                self._detour_until = t + self.config.detour_hold_s
        else:
            self._blocked_since = None
        if (
            self._detour_until is None
            or t > self._detour_until
            or not far
            or self.planner is None
            or self._pose is None
            or fix.x is None
        ):
            return None
        if self.clearance_m < self.config.slow_clearance_m:
            self._detour_until = max(self._detour_until, t + self.config.detour_hold_s)
        x, y, yaw = self._pose
        if (
            self._detour_path_t is None
            or t - self._detour_path_t >= self.config.replan_s
            or t < self._detour_path_t
        ):
            self._detour_path = self.planner((x, y), (fix.x, fix.y))
            self._detour_path_t = t
        carrot = self._ahead_on(self._detour_path, x, y) if self._detour_path else None
        if carrot is None:
            # No way round, or at its end: chase again (blocked again, it waits its
            # ``detour_after_s`` before the next try).
            self._detour_until = self._detour_path_t = self._blocked_since = None
            return None
        bearing = wrap(math.atan2(carrot[1] - y, carrot[0] - x) - yaw)
        facing = max(0.0, 1.0 - abs(bearing) / (math.pi / 3))
        return self.config.v_max_mps * facing, self.config.gain_w * bearing

    def _new_goal(self, goal):
        self._last_seen = goal
        self._searched_rad, self._path_t = 0.0, None

    def _stopped_out_of_view(self):
        """Where the wearer's dead reckoning says the person stopped since the last
        sighting (they walked on out of view and stand or sit there now), or None."""
        wearer, fix = self._wearer, self._last_seen_fix
        if (
            wearer is None
            or fix is None
            or wearer.fix_t < fix.t
            or wearer.walking
            or wearer.walked_m <= 0
        ):
            return None
        return wearer.x, wearer.y

    def _next_viewpoint(self, x, y, here=False):
        """A spot with a line of sight to the person's best known position, or None;
        with ``here``, away from where the robot stands (it does not see them from it)."""
        if self.viewpoint is None or len(self._viewpoints) >= self.config.viewpoint_tries:
            return None
        wearer, fix = self._wearer, self._last_seen_fix
        approach = None
        if wearer is not None and fix is not None and wearer.fix_t >= fix.t:
            person = (wearer.x, wearer.y)
            if wearer.walked_m > self.config.approach_m:
                approach = (
                    wearer.x - self.config.approach_m * math.cos(wearer.heading_rad),
                    wearer.y - self.config.approach_m * math.sin(wearer.heading_rad),
                )
        elif fix is not None and fix.x is not None:
            person = (fix.x, fix.y)
        else:
            return None
        tried = tuple(self._viewpoints) + (((x, y),) if here else ())
        return self.viewpoint((x, y), person, tried, approach)

    def _overdue(self, t, gx, gy, range_m):
        """True once the seek goal has had its time budget (see ``seek_slack_s``)."""
        since = self._goal_since
        if since is None or math.hypot(gx - since[1], gy - since[2]) > self.config.goal_moved_m:
            budget = range_m / (0.5 * self.config.v_max_mps) + self.config.seek_slack_s
            self._goal_since = since = (t, gx, gy, budget)
        return t - since[0] > since[3]

    def _carrot(self, t, x, y, gx, gy):
        """The point to head for: ``carrot_m`` along the planned path, or the goal itself;
        None when the plan's end, short of the goal, is already reached (the goal lies
        beyond what the robot can get to: it is as close as it gets).

        Close to an obstacle the look-ahead shrinks to ``carrot_near_m``: a far carrot
        cuts the corner round a door jamb, and the turn toward it and the push away from
        the jamb cancel out with the robot stopped in front of it."""
        if self.planner is None:
            return gx, gy
        if self._path_t is None or t - self._path_t >= self.config.replan_s or t < self._path_t:
            self._path, self._path_t = self.planner((x, y), (gx, gy)), t
        if not self._path:
            return gx, gy
        carrot = self._ahead_on(self._path, x, y)
        if carrot is not None:
            return carrot
        ex, ey = self._path[-1]
        if math.hypot(ex - gx, ey - gy) > self.config.seek_reach_m:
            return None
        return gx, gy

    def _ahead_on(self, path, x, y):
        """The first point of ``path`` a look-ahead from the robot at (x, y), or None when
        the rest of the path is closer than that."""
        ahead = (
            self.config.carrot_m
            if self.clearance_m >= self.config.slow_clearance_m
            else self.config.carrot_near_m
        )
        nearest = min(range(len(path)), key=lambda k: (path[k][0] - x) ** 2 + (path[k][1] - y) ** 2)
        for px, py in path[nearest:]:
            if math.hypot(px - x, py - y) >= ahead:
                return px, py
        return None

    def _chase(self, fix):
        error_m = fix.range_m - self.config.distance_m
        bearing = wrap(fix.bearing_rad)
        w_goal = self.config.gain_w * bearing
        walking_away = max(self.person_away_mps, 0.0)
        if error_m >= 0 or walking_away > 0:
            facing = max(0.0, 1.0 - abs(bearing) / (math.pi / 3))
            v_goal = (
                max(min(walking_away + self.config.gain_v * error_m, self.config.v_max_mps), 0.0)
                * facing
            )
        elif error_m < -self.config.back_off_m:
            v_goal = max(
                self.config.gain_v * (error_m + self.config.back_off_m), -self.config.v_back_max_mps
            )
        else:
            v_goal = 0.0
        return v_goal, w_goal


def free_travel_m(x: np.ndarray, y: np.ndarray, radius_m: float) -> float:
    """How far (m) a disc of ``radius_m`` at the origin can drive along +x before touching
    one of the points (x, y) (robot frame); ``inf`` if none lies in its path."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    in_path = (np.abs(y) < radius_m) & (x > 0)
    if not in_path.any():
        return math.inf
    travel = x[in_path] - np.sqrt(radius_m * radius_m - y[in_path] ** 2)
    return float(max(travel.min(), 0.0))


def _clamp(value, limit):
    return max(-limit, min(limit, value))
