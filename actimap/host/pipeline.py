"""The host pipeline: every input message in, the robot's maps out — a pure state machine.

``Pipeline.process(message)`` routes one timestamped record (DESIGN §2):

- ``ImuSample`` → :class:`~host.recognition.recognizer.ActivityRecognizer` → body
  activities, gestures and daily activities; ``Tick`` moves the recogniser on through radio
  silence.
- ``Odometry`` → SLAM's motion prior; ``LaserScan`` → SLAM → the robot's pose in ``map``
  and the occupancy grid.
- ``CameraFrame`` → colour tracker → the person tracker
  (:class:`~host.perception.person_tracker.PersonTracker`: one Kalman filter over the
  camera's bearing, the range of the person's legs in the newest scan where they lie along
  that bearing — apparent size when there are none — and the waist node's gait and dead
  reckoning, from the robot's map pose at that moment: SLAM's ``map → odom`` and the
  newest odometry) → ``PersonFix`` at the filtered position; the waist node's samples
  carry the wearer on from the last fix while out of view
  (:class:`~host.perception.wearer.WearerDeadReckoning`, ``wearer.estimate(t)``), and
  every fix's filtered position and covariance is kept in ``tracked`` (how calibrated the
  filter is: ``actimap sweep``).
- Daily activities → :class:`~host.mapping.visits.VisitSegmenter` → one observation per
  activity bout → :class:`~host.mapping.semantic.SemanticMap` (soft evidence: the
  recogniser's posterior) with the place's location type from the current grid.

Nothing here reads a clock or does I/O, so a recording fed through a fresh pipeline gives
the same maps byte for byte (``actimap replay``).  ``stage_seconds`` accumulates the CPU
time each stage takes on the calling thread (``time.thread_time``: in the live agent the
drivers' threads share the process, and process time would bill their work to whichever
stage was running) — measurement only, never an input to a decision — for
``actimap bench pipeline`` and the run summary.  In simulated time every process runs on
one thread and the thread clock (a system call, slow on a loaded VM) is not needed: the
rig passes ``stage_clock=time.perf_counter``.
"""

import dataclasses
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from actimap.host.geometry import compose, wrap
from actimap.host.mapping.grid import OccupancyGrid
from actimap.host.mapping.semantic import SemanticMap, SemanticModel
from actimap.host.mapping.slam import Slam
from actimap.host.mapping.visits import VisitSegmenter
from actimap.host.mapping.walls import near_walls
from actimap.host.messages import (
    BodyActivity,
    CameraFrame,
    DailyActivity,
    ImuSample,
    InputMessage,
    LaserScan,
    NodeStatus,
    Odometry,
    Record,
    Tick,
)
from actimap.host.perception.colour_tracker import ColourTracker
from actimap.host.perception.person_tracker import PersonTracker, TrackedFix
from actimap.host.perception.wearer import WearerDeadReckoning
from actimap.host.recognition.recognizer import ActivityRecognizer

if TYPE_CHECKING:  # the config module imports every stage's config: no import at run time
    from actimap.host.config import RobotConfig
    from actimap.host.control.follower import DriveCommand

STAGES = ("recognition", "tracking", "slam", "semantic")
STILL_M = 0.01
STILL_RAD = math.radians(0.5)
STILL_REFRESH_S = 1.0


class Pipeline:
    """Recognition, tracking, SLAM and the semantic map over one message stream."""

    def __init__(
        self,
        recognizer: ActivityRecognizer | None = None,
        slam: Slam | None = None,
        tracker: ColourTracker | None = None,
        semantic_map: SemanticMap | None = None,
        visits: VisitSegmenter | None = None,
        model: SemanticModel | None = None,
        wearer: WearerDeadReckoning | None = None,
        person: PersonTracker | None = None,
        stage_clock: Callable[[], float] = time.thread_time,
    ) -> None:
        self.recognizer = recognizer or ActivityRecognizer()
        self.slam = slam or Slam()
        self.tracker = tracker or ColourTracker()
        self.semantic_map = semantic_map or SemanticMap(model=model or default_model())
        self.visits = visits or VisitSegmenter()
        self.wearer = wearer or WearerDeadReckoning(
            walls_at=lambda xs, ys: near_walls(self.slam.grid, xs, ys)
        )
        self.person = person or PersonTracker()
        #: every camera fix's filtered position (TrackedFix), in order
        self.tracked: list[TrackedFix] = []
        self.stage_seconds = dict.fromkeys(STAGES, 0.0)
        #: seconds counter the stage timers read (measurement only)
        self._stage_clock = stage_clock
        self.counts = {
            "imu": 0,
            "status": 0,
            "scans": 0,
            "scans_still": 0,
            "odometry": 0,
            "frames": 0,
            "fixes": 0,
            "ticks": 0,
            "visits": 0,
        }
        # (t, Odometry) of the last scan SLAM matched
        self._slam_at: tuple[float, Odometry | None] | None = None
        self.node_status: dict[int, NodeStatus] = {}  # node_id -> latest NodeStatus
        self.last_body: BodyActivity | None = None
        self.last_scan: LaserScan | None = None
        self._odom: Odometry | None = None  # newest Odometry (odom frame)
        self.t: float | None = None  # newest message time (s)
        self.first_t: float | None = None  # oldest message time (s)

    @classmethod
    def from_config(
        cls,
        config: "RobotConfig",
        tracker: ColourTracker,
        stage_clock: Callable[[], float] = time.thread_time,
    ) -> "Pipeline":
        """The stages a robot config tunes (``[slam]``, ``[tracker]``, ``[recognition]``,
        ``[semantic]``; the defaults are the emulated rig's), around the camera's tracker."""
        return cls(
            recognizer=ActivityRecognizer(config=config.recognition),
            slam=Slam(config.slam),
            tracker=tracker,
            semantic_map=SemanticMap(default_model(), config.semantic),
            person=PersonTracker(config.tracker),
            stage_clock=stage_clock,
        )

    # ----------------------------------------------------------------- state

    @property
    def grid(self) -> OccupancyGrid:
        return self.slam.grid

    @property
    def robot_pose(self) -> tuple[float, float, float]:
        """The robot's best map pose now: SLAM's last match carried on by odometry."""
        if self._odom is None:
            return self.slam.pose
        return compose(self.slam.map_to_odom, (self._odom.x, self._odom.y, self._odom.yaw))

    # ----------------------------------------------------------------- routing

    def process(self, message: InputMessage) -> list[Record]:
        """Fold one message in; returns the records it produced (activities, fixes, places)."""
        if self.t is None:
            self.t = self.first_t = message.t
        else:
            self.t = max(self.t, message.t)
        if isinstance(message, ImuSample):
            self.counts["imu"] += 1
            started = self._stage_clock()
            self.wearer.on_imu(message)
            self.stage_seconds["tracking"] += self._stage_clock() - started
            return self._recognised(self.recognizer.push, message)
        if isinstance(message, Odometry):
            self.counts["odometry"] += 1
            self._odom = message
            self.slam.add_odometry(message)
            return []
        if isinstance(message, LaserScan):
            self.counts["scans"] += 1
            self.last_scan = message
            if self._base_still(message.t):
                self.counts["scans_still"] += 1
                return []
            started = self._stage_clock()
            pose = self.slam.add_scan(message)
            self.stage_seconds["slam"] += self._stage_clock() - started
            self._slam_at = (message.t, self._odom)
            return [pose]
        if isinstance(message, CameraFrame):
            self.counts["frames"] += 1
            return self._track(message)
        if isinstance(message, Tick):
            self.counts["ticks"] += 1
            return self._recognised(self.recognizer.advance, message.t)
        if isinstance(message, NodeStatus):
            self.counts["status"] += 1
            self.node_status[message.node_id] = message
            self.recognizer.status(message)  # a node gone to sleep is not a lost node
            return []
        return []

    def finish(self) -> list[Record]:
        """End of the session: decide what the recogniser still holds, close the last visit."""
        out = self._recognised(lambda _: self.recognizer.flush(), None)
        t = self.t if self.t is not None else 0.0
        out.extend(self._observe(self.visits.finish(t)))
        return out

    # ----------------------------------------------------------------- reports

    def status(self) -> dict[str, Any]:
        """The pipeline's part of the status document: each stage reports its own part."""
        x, y, yaw = self.robot_pose
        nodes = {
            str(node_id): {
                "power_state": s.power_state,
                "battery_mv": s.battery_mv,
                "wake_latency_ms": s.wake_latency_ms,
            }
            for node_id, s in sorted(self.node_status.items())
        }
        return {
            "t": self.t,
            "robot_pose": {"x": round(x, 3), "y": round(y, 3), "yaw": round(yaw, 4)},
            "body_activity": self.last_body.label if self.last_body else None,
            "daily_activity": self.visits.open_activity,
            "places": self.semantic_map.status(),
            "nodes": nodes,
            "counts": dict(self.counts),
            "visits": self.visits.status(),
            "recognizer": dict(self.recognizer.stats),
        }

    def progress_line(self, command: "DriveCommand | None" = None) -> str:
        """One line a person can follow: world time, pose, what the person does, the places."""
        t = self.t if self.t is not None else 0.0
        x, y, yaw = self.robot_pose
        doing = self.visits.open_activity or (self.last_body.label if self.last_body else "-")
        places = (
            " ".join(
                f"#{p['id']}:{p['label']}({p['probability']:.2f})"
                for p in self.semantic_map.status()
            )
            or "none yet"
        )
        follow = f" follow={command.state}" if command else ""
        return (
            f"t={t:7.1f}s robot=({x:5.2f},{y:5.2f},{math.degrees(yaw):4.0f}°) "
            f"person={doing}{follow} places: {places}"
        )

    # ----------------------------------------------------------------- stages

    def _base_still(self, t):
        """True when the base has not moved since SLAM's last scan (less than
        ``STILL_M`` / ``STILL_RAD`` by odometry, within ``STILL_REFRESH_S``): matching that
        scan would only find the same pose again, and the robot stands still for most of
        an activity.  (gmapping's linear/angular/temporal update thresholds, smaller.)"""
        if self._slam_at is None or self._odom is None or self._slam_at[1] is None:
            return False
        t0, odom0 = self._slam_at
        odom = self._odom
        turned = abs(wrap(odom.yaw - odom0.yaw))
        return (
            t - t0 < STILL_REFRESH_S
            and turned < STILL_RAD
            and math.hypot(odom.x - odom0.x, odom.y - odom0.y) < STILL_M
        )

    def _recognised(self, step, argument):
        started = self._stage_clock()
        records = step(argument)
        self.stage_seconds["recognition"] += self._stage_clock() - started
        out = list(records)
        for record in records:
            if isinstance(record, BodyActivity):
                self.last_body = record
                out.extend(self._observe(self.visits.on_body(record)))
            elif isinstance(record, DailyActivity):
                out.extend(self._observe(self.visits.on_daily(record)))
        return out

    def _track(self, frame):
        started = self._stage_clock()
        fix = self.tracker.track(frame.image, frame.t)
        walking = self.wearer.walking
        if fix is None:
            self.person.on_wearer(frame.t, self.wearer.estimate(frame.t), walking)
            self.stage_seconds["tracking"] += self._stage_clock() - started
            return []
        pose = self.robot_pose
        tracked = self.person.on_camera(fix, pose, self.last_scan, walking)
        self.stage_seconds["tracking"] += self._stage_clock() - started
        # The follower steers by the camera's bearing and keeps its distance by the
        # filtered range; the map gets the filtered position.
        fix = dataclasses.replace(
            fix,
            range_m=math.hypot(tracked.x - pose[0], tracked.y - pose[1]),
            x=tracked.x,
            y=tracked.y,
        )
        self.tracked.append(tracked)
        self.counts["fixes"] += 1
        self.visits.on_fix(fix, tracked.sigma_m)
        self.wearer.on_fix(fix)
        return [fix]

    def _observe(self, visits):
        out = []
        for visit in visits:
            started = self._stage_clock()
            out.append(
                self.semantic_map.observe(
                    visit.t, visit.x, visit.y, visit.activity, self.slam.grid, sigma_m=visit.sigma_m
                )
            )
            self.stage_seconds["semantic"] += self._stage_clock() - started
            self.counts["visits"] += 1
        return out


def default_model() -> SemanticModel:
    """The household model (every furniture type and activity of DESIGN §3) with ``P(O|A)``
    measured on the shipped recogniser."""
    return SemanticModel.household()
