"""The robot config file (DESIGN §4.2): which port each device is on.

TOML, one table per device with its port URL (``/dev/ttyUSB0``, ``socket://host:port``,
or ``emulated``), its baud, and the sensor nodes (``node_id``, ``location``).  No file
means the emulated rig: every device ``emulated``.  Unknown tables or keys, a value of the
wrong type or out of its range (docs/limits.md), a bad location or a duplicate node id are
an :class:`InputError` naming the file and the item, because a typo in a config silently
ignored is a robot that drives without its laser.  The whole file is checked before any
port is opened, so a bad ``[create]`` value is not found only after ``[xbee]``'s port has
been tried.
"""

import re
from dataclasses import dataclass, field
from collections.abc import Callable
from typing import Optional, Tuple

from actimap.host import validate
from actimap.host.errors import InputError
from actimap.vocabulary import LOCATIONS

EMULATED = "emulated"
#: The Create driver's models (``host.drivers.create.MODELS``, not imported: it pulls in
#: pycreate2 and numpy, and a config is read before any driver is needed).
CREATE_MODELS = ("create1", "create2")

#: Limits (docs/limits.md).
MAX_CONFIG_BYTES = 1 << 20
BAUD_RANGE = (300, 4_000_000)
CAMERA_SIDE_RANGE = (16, 4096)          # pixels; a recording holds frames up to 4096 x 4096
FOLLOW_DISTANCE_RANGE_M = (0.3, 5.0)    # the camera and laser see the person to ~5.6 m
MAX_PORT_CHARS = 4096
#: The agent id becomes the zeroconf name ``actimap-ID.local.``: one DNS label of <= 63.
AGENT_ID = re.compile(r"[A-Za-z0-9_-]{1,48}\Z")


@dataclass(frozen=True)
class NodeConfig:
    node_id: int
    location: str


@dataclass(frozen=True)
class DeviceConfig:
    port: str = EMULATED
    baud: Optional[int] = None

    @property
    def emulated(self):
        return self.port == EMULATED


@dataclass(frozen=True)
class CreateConfig(DeviceConfig):
    model: str = "create2"


@dataclass(frozen=True)
class CameraConfig(DeviceConfig):
    """``port`` is a device index (``"0"``), a video file, a stream URL, or ``emulated``."""

    hfov_deg: float = 60.0
    width: int = 640
    height: int = 480


@dataclass(frozen=True)
class AgentConfig:
    id: str = "actimap"
    status_port: int = 0
    follow_distance_m: float = 1.0


@dataclass(frozen=True)
class RobotConfig:
    xbee: DeviceConfig = field(default_factory=DeviceConfig)
    nodes: Tuple[NodeConfig, ...] = (NodeConfig(1, "waist"), NodeConfig(2, "thigh"),
                                     NodeConfig(3, "hand"))
    hokuyo: DeviceConfig = field(default_factory=DeviceConfig)
    create: CreateConfig = field(default_factory=CreateConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    source: str = "(emulated rig)"

    @property
    def fully_emulated(self):
        return all(dev.emulated for dev in (self.xbee, self.hokuyo, self.create, self.camera))


def _port(value):
    if not isinstance(value, str):
        raise validate.Invalid(f"expected a port name or URL in quotes (\"/dev/ttyUSB0\", "
                               f"\"0\"), got {validate.show(value)}")
    return validate.text(value, MAX_PORT_CHARS)


def _baud(value):
    return validate.number(value, *BAUD_RANGE, integer=True)


def _model(value):
    if not isinstance(value, str) or value not in CREATE_MODELS:
        raise validate.Invalid(f"expected one of {', '.join(CREATE_MODELS)}, "
                               f"got {validate.show(value)}")
    return value


def check_hfov_deg(value: object) -> float:
    """A camera's horizontal field of view (degrees), in (0, 180]."""
    return float(validate.number(value, 0.0, 180.0, above_low=True))


def check_camera_side(value: object) -> int:
    """A camera image's width or height (pixels), within ``CAMERA_SIDE_RANGE``."""
    return validate.number(value, *CAMERA_SIDE_RANGE, integer=True)


def _agent_id(value):
    if not isinstance(value, str) or not AGENT_ID.match(value):
        raise validate.Invalid("expected 1-48 letters, digits, '-' or '_' (it names the agent "
                               f"on the network), got {validate.show(value)}")
    return value


def _status_port(value):
    return validate.number(value, 0, 65535, integer=True)


def _follow_distance(value):
    return float(validate.number(value, *FOLLOW_DISTANCE_RANGE_M))


_DEVICE = {"port": _port, "baud": _baud}
#: Per table: the record it builds and a check per key (returns the value to use or raises
#: validate.Invalid); ``nodes`` is the one key with a structure of its own.
_TABLES = {
    "xbee": (DeviceConfig, {**_DEVICE, "nodes": None}),
    "hokuyo": (DeviceConfig, _DEVICE),
    "create": (CreateConfig, {**_DEVICE, "model": _model}),
    "camera": (CameraConfig, {**_DEVICE, "hfov_deg": check_hfov_deg,
                              "width": check_camera_side, "height": check_camera_side}),
    "agent": (AgentConfig, {"id": _agent_id, "status_port": _status_port,
                            "follow_distance_m": _follow_distance}),
}


class _Problems:
    """Every problem in one config, in file order; the CLI shows the first on its one line."""

    def __init__(self, path):
        self.path = path
        self.found = []

    def add(self, problem):
        self.found.append(f"{self.path}: {problem}")

    def check(self, where, value, check: Callable):
        try:
            return check(value)
        except validate.Invalid as err:
            self.add(f"{where}: {err}")
            return None

    def keys(self, where, table, allowed):
        unknown = [key for key in table if key not in allowed]
        for key in unknown:
            self.add(f"unknown key {key!r} in {where} (expected one of: "
                     f"{', '.join(sorted(allowed))})")
        return not unknown

    def raise_any(self):
        if self.found:
            more = len(self.found) - 1
            tail = f" (and {more} more problem{'s' * (more > 1)} after it)" if more else ""
            raise InputError(self.found[0] + tail)


def _nodes(problems, entries):
    if not isinstance(entries, list) or not entries:
        problems.add("[xbee] nodes: expected a list of {node_id = N, location = \"waist\"} "
                     f"tables, got {validate.show(entries)}")
        return ()
    nodes, seen = [], set()
    for i, entry in enumerate(entries[:254]):
        where = f"xbee.nodes[{i}]"
        if not isinstance(entry, dict):
            problems.add(f"{where}: expected {{node_id = N, location = \"waist\"}}, "
                         f"got {validate.show(entry)}")
            continue
        if not problems.keys(where, entry, {"node_id", "location"}):
            continue
        if "node_id" not in entry or "location" not in entry:
            problems.add(f"{where} needs node_id and location")
            continue
        node_id, location = entry["node_id"], entry["location"]
        if isinstance(node_id, bool) or not isinstance(node_id, int) or not 1 <= node_id <= 254:
            problems.add(f"{where}: node_id must be an integer 1-254, got "
                         f"{validate.show(node_id)}")
        elif not isinstance(location, str) or location not in LOCATIONS:
            problems.add(f"{where}: location must be one of {', '.join(LOCATIONS)}, "
                         f"got {validate.show(location)}")
        elif node_id in seen:
            problems.add(f"{where}: node_id {node_id} appears twice")
        else:
            seen.add(node_id)
            nodes.append(NodeConfig(node_id, location))
    if len(entries) > 254:
        problems.add(f"[xbee] nodes: {len(entries)} entries, but node ids run 1-254")
    return tuple(nodes)


def load_config(path):
    """Read and check a robot config; ``None`` gives the emulated rig.

    The whole file is checked before anything is built; the first problem is raised as an
    :class:`InputError` (with how many more there are).
    """
    if path is None:
        return RobotConfig()
    text = validate.read_text(path, "config file", "check the --config path", MAX_CONFIG_BYTES)
    data = validate.parse_toml(text, str(path))
    problems = _Problems(path)
    problems.keys("top level", data, set(_TABLES))
    parts = {"source": str(path)}
    for name, (cls, checks) in _TABLES.items():
        table = data.get(name, {})
        if not isinstance(table, dict):
            problems.add(f"{name} must be a table ([{name}] with key = value lines), "
                         f"got {validate.show(table)}")
            continue
        problems.keys(f"[{name}]", table, set(checks))
        values = {}
        for key, value in table.items():
            if key == "nodes" and name == "xbee":
                parts["nodes"] = _nodes(problems, value)
            elif key in checks:
                values[key] = problems.check(f"[{name}] {key}", value, checks[key])
        parts[name] = cls(**values)
    problems.raise_any()
    return RobotConfig(**parts)
