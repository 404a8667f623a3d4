"""The XBee coordinator on the robot: motion samples from the body-worn nodes.

The coordinator is an 802.15.4 XBee in API mode 2 on a USB serial port (hardware.md §4).
Nodes send actimap payloads (docs/protocol.md §1) in TX16 frames; the coordinator hands
them to the host as RX16 (or RX64 / 0x90) frames with the sender's address and RSSI.  This
driver reads the module's identity at open (``SH``, ``SL``, ``MY``, ``NP``, ``VR``, ``HV``
and ``AP`` over AT frames), then turns the stream into timestamped records:

* every sample of a motion batch → :class:`host.messages.ImuSample` in SI units and
  REP-103 body axes (``protocol.motion.motion_to_si``);
* every sample of an accelerometer-only batch (kind 4: what the node's ADXL362 FIFO held
  around a wake, before the VN-100 streamed) → an ``ImuSample`` with ``accel_only=True``,
  the same time base and axes, gyro / magnetometer / attitude zero (absent);
* every node status → :class:`host.messages.NodeStatus`.

Garbage on the line is skipped by ``protocol.xbee.FrameReader``, which resynchronises on
the next start byte, so no valid frame after it is lost; frames and payloads that fail to
decode are counted.  Only node ids in the allowlist are accepted; others are counted and
ignored.  Per node: samples and batches received, batches lost (16-bit sequence gaps),
bad frames, last RSSI, power state.  A pulled USB cable is reported and the port reopens
with backoff (``host.drivers.port.ReconnectingPort``), then the identity is read again.

Node time → host time (sample times never go backwards for a node): each batch pairs the node clock of its last sample with the host
time it arrived.  Radio latency only ever adds delay, so the lower envelope of
(host − node) is the clock offset plus the smallest latency; :class:`ClockAlignment` fits a
line (offset and drift) through per-bucket minima over a sliding window, which is robust
to latency jitter.  Host timestamps therefore carry the link's minimum latency as a
constant lag (a few milliseconds).
"""

from __future__ import annotations

import collections
import math
import threading
import time
from array import array
from collections.abc import Callable, Iterable, Mapping
from typing import Any, TextIO

from actimap.host.drivers.driver import CLOSE_TIMEOUT_S, Driver, join_reader
from actimap.host.drivers.port import ReconnectingPort, open_port
from actimap.host.errors import DeviceError
from actimap.host.messages import ImuSample, NodeStatus, Vector3
from actimap.host.runtime import WALL, Runtime, Task
from actimap.protocol import motion
from actimap.protocol import xbee as codec

#: Baud rates tried by ``probe`` when the coordinator does not answer at the one given.
PROBE_BAUDS = (115200, 9600, 57600, 38400, 19200, 230400)
IDENTITY_COMMANDS = ("SH", "SL", "MY", "NP", "VR", "HV", "AP")
#: Where the node clock wraps: ``node_t_ms`` is a u32 on the wire, but the firmware keeps
#: its clock below 2**30 (MicroPython's ``ticks_ms`` period; a small int on every port,
#: docs/protocol.md §1.3).  Taking 2**32 made the wrap, every 12.4 days, look like a restart.
NODE_CLOCK_PERIOD_MS = 1 << 30


#: The furthest (s) a status's node timestamp may place it from its arrival: a status is
#: sent as it is taken; one stamped further off (a node timestamp of any 32-bit value,
#: with a valid checksum) is stamped with its arrival instead.
MAX_STATUS_SKEW_S = 60.0


class ClockAlignment:
    """Maps a node's clock onto the host clock: ``host ≈ node + offset + drift·node``.

    ``add(node_s, host_s)`` takes one (sent, received) pair.  Pairs are grouped into
    ``bucket_s`` buckets of node time; the pair with the smallest host − node in each bucket
    is the one least delayed.  A least-squares line through the minima of the buckets in the
    last ``window_s`` gives offset and drift; with fewer than three buckets, the smallest
    host − node so far is the offset and drift is 0.
    """

    def __init__(self, window_s: float = 120.0, bucket_s: float = 2.0) -> None:
        self.window_s = window_s
        self.bucket_s = bucket_s
        self._minima: collections.deque[list[float]] = (
            collections.deque()
        )  # [bucket index, node_s, host - node]
        self._offset: float | None = None
        self._drift = 0.0
        self._origin = 0.0
        self._dirty = False

    def reset(self) -> None:
        self._minima.clear()
        self._offset = None
        self._drift = 0.0

    @property
    def ready(self) -> bool:
        return bool(self._minima)

    def add(self, node_s: float, host_s: float) -> None:
        delay = host_s - node_s
        bucket = math.floor(node_s / self.bucket_s)
        if self._minima and self._minima[-1][0] == bucket:
            if delay < self._minima[-1][2]:
                self._minima[-1][1:] = [node_s, delay]
                self._dirty = True
        else:
            self._minima.append([bucket, node_s, delay])
            while self._minima and node_s - self._minima[0][1] > self.window_s:
                self._minima.popleft()
            self._dirty = True

    def _fit(self) -> None:
        self._dirty = False
        points = list(self._minima)
        if len(points) < 3:
            self._origin = points[-1][1]
            self._offset = min(p[2] for p in points)
            self._drift = 0.0
            return
        n = len(points)
        x0 = sum(p[1] for p in points) / n
        y0 = sum(p[2] for p in points) / n
        sxx = sum((p[1] - x0) ** 2 for p in points)
        sxy = sum((p[1] - x0) * (p[2] - y0) for p in points)
        self._drift = sxy / sxx if sxx > 0 else 0.0
        self._origin = x0
        # the line through the means sits inside the minima; lower it onto their envelope
        self._offset = min(p[2] - self._drift * (p[1] - x0) for p in points)

    def to_host(self, node_s: float) -> float:
        if self._dirty:
            self._fit()
        assert self._offset is not None, "a node time is mapped once a pair was added"
        return node_s + self._offset + self._drift * (node_s - self._origin)

    @property
    def offset_s(self) -> float | None:
        """host − node at the node time of the newest pair (seconds)."""
        if not self._minima:
            return None
        newest = self._minima[-1][1]
        return self.to_host(newest) - newest

    @property
    def drift_ppm(self) -> float:
        if self._dirty:
            self._fit()
        return self._drift * 1e6


#: How many recent sequence numbers a node's link remembers, to tell a late batch from a
#: copy (64 batches: over 10 s of a node at 20 Hz in batches of four).
SEQUENCE_WINDOW = 64


class NodeStats:
    """What the coordinator knows about one node's link."""

    def __init__(self, node_id: int) -> None:
        self.node_id = node_id
        self.location: str | None = None
        self.samples = 0
        self.accel_samples = 0  # of ``samples``: accelerometer-only (kind 4)
        self.batches = 0
        self.statuses = 0
        self.lost_batches = 0
        self.late_batches = 0
        self.duplicates = 0
        self.bad_frames = 0
        self.rssi_dbm: int | None = None
        self.power_state: str | None = None
        self.last_seen_t: float | None = None
        self.last_sample_t = -math.inf
        self.restarts = 0
        self._last_seq: int | None = None
        self._seen = 0  # bit k: batch (newest − k) received
        self._last_node_ms: int | None = None
        self._wrapped_ms = 0  # what the node clock's wraps so far add up to
        self.clock = ClockAlignment()

    def track_sequence(self, seq: int) -> bool:
        """Count the batches lost since the newest one; False for a batch not to deliver.

        A batch behind the newest is a *late* one when its sequence number was skipped
        (a retry whose failed first try's TX status reached the node after it had sent the
        next batch): it was not lost on the air after all, but the pipeline has moved past
        its time, so it is counted in ``late_batches`` and not delivered.  A sequence
        number already received (or too far back to tell) is a ``duplicate``.
        """
        if self._last_seq is None:
            self._last_seq, self._seen = seq, 1
            return True
        ahead = (seq - self._last_seq) & 0xFFFF
        if 0 < ahead < 0x8000:
            self.lost_batches += ahead - 1
            self._seen = ((self._seen << ahead) | 1) & ((1 << SEQUENCE_WINDOW) - 1)
            self._last_seq = seq
            return True
        behind = (self._last_seq - seq) & 0xFFFF
        if behind < SEQUENCE_WINDOW and not self._seen >> behind & 1:
            self._seen |= 1 << behind
            self.late_batches += 1
            self.lost_batches -= 1
        else:
            self.duplicates += 1
        return False

    def unwrap_node_ms(self, node_ms: int, span_ms: int = 0) -> int:
        """The node clock in ms since first heard, unwrapped; resets on a node restart.

        ``span_ms``: how much later than ``node_ms`` the message's newest time is (a batch's
        last sample).  A restart is the newest time going back by more than 1 s, so a
        batch reaching back before the message sent ahead of it (a wake's accelerometer
        backlog, up to 1 s before the interrupt) is not taken for one.
        """
        node_ms += self._wrapped_ms
        newest = node_ms + span_ms
        last = self._last_node_ms
        if last is not None and newest < last:
            if last - newest > NODE_CLOCK_PERIOD_MS // 2:
                self._wrapped_ms += NODE_CLOCK_PERIOD_MS  # the clock wrapped
                node_ms += NODE_CLOCK_PERIOD_MS
                newest += NODE_CLOCK_PERIOD_MS
            elif last - newest > 1000:
                self.restarts += 1  # the node rebooted: its clock and sequence start over
                self.clock.reset()
                self.last_sample_t = -math.inf
                self._last_seq = None
                node_ms -= self._wrapped_ms
                newest -= self._wrapped_ms
                self._wrapped_ms = 0
                last = None  # its clock is new: what came before says nothing
        self._last_node_ms = newest if last is None else max(newest, last)
        return node_ms

    def as_dict(self) -> dict[str, Any]:
        return {
            "node_id": self.node_id,
            "location": self.location,
            "samples": self.samples,
            "accel_samples": self.accel_samples,
            "batches": self.batches,
            "statuses": self.statuses,
            "lost_batches": self.lost_batches,
            "late_batches": self.late_batches,
            "duplicates": self.duplicates,
            "bad_frames": self.bad_frames,
            "rssi_dbm": self.rssi_dbm,
            "power_state": self.power_state,
            "restarts": self.restarts,
            "clock_offset_s": self.clock.offset_s,
            "clock_drift_ppm": self.clock.drift_ppm if self.clock.ready else None,
        }


def _reader_counter(name: str, doc: str) -> property:
    return property(lambda self: getattr(self.reader, name), doc=doc)


class XBeeCoordinator(Driver):
    """The coordinator radio as a stream of :class:`ImuSample` and :class:`NodeStatus`.

    ``nodes``: the allowlist, node id → expected location name (or an iterable of ids;
    None accepts every node).  ``clock``: host time in seconds (world time on the emulated
    rig).  ``on_message(record)`` is called from the reader thread (``start()``); without it,
    records collect in a bounded buffer read by ``drain()``.  Counters: ``frames``,
    ``garbage_bytes``, ``bad_checksum``, ``bad_length``, ``truncated`` (from the frame
    reader), ``bad_payloads`` (payloads that are not actimap v1, from an unknown address),
    ``unknown_senders``, ``other_frames``; the port's ``disconnects``/``reconnects``.
    """

    name = "xbee"

    def __init__(
        self,
        url: str,
        baudrate: int = 115200,
        nodes: Mapping[int, str | None] | Iterable[int] | None = None,
        clock: Callable[[], float] | None = None,
        on_message: Callable[[ImuSample | NodeStatus], None] | None = None,
        log: Callable[[str], None] | None = None,
        reply_timeout_s: float = 1.0,
        backoff_s: tuple[float, float] = (0.1, 5.0),
        runtime: Runtime | None = None,
    ) -> None:
        self.url = url
        self.baudrate = baudrate
        self.allowed: Mapping[int, str | None] | None
        if nodes is None or isinstance(nodes, dict):
            self.allowed = nodes
        else:
            self.allowed = {node_id: None for node_id in nodes}
        #: deadlines and the reader thread (WALL, or world time when simulated)
        self._rt = runtime or WALL
        self.clock = clock or self._rt.monotonic
        self.on_message = on_message
        self.reply_timeout_s = reply_timeout_s
        self._log = log or (lambda message: None)
        self.port = ReconnectingPort(
            url,
            baudrate,
            timeout=0.05,
            device="xbee",
            on_reconnect=self._on_reopen,
            backoff_s=backoff_s,
            log=self._log,
            runtime=self._rt,
        )
        self.reader = codec.FrameReader(escaped=True)
        self.identity: dict[str, Any] = {}
        self.nodes: dict[int, NodeStats] = {}
        self._address_node: dict[tuple[str, int], int] = {}
        self.received: collections.deque[ImuSample | NodeStatus] = collections.deque(maxlen=100000)
        self.bad_payloads = 0
        self.unknown_senders = 0
        self.unknown_ids: set[int] = set()
        self.other_frames = 0
        self._at_replies: dict[int, Any] = {}
        self._frame_id = 0
        self._needs_init = False
        self._running = threading.Event()
        self._thread: Task | None = None

    # -- counters ------------------------------------------------------------------------
    frames = _reader_counter("frames", "frames decoded off the line")
    garbage_bytes = _reader_counter("garbage_bytes", "bytes skipped outside any frame")
    bad_checksum = _reader_counter("bad_checksum", "frames dropped for a bad checksum")
    bad_length = _reader_counter("bad_length", "frames dropped for an impossible length")
    truncated = _reader_counter("truncated", "frames cut short by a new start byte")

    @property
    def connected(self) -> bool:
        return self.port.connected

    def stats(self) -> dict[str, Any]:
        """Link and per-node statistics, as plain data."""
        return {
            "frames": self.frames,
            "garbage_bytes": self.garbage_bytes,
            "bad_checksum": self.bad_checksum,
            "bad_length": self.bad_length,
            "truncated": self.truncated,
            "bad_payloads": self.bad_payloads,
            "unknown_senders": self.unknown_senders,
            "other_frames": self.other_frames,
            "disconnects": self.port.disconnects,
            "reconnects": self.port.reconnects,
            "nodes": {nid: s.as_dict() for nid, s in sorted(self.nodes.items())},
        }

    # -- opening -------------------------------------------------------------------------
    def open(self) -> XBeeCoordinator:
        """Open the port and read the module's identity; DeviceError if it does not answer."""
        self.port.open()
        self._needs_init = False
        self._read_identity(raise_errors=True)
        return self

    def _on_reopen(self, raw_port: object) -> None:
        self._needs_init = True

    def _next_frame_id(self) -> int:
        self._frame_id = self._frame_id % 255 + 1
        return self._frame_id

    def at(
        self, command: str, parameter: bytes = b"", timeout_s: float | None = None
    ) -> bytes | None:
        """Send AT ``command`` as an API frame; the response value (bytes) or None.

        Frames that arrive meanwhile are processed as usual, so nothing is lost while
        waiting.  Raises DeviceError if the module answers with an error status.
        """
        frame_id = self._next_frame_id()
        self._at_replies.pop(frame_id, None)
        self.port.write(codec.encode(codec.at_command(frame_id, command, parameter)))
        deadline = self._rt.monotonic() + (timeout_s or self.reply_timeout_s)
        while self._rt.monotonic() < deadline:
            self.feed(self.port.read_available())
            reply = self._at_replies.pop(frame_id, None)
            if reply is not None:
                if reply.status != 0:
                    raise DeviceError(
                        f"xbee: AT{command} on {self.url} failed with status "
                        f"{reply.status}; check the module's firmware "
                        "(802.15.4, API mode 2)"
                    )
                return reply.value
        return None

    def _read_identity(self, raise_errors: bool) -> None:
        identity: dict[str, Any] = {}
        for command in IDENTITY_COMMANDS:
            value = self.at(command)
            if value is None:
                message = (
                    f"xbee: no answer to AT{command} on {self.url} at "
                    f"{self.baudrate} baud; check the coordinator is powered, in API "
                    "mode 2 (ATAP2) and set to this baud (ATBD)"
                )
                if raise_errors:
                    raise DeviceError(message)
                self._log(message)
                self._needs_init = True
                return
            identity[command] = int.from_bytes(value, "big")
        identity["address64"] = "%08X%08X" % (identity["SH"], identity["SL"])
        identity["max_payload"] = identity["NP"]
        if identity["AP"] != 2:
            self._log(
                f"xbee: coordinator on {self.url} reports AP={identity['AP']}, "
                "expected 2 (escaped API)"
            )
        self.identity = identity

    # -- reading -------------------------------------------------------------------------
    def poll(self) -> list[ImuSample | NodeStatus]:
        """Read what has arrived and process it; returns the new records."""
        if self._needs_init and self.port.connected:
            self._needs_init = False
            self._read_identity(raise_errors=False)
        return self.feed(self.port.read_available())

    def feed(self, data: bytes, t: float | None = None) -> list[ImuSample | NodeStatus]:
        """Process raw coordinator bytes received at host time ``t`` (now if None)."""
        if not data:
            return []
        t = self.clock() if t is None else t
        records: list[ImuSample | NodeStatus] = []
        for frame_data in self.reader.feed(data):
            records.extend(self._frame(frame_data, t))
        for record in records:
            if self.on_message:
                self.on_message(record)
            else:
                self.received.append(record)
        return records

    def drain(self) -> list[ImuSample | NodeStatus]:
        """Records collected since the last call (when no ``on_message`` is set)."""
        out = list(self.received)
        self.received.clear()
        return out

    def _frame(self, frame_data: bytes, t: float) -> list[ImuSample | NodeStatus]:
        try:
            frame = codec.decode(frame_data)
        except codec.XBeeFrameError:
            self.other_frames += 1
            return []
        kind = frame.frame_type
        if kind == codec.AT_RESPONSE:
            self._at_replies[frame.frame_id] = frame
            return []
        if kind == codec.RX16:
            return self._payload(("16", frame.src16), frame.rssi_dbm, frame.data, t)
        if kind == codec.RX64:
            return self._payload(("64", frame.src64), frame.rssi_dbm, frame.data, t)
        if kind == codec.RECEIVE_PACKET:
            return self._payload(("64", frame.src64), None, frame.data, t)
        self.other_frames += 1
        return []

    def _payload(
        self, address: tuple[str, int], rssi_dbm: int | None, data: bytes, t: float
    ) -> list[ImuSample | NodeStatus]:
        try:
            message = motion.decode(data)
        except motion.MotionPayloadError as err:
            node_id = self._address_node.get(address)
            if node_id is not None:
                self.nodes[node_id].bad_frames += 1
            else:
                self.bad_payloads += 1
            if data[:1] == b"\x7e":
                # An API frame carried as data: a radio still in transparent mode (a
                # factory node radio, which a node's firmware probes in API mode first
                # and then sets up) sends its UART bytes over the air as they are.
                self._log(
                    f"xbee: radio {address[1]:X} sent an API frame as data (a radio "
                    "in transparent mode, e.g. a node being set up); skipped"
                )
            else:
                self._log(f"xbee: bad payload from {address[1]:X}: {err}")
            return []
        node_id = message.node_id
        if self.allowed is not None and node_id not in self.allowed:
            self.unknown_senders += 1
            self.unknown_ids.add(node_id)
            return []
        if not isinstance(message, (motion.MotionBatch, motion.AccelBatch, motion.NodeStatus)):
            self.other_frames += 1
            return []
        stats = self.nodes.get(node_id)
        if stats is None:
            stats = self.nodes[node_id] = NodeStats(node_id)
        self._address_node[address] = node_id
        stats.location = motion.LOCATIONS[message.location]
        stats.power_state = motion.POWER_STATES[message.power_state]
        stats.last_seen_t = t
        if rssi_dbm is not None:
            stats.rssi_dbm = rssi_dbm
        if isinstance(message, motion.NodeStatus):
            return self._status(stats, message, t)
        return self._batch(stats, message, t)

    def _batch(self, stats: NodeStats, batch: Any, t: float) -> list[ImuSample | NodeStatus]:
        """The samples of a motion or accelerometer-only batch, on the host clock."""
        node_ms = stats.unwrap_node_ms(batch.node_t_ms, batch.period_ms * (batch.count - 1))
        if not stats.track_sequence(batch.seq):
            return []
        stats.batches += 1
        stats.samples += batch.count
        last_ms = node_ms + batch.period_ms * (batch.count - 1)
        stats.clock.add(last_ms * 1e-3, t)
        accel_only = isinstance(batch, motion.AccelBatch)
        fields: Iterable[tuple[Any, Any, Any, Any]]
        if accel_only:
            stats.accel_samples += batch.count
            _, accel = motion.accel_to_si(batch)
            absent: Any = (0.0, 0.0, 0.0)  # typed as the other branch's tolist() rows are
            fields = [(a, absent, absent, absent) for a in accel.tolist()]
        else:
            si = motion.motion_to_si(batch)
            fields = zip(
                si.accel_mps2.tolist(),
                si.gyro_rps.tolist(),
                si.mag_t.tolist(),
                si.attitude_rad.tolist(),
            )
        location = stats.location
        assert location is not None, "_payload sets the node's location before its batch"
        records: list[ImuSample | NodeStatus] = []
        for i, (accel, gyro, mag, attitude) in enumerate(fields):
            sample_ms = node_ms + batch.period_ms * i
            # a lower delay seen later moves the estimate back; a node's samples never do
            t_sample = max(stats.clock.to_host(sample_ms * 1e-3), stats.last_sample_t + 1e-6)
            stats.last_sample_t = t_sample
            records.append(
                ImuSample(
                    t=t_sample,
                    node_id=batch.node_id,
                    location=location,
                    accel_mps2=tuple(accel),
                    gyro_rps=tuple(gyro),
                    mag_t=tuple(mag),
                    attitude_rad=tuple(attitude),
                    seq=batch.seq,
                    node_t_ms=(batch.node_t_ms + batch.period_ms * i) & 0xFFFFFFFF,
                    accel_only=accel_only,
                )
            )
        return records

    def _status(self, stats: NodeStats, status: Any, t: float) -> list[ImuSample | NodeStatus]:
        stats.statuses += 1
        node_ms = stats.unwrap_node_ms(status.node_t_ms)
        host_t = stats.clock.to_host(node_ms * 1e-3) if stats.clock.ready else t
        if abs(host_t - t) > MAX_STATUS_SKEW_S:
            host_t = t  # a node timestamp no clock alignment explains: when it came
        assert stats.location is not None and stats.power_state is not None, "set by _payload"
        attitude, gravity = _status_vectors(status)
        return [
            NodeStatus(
                t=host_t,
                node_id=status.node_id,
                location=stats.location,
                power_state=stats.power_state,
                battery_mv=status.battery_mv,
                wake_latency_ms=status.wake_latency_ms,
                attitude_rad=attitude,
                gravity_mps2=gravity,
            )
        ]

    # -- background reading --------------------------------------------------------------
    def start(self) -> XBeeCoordinator:
        """Read in a background thread (after ``open()``)."""
        self._running.set()
        self._thread = self._rt.spawn(self._run, "xbee coordinator")
        return self

    def _run(self) -> None:
        while self._running.is_set():
            self.poll()

    def send_config(self, config: Any, dest16: int = codec.BROADCAST16) -> int:
        """Send a ``motion.NodeConfig`` to one node (16-bit address) or all (broadcast)."""
        frame_id = self._next_frame_id()
        data = codec.tx16(frame_id, dest16, motion.encode_config(config))
        return self.port.write(codec.encode(data))

    def close(self) -> None:
        self._running.clear()
        join_reader(self._thread, CLOSE_TIMEOUT_S, self._log, f"xbee: the reader on {self.url}")
        self._thread = None
        self.port.close()


def _status_vectors(status: Any) -> tuple[Vector3, Vector3]:
    """A status's last attitude and ADXL362 gravity in the same SI/REP-103 terms as samples.

    Both are packed as one sample (attitude in its 0.01° slots, gravity converted from mg
    to the accel slots) so the one NED → FLU/ENU conversion of ``motion_to_si`` applies.
    """
    sample = [0] * motion.SAMPLE_VALUES
    sample[0:3] = list(status.last_attitude)
    mps2_per_mg = 9.80665e-3
    sample[3:6] = [
        int(round(g * mps2_per_mg * 1e6 / motion.ACCEL_LSB_UMPS2)) for g in status.gravity_mg
    ]
    batch = motion.MotionBatch(
        status.node_id,
        status.location,
        status.power_state,
        0,
        status.node_t_ms,
        0,
        array("h", sample),
    )
    si = motion.motion_to_si(batch)
    return tuple(si.attitude_rad[0].tolist()), tuple(si.accel_mps2[0].tolist())


def probe(port_url: str, out: TextIO, baudrate: int | None = None, listen_s: float = 3.0) -> None:
    """``actimap probe xbee PORT``: identity and what the nodes are sending.

    Tries ``baudrate`` (default 115200), then the common rates, so a wrong ``BD`` is named
    rather than reported as silence.  Raises DeviceError (one line) if the port is missing
    or no rate gets an answer.
    """
    open_port(port_url, baudrate or 115200, device="xbee").close()  # names a missing port
    tried = [baudrate] if baudrate else list(PROBE_BAUDS)
    coordinator = None
    for baud in tried:
        candidate = XBeeCoordinator(port_url, baud, reply_timeout_s=0.5)
        try:
            candidate.open()
            coordinator = candidate
            break
        except DeviceError:
            candidate.close()
    if coordinator is None:
        rates = ", ".join(str(b) for b in tried)
        raise DeviceError(
            f"xbee: no API-mode-2 answer on {port_url} at {rates} baud; check "
            "the coordinator is powered, AP=2 and BD matches (or pass --baud)"
        )
    try:
        ident = coordinator.identity
        out.write(
            f"xbee on {port_url} at {coordinator.baudrate} baud: address "
            f"{ident['address64']} MY {ident['MY']:04X}, hardware {ident['HV']:04X}, "
            f"firmware {ident['VR']:04X}, AP={ident['AP']}, max payload "
            f"{ident['NP']} bytes\n"
        )
        deadline = time.monotonic() + listen_s
        latest: dict[int, ImuSample | NodeStatus] = {}
        while time.monotonic() < deadline:
            for record in coordinator.poll():
                latest[record.node_id] = record
        coordinator.drain()
        if not coordinator.nodes:
            out.write(
                f"  no node heard in {listen_s:.0f} s (check the nodes are powered, "
                "on the same channel CH and PAN ID)\n"
            )
        for node_id, stats in sorted(coordinator.nodes.items()):
            line = (
                f"  node {node_id} ({stats.location}): {stats.samples} samples, "
                f"{stats.lost_batches} batches lost, RSSI {stats.rssi_dbm} dBm, "
                f"{stats.power_state}"
            )
            newest = latest.get(node_id)
            if isinstance(newest, ImuSample):
                ax, ay, az = newest.accel_mps2
                line += f", accel ({ax:+.2f}, {ay:+.2f}, {az:+.2f}) m/s²"
            out.write(line + "\n")
        if coordinator.unknown_senders:
            ids = ", ".join(str(i) for i in sorted(coordinator.unknown_ids))
            out.write(f"  {coordinator.unknown_senders} frames from unknown node ids {ids}\n")
    finally:
        coordinator.close()
