"""The robot config file (DESIGN §4.2): which port each device is on, and each stage's tuning.

TOML, one table per device with its port (``/dev/ttyUSB0``, ``socket://host:port``; a
camera's device index, file or stream URL) and baud, and the sensor nodes (``node_id``,
``location``); every device needs its port (a device to stand in for is started with
``actimap emulate DEVICE --link PATH`` and named by PATH: there is no "emulated" port —
``actimap run`` with no config is the emulated rig).  The pipeline's stages read their
tuning from ``[slam]``, ``[follower]``, ``[tracker]``, ``[recognition]`` and
``[semantic]``: any field of the stage's config dataclass, its default when left out
(``actimap.host.tuning``).  Unknown tables or keys, a value of the wrong type or out of its
range (docs/limits.md), a bad location or a duplicate node id are an :class:`InputError`
naming the file and the item, because a typo in a config silently ignored is a robot that
drives without its laser.  The whole file is checked before any port is opened, so a bad
``[create]`` value is not found only after ``[xbee]``'s port has been tried.
"""

import dataclasses
import re
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Optional

from actimap.host import tuning, validate
from actimap.host.control.follower import FollowerConfig
from actimap.host.errors import InputError
from actimap.host.mapping.semantic import SemanticConfig
from actimap.host.mapping.slam import SlamConfig
from actimap.host.perception.person_tracker import TrackerConfig
from actimap.host.recognition.recognizer import RecognitionConfig
from actimap.vocabulary import LOCATIONS

#: The Create driver's models (``host.drivers.create.MODELS``, not imported: it pulls in
#: pycreate2 and numpy, and a config is read before any driver is needed).
CREATE_MODELS = ("create1", "create2")

#: Limits (docs/limits.md).
MAX_CONFIG_BYTES = 1 << 20
BAUD_RANGE = (300, 4_000_000)
CAMERA_SIDE_RANGE = (16, 4096)  # pixels; a recording holds frames up to 4096 x 4096
MAX_PORT_CHARS = 4096
#: The agent id becomes the zeroconf name ``actimap-ID.local.``: one DNS label of <= 63.
AGENT_ID = re.compile(r"[A-Za-z0-9_-]{1,48}\Z")


@dataclass(frozen=True)
class NodeConfig:
    node_id: int
    location: str


@dataclass(frozen=True)
class DeviceConfig:
    port: str
    baud: Optional[int] = None


@dataclass(frozen=True)
class CreateConfig(DeviceConfig):
    model: str = "create2"


@dataclass(frozen=True)
class CameraConfig(DeviceConfig):
    """``port`` is a device index (``"0"``), a video file or a stream URL."""

    hfov_deg: float = 60.0
    width: int = 640
    height: int = 480


@dataclass(frozen=True)
class AgentConfig:
    id: str = "actimap"
    status_port: int = 0


@dataclass(frozen=True)
class RobotConfig:
    """One robot: its devices' ports, its sensor nodes, and the tuning of every stage."""

    xbee: DeviceConfig
    hokuyo: DeviceConfig
    create: CreateConfig
    camera: CameraConfig
    nodes: tuple[NodeConfig, ...] = (
        NodeConfig(1, "waist"),
        NodeConfig(2, "thigh"),
        NodeConfig(3, "hand"),
    )
    agent: AgentConfig = field(default_factory=AgentConfig)
    slam: SlamConfig = field(default_factory=SlamConfig)
    follower: FollowerConfig = field(default_factory=FollowerConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    recognition: RecognitionConfig = field(default_factory=RecognitionConfig)
    semantic: SemanticConfig = field(default_factory=SemanticConfig)
    source: str = "(emulated rig)"


def _port(value):
    if not isinstance(value, str):
        raise validate.Invalid(
            f'expected a port name or URL in quotes ("/dev/ttyUSB0", '
            f'"0"), got {validate.show(value)}'
        )
    return validate.text(value, MAX_PORT_CHARS)


def _baud(value):
    return validate.number(value, *BAUD_RANGE, integer=True)


def _model(value):
    if not isinstance(value, str) or value not in CREATE_MODELS:
        raise validate.Invalid(
            f"expected one of {', '.join(CREATE_MODELS)}, got {validate.show(value)}"
        )
    return value


def check_hfov_deg(value: object) -> float:
    """A camera's horizontal field of view (degrees), in (0, 180]."""
    return float(validate.number(value, 0.0, 180.0, above_low=True))


def check_camera_side(value: object) -> int:
    """A camera image's width or height (pixels), within ``CAMERA_SIDE_RANGE``."""
    return validate.number(value, *CAMERA_SIDE_RANGE, integer=True)


def _agent_id(value):
    if not isinstance(value, str) or not AGENT_ID.match(value):
        raise validate.Invalid(
            "expected 1-48 letters, digits, '-' or '_' (it names the agent "
            f"on the network), got {validate.show(value)}"
        )
    return value


def _status_port(value):
    return validate.number(value, 0, 65535, integer=True)


def _boolean(value: object) -> bool:
    if not isinstance(value, bool):
        raise validate.Invalid(f"expected true or false, got {validate.show(value)}")
    return value


def _numbers(value: object, low: float, high: float, length: int | None) -> tuple[float, ...]:
    """A TOML array of numbers in ``[low, high]``: ``length`` of them, or one or more."""
    if not isinstance(value, list) or not value or (length is not None and len(value) != length):
        count = f"{length} numbers" if length is not None else "one or more numbers"
        raise validate.Invalid(
            f"expected a list of {count} ([1.0, 2.0]), got {validate.show(value)}"
        )
    return tuple(float(validate.number(v, low, high)) for v in value)


def _tuning_check(spec: dataclasses.Field, kind: Any) -> Callable[[object], Any]:
    """The check of one field of a stage's config, from its annotation and limits."""
    if kind is bool:
        return _boolean
    if tuning.CHOICES in spec.metadata:
        options = spec.metadata[tuning.CHOICES]

        def one_of(value: object) -> str:
            if not isinstance(value, str) or value not in options:
                raise validate.Invalid(
                    f"expected one of {', '.join(options)}, got {validate.show(value)}"
                )
            return value

        return one_of
    low, high = spec.metadata[tuning.RANGE]
    if kind is int:
        return lambda value: validate.number(value, low, high, integer=True)
    if kind is float:
        return lambda value: float(validate.number(value, low, high))
    if typing.get_origin(kind) is tuple:
        args = typing.get_args(kind)
        length = None if args[-1] is Ellipsis else len(args)
        return lambda value: _numbers(value, low, high, length)
    raise TypeError(f"{spec.name}: a robot config cannot set a field of type {kind}")


def tuning_checks(cls: type) -> dict[str, Callable[[object], Any]]:
    """A check per field of a stage's frozen config dataclass, by the field's name."""
    kinds = typing.get_type_hints(cls)
    return {spec.name: _tuning_check(spec, kinds[spec.name]) for spec in dataclasses.fields(cls)}


_DEVICE = {"port": _port, "baud": _baud}
#: Per table: the record it builds and a check per key (returns the value to use or raises
#: validate.Invalid); ``nodes`` is the one key with a structure of its own.
_TABLES: dict[str, tuple[type, dict[str, Any]]] = {
    "xbee": (DeviceConfig, {**_DEVICE, "nodes": None}),
    "hokuyo": (DeviceConfig, _DEVICE),
    "create": (CreateConfig, {**_DEVICE, "model": _model}),
    "camera": (
        CameraConfig,
        {
            **_DEVICE,
            "hfov_deg": check_hfov_deg,
            "width": check_camera_side,
            "height": check_camera_side,
        },
    ),
    "agent": (AgentConfig, {"id": _agent_id, "status_port": _status_port}),
    **{
        name: (cls, tuning_checks(cls))
        for name, cls in (
            ("slam", SlamConfig),
            ("follower", FollowerConfig),
            ("tracker", TrackerConfig),
            ("recognition", RecognitionConfig),
            ("semantic", SemanticConfig),
        )
    },
}
#: The device tables, each of which must name its port, and an example port for the hint.
_DEVICE_PORTS = {
    "xbee": "/dev/ttyUSB0",
    "hokuyo": "/dev/ttyACM0",
    "create": "/dev/ttyUSB1",
    "camera": "0",
}
#: Keys that have moved: (table, key) -> where they are now.
_MOVED = {("agent", "follow_distance_m"): "[follower] distance_m"}


class _Problems:
    """Every problem in one config, in file order; the CLI shows the first on its one line."""

    def __init__(self, path) -> None:
        self.path = path
        self.found: list[str] = []

    def add(self, problem) -> None:
        self.found.append(f"{self.path}: {problem}")

    def check(self, where, value, check: Callable):
        try:
            return check(value)
        except validate.Invalid as err:
            self.add(f"{where}: {err}")
            return None

    def keys(self, where, table, allowed) -> bool:
        unknown = [key for key in table if key not in allowed]
        for key in unknown:
            self.add(
                f"unknown key {key!r} in {where} (expected one of: {', '.join(sorted(allowed))})"
            )
        return not unknown

    def raise_any(self):
        if self.found:
            more = len(self.found) - 1
            tail = f" (and {more} more problem{'s' * (more > 1)} after it)" if more else ""
            raise InputError(self.found[0] + tail)


def _nodes(problems, entries):
    if not isinstance(entries, list) or not entries:
        problems.add(
            '[xbee] nodes: expected a list of {node_id = N, location = "waist"} '
            f"tables, got {validate.show(entries)}"
        )
        return ()
    nodes, seen = [], set()
    for i, entry in enumerate(entries[:254]):
        where = f"xbee.nodes[{i}]"
        if not isinstance(entry, dict):
            problems.add(
                f'{where}: expected {{node_id = N, location = "waist"}}, got {validate.show(entry)}'
            )
            continue
        if not problems.keys(where, entry, {"node_id", "location"}):
            continue
        if "node_id" not in entry or "location" not in entry:
            problems.add(f"{where} needs node_id and location")
            continue
        node_id, location = entry["node_id"], entry["location"]
        if isinstance(node_id, bool) or not isinstance(node_id, int) or not 1 <= node_id <= 254:
            problems.add(f"{where}: node_id must be an integer 1-254, got {validate.show(node_id)}")
        elif not isinstance(location, str) or location not in LOCATIONS:
            problems.add(
                f"{where}: location must be one of {', '.join(LOCATIONS)}, "
                f"got {validate.show(location)}"
            )
        elif node_id in seen:
            problems.add(f"{where}: node_id {node_id} appears twice")
        else:
            seen.add(node_id)
            nodes.append(NodeConfig(node_id, location))
    if len(entries) > 254:
        problems.add(f"[xbee] nodes: {len(entries)} entries, but node ids run 1-254")
    return tuple(nodes)


def load_config(path: str) -> RobotConfig:
    """Read and check a robot config.

    The whole file is checked before anything is built; the first problem is raised as an
    :class:`InputError` (with how many more there are).  Problems with a key come first in
    file order, then any device table left without its port.
    """
    text = validate.read_text(path, "config file", "check the --config path", MAX_CONFIG_BYTES)
    data = validate.parse_toml(text, str(path))
    problems = _Problems(path)
    problems.keys("top level", data, set(_TABLES))
    parts: dict[str, Any] = {"source": str(path)}
    tables: dict[str, dict[str, Any]] = {}
    for name, (_, checks) in _TABLES.items():
        table = data.get(name, {})
        if not isinstance(table, dict):
            problems.add(
                f"{name} must be a table ([{name}] with key = value lines), "
                f"got {validate.show(table)}"
            )
            continue
        for key in table:
            if (name, key) in _MOVED:
                problems.add(f"[{name}] {key}: moved to {_MOVED[name, key]}")
        problems.keys(
            f"[{name}]", {k: v for k, v in table.items() if (name, k) not in _MOVED}, set(checks)
        )
        values = tables[name] = {}
        for key, value in table.items():
            if key == "nodes" and name == "xbee":
                parts["nodes"] = _nodes(problems, value)
            elif key in checks:
                values[key] = problems.check(f"[{name}] {key}", value, checks[key])
    for name, example in _DEVICE_PORTS.items():
        if name in tables and "port" not in tables[name]:
            problems.add(
                f"[{name}] port: missing; give the device's port (port = "
                f'"{example}"), or stand an emulator in for it with `actimap '
                f"emulate {name} --link PATH` and give PATH"
            )
    problems.raise_any()
    for name, values in tables.items():
        parts[name] = _TABLES[name][0](**values)
    return RobotConfig(**parts)
