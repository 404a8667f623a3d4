"""Recordings as ROS 2 bags: one MCAP file (rosbag2 storage, ROS 2 Jazzy types) via ``rosbags``.

``actimap run --record FILE.mcap`` writes one (docs/ros2.md), ``actimap replay FILE.mcap``
reads it, ``actimap export RECORDING --ros2 OUT.mcap`` makes one from any recording.

Two audiences read the same file, so it holds two things:

- **What ROS tools show** — ``/scan`` (sensor_msgs/msg/LaserScan), ``/odom``
  (nav_msgs/msg/Odometry), ``/tf`` and ``/tf_static`` (tf2_msgs/msg/TFMessage, REP-105:
  ``map → odom`` at each scan SLAM matched, ``odom → base_link`` at each odometry,
  ``base_link → laser``, ``camera_link`` static), ``/imu/<location>`` (sensor_msgs/msg/Imu),
  ``/camera/image_raw`` (sensor_msgs/msg/Image, bgr8: the exact pixels),
  ``/camera/image/compressed`` (sensor_msgs/msg/CompressedImage, JPEG, for viewers), ``/map``
  (nav_msgs/msg/OccupancyGrid when it changed, at most once a world second, and at the end),
  ``/semantic/places`` (visualization_msgs/msg/MarkerArray at each observation and at the
  end) and ``/activity`` (actimap_msgs/msg/Activity: each body and daily activity decided).
- **What replay needs, exactly** — ROS types round times to nanoseconds and angles, ranges
  and scan timing to float32, and turn an attitude into a quaternion; a replay fed those
  would not reach the same ``semantic.json`` bit for bit.  So every input message the
  pipeline consumed is also under ``/actimap/input/<kind>`` in an ``actimap_msgs`` type that
  keeps each field as the pipeline saw it (float64 time and values), and ``/actimap/header``
  (std_msgs/msg/String) holds the recording's header as JSON.  Exact camera images are
  stored once: ``/actimap/input/frame`` carries the frame's exact time and the index of its
  image on ``/camera/image_raw``, written just before it.  Raw rather than PNG: the camera's
  noisy pixels barely compress (133 KB PNG of 230 KB), and a PNG costs ~25 ms to encode on
  the pipeline thread and ~5 ms to decode in a replay, where a raw image costs a copy.

Order: the pipeline takes messages in its own order (odometry, scans and frames before
motion samples when both wait), not in time order, and a bag reader returns messages in
log-time order.  So the log time of every message is its own time in nanoseconds, pushed
on to one more than the previous message's when that would go backwards: strictly
increasing over the whole file, the bag reads back in exactly the order it was written.

Crash safety is the JSON Lines format's strength, not MCAP's: the file is written to
``FILE.mcap.partial/`` and moved into place on close; a run killed mid-way leaves that
folder, whose MCAP lacks its summary and footer: read as a bag cut short (its complete
chunks, then ``truncated``).

Damage: rosbags' writer leaves the MCAP checksums at 0 ("not computed"), so a flipped bit
in a bag would replay as a different session with no word said.  Closing a bag therefore
fills in every chunk's CRC-32 and the summary's (:func:`seal`, the MCAP specification's
fields); rosbags checks a chunk's as it reads it and :class:`BagRecording` the summary's on
opening.  A damaged bag is one line naming the file, what is damaged and how many input
messages cannot be read (docs/recording.md), and a replay of it is refused, as one of a
damaged JSON Lines recording is.  Bags written before sealing carry no checksums: damage
to their structure is still found (every input message the index counts must be read),
damage to a value is not.
"""

from __future__ import annotations

import functools
import io
import json
import math
import os
import shutil
import struct
import zlib
from pathlib import Path
from typing import Any, Callable, Iterator, Optional

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from actimap.host.errors import InputError
from actimap.host.messages import (
    BodyActivity,
    CameraFrame,
    DailyActivity,
    ImuSample,
    LaserScan,
    NodeStatus,
    Odometry,
    PlaceBelief,
    Pose2D,
    Tick,
)
from actimap.host.recording_header import FORMAT, VERSION, value_problem
from actimap.vocabulary import LOCATIONS

#: The actimap message types (package ``actimap_msgs``), as ROS 2 .msg text; the bag
#: carries these definitions, so any rosbag2 reader can decode them.
ACTIMAP_MSGS = {
    "actimap_msgs/msg/ImuSample": """\
float64 t
int32 node_id
string location
float64[3] accel_mps2
float64[3] gyro_rps
float64[3] mag_t
float64[3] attitude_rad
int32 seq
int64 node_t_ms
bool accel_only
""",
    "actimap_msgs/msg/NodeStatus": """\
float64 t
int32 node_id
string location
string power_state
int32 battery_mv
int32 wake_latency_ms
float64[] attitude_rad
float64[] gravity_mps2
""",
    "actimap_msgs/msg/LaserScan": """\
float64 t
float64 angle_min
float64 angle_increment
float64 time_increment
float64 scan_time
float64 range_min
float64 range_max
string ranges_dtype
float64[] ranges
""",
    "actimap_msgs/msg/Odometry": """\
float64 t
float64 x
float64 y
float64 yaw
float64 v_mps
float64 w_rps
bool bumped
""",
    "actimap_msgs/msg/CameraFrame": """\
float64 t
uint32 image_index
""",
    "actimap_msgs/msg/Tick": """\
float64 t
""",
    "actimap_msgs/msg/Activity": """\
std_msgs/Header header
string kind
string label
float64 t_start
string[] labels
float64[] posterior
""",
}

#: Input message class -> (topic, actimap type).
INPUT_TOPICS = {
    ImuSample: ("/actimap/input/imu", "actimap_msgs/msg/ImuSample"),
    NodeStatus: ("/actimap/input/node_status", "actimap_msgs/msg/NodeStatus"),
    LaserScan: ("/actimap/input/scan", "actimap_msgs/msg/LaserScan"),
    Odometry: ("/actimap/input/odom", "actimap_msgs/msg/Odometry"),
    CameraFrame: ("/actimap/input/frame", "actimap_msgs/msg/CameraFrame"),
    Tick: ("/actimap/input/tick", "actimap_msgs/msg/Tick"),
}
HEADER_TOPIC = "/actimap/header"
IMAGE_TOPIC = "/camera/image_raw"
COMPRESSED_TOPIC = "/camera/image/compressed"
#: JPEG quality of /camera/image/compressed (viewing only; replay uses the raw image).
JPEG_QUALITY = 90
#: The scan range types a recorder writes (``ranges_dtype``).
_RANGE_TYPES = ("<f8", "<f4")
#: World seconds between two /map messages at most.
MAP_PERIOD_S = 1.0

_MARKER_SPHERE = 2
_MARKER_TEXT = 9
_MARKER_ADD = 0
_MARKER_DELETEALL = 3


@functools.cache
def typestore() -> Any:
    """ROS 2 Jazzy's types plus ``actimap_msgs``: one store per process, since a store
    compiles its (de)serialisers per type on first use (~2 ms a type, ~40 types)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in ACTIMAP_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


class _Stamps:
    """Log times: each message's own time in ns, strictly increasing over the file."""

    def __init__(self):
        self.last = -1

    def __call__(self, t: float) -> int:
        ns = max(int(round(t * 1e9)), self.last + 1, 0)
        self.last = ns
        return ns


#: The standard topics (what ROS tools show) and their ROS 2 Jazzy types: what the bag and
#: the live ROS 2 node (host/ros2_zenoh.py) both carry.
ROS_TOPICS = {
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/odom": "nav_msgs/msg/Odometry",
    **{f"/imu/{location}": "sensor_msgs/msg/Imu" for location in LOCATIONS},
    IMAGE_TOPIC: "sensor_msgs/msg/Image",
    COMPRESSED_TOPIC: "sensor_msgs/msg/CompressedImage",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/semantic/places": "visualization_msgs/msg/MarkerArray",
    "/activity": "actimap_msgs/msg/Activity",
}


def _everything(topic: str) -> bool:
    return True


class RosTopics:
    """A session in ROS 2 form: the standard topics of :data:`ROS_TOPICS` built from the
    messages the pipeline takes and what it produced.  One builder serves every sink — the
    bag (:class:`BagRecorder`) and the live ROS 2 node — so both say exactly the same.

    Each method returns ``(topic, t, cdr)`` triples in the order they are to be written,
    ``cdr`` the message serialised (CDR, little-endian, as rosbags writes it): once for
    every sink.  The messages that go out most — motion samples, odometry, transforms and
    scans, nine in ten — are packed into byte templates of their fixed layout
    (:class:`_Template`) rather than built as rosbags objects and serialised, which costs
    three times as much; the rest go through rosbags.
    ``wanted(topic)``: whether anyone will read the topic; a message for an unwanted topic
    is never built (a live node skips what no subscriber matched; a bag wants everything).
    ``pipeline``: the pipeline whose grid, poses and places the derived topics show.
    """

    def __init__(
        self,
        pipeline: Any,
        store: Any,
        laser_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        map_period_s: float = MAP_PERIOD_S,
    ) -> None:
        self.pipeline = pipeline
        self.map_period_s = float(map_period_s)
        self.store = store
        self._types = store.types
        self.laser_pose = tuple(float(v) for v in laser_pose)
        self._last_grid: np.ndarray | None = None
        self._map_t = -math.inf
        self._templates: dict = {}  # _Template per layout (frames, message kind)

    # ------------------------------------------------------------------ building blocks

    def _time(self, t: float):
        sec, nanosec = _stamp(t)
        return self._types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)

    def header(self, t: float, frame: str) -> Any:
        """std_msgs/Header stamped ``t`` (host seconds) in ``frame``."""
        return self._types["std_msgs/msg/Header"](stamp=self._time(t), frame_id=frame)

    def _pose(self, x: float, y: float, yaw: float):
        T = self._types
        qx, qy, qz, qw = _quaternion(0.0, 0.0, yaw)
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
        )

    def _serialized(self, topic: str, msg: Any):
        return self.store.serialize_cdr(msg, ROS_TOPICS[topic])

    def _tf(self, t: float, frames: list) -> bytearray:
        """tf2_msgs/TFMessage of ``(parent, child, x, y, yaw)`` transforms stamped ``t``."""
        key = tuple((parent, child) for parent, child, *_ in frames)
        template = self._templates.get(key)
        if template is None:
            fields = ["I"]
            for parent, child in key:
                fields += ["iI", parent.encode(), child.encode(), "7d"]
            template = self._templates[key] = _Template(*fields)
        stamp = _stamp(t)
        groups = [(len(frames),)]
        for _, _, x, y, yaw in frames:
            groups += [stamp, (x, y, 0.0, *_quaternion(0.0, 0.0, yaw))]
        return template.pack(*groups)

    # ------------------------------------------------------------------ topics

    def static(self, t: float = 0.0) -> list:
        """``/tf_static``: the laser and the camera on the robot."""
        lx, ly, lyaw = self.laser_pose
        return [
            (
                "/tf_static",
                t,
                self._tf(
                    t,
                    [
                        ("base_link", "laser", lx, ly, lyaw),
                        ("base_link", "camera_link", 0.0, 0.0, 0.0),
                    ],
                ),
            )
        ]

    def inputs(
        self, message: Any, wanted: Callable[[str], bool] = _everything
    ) -> list[tuple[str, float, Any]]:
        """The standard topics of one input message (before or after the pipeline took it)."""
        T = self._types
        t = message.t
        out: list[tuple[str, float, Any]] = []
        if isinstance(message, ImuSample):
            topic = f"/imu/{message.location}"
            if wanted(topic):
                out.append((topic, t, self._imu(message)))
        elif isinstance(message, LaserScan):
            if wanted("/scan"):
                out.append(("/scan", t, self._scan(message)))
        elif isinstance(message, Odometry):
            if wanted("/odom"):
                out.append(("/odom", t, self._odometry(message)))
            if wanted("/tf"):
                out.append(
                    (
                        "/tf",
                        t,
                        self._tf(t, [("odom", "base_link", message.x, message.y, message.yaw)]),
                    )
                )
        elif isinstance(message, CameraFrame):
            image = np.ascontiguousarray(message.image, np.uint8)
            height, width = image.shape[:2]
            if wanted(IMAGE_TOPIC):
                out.append(
                    (
                        IMAGE_TOPIC,
                        t,
                        self._serialized(
                            IMAGE_TOPIC,
                            T["sensor_msgs/msg/Image"](
                                header=self.header(t, "camera_link"),
                                height=height,
                                width=width,
                                encoding="bgr8",
                                is_bigendian=0,
                                step=width * 3,
                                data=image.reshape(-1),
                            ),
                        ),
                    )
                )
            if wanted(COMPRESSED_TOPIC):
                out.append(
                    (
                        COMPRESSED_TOPIC,
                        t,
                        self._serialized(
                            COMPRESSED_TOPIC,
                            T["sensor_msgs/msg/CompressedImage"](
                                header=self.header(t, "camera_link"),
                                format="jpeg",
                                data=np.frombuffer(_jpeg(image), np.uint8),
                            ),
                        ),
                    )
                )
        return out

    def _scan(self, scan: LaserScan) -> bytes:
        ranges = np.asarray(scan.ranges)
        head = self._layout("sensor_msgs/msg/LaserScan", ("iI", b"laser", "7f")).pack(
            _stamp(scan.t),
            (
                scan.angle_min,
                scan.angle_min + scan.angle_increment * (len(ranges) - 1),
                scan.angle_increment,
                scan.time_increment,
                scan.scan_time,
                scan.range_min,
                scan.range_max,
            ),
        )
        # float32[] ranges (its length, then the values), an empty float32[] intensities.
        return b"".join(
            (head, struct.pack("<I", len(ranges)), ranges.astype("<f4").tobytes(), bytes(4))
        )

    def _imu(self, sample: ImuSample) -> bytearray:
        # sensor_msgs/Imu: covariance[0] = -1 marks "no estimate"; else all zeros, unknown.
        absent = _ABSENT if sample.accel_only else _UNKNOWN
        frame = f"imu_{sample.location}"
        return self._layout(frame, ("iI", frame.encode(), "37d")).pack(
            _stamp(sample.t),
            (
                *_quaternion(*sample.attitude_rad),
                *absent,
                *sample.gyro_rps,
                *absent,
                *sample.accel_mps2,
                *_UNKNOWN,
            ),
        )

    def _odometry(self, odom: Odometry) -> bytearray:
        return self._layout("nav_msgs/msg/Odometry", ("iI", b"odom", b"base_link", "85d")).pack(
            _stamp(odom.t),
            (
                odom.x,
                odom.y,
                0.0,
                *_quaternion(0.0, 0.0, odom.yaw),
                *_ZEROS_36,
                odom.v_mps,
                0.0,
                0.0,
                0.0,
                0.0,
                odom.w_rps,
                *_ZEROS_36,
            ),
        )

    def _layout(self, key: str, fields: tuple) -> "_Template":
        template = self._templates.get(key)
        if template is None:
            template = self._templates[key] = _Template(*fields)
        return template

    def outputs(
        self, message: Any, records: list, wanted: Callable[[str], bool] = _everything
    ) -> list[tuple[str, float, Any]]:
        """What the pipeline produced from ``message``: map → odom, activities, places, the
        map (when it changed, at most once every ``map_period_s``)."""
        t = message.t
        if not records and t - self._map_t < self.map_period_s:
            return []  # most messages: nothing decided, the map not due
        out = []
        placed = False
        for record in records:
            if isinstance(record, Pose2D):
                if wanted("/tf"):
                    mx, my, myaw = self.pipeline.slam.map_to_odom
                    out.append(("/tf", t, self._tf(t, [("map", "odom", mx, my, myaw)])))
            elif isinstance(record, (BodyActivity, DailyActivity)):
                if wanted("/activity"):
                    out.append(
                        ("/activity", t, self._serialized("/activity", self._activity(record)))
                    )
            elif isinstance(record, PlaceBelief):
                placed = True
        if placed and wanted("/semantic/places"):
            out.append(
                ("/semantic/places", t, self._serialized("/semantic/places", self._places(t)))
            )
        if (
            t - self._map_t >= self.map_period_s
            and self.pipeline.counts["scans"]
            and wanted("/map")
        ):
            out.extend(self._map(t))
        return out

    def finish(
        self, records: list, wanted: Callable[[str], bool] = _everything
    ) -> list[tuple[str, float, Any]]:
        """The session's end: the last activities, the final places and map."""
        t = self.pipeline.t if self.pipeline.t is not None else 0.0
        out = [
            ("/activity", t, self._serialized("/activity", self._activity(record)))
            for record in records
            if isinstance(record, (BodyActivity, DailyActivity)) and wanted("/activity")
        ]
        if wanted("/semantic/places"):
            out.append(
                ("/semantic/places", t, self._serialized("/semantic/places", self._places(t)))
            )
        if self.pipeline.counts["scans"] and wanted("/map"):
            out.extend(self._map(t, force=True))
        return out

    def _map(self, t: float, force: bool = False) -> list:
        grid = self.pipeline.grid
        self._map_t = t
        data = np.ascontiguousarray(grid.to_msg_data(), dtype=np.int8).ravel()
        if not force and self._last_grid is not None and np.array_equal(data, self._last_grid):
            return []
        self._last_grid = data
        T = self._types
        return [
            (
                "/map",
                t,
                self._serialized(
                    "/map",
                    T["nav_msgs/msg/OccupancyGrid"](
                        header=self.header(t, "map"),
                        info=T["nav_msgs/msg/MapMetaData"](
                            map_load_time=self._time(t),
                            resolution=grid.resolution,
                            width=grid.width,
                            height=grid.height,
                            origin=self._pose(grid.origin[0], grid.origin[1], 0.0),
                        ),
                        data=data,
                    ),
                ),
            )
        ]

    def _places(self, t: float):
        from actimap.host.mapping.semantic_io import type_colour
        from actimap.host.view import place_text

        T = self._types
        header = self.header(t, "map")
        markers = [self._marker(header, "places", 0, _MARKER_DELETEALL)]
        for place in self.pipeline.semantic_map.places:
            r, g, b = (c / 255.0 for c in type_colour(place.label))
            probability = float(place.belief.as_dict()[place.label])
            markers.append(
                self._marker(
                    header,
                    "places",
                    place.id,
                    _MARKER_SPHERE,
                    pose=self._pose(place.x, place.y, 0.0),
                    scale=(0.3, 0.3, 0.3),
                    color=(r, g, b, 0.8),
                )
            )
            markers.append(
                self._marker(
                    header,
                    "labels",
                    place.id,
                    _MARKER_TEXT,
                    pose=self._pose(place.x, place.y + 0.0, 0.0),
                    scale=(0.0, 0.0, 0.2),
                    color=(1.0, 1.0, 1.0, 1.0),
                    text=place_text(place.label, probability, float(place.belief.entropy_bits)),
                )
            )
        return T["visualization_msgs/msg/MarkerArray"](markers=markers)

    def _marker(
        self,
        header,
        ns,
        marker_id,
        kind,
        pose=None,
        scale=(0.0, 0.0, 0.0),
        color=(0.0, 0.0, 0.0, 0.0),
        text="",
    ):
        T = self._types
        action = _MARKER_DELETEALL if kind == _MARKER_DELETEALL else _MARKER_ADD
        return T["visualization_msgs/msg/Marker"](
            header=header,
            ns=ns,
            id=int(marker_id),
            type=kind if action == _MARKER_ADD else 0,
            action=action,
            pose=pose or self._pose(0.0, 0.0, 0.0),
            scale=T["geometry_msgs/msg/Vector3"](x=scale[0], y=scale[1], z=scale[2]),
            color=T["std_msgs/msg/ColorRGBA"](r=color[0], g=color[1], b=color[2], a=color[3]),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False,
            points=[],
            colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](
                header=header, format="", data=np.zeros(0, np.uint8)
            ),
            uv_coordinates=[],
            text=text,
            mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
            mesh_use_embedded_materials=False,
        )

    def _activity(self, record: Any):
        labels = sorted(record.posterior)
        return self._types["actimap_msgs/msg/Activity"](
            header=self.header(record.t, "map"),
            kind="daily" if isinstance(record, DailyActivity) else "body",
            label=record.label,
            t_start=float(getattr(record, "t_start", record.t)),
            labels=labels,
            posterior=np.array([record.posterior[k] for k in labels], np.float64),
        )


class BagRecorder:
    """Writes a ROS 2 bag of a session: ``write(message)`` before the pipeline takes it (the
    :class:`~host.recording.Recorder` interface), ``on_record`` / ``on_finish`` with what
    it produced (an agent observer), ``close()`` at the end.  See the module docstring.

    ``pipeline``: the pipeline whose grid, poses and places the derived topics show.
    ``metadata``: the header fields (world, seed, camera model...), as the JSON Lines header.
    ``laser_pose``: the laser in ``base_link`` (x, y, yaw), for ``/tf_static``.
    """

    def __init__(
        self,
        path: str,
        pipeline: Any,
        metadata: Optional[dict] = None,
        laser_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        self.path = os.fspath(path)
        if os.path.exists(self.path):
            raise InputError(f"{self.path}: exists already; a bag is never overwritten")
        self._partial = Path(self.path + ".partial")
        if self._partial.exists():
            shutil.rmtree(self._partial)
        self.pipeline = pipeline
        self.store = typestore()
        self._types = self.store.types
        self.topics = RosTopics(pipeline, self.store, laser_pose)
        self._writer = Writer(self._partial, version=9, storage_plugin=StoragePlugin.MCAP)
        try:  # as the JSON Lines recorder: a folder that cannot be made is one line
            os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
            self._writer.open()
        except (OSError, WriterError) as err:
            raise InputError(
                f"{self.path}: cannot record there "
                f"({getattr(err, 'strerror', None) or err}); check the path"
            ) from None
        self._connections: dict[str, Any] = {}
        self._stamp = _Stamps()
        self.count = 0  # input messages written (the JSON Lines recorder's count)
        self._images = 0
        self._closed = False
        header = {"format": FORMAT, "version": VERSION, **(metadata or {})}
        self._put(
            HEADER_TOPIC,
            "std_msgs/msg/String",
            0.0,
            self._types["std_msgs/msg/String"](data=json.dumps(header)),
        )
        self._put_all(self.topics.static(0.0))

    def _connection(self, topic: str, msgtype: str):
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._writer.add_connection(topic, msgtype, typestore=self.store)
            self._connections[topic] = connection
        return connection

    def _put(self, topic: str, msgtype: str, t: float, msg: Any) -> None:
        self._writer.write(
            self._connection(topic, msgtype), self._stamp(t), self.store.serialize_cdr(msg, msgtype)
        )

    def _put_all(self, messages: list) -> None:
        for topic, t, cdr in messages:
            self._writer.write(self._connection(topic, ROS_TOPICS[topic]), self._stamp(t), cdr)

    def write(self, message: Any) -> None:
        """One input message, before the pipeline takes it: its ROS form and its exact form."""
        T = self._types
        t = message.t
        topic, msgtype = INPUT_TOPICS[type(message)]
        self._put_all(self.topics.inputs(message))
        if isinstance(message, ImuSample):
            exact = T[msgtype](
                t=t,
                node_id=message.node_id,
                location=message.location,
                accel_mps2=np.array(message.accel_mps2, np.float64),
                gyro_rps=np.array(message.gyro_rps, np.float64),
                mag_t=np.array(message.mag_t, np.float64),
                attitude_rad=np.array(message.attitude_rad, np.float64),
                seq=message.seq,
                node_t_ms=message.node_t_ms,
                accel_only=message.accel_only,
            )
        elif isinstance(message, LaserScan):
            ranges = np.asarray(message.ranges)
            exact = T[msgtype](
                t=t,
                angle_min=message.angle_min,
                angle_increment=message.angle_increment,
                time_increment=message.time_increment,
                scan_time=message.scan_time,
                range_min=message.range_min,
                range_max=message.range_max,
                ranges_dtype=ranges.dtype.str,
                ranges=ranges.astype(np.float64),
            )
        elif isinstance(message, Odometry):
            exact = T[msgtype](
                t=t,
                x=message.x,
                y=message.y,
                yaw=message.yaw,
                v_mps=message.v_mps,
                w_rps=message.w_rps,
                bumped=message.bumped,
            )
        elif isinstance(message, CameraFrame):
            exact = T[msgtype](t=t, image_index=self._images)
            self._images += 1
        elif isinstance(message, NodeStatus):
            exact = T[msgtype](
                t=t,
                node_id=message.node_id,
                location=message.location,
                power_state=message.power_state,
                battery_mv=message.battery_mv,
                wake_latency_ms=message.wake_latency_ms,
                attitude_rad=np.array(message.attitude_rad or (), np.float64),
                gravity_mps2=np.array(message.gravity_mps2 or (), np.float64),
            )
        else:
            exact = T[msgtype](t=t)
        self._put(topic, msgtype, t, exact)
        self.count += 1

    def on_record(self, message: Any, records: list) -> None:
        """What the pipeline produced from ``message`` (:meth:`RosTopics.outputs`)."""
        self._put_all(self.topics.outputs(message, records))

    def on_finish(self, records: list) -> None:
        """The session's end: the last activities, the final places and map."""
        self._put_all(self.topics.finish(records))

    def close(self) -> None:
        """Write the bag's summary, seal it with its checksums and move the MCAP file into
        place."""
        if self._closed:
            return
        self._closed = True
        self._writer.close()
        inner = self._partial / f"{self._partial.name}.mcap"
        seal(inner)
        os.replace(inner, self.path)
        shutil.rmtree(self._partial)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class BagRecording:
    """A ROS 2 bag recording opened for reading: ``header`` plus the input messages, in the
    order the recording pipeline took them (the :class:`~host.recording.Recording`
    interface).  ``path``: an MCAP file, or a rosbag2 folder holding one."""

    #: Whether the bag was cut short (its footer gone), and what that lost: the complete
    #: chunks before the cut are read, as a JSON Lines recording's complete lines are.
    truncated = False
    truncation = None

    def __init__(self, path: str) -> None:
        self.path = os.fspath(path)
        self.store = typestore()
        self.header = None
        # Kept open for the first iteration: opening reads the index and parses each
        # connection's QoS YAML, ~15 ms a time, a tenth of reading a 40 s session.
        self._reader = None
        self._cut = None  # a bag cut short: its complete chunks (_CutBag)
        reader = None  # once open: closed below unless kept
        try:
            if _cut_short(self.path):
                self._cut = _CutBag(self.path)
                self.truncated, self.truncation = True, self._cut.truncation
            else:  # the index checked before rosbags trusts it: a flipped length in it
                damage = _damage(self.path, summary_only=True)  # asked for 256 MB at once
                if damage:
                    raise InputError(
                        f"{self.path}: {damage}; the bag is damaged, none of "
                        "its messages can be trusted"
                    )
            opening = self._cut or Reader(self.path)
            opening.open()  # a damaged bag fails here, with nothing to close
            reader = opening
            topics = {c.topic: c for c in reader.connections}
            header = topics.get(HEADER_TOPIC)
            if header is None:
                raise InputError(
                    f"{self.path}: a ROS 2 bag, but not an actimap recording "
                    f"(no {HEADER_TOPIC} topic); `actimap map BAG --format "
                    "ros2` is for other bags"
                )
            for _, _, raw in reader.messages(connections=[header]):
                self.header = json.loads(
                    self.store.deserialize_cdr(raw, "std_msgs/msg/String").data
                )
                break
            self._inputs = sum(
                c.msgcount for c in reader.connections if c.topic.startswith("/actimap/input/")
            )
            self._sealed = self._cut is None and _sealed(self.path)
            self._reader, reader = reader, None
        except InputError:
            raise
        except _Damage as damage:  # a chunk before the cut
            raise InputError(
                f"{self.path}: not a readable ROS 2 bag ({damage}); none of its "
                "messages can be read"
            ) from None
        except Exception as err:  # rosbags' ReaderError and friends: a damaged bag
            raise InputError(
                f"{self.path}: not a readable ROS 2 bag "
                f"({_damage(self.path) or err}); none of its messages can be "
                "read"
            ) from None
        finally:
            if reader is not None:
                reader.close()
        if not isinstance(self.header, dict) or self.header.get("version") != VERSION:
            raise InputError(
                f"{self.path}: recording version "
                f"{self.header.get('version') if isinstance(self.header, dict) else None}"
                f" is not supported (this actimap reads version {VERSION})"
            )

    def __iter__(self) -> Iterator[Any]:
        decode: dict[str, Callable[[Any], Any]] = {
            "actimap_msgs/msg/ImuSample": self._imusample,
            "actimap_msgs/msg/NodeStatus": self._nodestatus,
            "actimap_msgs/msg/LaserScan": self._laserscan,
            "actimap_msgs/msg/Odometry": self._odometry,
            "actimap_msgs/msg/Tick": self._tick,
        }
        # Nine messages in ten are motion samples or odometry: read straight from their
        # CDR, they cost a third of what rosbags' message objects and arrays cost.
        direct = {
            "actimap_msgs/msg/ImuSample": imusample_cdr,
            "actimap_msgs/msg/Odometry": odometry_cdr,
        }
        deserialize = self.store.deserialize_cdr
        images = 0
        image = None
        reader, self._reader = self._reader, None
        if reader is None:  # iterated again: open it anew
            reader = self._cut or Reader(self.path)
            reader.open()
        read = 0  # input messages yielded
        t = None
        try:
            wanted = [
                c
                for c in reader.connections
                if c.topic == IMAGE_TOPIC or c.topic.startswith("/actimap/input/")
            ]
            messages = (
                _sealed_messages(self.path, wanted)
                if self._sealed
                else reader.messages(connections=wanted)
            )
            while True:
                try:
                    connection, _, raw = next(messages)
                    if connection.topic == IMAGE_TOPIC:
                        image = (images, raw)
                        images += 1
                        continue
                    read_direct = direct.get(connection.msgtype)
                    message: Any = read_direct(raw) if read_direct is not None else None
                    if message is not None:
                        pass  # read directly
                    elif connection.msgtype == "actimap_msgs/msg/CameraFrame":
                        msg = deserialize(raw, connection.msgtype)
                        if image is None or image[0] != msg.image_index:
                            raise InputError(
                                f"{self.path}: camera frame at t={msg.t} has no "
                                f"image {msg.image_index} before it; the bag is "
                                "damaged"
                            )
                        # A memoryview: rosbags slices off the CDR header, and a slice
                        # of bytes would copy the 230 KB image once more.
                        message = CameraFrame(
                            t=msg.t,
                            image=_image(
                                self.path,
                                deserialize(memoryview(image[1]), "sensor_msgs/msg/Image"),
                            ),
                        )
                    else:  # what the direct readers turn down, rosbags decodes or names
                        message = decode[connection.msgtype](deserialize(raw, connection.msgtype))
                    problem = value_problem(message)
                    if problem:
                        raise InputError(
                            f"{self.path}: input message {read + 1} "
                            f"(t={message.t:.3f} s) is damaged ({problem})"
                        )
                except StopIteration:
                    break
                except InputError:
                    raise
                except Exception as err:  # rosbags' ReaderError, SerdeError...: damage
                    raise self._unreadable(read, t, str(err)) from None
                read += 1
                t = message.t
                yield message
        finally:
            reader.close()
        if read < self._inputs:  # a message whose channel or time was hit is skipped
            raise self._unreadable(
                read, t, "input messages its index counts are missing from its chunks"
            )
        if read > self._inputs:
            raise InputError(
                f"{self.path}: its index counts {self._inputs} input messages, "
                f"its chunks hold {read}; the bag is damaged"
            )

    def _unreadable(self, read: int, t: Optional[float], why: str) -> InputError:
        """The one line for a bag that cannot be read past input message ``read`` (at
        world time ``t``): what is damaged (the damaged chunk when its checksum names it,
        else what the reader met) and how many of the index's input messages are lost."""
        after = f"after input message {read} (t={t:.3f} s)" if read else "before its first message"
        total = max(self._inputs, read + 1)
        what = (None if self._cut else _damage(self.path)) or why
        return InputError(
            f"{self.path}: damaged {after}: {what}; "
            f"{total - read} of its {total} input messages cannot be read"
        )

    @staticmethod
    def _imusample(m) -> ImuSample:
        return ImuSample(
            t=m.t,
            node_id=m.node_id,
            location=m.location,
            accel_mps2=tuple(m.accel_mps2.tolist()),
            gyro_rps=tuple(m.gyro_rps.tolist()),
            mag_t=tuple(m.mag_t.tolist()),
            attitude_rad=tuple(m.attitude_rad.tolist()),
            seq=m.seq,
            node_t_ms=m.node_t_ms,
            accel_only=m.accel_only,
        )

    @staticmethod
    def _nodestatus(m) -> NodeStatus:
        return NodeStatus(
            t=m.t,
            node_id=m.node_id,
            location=m.location,
            power_state=m.power_state,
            battery_mv=m.battery_mv,
            wake_latency_ms=m.wake_latency_ms,
            attitude_rad=tuple(m.attitude_rad.tolist()) or None,
            gravity_mps2=tuple(m.gravity_mps2.tolist()) or None,
        )

    def _laserscan(self, m) -> LaserScan:
        if m.ranges_dtype not in _RANGE_TYPES:  # np.dtype parses far more than it should
            raise InputError(
                f"{self.path}: a scan's ranges_dtype {m.ranges_dtype!r} is not "
                f"one the recorder writes ({', '.join(_RANGE_TYPES)})"
            )
        with np.errstate(over="ignore", invalid="ignore"):  # a hostile range: inf, quietly
            ranges = m.ranges.astype(np.dtype(m.ranges_dtype))
        return LaserScan(
            t=m.t,
            angle_min=m.angle_min,
            angle_increment=m.angle_increment,
            time_increment=m.time_increment,
            scan_time=m.scan_time,
            range_min=m.range_min,
            range_max=m.range_max,
            ranges=ranges,
        )

    @staticmethod
    def _odometry(m) -> Odometry:
        return Odometry(
            t=m.t, x=m.x, y=m.y, yaw=m.yaw, v_mps=m.v_mps, w_rps=m.w_rps, bumped=m.bumped
        )

    @staticmethod
    def _tick(m) -> Tick:
        return Tick(t=m.t)


#: CDR of ``actimap_msgs`` messages as the recorder writes them (little-endian, offsets from
#: the start of the message, whose 4-byte encapsulation header puts the data's 8-byte
#: alignment at 4): ImuSample's t, node_id and location length, then after the location
#: (NUL-terminated, padded to 8) its four float64[3], seq, 4 bytes of padding, node_t_ms
#: and accel_only; Odometry's t, x, y, yaw, v_mps, w_rps and bumped.
_CDR_LE = b"\x00\x01\x00\x00"
_IMU_HEAD = struct.Struct("<4xdiI")
_IMU_TAIL = struct.Struct("<12di4xq?")
_ODOMETRY = struct.Struct("<4x6d?")


def imusample_cdr(raw: bytes | memoryview) -> Optional[ImuSample]:
    """The motion sample in ``raw``, or None unless it is laid out exactly as the recorder
    writes one (then rosbags decodes it, or names what is wrong)."""
    if len(raw) < _IMU_HEAD.size or raw[:4] != _CDR_LE:
        return None
    t, node_id, length = _IMU_HEAD.unpack_from(raw)
    end = _IMU_HEAD.size + length  # just past the location's NUL
    tail = 4 + ((end - 4 + 7) & -8)
    if length < 1 or tail + _IMU_TAIL.size != len(raw) or raw[end - 1] != 0:
        return None
    try:
        location = str(raw[_IMU_HEAD.size : end - 1], "utf-8")  # bytes or a memoryview
    except UnicodeDecodeError:
        return None
    v = _IMU_TAIL.unpack_from(raw, tail)
    return ImuSample(
        t=t,
        node_id=node_id,
        location=location,
        accel_mps2=v[0:3],
        gyro_rps=v[3:6],
        mag_t=v[6:9],
        attitude_rad=v[9:12],
        seq=v[12],
        node_t_ms=v[13],
        accel_only=v[14],
    )


def odometry_cdr(raw: bytes | memoryview) -> Optional[Odometry]:
    """The odometry in ``raw``, or None unless it is exactly as the recorder writes it."""
    if len(raw) != _ODOMETRY.size or raw[:4] != _CDR_LE:
        return None
    t, x, y, yaw, v_mps, w_rps, bumped = _ODOMETRY.unpack(raw)
    return Odometry(t=t, x=x, y=y, yaw=yaw, v_mps=v_mps, w_rps=w_rps, bumped=bumped)


#: The MCAP specification's layout, as far as sealing and damage reports read it: the
#: magic at both ends, a record's opcode and length, a chunk's fixed fields
#: (message_start_time, message_end_time, uncompressed_size, uncompressed_crc) and the
#: footer (opcode, length, summary_start, summary_offset_start, summary_crc, magic).
_MAGIC = b"\x89MCAP0\r\n"
_RECORD = struct.Struct("<BQ")
_OP_CHUNK = 0x06
_CHUNK = struct.Struct("<QQQI")
_FOOTER = struct.Struct("<BQQQI8s")


class _Damage(Exception):
    """What is damaged in an MCAP file, as the phrase a report line takes."""


def _footer(f, size: int) -> tuple:
    """``(summary_start, summary_crc)`` from the footer of the open MCAP file ``f``."""
    if size < len(_MAGIC) + _FOOTER.size:
        raise _Damage(f"it is cut short ({size} bytes)")
    f.seek(size - _FOOTER.size)
    opcode, length, summary_start, _, crc, magic = _FOOTER.unpack(f.read(_FOOTER.size))
    if (opcode, length, magic) != (0x02, 20, _MAGIC) or summary_start > size - _FOOTER.size:
        raise _Damage(
            f"it is cut short or its end is damaged (no MCAP footer in its last "
            f"{_FOOTER.size} bytes)"
        )
    return summary_start, crc


def _records(f, end: int, offset: int = len(_MAGIC)):
    """``(offset, opcode, length)`` of each record from byte ``offset`` (the first after
    the magic) up to byte ``end`` of ``f``, an open MCAP file or a chunk's records in a
    BytesIO; one that runs past ``end`` is damage."""
    while offset < end:
        f.seek(offset)
        head = f.read(_RECORD.size)
        opcode, length = _RECORD.unpack(head) if len(head) == _RECORD.size else (None, 0)
        if opcode is None or offset + _RECORD.size + length > end:
            raise _Damage(f"the record at byte {offset} runs past byte {end}, the end of its data")
        yield offset, opcode, length
        offset += _RECORD.size + length


def _chunk(f, offset: int, length: int) -> tuple:
    """``(start_ns, end_ns, crc, data)`` of the chunk record at ``offset``: ``data`` its
    records as stored (rosbags writes them uncompressed)."""
    f.seek(offset + _RECORD.size)
    body = f.read(length)
    start_ns, end_ns, _, crc = _CHUNK.unpack_from(body)
    name = struct.unpack_from("<I", body, _CHUNK.size)[0]
    at = _CHUNK.size + 4 + name
    if at + 8 > length or body[_CHUNK.size + 4 : at] != b"":
        raise _Damage(f"the chunk at byte {offset} is not an uncompressed MCAP chunk")
    stored = struct.unpack_from("<Q", body, at)[0]
    return start_ns, end_ns, crc, body[at + 8 : at + 8 + stored]


_OP_MESSAGE = 0x05
_OP_CHUNK_INDEX = 0x08
#: A chunk index's message_start_time, message_end_time, chunk_start_offset and
#: chunk_length (the whole record's), and a message record's channel_id, sequence,
#: log_time and publish_time, before its data.
_CHUNK_INDEX = struct.Struct("<QQQQ")
_MESSAGE = struct.Struct("<HIQQ")


def _sealed(path) -> bool:
    """Whether ``path`` is one MCAP file that actimap sealed (its summary's CRC-32 filled
    in by :func:`seal`; BagRecording checks it on opening)."""
    if not os.path.isfile(path):
        return False
    with open(path, "rb") as f:
        try:
            return _footer(f, f.seek(0, os.SEEK_END))[1] != 0
        except _Damage:
            return False


def _sealed_messages(path: str, connections: list) -> Iterator[tuple]:
    """``(connection, log time, raw)`` of each message on ``connections`` in the sealed MCAP
    file at ``path``, chunk by chunk in file order — the order it was written in, since an
    actimap bag's log times only increase — each chunk's CRC-32 checked, ``raw`` a view of
    the chunk.  What rosbags' reader gives for such a bag at a fraction of the cost: it
    copies every record twice and merges the chunks by time.  The chunks are the ones the
    summary indexes (its checksum checked on opening)."""
    by_id = {c.id: c for c in connections}
    with open(path, "rb") as f:
        size = f.seek(0, os.SEEK_END)
        summary_start, _ = _footer(f, size)
        chunks = []
        for offset, opcode, _ in _records(f, size - _FOOTER.size, summary_start):
            if opcode == _OP_CHUNK_INDEX:
                f.seek(offset + _RECORD.size)
                chunks.append(_CHUNK_INDEX.unpack(f.read(_CHUNK_INDEX.size))[2:])
        for offset, length in sorted(chunks):
            start_ns, end_ns, crc, data = _chunk(f, offset, length - _RECORD.size)
            if zlib.crc32(data) != crc:
                raise _Damage(
                    f"the chunk at bytes {offset}-{offset + length} "
                    f"(t={start_ns / 1e9:.3f}-{end_ns / 1e9:.3f} s) fails its checksum"
                )
            records = memoryview(data)
            at, end = 0, len(data)
            while at < end:
                opcode, record_size = _RECORD.unpack_from(records, at)
                body, at = at + _RECORD.size, at + _RECORD.size + record_size
                if at > end:
                    raise _Damage(f"a record in the chunk at byte {offset} runs past its end")
                if opcode == _OP_MESSAGE:
                    channel, _, log_ns, _ = _MESSAGE.unpack_from(records, body)
                    connection = by_id.get(channel)
                    if connection is not None:
                        yield connection, log_ns, records[body + _MESSAGE.size : at]


def seal(path: str | os.PathLike[str]) -> None:
    """Fill in the CRC-32 of every chunk and of the summary of the MCAP file at ``path``,
    which rosbags' writer leaves at 0: what lets a reader tell a damaged bag from another
    session.  One pass over the file (a CRC-32 runs at about a GB a second)."""
    with open(path, "r+b") as f:
        size = f.seek(0, os.SEEK_END)
        summary_start, _ = _footer(f, size)
        for offset, opcode, length in _records(f, summary_start):
            if opcode == _OP_CHUNK:
                data = _chunk(f, offset, length)[3]
                f.seek(offset + _RECORD.size + _CHUNK.size - 4)
                f.write(struct.pack("<I", zlib.crc32(data)))
        f.seek(summary_start)
        crc = zlib.crc32(f.read(size - 12 - summary_start))
        f.seek(size - 12)
        f.write(struct.pack("<I", crc))


def _damage(path, summary_only: bool = False) -> Optional[str]:
    """What is damaged in the bag at ``path`` (an MCAP file or a rosbag2 folder of them),
    as a phrase, or None when nothing is found: the footer, the summary's checksum, and
    (unless ``summary_only``) each record's length and each chunk's checksum.  A checksum
    of 0 (a bag written before sealing) is not checked."""
    files = sorted(Path(path).glob("*.mcap")) if os.path.isdir(path) else [Path(path)]
    try:
        for mcap in files:
            with open(mcap, "rb") as f:
                size = f.seek(0, os.SEEK_END)
                summary_start, summary_crc = _footer(f, size)
                if summary_crc and summary_start:
                    f.seek(summary_start)
                    if zlib.crc32(f.read(size - 12 - summary_start)) != summary_crc:
                        raise _Damage(
                            f"its index (the summary, bytes {summary_start}-{size})"
                            " fails its checksum"
                        )
                if summary_only:
                    continue
                for offset, opcode, length in _records(f, summary_start or size - _FOOTER.size):
                    if opcode != _OP_CHUNK:
                        continue
                    start_ns, end_ns, crc, data = _chunk(f, offset, length)
                    if crc and zlib.crc32(data) != crc:
                        end = offset + _RECORD.size + length
                        raise _Damage(
                            f"the chunk at bytes {offset}-{end} "
                            f"(t={start_ns / 1e9:.3f}-{end_ns / 1e9:.3f} s) fails "
                            "its checksum"
                        )
    except _Damage as damage:
        return f"{mcap.name}: {damage}" if os.path.isdir(path) else str(damage)
    except (OSError, struct.error):  # unreadable: the reader's own error says more
        return None
    return None


def _cut_short(path) -> bool:
    """Whether ``path`` is an MCAP file without its footer: cut short (a copy that did not
    finish, a disk that filled, the ``.partial`` MCAP of a recorder killed before closing),
    since MCAP writes its summary and footer last."""
    if not os.path.isfile(path):
        return False
    with open(path, "rb") as f:
        try:
            _footer(f, f.seek(0, os.SEEK_END))
        except _Damage:
            return True
    return False


class _CutConnection(tuple):
    """A channel of a cut bag as rosbags names a connection's parts."""

    topic = property(lambda self: self[0])
    msgtype = property(lambda self: self[1])
    msgcount = property(lambda self: self[2])


class _CutBag:
    """The complete chunks of an MCAP file cut short, read in file order (our bags' log
    times only increase, so that is their order) behind the part of rosbags' reader
    interface :class:`BagRecording` uses.  Opening reads every complete chunk once:
    its checksum, its channels and how many messages each holds."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._chunks = []  # (offset, length) of each complete chunk
        with open(path, "rb") as f:
            size = f.seek(0, os.SEEK_END)
            try:
                for offset, opcode, length in _records(f, size):
                    if opcode == _OP_CHUNK:
                        self._chunks.append((offset, length))
            except _Damage:
                pass  # the record the cut fell in: what is lost
        if not self._chunks:
            raise _Damage(f"it is cut short at byte {size}, inside its first chunk")
        kept = self._chunks[-1][0] + _RECORD.size + self._chunks[-1][1]
        self.truncation = (
            f"it is cut short at byte {size}: a bag's index and footer come "
            f"last and are gone, with whatever followed byte {kept}"
        )
        self.connections: list[Any] = []  # rosbags Connections, as far as they are read

    def open(self) -> None:
        counts: dict[int, int] = {}
        channels: dict[int, tuple[Any, ...]] = {}
        self._channels = channels
        for channel, _, _ in self._records():
            counts[channel] = counts.get(channel, 0) + 1
        self.connections = [
            _CutConnection((*channels[c], counts.get(c, 0))) for c in sorted(channels)
        ]

    def _records(self):
        """``(channel id, log time, raw)`` of each message, noting channels on the way."""
        schemas = {}
        with open(self.path, "rb") as f:
            for offset, length in self._chunks:
                start_ns, end_ns, crc, data = _chunk(f, offset, length)
                if crc and zlib.crc32(data) != crc:
                    raise _Damage(
                        f"the chunk at bytes {offset}-{offset + _RECORD.size + length}"
                        f" (t={start_ns / 1e9:.3f}-{end_ns / 1e9:.3f} s) fails its "
                        "checksum"
                    )
                records = io.BytesIO(data)
                for at, opcode, size in _records(records, len(data), 0):
                    body = data[at + _RECORD.size : at + _RECORD.size + size]
                    if opcode == 0x03:  # Schema: id, name, ...
                        schemas[struct.unpack_from("<H", body)[0]] = _string(body, 2)
                    elif opcode == 0x04:  # Channel: id, schema id, topic, ...
                        key, schema = struct.unpack_from("<HH", body)
                        self._channels[key] = (_string(body, 4), schemas.get(schema))
                    elif opcode == 0x05:  # Message: channel, sequence, log time, ...
                        channel, _, log_ns = struct.unpack_from("<HIQ", body)
                        yield channel, log_ns, body[22:]

    def messages(self, connections):
        wanted = {c.topic for c in connections}
        topics = {key: _CutConnection((*value, 0)) for key, value in self._channels.items()}
        for channel, log_ns, raw in self._records():
            connection = topics.get(channel)
            if connection is not None and connection.topic in wanted:
                yield connection, log_ns, raw

    def close(self) -> None:
        """Nothing stays open between reads."""


def _string(body: bytes, at: int) -> str:
    """An MCAP string (u32 length, UTF-8) at byte ``at`` of a record's body."""
    length = struct.unpack_from("<I", body, at)[0]
    return bytes(body[at + 4 : at + 4 + length]).decode()


def _quaternion(roll: float, pitch: float, yaw: float) -> tuple:
    """(x, y, z, w) of the quaternion of ZYX Euler angles (REP-103)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def _stamp(t: float) -> tuple:
    """builtin_interfaces/Time ``(sec, nanosec)`` of host seconds ``t``."""
    sec = math.floor(t)
    return int(sec), min(int(round((t - sec) * 1e9)), 999_999_999)


#: sensor_msgs/Imu covariances: all zeros (unknown), or -1 first (no estimate at all).
_UNKNOWN = (0.0,) * 9
_ABSENT = (-1.0,) + (0.0,) * 8
_ZEROS_36 = (0.0,) * 36
#: CDR alignment of each struct code: its size, from the start of the data.
_ALIGN = {"d": 8, "f": 4, "i": 4, "I": 4}


class _Template:
    """A message of one fixed layout as CDR bytes: ``fields`` are its strings as bytes
    (frame ids, written once into the template, NUL-terminated after their length) and its
    numbers as struct codes of one alignment each (``"iI"``, ``"7d"``), padded as CDR pads
    them (each value aligned to its size from the start of the data, after the 4-byte
    encapsulation header); :meth:`pack` fills in the numbers, one tuple per code.  The
    bytes are the ones rosbags' serialiser writes for the same message
    (tests/test_ros2_bag.py), at a third of the cost of building and serialising it."""

    def __init__(self, *fields: str | bytes):
        out = bytearray(_CDR_LE)
        self._numbers = []  # (offset, struct) of each number field
        for field in fields:
            if isinstance(field, bytes):  # a string: length (uint32), text, NUL
                text = field + b"\0"
                out += bytes(-(len(out) - 4) % 4) + struct.pack("<I", len(text)) + text
                continue
            out += bytes(-(len(out) - 4) % _ALIGN[field[-1]])
            number = struct.Struct("<" + field)
            self._numbers.append((len(out), number))
            out += bytes(number.size)
        self._template = bytes(out)

    def pack(self, *groups: tuple) -> bytearray:
        out = bytearray(self._template)
        for (offset, number), values in zip(self._numbers, groups):
            number.pack_into(out, offset, *values)
        return out


def _jpeg(image: np.ndarray) -> bytes:
    import cv2

    ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise ValueError("could not JPEG-encode a camera frame")
    return jpeg.tobytes()


def _image(path: str, msg: Any) -> np.ndarray:
    """The BGR pixels of a sensor_msgs/Image as the recorder wrote it (bgr8, packed rows):
    a read-only view of the bag's bytes, as immutable as the message holding it — nothing
    writes into a frame, and a copy of each cost an eighth of reading a bag."""
    if (
        msg.encoding != "bgr8"
        or msg.step != msg.width * 3
        or len(msg.data) != msg.step * msg.height
    ):
        raise InputError(
            f"{path}: a camera image is not packed bgr8 of its size; the bag is damaged"
        )
    return msg.data.reshape(msg.height, msg.width, 3)
