"""Live ROS 2 over Zenoh: actimap on the wire as a ROS 2 node built on ``rmw_zenoh`` is.

``actimap run --ros2 [ENDPOINT]`` gives the agent a :class:`Ros2Node` as an observer.  It
publishes the bag's standard topics (:data:`~host.rosbag.ROS_TOPICS`: ``/scan``, ``/odom``,
``/tf``, ``/tf_static``, ``/imu/<location>``, ``/map``, ``/semantic/places``, ``/activity``,
the camera) exactly as ``rmw_zenoh_cpp`` would, following its design document
(``docs/design.md`` in ros2/rmw_zenoh, "Topic and Service name mapping to Zenoh key
expressions", "Graph Cache", "Publishers", "Quality of Service"):

- each topic's key expression is ``<domain_id>/<topic without its leading slash>/<DDS type
  name>/RIHS01_<type hash>`` — the DDS name as ``sensor_msgs::msg::dds_::LaserScan_``, the
  REP-2016 hash as ``rosbags`` computes it from the type definition;
- the payload is the message in CDR, the bytes ``rosbags``' serialiser writes (the same
  rosidl's typesupport writes, encapsulation header included; the most frequent messages
  are packed from templates of their layout, byte for byte the same: ``RosTopics``);
- each put carries the 33-byte attachment: sequence number (int64 LE, from 1 per
  publisher), source timestamp (int64 LE nanoseconds: the message's own stamp, host time,
  so a run is the same on the wire every time), the GID length (16) and the GID — the
  128-bit XXH3 of the publisher's liveliness key expression, low half first, as
  ``liveliness::Entity`` derives it;
- liveliness tokens announce the node (``@ros2_lv/<domain>/<zid>/0/0/NN/%/%/actimap``) and
  every publisher (``.../<entity id>/MP/%/%/actimap/<topic, / as %>/<type>/<hash>/<qos>``),
  so ``ros2 node list`` and ``ros2 topic list`` see them;
- ``/map`` and ``/tf_static`` are TRANSIENT_LOCAL (depth 1, as ``map_server`` and
  ``static_transform_publisher`` publish them): an advanced publisher keeps the latest
  sample in a cache a late subscriber's history query reads, with publisher detection and
  sporadic heartbeats for RELIABLE + TRANSIENT_LOCAL, as ``rmw_publisher_data.cpp`` does.
  The other topics are RELIABLE, VOLATILE, KEEP_LAST 10.

Why it costs little: a volatile topic that no subscriber matches is skipped before its
message is built (a matching listener keeps a flag per publisher); puts use congestion
control DROP, so a subscriber that stalls or vanishes costs dropped samples, never a wait.

Where it connects: the session is a Zenoh peer with multicast scouting off (rmw_zenoh's
defaults); it listens on ``127.0.0.1`` only (``--bind`` to listen elsewhere) and connects
to ENDPOINT, by default ``tcp/localhost:7447`` where ``ros2 run rmw_zenoh_cpp rmw_zenohd``
listens.  ``ROS_DOMAIN_ID`` sets the domain, as in ROS (default 0).
"""

from __future__ import annotations

import json
import os
import struct
import threading
from dataclasses import dataclass
from typing import Any, Optional

import xxhash
import zenoh
import zenoh.ext

from actimap.host.errors import InputError
from actimap.host.fleet.session import check_endpoint
from actimap.host.rosbag import COMPRESSED_TOPIC, IMAGE_TOPIC, ROS_TOPICS, RosTopics, typestore
from actimap.host.view import IMU_PERIOD_S, MAP_PERIOD_S, RateLimit
from actimap.vocabulary import LOCATIONS

#: Where rmw_zenoh's default session config looks for the router.
DEFAULT_ENDPOINT = "tcp/localhost:7447"
NODE_NAME = "actimap"
#: The liveliness admin space (a Zenoh hermetic namespace).
ADMIN_SPACE = "@ros2_lv"
#: Topics published TRANSIENT_LOCAL with depth 1 (a late subscriber gets the latest).
TRANSIENT_LOCAL = ("/map", "/tf_static")
#: Seconds between sporadic heartbeats of a RELIABLE + TRANSIENT_LOCAL publisher
#: (rmw_zenoh's SAMPLE_MISS_DETECTION_HEARTBEAT_PERIOD, 500 ms).
HEARTBEAT_S = 0.5
_GID_BYTES = 16
#: Wall seconds :meth:`Ros2Node.close` waits for the session to close.
CLOSE_WAIT_S = 2.0
#: Host seconds between two messages of a fast input stream on the wire (the bag keeps
#: every one): odometry and its transform at 20 Hz (the Create streams at 66 Hz), the
#: motion samples at 10 Hz a node, the camera at 2 Hz (230 KB a raw frame, a JPEG encode
#: a compressed one).  Scans, map → odom and everything the pipeline decides go out whole;
#: the map at most every five world seconds, as in the live view (the bag: every second).
LIVE_PERIODS_S = {
    "/odom": 0.05,
    "/tf": 0.05,
    IMAGE_TOPIC: 0.5,
    COMPRESSED_TOPIC: 0.5,
    **{f"/imu/{location}": IMU_PERIOD_S for location in LOCATIONS},
}

# rmw QoS enums (rmw/types.h) and rmw_zenoh's defaults (qos.cpp): RELIABLE, VOLATILE,
# KEEP_LAST 42, infinite deadline, lifespan and lease, AUTOMATIC liveliness.
_TRANSIENT_LOCAL = 1
_DEFAULT_DEPTH = 42


@dataclass(frozen=True)
class Qos:
    """The QoS a publisher declares (the policies actimap varies; the rest at default)."""

    transient_local: bool = False
    depth: int = 10

    def keyexpr(self) -> str:
        """The compact form rmw_zenoh's ``qos_to_keyexpr`` writes into a liveliness token:
        ``reliability:durability:history,depth:deadline s,ns:lifespan s,ns:liveliness,s,ns``
        with each field left empty where it equals rmw_zenoh's default."""
        durability = str(_TRANSIENT_LOCAL) if self.transient_local else ""
        depth = "" if self.depth == _DEFAULT_DEPTH else str(self.depth)
        return f":{durability}:,{depth}:,:,:,,"


def dds_type_name(msgtype: str) -> str:
    """``sensor_msgs/msg/LaserScan`` -> ``sensor_msgs::msg::dds_::LaserScan_``."""
    package, kind, name = msgtype.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def mangle(name: str) -> str:
    """A name inside a liveliness token: every ``/`` as ``%`` (empty: ``%``)."""
    return name.replace("/", "%") or "%"


def topic_keyexpr(domain_id: int, topic: str, msgtype: str, type_hash: str) -> str:
    """The key expression a topic's samples travel under."""
    return f"{domain_id}/{topic.strip('/')}/{dds_type_name(msgtype)}/{type_hash}"


def node_token(
    domain_id: int,
    zid: str,
    node_id: int = 0,
    name: str = NODE_NAME,
    namespace: str = "",
    enclave: str = "",
) -> str:
    """The liveliness key expression announcing a node (entity kind ``NN``)."""
    return (
        f"{ADMIN_SPACE}/{domain_id}/{zid}/{node_id}/{node_id}/NN/{mangle(enclave)}/"
        f"{mangle(namespace)}/{name}"
    )


def publisher_token(
    domain_id: int,
    zid: str,
    node_id: int,
    entity_id: int,
    topic: str,
    msgtype: str,
    type_hash: str,
    qos: Qos,
    name: str = NODE_NAME,
    namespace: str = "",
    enclave: str = "",
) -> str:
    """The liveliness key expression announcing a publisher (entity kind ``MP``)."""
    return (
        f"{ADMIN_SPACE}/{domain_id}/{zid}/{node_id}/{entity_id}/MP/{mangle(enclave)}/"
        f"{mangle(namespace)}/{name}/{mangle(topic)}/{dds_type_name(msgtype)}/"
        f"{type_hash}/{qos.keyexpr()}"
    )


def entity_gid(token: str) -> bytes:
    """An entity's 16-byte GID: XXH3-128 of its liveliness key expression, the low 64 bits
    then the high 64 bits, each little-endian (``liveliness::Entity``)."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(_GID_BYTES, "little")


def attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """The attachment of a put: int64 LE sequence number, int64 LE source timestamp (ns),
    the GID's length in one byte, the GID."""
    return struct.pack("<qqB", sequence_number, source_timestamp_ns, len(gid)) + gid


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp ns, GID) of an attachment."""
    sequence_number, stamp_ns, length = struct.unpack_from("<qqB", data)
    gid = bytes(data[17 : 17 + length])
    if len(gid) != length or len(data) != 17 + length:
        raise ValueError(f"attachment of {len(data)} bytes does not hold a {length}-byte GID")
    return sequence_number, stamp_ns, gid


def session_config(endpoint: Optional[str], listen_host: str = "127.0.0.1") -> zenoh.Config:
    """A peer session as rmw_zenoh opens one: multicast scouting off, listening on
    ``listen_host`` only, connecting to ``endpoint`` (default :data:`DEFAULT_ENDPOINT`)."""
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps([f"tcp/{_host(listen_host)}:0"]))
    config.insert_json5("connect/endpoints", json.dumps([endpoint or DEFAULT_ENDPOINT]))
    return config


def _host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def domain_id_from_env() -> int:
    """``ROS_DOMAIN_ID`` (0 unset), checked as ROS checks it (0..232)."""
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    if not text.isdigit() or int(text) > 232:
        raise InputError(f"ROS_DOMAIN_ID must be a number 0 to 232, got {text!r}")
    return int(text)


class _Publisher:
    """One topic: its Zenoh publisher, liveliness token, GID and sequence number."""

    def __init__(
        self,
        session: zenoh.Session,
        domain_id: int,
        zid: str,
        entity_id: int,
        topic: str,
        msgtype: str,
        type_hash: str,
    ) -> None:
        self.topic = topic
        self.msgtype = msgtype
        self.qos = Qos(transient_local=True, depth=1) if topic in TRANSIENT_LOCAL else Qos()
        self.keyexpr = topic_keyexpr(domain_id, topic, msgtype, type_hash)
        self.token_keyexpr = publisher_token(
            domain_id, zid, 0, entity_id, topic, msgtype, type_hash, self.qos
        )
        self.gid = entity_gid(self.token_keyexpr)
        self.sequence_number = 0
        self.matched = self.qos.transient_local  # the cache wants every sample
        self._listener = None
        self.publisher: zenoh.ext.AdvancedPublisher | zenoh.Publisher
        if self.qos.transient_local:
            self.publisher = zenoh.ext.declare_advanced_publisher(
                session,
                self.keyexpr,
                congestion_control=zenoh.CongestionControl.DROP,
                reliability=zenoh.Reliability.RELIABLE,
                cache=zenoh.ext.CacheConfig(self.qos.depth),
                publisher_detection=True,
                sample_miss_detection=zenoh.ext.MissDetectionConfig(
                    heartbeat=None, sporadic_heartbeat=HEARTBEAT_S
                ),
            )
        else:
            publisher = self.publisher = session.declare_publisher(
                self.keyexpr,
                congestion_control=zenoh.CongestionControl.DROP,
                reliability=zenoh.Reliability.RELIABLE,
            )
            self._listener = publisher.declare_matching_listener(self._on_matching)
            # zenoh 1.10's stub says bool; the runtime gives a MatchingStatus
            self.matched = publisher.matching_status.matching  # type: ignore[attr-defined]
        self.token = session.liveliness().declare_token(self.token_keyexpr)

    def _on_matching(self, status: Any) -> None:
        self.matched = status.matching  # on a Zenoh thread; a bool write is atomic

    def put(self, payload: bytes | bytearray, t: float) -> None:
        self.sequence_number += 1
        stamp_ns = max(int(round(t * 1e9)), 0)
        self.publisher.put(payload, attachment=attachment(self.sequence_number, stamp_ns, self.gid))

    def undeclare(self) -> None:
        self.token.undeclare()
        if self._listener is not None:
            self._listener.undeclare()
        self.publisher.undeclare()


class Ros2Node:
    """A ROS 2 node on Zenoh fed by an agent's pipeline; see the module docstring.

    ``endpoint``: a Zenoh endpoint to connect to (``tcp/HOST:PORT``; None: the local
    router).  ``listen_host``: the only address the session listens on.  ``laser_pose``:
    the laser in ``base_link``, for ``/tf_static``.  ``domain_id``: None reads
    ``ROS_DOMAIN_ID``.
    """

    def __init__(
        self,
        pipeline: Any,
        endpoint: Optional[str] = None,
        listen_host: str = "127.0.0.1",
        laser_pose: tuple = (0.0, 0.0, 0.0),
        domain_id: Optional[int] = None,
    ) -> None:
        self.domain_id = domain_id_from_env() if domain_id is None else int(domain_id)
        self.endpoint = check_endpoint(endpoint or DEFAULT_ENDPOINT, "--ros2")
        try:
            self.session = zenoh.open(session_config(endpoint, listen_host))
        except zenoh.ZError as err:
            reason = " ".join(str(err).split(" at /")[0].split())[:160]
            raise InputError(
                f"--ros2: cannot open a Zenoh session to {self.endpoint} ({reason})"
            ) from None
        store = typestore()
        self.topics = RosTopics(pipeline, store, laser_pose, map_period_s=MAP_PERIOD_S)
        self.zid = str(self.session.zid())
        self.node_keyexpr = node_token(self.domain_id, self.zid)
        self._node_token = self.session.liveliness().declare_token(self.node_keyexpr)
        # Entity ids come from one counter per context, the node's first (rmw_zenoh).
        self.publishers = {
            topic: _Publisher(
                self.session,
                self.domain_id,
                self.zid,
                entity_id,
                topic,
                msgtype,
                store.hash_rihs01(msgtype),
            )
            for entity_id, (topic, msgtype) in enumerate(ROS_TOPICS.items(), start=1)
        }
        self.sent = dict.fromkeys(ROS_TOPICS, 0)
        self._rate = RateLimit(LIVE_PERIODS_S)
        self._closed = False
        self._publish(self.topics.static(0.0))

    def _wanted(self, topic: str) -> bool:
        return self.publishers[topic].matched

    def _due(self, t: float):
        """``wanted`` for an input stamped ``t``: matched, and not within its topic's
        :data:`LIVE_PERIODS_S` of the last one sent."""
        return lambda topic: self.publishers[topic].matched and self._rate.due(topic, t)

    def _publish(self, messages: list) -> None:
        for topic, t, cdr in messages:
            # Zenoh takes bytes and bytearrays (a template's) as they are, not memoryviews.
            self.publishers[topic].put(
                cdr if isinstance(cdr, (bytes, bytearray)) else bytes(cdr), t
            )
            self.sent[topic] += 1

    def on_record(self, message: Any, records: list) -> None:
        """Publish the input ``message`` and what the pipeline produced from it."""
        messages = self.topics.inputs(message, self._due(message.t))
        messages += self.topics.outputs(message, records, self._wanted)
        if messages:  # most inputs send nothing: rate-limited or unmatched
            self._publish(messages)

    def on_finish(self, records: list) -> None:
        """The session's end: the last activities, the final places and map."""
        self._publish(self.topics.finish(records, self._wanted))

    def close(self) -> None:
        """Withdraw the tokens and publishers and close the session, waiting at most
        :data:`CLOSE_WAIT_S`: Zenoh's close waits up to 10 s for a peer that stopped
        reading, and a stalled subscriber must not hold up the agent's exit."""
        if self._closed:
            return
        self._closed = True
        closing = threading.Thread(target=self._close, name="ros2-close", daemon=True)
        closing.start()
        closing.join(CLOSE_WAIT_S)

    def _close(self) -> None:
        try:
            for publisher in self.publishers.values():
                publisher.undeclare()
            self._node_token.undeclare()
            self.session.close()
        except zenoh.ZError:  # "close operation timed out": a peer that stopped reading
            pass
