"""The robot config file (DESIGN §4.2): which port each device is on.

TOML, one table per device with its port URL (``/dev/ttyUSB0``, ``socket://host:port``,
or ``emulated``), its baud, and the sensor nodes (``node_id``, ``location``).  No file
means the emulated rig: every device ``emulated``.  Unknown tables or keys, a bad location
or a duplicate node id are an :class:`InputError` naming the file and the item, because a
typo in a config silently ignored is a robot that drives without its laser.
"""

import tomllib
from dataclasses import dataclass, field
from typing import Optional, Tuple

from actimap.host.errors import InputError

EMULATED = "emulated"
LOCATIONS = ("waist", "thigh", "hand")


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


_TABLES = {
    "xbee": (DeviceConfig, {"port", "baud", "nodes"}),
    "hokuyo": (DeviceConfig, {"port", "baud"}),
    "create": (CreateConfig, {"port", "baud", "model"}),
    "camera": (CameraConfig, {"port", "baud", "hfov_deg", "width", "height"}),
    "agent": (AgentConfig, {"id", "status_port", "follow_distance_m"}),
}


def _check_keys(path, where, table, allowed):
    for key in table:
        if key not in allowed:
            raise InputError(f"{path}: unknown key {key!r} in [{where}] "
                             f"(expected one of: {', '.join(sorted(allowed))})")


def _build(path, where, cls, table):
    try:
        return cls(**table)
    except TypeError as err:
        raise InputError(f"{path}: [{where}] {err}") from None


def _nodes(path, entries):
    nodes, seen = [], set()
    for i, entry in enumerate(entries):
        where = f"xbee.nodes[{i}]"
        _check_keys(path, where, entry, {"node_id", "location"})
        if "node_id" not in entry or "location" not in entry:
            raise InputError(f"{path}: {where} needs node_id and location")
        node_id, location = entry["node_id"], entry["location"]
        if not isinstance(node_id, int) or not 1 <= node_id <= 254:
            raise InputError(f"{path}: {where}: node_id must be an integer 1-254, got {node_id!r}")
        if location not in LOCATIONS:
            raise InputError(f"{path}: {where}: location must be one of {', '.join(LOCATIONS)}, "
                             f"got {location!r}")
        if node_id in seen:
            raise InputError(f"{path}: {where}: node_id {node_id} appears twice")
        seen.add(node_id)
        nodes.append(NodeConfig(node_id, location))
    return tuple(nodes)


def load_config(path):
    """Read and check a robot config; ``None`` gives the emulated rig."""
    if path is None:
        return RobotConfig()
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise InputError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{path}: not valid TOML ({err})") from None
    _check_keys(path, "top level", data, set(_TABLES))
    parts = {"source": str(path)}
    for name, (cls, allowed) in _TABLES.items():
        table = dict(data.get(name, {}))
        if not isinstance(table, dict):
            raise InputError(f"{path}: {name} must be a table")
        _check_keys(path, name, table, allowed)
        if name == "xbee" and "nodes" in table:
            parts["nodes"] = _nodes(path, table.pop("nodes"))
        parts[name] = _build(path, name, cls, table)
    return RobotConfig(**parts)
