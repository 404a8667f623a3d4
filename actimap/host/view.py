"""The live view: what the agent processes, published to Foxglove over its WebSocket protocol.

``actimap run --view [PORT]`` and ``actimap replay FILE --view [PORT]`` start a
``foxglove-sdk`` WebSocket server (127.0.0.1 unless ``--bind``; default port 8765) and
give the agent a :class:`LiveView` as an observer: after each message the pipeline takes,
:meth:`LiveView.on_record` turns the input and what it produced into messages of Foxglove's
well-known schemas (docs/ros2.md lists the topics):

- ``/tf`` (FrameTransforms, REP-105: ``map → odom → base_link → laser``, ``camera_link``;
  ``map → person``), ``/scan`` (LaserScan in ``laser``), ``/map`` (Grid in ``map``, ROS
  ``OccupancyGrid`` values −1/0/100, row 0 at the origin; sent when it changed, at most once
  every five world seconds), ``/robot/path`` and ``/person`` (PosesInFrame), ``/places``
  (SceneUpdate: one entity per place, coloured by its label as in ``semantic.png``, text
  ``"label p=… H=… bits"``; sent at each observation);
- JSON channels where Foxglove has no schema: ``/activity`` (body and daily activity now),
  ``/imu/<location>`` (the sample, sensor_msgs/Imu-like field names), ``/places/beliefs``
  (per-place label, probability and entropy, for plots), ``/status`` (the status document,
  once a world second).

Why it costs little: a channel nobody subscribes to is skipped before its message is built
(``has_sinks``), and the SDK's server sends from its own threads with a bounded queue per
client that drops the oldest data when a client falls behind, so a slow, stalled or vanished
client never blocks :meth:`on_record` — the agent never waits for a viewer.  Nothing here
decides anything: with or without a view a run's outputs are the same.

Foxglove sends nothing old to a late subscriber, so a client that subscribes to ``/map``
or ``/places`` gets them again with the next message the agent processes.
"""

from __future__ import annotations

import json
import math
import threading
from collections import deque
from typing import Any, Callable, Iterable, Optional

import foxglove
import numpy as np
from foxglove.channels import (
    FrameTransformsChannel,
    GridChannel,
    LaserScanChannel,
    PosesInFrameChannel,
    SceneUpdateChannel,
)
from foxglove.messages import (
    Color,
    FrameTransform,
    FrameTransforms,
    Grid,
    LaserScan,
    PackedElementField,
    PackedElementFieldNumericType,
    Pose,
    PosesInFrame,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector2,
    Vector3,
)
from foxglove.websocket import ServerListener

from actimap.host.errors import InputError
from actimap.host.mapping.semantic_io import type_colour
from actimap.host.messages import (
    BodyActivity,
    DailyActivity,
    ImuSample,
    Odometry,
    PersonFix,
    PlaceBelief,
)
from actimap.host.messages import LaserScan as ScanMessage
from actimap.host.outputs import json_plain
from actimap.vocabulary import LOCATIONS

DEFAULT_PORT = 8765
#: World seconds between two /map, /robot/path and /status messages at most.
SLOW_PERIOD_S = 1.0
#: World seconds between two /map messages at most on a live sink (the view, the ROS 2
#: node): drawing the trinary grid (its wall mask) costs 1-3 ms, a tenth of a world
#: second's pipeline work, so a live map is drawn every five seconds, as slam_toolbox
#: publishes its map by default (``map_update_interval: 5.0`` in its shipped
#: ``mapper_params_online_async.yaml``); the bag keeps the 1 Hz map.
MAP_PERIOD_S = 5.0
#: The person's recent track on /person: this many fixes.
TRACK_FIXES = 50
#: /robot/path carries at most this many poses (evenly thinned beyond).
PATH_POSES = 2000
#: Wall seconds :meth:`LiveView.close` lets queued messages go out to subscribed clients
#: (the final map and places) before it stops the server.
LINGER_S = 0.5
#: Host seconds between two samples a live sink sends per motion node (10 Hz: smooth
#: enough for a plot; each node samples at 20 Hz and the samples were a third of the
#: view's cost).  Recordings keep every sample.
IMU_PERIOD_S = 0.1


class RateLimit:
    """At most one message per topic every ``periods_s[topic]`` host seconds (topics not
    named: every message) — what a live sink sends of a fast stream.  ``due`` is asked
    before a message is built, so a skipped one costs nothing."""

    def __init__(self, periods_s: dict) -> None:
        self.periods_s = dict(periods_s)
        self._last: dict = {}

    def due(self, topic: str, t: float) -> bool:
        period = self.periods_s.get(topic)
        if period is None:
            return True
        last = self._last.get(topic)
        if last is not None and t - last < period:
            return False
        self._last[topic] = t
        return True


def stamp(t: float) -> Timestamp:
    """A Foxglove timestamp of a host time (world seconds on the rig)."""
    return Timestamp.from_epoch_secs(max(float(t), 0.0))


def nanoseconds(t: float) -> int:
    return int(round(max(float(t), 0.0) * 1e9))


def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def planar_pose(x: float, y: float, yaw: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=float(x), y=float(y), z=0.0), orientation=yaw_quaternion(yaw))


def place_text(label: str, probability: float, entropy: float) -> str:
    """What a place's entity says: its label, the label's probability and the entropy."""
    return f"{label} p={probability:.2f} H={entropy:.2f} bits"


class _Resubscribed(ServerListener):
    """Server listener: notes that a client subscribed to a latched topic (``/map``,
    ``/places``), so the view sends it again; called on the server's thread."""

    def __init__(self, latched: Iterable[str]) -> None:
        self.latched = frozenset(latched)
        self.pending: set[str] = set()
        self._lock = threading.Lock()

    def on_subscribe(self, client: Any, channel: Any) -> None:
        if channel.topic in self.latched:
            with self._lock:
                self.pending.add(channel.topic)

    def take(self) -> set[str]:
        if not self.pending:  # the common case, without the lock (a read is atomic)
            return set()
        with self._lock:
            pending, self.pending = self.pending, set()
        return pending


class LiveView:
    """A Foxglove WebSocket server fed by an agent's pipeline; see the module docstring.

    ``pipeline``: the :class:`~host.pipeline.Pipeline` whose state (grid, poses, places)
    is drawn.  ``status()``: the status document for ``/status`` (None: none is sent).
    ``laser_pose``: the laser in ``base_link`` (x, y, yaw).  ``host``/``port``: where the
    server listens (port 0: any free one; :attr:`port` says which).
    """

    def __init__(
        self,
        pipeline: Any,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        status: Optional[Callable[[], dict]] = None,
        laser_pose: tuple = (0.0, 0.0, 0.0),
        name: str = "actimap",
    ) -> None:
        self.pipeline = pipeline
        self.status = status
        self.laser_pose = tuple(float(v) for v in laser_pose)
        self.host = host
        self._context = foxglove.Context()
        self._resend = _Resubscribed(("/map", "/places"))
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, context=self._context, server_listener=self._resend
            )
        except Exception as err:  # the SDK raises its own error type for a busy port
            raise InputError(
                f"--view: cannot serve the live view on {host}:{port} ({err}); "
                "choose another port with --view PORT"
            ) from None
        context = self._context
        self.tf = FrameTransformsChannel("/tf", context=context)
        self.scan = LaserScanChannel("/scan", context=context)
        self.grid = GridChannel("/map", context=context)
        self.path = PosesInFrameChannel("/robot/path", context=context)
        self.person = PosesInFrameChannel("/person", context=context)
        self.places = SceneUpdateChannel("/places", context=context)
        self.activity = foxglove.Channel("/activity", context=context)
        self.beliefs = foxglove.Channel("/places/beliefs", context=context)
        self.status_channel = foxglove.Channel("/status", context=context)
        self.imu = {
            location: foxglove.Channel(f"/imu/{location}", context=context)
            for location in LOCATIONS
        }
        self._track: deque = deque(maxlen=TRACK_FIXES)
        self._track_poses: deque = deque(maxlen=TRACK_FIXES)  # the same fixes as Poses
        self._rate = RateLimit({f"/imu/{location}": IMU_PERIOD_S for location in LOCATIONS})
        self._path_poses: list = []  # trajectory poses converted so far (it only grows)
        self._odom: Optional[Odometry] = None
        self._last_grid: Optional[bytes] = None
        self._grid_t = self._path_t = self._status_t = -math.inf
        self._places_dirty = False
        self.sent = dict.fromkeys(
            ("tf", "scan", "map", "path", "person", "places", "activity", "imu", "status"), 0
        )

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        """Where Foxglove connects ("Open connection" → Foxglove WebSocket)."""
        return f"ws://{self.host}:{self.port}"

    # ------------------------------------------------------------------ observer

    def on_record(self, message: Any, records: list) -> None:
        """Publish what ``message`` and the ``records`` it produced changed."""
        t = message.t
        latched = self._resend.take()
        if isinstance(message, ImuSample):
            self._imu(message)
        elif isinstance(message, Odometry):
            self._odom = message
        elif isinstance(message, ScanMessage):
            self._scan(message)
            self._transforms(t)
        for record in records:
            if isinstance(record, PersonFix) and record.x is not None and record.y is not None:
                self._track.append(record)
                self._track_poses.append(planar_pose(record.x, record.y))
                self._person(record)
            elif isinstance(record, PlaceBelief):
                self._places_dirty = True
            elif isinstance(record, (BodyActivity, DailyActivity)):
                self._activity(t, record)
        if self._places_dirty or "/places" in latched:
            self._places(t)
        if t - self._grid_t >= MAP_PERIOD_S or "/map" in latched:
            self._map(t, force="/map" in latched)
        if t - self._path_t >= SLOW_PERIOD_S:
            self._path_t = t
            self._robot_path(t)
        if self.status is not None and t - self._status_t >= SLOW_PERIOD_S:
            self._status_t = t
            if self.status_channel.has_sinks():
                self.status_channel.log(
                    json.dumps(self.status(), default=json_plain), log_time=nanoseconds(t)
                )
                self.sent["status"] += 1

    def on_finish(self, records: list) -> None:
        """The session's end: the final map, path and places, whatever their period."""
        t = self.pipeline.t if self.pipeline.t is not None else 0.0
        for record in records:
            if isinstance(record, (BodyActivity, DailyActivity)):
                self._activity(t, record)
        self._places(t)
        self._map(t, force=True)
        self._robot_path(t)

    def close(self) -> None:
        """Stop the server, after :data:`LINGER_S` if a client is subscribed so the final
        messages reach it (the SDK offers no flush)."""
        if self.grid.has_sinks() or self.places.has_sinks():
            threading.Event().wait(LINGER_S)
        self.server.stop()

    # ------------------------------------------------------------------ topics

    def _scan(self, scan: ScanMessage) -> None:
        if not self.scan.has_sinks():
            return
        n = len(scan.ranges)
        self.scan.log(
            LaserScan(
                timestamp=stamp(scan.t),
                frame_id="laser",
                pose=planar_pose(0, 0),
                start_angle=float(scan.angle_min),
                end_angle=float(scan.angle_min + scan.angle_increment * (n - 1)),
                ranges=np.asarray(scan.ranges, dtype=np.float64).tolist(),
            ),
            log_time=nanoseconds(scan.t),
        )
        self.sent["scan"] += 1

    def _transforms(self, t: float) -> None:
        if not self.tf.has_sinks():
            return
        ts = stamp(t)
        mx, my, myaw = self.pipeline.slam.map_to_odom
        odom = self._odom
        ox, oy, oyaw = (odom.x, odom.y, odom.yaw) if odom is not None else (0.0, 0.0, 0.0)
        lx, ly, lyaw = self.laser_pose
        frames = [
            ("map", "odom", mx, my, myaw),
            ("odom", "base_link", ox, oy, oyaw),
            ("base_link", "laser", lx, ly, lyaw),
            ("base_link", "camera_link", 0, 0, 0),
        ]
        if self._track:
            fix = self._track[-1]
            frames.append(("map", "person", fix.x, fix.y, 0.0))
        self.tf.log(
            FrameTransforms(
                transforms=[
                    FrameTransform(
                        timestamp=ts,
                        parent_frame_id=parent,
                        child_frame_id=child,
                        translation=Vector3(x=float(x), y=float(y), z=0.0),
                        rotation=yaw_quaternion(yaw),
                    )
                    for parent, child, x, y, yaw in frames
                ]
            ),
            log_time=nanoseconds(t),
        )
        self.sent["tf"] += 1

    def _map(self, t: float, force: bool = False) -> None:
        if not self.grid.has_sinks() or not self.pipeline.counts["scans"]:
            return
        grid = self.pipeline.grid
        data = np.ascontiguousarray(grid.to_msg_data(), dtype=np.int8).tobytes()
        self._grid_t = t
        if data == self._last_grid and not force:
            return
        self._last_grid = data
        self.grid.log(
            Grid(
                timestamp=stamp(t),
                frame_id="map",
                pose=planar_pose(grid.origin[0], grid.origin[1]),
                column_count=grid.width,
                cell_size=Vector2(x=grid.resolution, y=grid.resolution),
                row_stride=grid.width,
                cell_stride=1,
                fields=[
                    PackedElementField(
                        name="occupancy", offset=0, type=PackedElementFieldNumericType.Int8
                    )
                ],
                data=data,
            ),
            log_time=nanoseconds(t),
        )
        self.sent["map"] += 1

    def _robot_path(self, t: float) -> None:
        if not self.path.has_sinks():
            return
        trajectory = self.pipeline.slam.trajectory
        converted = self._path_poses
        converted.extend(planar_pose(p.x, p.y, p.yaw) for p in trajectory[len(converted) :])
        step = max(1, math.ceil(len(converted) / PATH_POSES))
        self.path.log(
            PosesInFrame(timestamp=stamp(t), frame_id="map", poses=converted[::step]),
            log_time=nanoseconds(t),
        )
        self.sent["path"] += 1

    def _person(self, fix: PersonFix) -> None:
        if not self.person.has_sinks():
            return
        self.person.log(
            PosesInFrame(timestamp=stamp(fix.t), frame_id="map", poses=list(self._track_poses)),
            log_time=nanoseconds(fix.t),
        )
        self.sent["person"] += 1

    def _places(self, t: float) -> None:
        self._places_dirty = False
        places = self.pipeline.semantic_map.places
        if self.beliefs.has_sinks():
            self.beliefs.log(
                json.dumps(
                    {
                        "t": t,
                        "places": [
                            {
                                "id": p.id,
                                "label": p.label,
                                "probability": float(p.belief.as_dict()[p.label]),
                                "entropy_bits": float(p.belief.entropy_bits),
                                "observations": p.observations,
                            }
                            for p in places
                        ],
                    }
                ),
                log_time=nanoseconds(t),
            )
        if not self.places.has_sinks():
            return
        ts = stamp(t)
        entities = []
        for place in places:
            r, g, b = (c / 255.0 for c in type_colour(place.label))
            probability = float(place.belief.as_dict()[place.label])
            entities.append(
                SceneEntity(
                    timestamp=ts,
                    frame_id="map",
                    id=f"place-{place.id}",
                    spheres=[
                        SpherePrimitive(
                            pose=planar_pose(place.x, place.y),
                            size=Vector3(x=0.3, y=0.3, z=0.3),
                            color=Color(r=r, g=g, b=b, a=0.8),
                        )
                    ],
                    texts=[
                        TextPrimitive(
                            pose=Pose(
                                position=Vector3(x=place.x, y=place.y, z=0.4),
                                orientation=Quaternion(w=1.0),
                            ),
                            billboard=True,
                            font_size=14.0,
                            scale_invariant=True,
                            color=Color(r=1.0, g=1.0, b=1.0, a=1.0),
                            text=place_text(
                                place.label, probability, float(place.belief.entropy_bits)
                            ),
                        )
                    ],
                )
            )
        # Deletions apply before the entities: places never vanish today, but a viewer
        # that joined late or a place renumbered never leaves a stale entity behind.
        self.places.log(
            SceneUpdate(
                deletions=[SceneEntityDeletion(timestamp=ts, type=SceneEntityDeletionType.All)],
                entities=entities,
            ),
            log_time=nanoseconds(t),
        )
        self.sent["places"] += 1

    def _activity(self, t: float, record: Any) -> None:
        if not self.activity.has_sinks():
            return
        pipeline = self.pipeline
        body = pipeline.last_body
        doc = {
            "t": t,
            "body": body.label if body is not None else None,
            "body_probability": (
                float(body.posterior.get(body.label, 0.0)) if body is not None else None
            ),
            "daily": pipeline.visits.open_activity,
        }
        if isinstance(record, DailyActivity):
            doc["daily_decided"] = record.label
            doc["daily_probability"] = float(record.posterior.get(record.label, 0.0))
        self.activity.log(json.dumps(doc), log_time=nanoseconds(t))
        self.sent["activity"] += 1

    def _imu(self, sample: ImuSample) -> None:
        channel = self.imu.get(sample.location)
        if (
            channel is None
            or not channel.has_sinks()
            or not self._rate.due(f"/imu/{sample.location}", sample.t)
        ):
            return
        roll, pitch, yaw = sample.attitude_rad
        ax, ay, az = sample.accel_mps2
        gx, gy, gz = sample.gyro_rps
        channel.log(
            json.dumps(
                {
                    "t": sample.t,
                    "node_id": sample.node_id,
                    "accel_only": sample.accel_only,
                    "linear_acceleration": {"x": ax, "y": ay, "z": az},
                    "angular_velocity": {"x": gx, "y": gy, "z": gz},
                    "attitude_rpy": {"roll": roll, "pitch": pitch, "yaw": yaw},
                }
            ),
            log_time=nanoseconds(sample.t),
        )
        self.sent["imu"] += 1
