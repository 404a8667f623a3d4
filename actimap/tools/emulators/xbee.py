"""An 802.15.4 XBee network: one pty per node radio plus the coordinator's pty.

Each radio is a Digi XBee 802.15.4 (S1) module as seen on its UART (hardware.md §4):

* **Operating modes.**  Transparent (``AP=0``, factory default of a node radio): UART bytes
  are sent over the air to ``DH:DL``; command mode is entered with ``+++`` between guard
  times (``GT``, default 1 s of silence before and after) and answers ``AT..`` lines with
  ``OK``/``ERROR``/values, leaving on ``ATCN`` or after ``CT``.  API mode 1 and 2
  (``AP=1``/``2``; 2 escapes 0x7E 0x7D 0x11 0x13): AT command frames 0x08 → 0x88;
  TX64 0x00 / TX16 0x01 → TX status 0x89; transmit request 0x10 → transmit status 0x8B.
* **Reception.**  A frame from a sender whose ``MY`` is a 16-bit address (< 0xFFFE)
  arrives as RX16 0x81 with that source; from a sender with ``MY`` ≥ 0xFFFE (64-bit
  addressing) as RX64 0x80 with its SH:SL; a 0x10 request arrives as 0x90.  RSSI is the
  radio's configured level plus seeded jitter, in −dBm as on the module; ``ATDB`` reads it.
  Radios only hear each other on the same channel (``CH``) and PAN (``ID``).
* **Pin sleep.**  With ``SM=1`` (pin hibernate) or ``SM=2`` (pin doze) the radio sleeps
  while SLEEP_RQ is high: UART input is discarded and frames sent to it directly are lost
  (the module "will not respond to either serial or RF activity while in pin sleep"); it
  wakes 13.2 ms (hibernate) or 2.6 ms (doze) after the pin falls [S: 802.15.4 manual
  90000982, "Sleep Mode": 13.2 ms for pin hibernate; U: the 2.6 ms of pin doze].  On the
  pin rising it "will finish any transmit, receive or association activities" first (same
  section): what its UART had received before the pin is still handled (on the live rig
  the pin comes over a socket, ordered with the UART by ``_pin_from_socket``), and
  what its coordinator held for it and is sending finishes landing.
* **Indirect messaging.**  A coordinator (``CE=1``) with ``SP`` ≠ 0 holds a unicast for an
  end device (a radio with ``SM`` ≠ 0) until that device polls, for at most 2.5 × SP, and
  at most two at once [S: 802.15.4 manual, "Direct and indirect transmission": "retain up
  to two indirect messages"; U: that a third pushes out the oldest, purged]; the TX status
  (0 once delivered, 3 = purged) comes only then.  It sends directly to a device it heard
  from within ``ST`` ms (same section).  An end device with ``A1`` bit 3 polls when it
  wakes from pin sleep [S: S2C 802.15.4 guide, "Indirect addressing"; U: on the S1
  firmware].  Broadcasts are never held (a sleeping radio misses them).
* **Energy.**  Each radio's :class:`~tools.emulators.energy.StateMeter` (``.meter``)
  integrates its time asleep (hibernate / doze), waking and awake, and its air time
  (each attempt of a frame, a poll) as transmitting.
* **Loss and latency.**  ``loss`` is the probability that a frame is not delivered after the
  MAC's retries; an acknowledged unicast that is lost gets TX status 1 (no ACK), a
  broadcast or ``disable ACK`` frame reports success regardless.  Every delivery takes
  ``latency_s`` plus uniform jitter up to ``jitter_s`` (world seconds).  Loss is drawn from
  one seeded generator per sending radio, so a run is reproducible whatever the thread
  interleaving.  On top of it, a node's link may lose frames in bursts
  (:class:`BurstLoss`, added with ``add_burst_loss``: a fault file's ``radio_loss``).
* **Baud.**  The coordinator checks the speed its host opened the pty at (``check_baud``):
  at a speed other than ``BD`` its input is garbled (discarded) and its output is garbage,
  as with a real UART.  Node radios skip the check by default, because the firmware's unix
  HAL does not set a pty speed.

Radios are built from ``nodes`` (node ids, or dicts overriding settings: ``{"node_id": 1,
"MY": 1, "AP": 2, "link": path, "rssi_dbm": -50}``).  Node radios start with the
802.15.4 factory settings; the coordinator with those a user sets once in XCTU (AP=2,
BD=7 = 115200, CE=1, NI "COORDINATOR").  Every period and timeout is world time from
``sim.clock``.  Frames are built and parsed by ``protocol.xbee`` (one codec for all).
"""

import functools
import heapq
import itertools
import os
import random
import tempfile
import threading
from typing import Any, Callable, Iterable, NamedTuple

from actimap.protocol import xbee as codec
from actimap.tools.emulators.energy import MAC_RETRIES, StateMeter, air_time_s
from actimap.tools.emulators.line import LineSocket

#: BD code -> bit/s (802.15.4 firmware; codes above 7 are taken as a literal rate).
BAUD_CODES = {0: 1200, 1: 2400, 2: 4800, 3: 9600, 4: 19200, 5: 38400, 6: 57600, 7: 115200}

#: AT parameter -> (bytes in an API response, valid range or None for any value).
NUMERIC_PARAMS = {
    "AP": (1, range(0, 3)),
    "BD": (4, None),
    "MY": (2, range(0, 0x10000)),
    "SH": (4, None),
    "SL": (4, None),
    "NP": (2, None),
    "SM": (1, (0, 1, 2, 4, 5)),
    "CH": (1, range(0x0B, 0x1B)),
    "ID": (2, range(0, 0x10000)),
    "HV": (2, None),
    "VR": (2, None),
    "CE": (1, range(0, 2)),
    "DH": (4, range(0, 1 << 32)),
    "DL": (4, range(0, 1 << 32)),
    "GT": (2, range(2, 0x10000)),
    "CT": (2, range(2, 0x10000)),
    "RO": (1, range(0, 256)),
    "DB": (1, None),
    "PL": (1, range(0, 5)),
    "MM": (1, range(0, 4)),
    "RR": (1, range(0, 7)),
    "A1": (1, range(0, 16)),
    "A2": (1, range(0, 16)),
    "SP": (2, range(0, 0x10000)),
    "ST": (2, range(1, 0x10000)),
}
READ_ONLY = {"SH", "SL", "NP", "HV", "VR", "DB"}
#: Commands that act rather than hold a value.
ACTIONS = {"WR", "RE", "AC", "CN", "FR"}

FACTORY = {
    "AP": 0,
    "BD": 3,
    "MY": 0,
    "SM": 0,
    "CH": 0x0C,
    "ID": 0x3332,
    "CE": 0,
    "DH": 0,
    "DL": 0,
    "GT": 0x3E8,
    "CT": 0x64,
    "RO": 3,
    "NP": 100,
    "HV": 0x1746,
    "VR": 0x10EF,
    "DB": 0,
    "PL": 4,
    "MM": 0,
    "RR": 0,
    "A1": 0,
    "A2": 0,
    "NI": " ",
    "SP": 0,
    "ST": 0x1388,
}
#: the coordinator as set once in XCTU: SP = 10 s keeps a held message 25 s, past a
#: sleeping node's heartbeat; ST = 1 ms: a node radio is awake only around its own
#: transmissions, so everything for it is held for its next poll (docs/protocol.md §2).
COORDINATOR = {"AP": 2, "BD": 7, "CE": 1, "NI": "COORDINATOR", "SP": 0x3E8, "ST": 0x1}
SH_DIGI = 0x0013A200

AT_OK, AT_ERROR, AT_INVALID_COMMAND, AT_INVALID_PARAMETER = 0, 1, 2, 3
TX_PAYLOAD_TOO_LARGE = 0x74
AT_COMMAND_QUEUE = 0x09
AT_PROCESSING_S = 0.002
MODEM_HARDWARE_RESET = 0
WAKE_S = {1: 0.0132, 2: 0.0026}
SLEEP_STATE = {1: "hibernate", 2: "doze"}
#: A1 bit 3: poll the coordinator on a pin wake
A1_POLL_ON_PIN_WAKE = 0x08
TX_STATUS_PURGED = 3
#: indirect messages a coordinator holds at once
INDIRECT_SLOTS = 2
#: a MAC data request (poll): 10 bytes of MAC command, on the air like a data frame
POLL_BYTES = 10


class BurstLoss:
    """Frame loss in bursts on one link: a two-state (Gilbert–Elliott) channel.

    Real 802.15.4 loss comes in bursts (a person's body between node and robot, a microwave
    oven), which a per-frame coin cannot show: a burst outlasts the MAC's and the
    firmware's retries, where independent losses mostly do not.  In the *bad* state every
    frame is lost, in the *good* none; the state is drawn afresh for each frame, leaving
    *bad* with probability ``1 / burst`` (so bursts last ``burst`` frames on average) and
    entering it at the rate that makes the long-run share of lost frames ``probability``.
    ``burst=None`` is independent loss (mean burst ``1 / (1 - probability)``).  A mean
    burst of ``burst`` frames needs at least one good frame between bursts on average, so
    ``probability`` may be at most ``burst / (burst + 1)``, or 1 (every frame lost).
    """

    def __init__(self, probability: float, burst: float | None, rng: random.Random) -> None:
        self.enter, self.leave = self.rates(probability, burst)
        self.rng = rng
        self.bad = rng.random() < probability  # the chain starts in its long-run state

    @staticmethod
    def rates(probability: float, burst: float | None) -> tuple[float, float]:
        """(enter, leave): the chance per frame of entering and of leaving the bad state;
        ValueError for a pair no such channel has."""
        if not 0.0 <= probability <= 1.0:
            raise ValueError(f"the loss probability must be in [0, 1], got {probability!r}")
        if probability == 1.0:
            return 1.0, 0.0
        if burst is not None and not burst >= 1.0:
            raise ValueError(f"a mean burst is at least 1 frame, got {burst!r}")
        leave = 1.0 - probability if burst is None else 1.0 / burst
        enter = probability * leave / (1.0 - probability)
        if burst is not None and enter > 1.0 + 1e-9:  # without a burst enter == probability
            raise ValueError(
                f"a loss of {probability:g} cannot come in bursts of {burst:g} "
                f"frames on average: with that burst the loss is at most "
                f"{burst / (burst + 1):.4g} (or 1); raise burst or lower the "
                "probability"
            )
        return min(enter, 1.0), leave

    def lost(self) -> bool:
        """Whether the next frame on this link is lost."""
        draw = self.rng.random()
        self.bad = draw >= self.leave if self.bad else draw < self.enter
        return self.bad


class HeldFrame(NamedTuple):
    """A frame an indirect-messaging coordinator keeps for an end device's poll."""

    nbytes: int
    deliver: Callable[[float], None]
    purge: Callable[..., None]


class XBeeRadio:
    """One module: its settings, its UART (a pty) and its modes.  Driven by the network."""

    def __init__(
        self,
        network: "XBeeNetworkEmulator",
        name: str,
        sl: int,
        settings: dict[str, Any],
        link: str | None = None,
        rssi_dbm: int = -45,
        check_baud: bool = False,
        seed: int = 0,
    ) -> None:
        self.network = network
        self.name = name
        self.saved: dict[str, Any] = dict(FACTORY, SH=SH_DIGI, SL=sl)
        self.saved.update(settings)
        self.settings: dict[str, Any] = dict(self.saved)
        self.link = network.sim.serial_link(link, "xbee-" + name)
        self.rssi_dbm = rssi_dbm
        self.check_baud = check_baud
        self.rng = random.Random(seed)
        self.sleep_rq = False
        self.awake_at = 0.0
        #: receiving what the coordinator held for it until then (pin sleep waits)
        self.busy_until = 0.0
        #: the last time this radio was heard (the coordinator's direct-or-indirect choice)
        self.heard_t = -1e9
        #: frames held for it (on the coordinator's side): [(expiry t, deliver), ...]
        self.held: list[HeldFrame] = []
        self.meter = StateMeter("xbee", "receiving", network.sim.clock.now())
        self.counters = dict(
            uart_frames=0,
            bad_uart_bytes=0,
            lost_asleep_uart_bytes=0,
            tx=0,
            rx=0,
            lost_asleep_rx=0,
            baud_garbled_bytes=0,
            unsupported_frames=0,
            polls=0,
            held=0,
            purged=0,
        )
        self._reset_uart(0.0)

    # -- identity and state ------------------------------------------------------------
    @property
    def endpoint(self) -> str:
        return self.link.name

    @property
    def address64(self) -> int:
        return (self.settings["SH"] << 32) | self.settings["SL"]

    @property
    def baud(self) -> int:
        bd = self.settings["BD"]
        return BAUD_CODES.get(bd, bd)

    def asleep(self, now: float) -> bool:
        if self.settings["SM"] not in WAKE_S or now < self.busy_until:
            return False
        return self.sleep_rq or now < self.awake_at

    def metered(self, now: float) -> None:
        """Tell the meter the state the pin, SM and the wake-up put the radio in."""
        sm = self.settings["SM"]
        if sm not in WAKE_S:
            self.meter.set("receiving", now)
        elif self.sleep_rq and now >= self.busy_until:
            self.meter.set(SLEEP_STATE[sm], now)
        elif self.sleep_rq:
            self.meter.set("receiving", now, until=self.busy_until, then=SLEEP_STATE[sm])
        else:
            self.meter.set("waking", now, until=self.awake_at, then="receiving")

    def on_air(self, seconds: float) -> None:
        """``seconds`` of this radio's awake time spent transmitting."""
        self.meter.borrow("transmitting", seconds, "receiving")

    def _reset_uart(self, now):
        self.reader = codec.FrameReader(escaped=self.settings["AP"] == 2)
        self.command_mode = False
        self.command_deadline = 0.0
        self.command_line = bytearray()
        self.plus_count = 0
        self.plus_deadline = None
        self.last_rx_t = -1e9
        self.transparent = bytearray()
        self.transparent_t = 0.0

    def _reader_counts(self):
        r = self.reader
        return r.garbage_bytes + r.bad_checksum + r.bad_length + r.truncated

    # -- UART in -------------------------------------------------------------------------
    def uart_in(self, data: bytes, now: float) -> None:
        if self.check_baud and self.link.baudrate != self.baud:
            self.counters["baud_garbled_bytes"] += len(data)
            return
        if self.asleep(now):
            self.counters["lost_asleep_uart_bytes"] += len(data)
            return
        guard_s = self.settings["GT"] / 1000.0
        for byte in data:
            if self.command_mode:
                self._command_byte(byte, now)
            elif byte == 0x2B and self._plus_may_continue(now, guard_s):
                self.plus_count += 1
                if self.plus_count == 3:
                    self.plus_deadline = now + guard_s
            else:
                self._flush_pluses(now)
                self._data_byte(byte, now)
            self.last_rx_t = now

    def _plus_may_continue(self, now, guard_s):
        if self.plus_count == 0:
            return now - self.last_rx_t >= guard_s
        return self.plus_count < 3 and now - self.last_rx_t < guard_s

    def _flush_pluses(self, now):
        pluses, self.plus_count, self.plus_deadline = self.plus_count, 0, None
        for _ in range(pluses):
            self._data_byte(0x2B, now)

    def _data_byte(self, byte, now):
        if self.settings["AP"] == 0:
            if not self.transparent:
                self.transparent_t = now
            self.transparent.append(byte)
            if len(self.transparent) >= self.settings["NP"]:
                self._send_transparent(now)
            return
        reader = self.reader
        before = self._reader_counts()
        n = reader.push(byte)
        if not n:
            self.counters["bad_uart_bytes"] += self._reader_counts() - before
            return
        frames = []
        while n:
            frames.append(bytes(reader.frame[:n]))
            n = reader.poll()
        self.counters["bad_uart_bytes"] += self._reader_counts() - before
        for frame_data in frames:
            self.counters["uart_frames"] += 1
            self._api_frame(frame_data, now)

    def tick(self, now: float) -> None:
        """Timers: the guard time after ``+++``, command-mode timeout, packetisation."""
        if self.plus_deadline is not None and now >= self.plus_deadline:
            self.plus_count, self.plus_deadline = 0, None
            self.command_mode = True
            self.command_deadline = now + self.settings["CT"] / 10.0
            self.uart_out(b"OK\r")
        if self.command_mode and now >= self.command_deadline:
            self.command_mode = False
            self.command_line.clear()
        if self.transparent and now - self.transparent_t >= self._packetisation_s():
            self._send_transparent(now)

    def _packetisation_s(self):
        """RO character times of silence end a transparent packet (at least 1 ms)."""
        return max(0.001, self.settings["RO"] * 10.0 / self.baud)

    def _send_transparent(self, now):
        data, self.transparent = bytes(self.transparent), bytearray()
        dh, dl = self.settings["DH"], self.settings["DL"]
        if dh == 0 and dl < 0xFFFE:
            self.network.transmit(self, "16", dl, data, 0, 0, "transparent", now)
        else:
            self.network.transmit(self, "64", (dh << 32) | dl, data, 0, 0, "transparent", now)

    # -- command mode --------------------------------------------------------------------
    def _command_byte(self, byte, now):
        self.command_deadline = now + self.settings["CT"] / 10.0
        if byte != 0x0D:
            if len(self.command_line) < 128:
                self.command_line.append(byte)
            return
        line = bytes(self.command_line).decode("ascii", "replace").strip()
        self.command_line.clear()
        self.uart_out(self._command_line(line, now).encode("ascii", "replace") + b"\r")

    def _command_line(self, line, now):
        if not line.upper().startswith("AT"):
            return "ERROR"
        replies = []
        for part in line[2:].split(","):
            part = part.strip()
            name, param = part[:2].upper(), part[2:].strip()
            if not name:
                replies.append("OK")
                continue
            status, value = self.execute(
                name, param.encode() if name == "NI" else param, now, text=True
            )
            if status != AT_OK:
                return "ERROR"
            replies.append(value if value is not None else "OK")
        return "\r".join(replies)

    # -- AT commands (both modes) --------------------------------------------------------
    def execute(self, name: str, param: Any, now: float, text: bool = False) -> tuple[int, Any]:
        """Run AT command ``name``; returns (status, value) — value is text or bytes."""
        if name in ACTIONS:
            if param:
                return AT_INVALID_PARAMETER, None
            return self._action(name, now), None
        if name == "NI":
            if param:
                self.settings["NI"] = bytes(param)[:20].decode("ascii", "replace")
                return AT_OK, None
            ni = self.settings["NI"]
            return AT_OK, ni if text else ni.encode()
        spec = NUMERIC_PARAMS.get(name)
        if spec is None:
            return AT_INVALID_COMMAND, None
        width, valid = spec
        if param:
            if name in READ_ONLY:
                return AT_INVALID_PARAMETER, None
            try:
                value = int(param, 16) if text else int.from_bytes(param, "big")
            except ValueError:
                return AT_INVALID_PARAMETER, None
            if valid is not None and value not in valid:
                return AT_INVALID_PARAMETER, None
            self.settings[name] = value
            if name == "AP":
                self.reader = codec.FrameReader(escaped=value == 2)
            elif name == "SM":
                self.metered(now)
            return AT_OK, None
        value = self.settings[name]
        if text:
            return AT_OK, "%X" % value
        return AT_OK, value.to_bytes(width, "big")

    def _action(self, name, now):
        if name == "WR":
            self.saved = dict(self.settings)
        elif name == "RE":
            self.settings = dict(FACTORY, SH=self.settings["SH"], SL=self.settings["SL"])
        elif name == "CN":
            self.command_mode = False
        elif name == "FR":
            self.settings = dict(self.saved)
            self.network.after(now + 0.1, self._restarted)
        return AT_OK

    def _restarted(self, now):
        self._reset_uart(now)
        if self.settings["AP"]:
            self.uart_out(
                codec.encode(codec.modem_status(MODEM_HARDWARE_RESET), self.settings["AP"] == 2)
            )

    # -- API frames ----------------------------------------------------------------------
    def _api_frame(self, frame_data, now):
        try:
            frame = codec.decode(frame_data)
        except codec.XBeeFrameError:
            self.counters["bad_uart_bytes"] += len(frame_data)
            return
        kind = frame.frame_type
        if kind == AT_COMMAND_QUEUE and len(frame_data) >= codec.AtCommand.MIN:
            # 0x09 queues a parameter (applied on AC); its layout is 0x08's, and so is the
            # 0x88 answer.  digi-xbee reads every parameter with it at open().
            frame, kind = codec.AtCommand.parse(frame_data), codec.AT_COMMAND
        if kind == codec.AT_COMMAND:
            command = bytes(frame.command).decode("ascii", "replace").upper()
            status, value = self.execute(command, frame.parameter, now)
            if frame.frame_id:
                response = codec.at_response(frame.frame_id, frame.command, status, value or b"")
                self.network.after(
                    now + self.network.response_delay_s(), lambda t: self.api_out(response)
                )
        elif kind == codec.TX64:
            self.network.transmit(
                self, "64", frame.dest64, frame.data, frame.frame_id, frame.options, "tx", now
            )
        elif kind == codec.TX16:
            self.network.transmit(
                self, "16", frame.dest16, frame.data, frame.frame_id, frame.options, "tx", now
            )
        elif kind == codec.TRANSMIT_REQUEST:
            self.network.transmit(
                self, "64", frame.dest64, frame.data, frame.frame_id, frame.options, "request", now
            )
        else:
            self.counters["unsupported_frames"] += 1

    # -- UART out ------------------------------------------------------------------------
    def api_out(self, frame_data: bytes) -> None:
        self.uart_out(codec.encode(frame_data, escaped=self.settings["AP"] == 2))

    def uart_out(self, data: bytes) -> None:
        if self.check_baud and self.link.baudrate not in (None, self.baud):
            data = bytes(self.rng.getrandbits(8) for _ in data)  # what a wrong baud reads
        self.link.write(data)

    def rf_in(
        self, sender: "XBeeRadio", data: bytes, kind: str, broadcast: bool, now: float
    ) -> None:
        """A frame arrives over the air (the network checked channel, PAN and sleep)."""
        rssi = max(-100, min(-10, round(self.rssi_dbm + self.rng.uniform(-3.0, 3.0))))
        self.settings["DB"] = -rssi
        self.counters["rx"] += 1
        if self.settings["AP"] == 0:
            self.uart_out(data)
            return
        options = 0x02 if broadcast else 0x00
        my = sender.settings["MY"]
        if kind == "request":
            src16 = my if my < 0xFFFE else codec.ADDRESS16_UNKNOWN
            self.api_out(codec.receive_packet(sender.address64, src16, data, options))
        elif my < 0xFFFE:
            self.api_out(codec.rx16(my, rssi, data, options))
        else:
            self.api_out(codec.rx64(sender.address64, rssi, data, options))


class XBeeNetworkEmulator:
    """The radios of one rig and the air between them.

    ``.coordinator`` is the host's radio (``.endpoint`` its pty); ``.radios[node_id]`` a
    node's.  ``set_sleep_rq(node_id, asserted)`` drives a node's SLEEP_RQ pin (also
    reachable over ``.sleep_socket(node_id)`` for the firmware's unix HAL, see
    ``tools.emulators.line``).
    """

    TICK_WALL_S = 0.002
    IDLE_WALL_S = 0.05

    def __init__(
        self,
        sim: Any,
        nodes: Iterable[int | dict[str, Any]] = (1, 2, 3),
        loss: float = 0.0,
        latency_s: float = 0.004,
        jitter_s: float = 0.0,
        seed: int = 0,
        coordinator: dict[str, Any] | None = None,
        coordinator_link: str | None = None,
        check_baud: bool = True,
        sleep_sockets: bool = False,
    ) -> None:
        self.sim = sim
        self.loss = loss
        self.latency_s = latency_s
        self.jitter_s = jitter_s
        self._lock = threading.RLock()
        self._events: list[tuple[float, int, Callable[[float], None]]] = []
        self._event_ids = itertools.count()
        self._wakeup = sim.event()
        self.coordinator = XBeeRadio(
            self,
            "coordinator",
            0x40B00000,
            dict(COORDINATOR, **(coordinator or {})),
            link=coordinator_link,
            check_baud=check_baud,
            seed=seed * 1000 + 999,
        )
        self.radios = {}
        for index, node in enumerate(nodes):
            spec: dict[str, Any] = dict(node) if isinstance(node, dict) else {"node_id": node}
            node_id = spec.pop("node_id")
            link = spec.pop("link", None)
            rssi = spec.pop("rssi_dbm", -45 - 5 * index)
            self.radios[node_id] = XBeeRadio(
                self,
                "node %d" % node_id,
                0x40B00001 + index,
                spec,
                link=link,
                rssi_dbm=rssi,
                seed=seed * 1000 + index,
            )
        self.stats = dict(sent=0, delivered=0, lost=0, lost_asleep=0, unreachable=0, burst_lost=0)
        #: node id -> the BurstLoss models on that node's link (a fault's, while it lasts)
        self.burst_losses: dict[int, list[BurstLoss]] = {}
        self._node_of = {radio: node_id for node_id, radio in self.radios.items()}
        self._tmpdir = None
        self._sleep_lines = {}
        if sleep_sockets:
            self._tmpdir = tempfile.mkdtemp(prefix="xbee-")
            for node_id in self.radios:
                path = os.path.join(self._tmpdir, "sleep%d.sock" % node_id)
                self._sleep_lines[node_id] = LineSocket(
                    path,
                    functools.partial(self._pin_from_socket, node_id),
                    name="xbee-sleep-%d" % node_id,
                )
        self._threads: list[Any] = []
        self._running = False

    @property
    def endpoint(self) -> str:
        return self.coordinator.endpoint

    def all_radios(self) -> list[XBeeRadio]:
        return [self.coordinator] + list(self.radios.values())

    def response_delay_s(self) -> float:
        """How long (world s) a module takes to answer an AT frame.

        A couple of milliseconds of processing, and never less than 1 ms of wall time (the
        floor a USB-serial adapter adds): digi-xbee 1.5.0 registers for the answer and
        only then starts waiting, so an answer inside that gap would be missed.
        """
        return max(AT_PROCESSING_S, 0.001 * self.sim.clock.speed)

    def sleep_socket(self, node_id: int) -> str:
        return self._sleep_lines[node_id].path

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> "XBeeNetworkEmulator":
        self._running = True
        now = self.sim.clock.now()
        for radio in self.all_radios():
            if radio.settings["AP"]:
                radio._restarted(now)
        for line in self._sleep_lines.values():
            line.start()
        for radio in self.all_radios():
            self._threads.append(self.sim.spawn(self._serve_radio, "xbee " + radio.name, radio))
        self._threads.append(self.sim.spawn(self._deliver, "xbee air"))
        return self

    def stop(self) -> None:
        self._running = False
        self._wakeup.set()
        for thread in self._threads:
            thread.join(timeout=2)
        for line in self._sleep_lines.values():
            line.stop()
        for radio in self.all_radios():
            radio.link.close()
        if self._tmpdir:
            os.rmdir(self._tmpdir)
            self._tmpdir = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False

    # -- pins ----------------------------------------------------------------------------
    def set_sleep_rq(self, node_id: int, asserted: bool) -> None:
        """Drive a node radio's SLEEP_RQ pin (high = sleep when SM is 1 or 2).  A radio
        with ``A1`` bit 3 polls its coordinator once awake."""
        radio = self.radios[node_id]
        with self._lock:
            now = self.sim.clock.now()
            woke = radio.sleep_rq and not asserted
            if woke:
                radio.awake_at = now + WAKE_S.get(radio.settings["SM"], 0.0)
            radio.sleep_rq = bool(asserted)
            if asserted:
                radio.transparent.clear()
            radio.metered(now)
            if (
                woke
                and radio.settings["SM"] in WAKE_S
                and radio.settings["A1"] & A1_POLL_ON_PIN_WAKE
            ):
                self.after(radio.awake_at, lambda t: self._poll(radio, t))

    def _pin_from_socket(self, node_id, asserted):
        """SLEEP_RQ from the firmware's unix HAL, which waits for the line's answer before
        it writes the UART again: the bytes the UART received before the level are taken
        first (a module asked to sleep finishes what it was receiving: 802.15.4 manual
        90000982, "Sleep Mode"), so on the live rig the level lands between the bytes
        written before and after it, as on a board's wires."""
        radio = self.radios[node_id]
        with self._lock:
            now = self.sim.clock.now()
            data = radio.link.read(timeout=0)
            while data:
                radio.uart_in(data, now)
                data = radio.link.read(timeout=0)
            self.set_sleep_rq(node_id, asserted)

    def _poll(self, radio, now):
        """An end device's data request: the coordinator sends what it holds for it; the
        radio stays awake until the last of it has landed."""
        if radio.asleep(now):
            return  # slept again before it was awake
        radio.counters["polls"] += 1
        radio.on_air(air_time_s(POLL_BYTES))
        radio.heard_t = now
        held, radio.held = radio.held, []
        arrive = now + self.latency_s
        for entry in held:
            arrive += air_time_s(entry.nbytes)
            radio.busy_until = max(radio.busy_until, arrive)
            self.after(arrive, entry.deliver)
        radio.metered(now)

    def _indirect(self, sender, targets, broadcast):
        """The one sleeping end device a coordinator holds this frame for, or None."""
        if broadcast or len(targets) != 1 or not sender.settings["CE"] or not sender.settings["SP"]:
            return None
        radio = targets[0]
        if radio.settings["SM"] not in WAKE_S:
            return None
        if self.sim.clock.now() - radio.heard_t < sender.settings["ST"] / 1000.0:
            return None
        return radio

    def _hold(self, sender, radio, frame_id, kind, nbytes, deliver, now):
        """Keep ``deliver`` for ``radio``'s next poll; purged (TX status 3) after 2.5 × SP
        or when a third comes."""

        def purge(t=None):
            if entry in radio.held:
                radio.held.remove(entry)
                radio.counters["purged"] += 1
                self._status(sender, frame_id, kind, TX_STATUS_PURGED)

        entry = HeldFrame(nbytes, deliver, purge)
        if len(radio.held) >= INDIRECT_SLOTS:
            radio.held[0].purge()
        radio.held.append(entry)
        radio.counters["held"] += 1
        self.after(now + 2.5 * sender.settings["SP"] / 100.0, purge)

    # -- threads -------------------------------------------------------------------------
    def _serve_radio(self, radio):
        clock = self.sim.clock
        while self._running:
            if not radio.link.plugged:  # unplugged: nothing to read until replug()
                self.sim.idle(self.TICK_WALL_S)
            # wake often only while a timer runs (guard time, command mode, packetising)
            busy = radio.plus_deadline is not None or radio.command_mode or radio.transparent
            timeout = self.TICK_WALL_S if busy else self.IDLE_WALL_S
            if self._sleep_lines:
                # pins arrive on other threads: read under the lock, so a pin change
                # (_pin_from_socket) never lands between this read and its bytes' handling
                radio.link.wait(timeout)
                with self._lock:
                    self._take_uart(radio, radio.link.read(timeout=0), clock.now())
            else:
                data = radio.link.read(timeout=timeout)
                with self._lock:
                    self._take_uart(radio, data, clock.now())

    @staticmethod
    def _take_uart(radio, data, now):
        if data:
            radio.uart_in(data, now)
        radio.tick(now)

    def after(self, t: float, action: Callable[[float], None]) -> None:
        """Run ``action(now)`` at world time ``t`` on the air thread."""
        with self._lock:
            heapq.heappush(self._events, (t, next(self._event_ids), action))
        self._wakeup.set()

    def _deliver(self):
        clock = self.sim.clock
        while self._running:
            with self._lock:
                now = clock.now()
                due = []
                while self._events and self._events[0][0] <= now:
                    due.append(heapq.heappop(self._events))
                for t, _, action in due:
                    action(t)
                wait_s = self._events[0][0] - now if self._events else 0.05
            self._wakeup.wait(min(clock.wall_seconds(max(wait_s, 0.0)), 0.05))
            self._wakeup.clear()

    # -- the air -------------------------------------------------------------------------
    def add_burst_loss(self, node_id: int, model: BurstLoss) -> None:
        """Lose frames to and from node ``node_id``'s radio as ``model`` (a BurstLoss) says,
        besides ``loss``, until :meth:`remove_burst_loss`."""
        with self._lock:
            self.burst_losses.setdefault(node_id, []).append(model)

    def remove_burst_loss(self, node_id: int, model: BurstLoss) -> None:
        with self._lock:
            self.burst_losses[node_id].remove(model)

    def _burst_lost(self, sender, targets):
        """Whether a burst-loss model of a node link this frame crosses loses it (each
        model on those links draws once per frame, so its chain sees every frame)."""
        nodes = sorted(
            {self._node_of[radio] for radio in (sender, *targets) if radio in self._node_of}
        )
        draws = [model.lost() for node_id in nodes for model in self.burst_losses.get(node_id, ())]
        return any(draws)

    def _destinations(self, sender, mode, address):
        broadcast = address == codec.BROADCAST16 if mode == "16" else address == codec.BROADCAST64
        found = []
        for radio in self.all_radios():
            if radio is sender:
                continue
            if (radio.settings["CH"], radio.settings["ID"]) != (
                sender.settings["CH"],
                sender.settings["ID"],
            ):
                continue
            if (
                broadcast
                or (mode == "16" and radio.settings["MY"] == address)
                or (mode == "64" and radio.address64 == address)
            ):
                found.append(radio)
        return found, broadcast

    def transmit(
        self,
        sender: XBeeRadio,
        mode: str,
        address: int,
        data: bytes,
        frame_id: int,
        options: int,
        kind: str,
        now: float,
    ) -> None:
        """Send ``data`` over the air; schedule delivery and the sender's TX status."""
        sender.counters["tx"] += 1
        sender.heard_t = now
        self.stats["sent"] += 1
        if len(data) > sender.settings["NP"]:
            self._status_later(sender, frame_id, kind, TX_PAYLOAD_TOO_LARGE, now)
            return
        targets, broadcast = self._destinations(sender, mode, address)
        lost = sender.rng.random() < self.loss
        if self._burst_lost(sender, targets):
            self.stats["burst_lost"] += 1
            lost = True
        arrive = now + self.latency_s + sender.rng.uniform(0.0, self.jitter_s)
        acked = not broadcast and not options & codec.OPTION_DISABLE_ACK

        def land(t):
            delivered = False
            for radio in targets:
                if radio.asleep(t):
                    self.stats["lost_asleep"] += 1
                    radio.counters["lost_asleep_rx"] += 1
                    continue
                if not lost:
                    radio.rf_in(sender, data, kind, broadcast, t)
                    delivered = True
            if not targets:
                self.stats["unreachable"] += 1
            elif lost:
                self.stats["lost"] += 1
            if delivered:
                self.stats["delivered"] += 1
            status = codec.TX_STATUS_SUCCESS if delivered or not acked else codec.TX_STATUS_NO_ACK
            sender.on_air(
                air_time_s(len(data))
                * (1 if status == codec.TX_STATUS_SUCCESS or not acked else 1 + MAC_RETRIES)
            )
            self._status(sender, frame_id, kind, status)

        held_for = self._indirect(sender, targets, broadcast)
        if held_for is not None:
            self._hold(sender, held_for, frame_id, kind, len(data), land, now)
        else:
            self.after(arrive, land)

    def _status_later(self, sender, frame_id, kind, status, now):
        self.after(now, lambda t: self._status(sender, frame_id, kind, status))

    def _status(self, sender, frame_id, kind, status):
        if not frame_id or kind == "transparent" or not sender.settings["AP"]:
            return
        if kind == "request":
            sender.api_out(codec.transmit_status(frame_id, codec.ADDRESS16_UNKNOWN, 0, status))
        else:
            sender.api_out(codec.tx_status(frame_id, status))
