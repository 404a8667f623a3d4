"""Fault files: faults injected on purpose into the simulated rig, ``--faults FILE``
(DESIGN §5.2; the format and each kind's effect: docs/faults.md).

Why: "the agent survives a pulled laser cable" or "bursts of radio loss cost one
label" is a claim only when the fault can be put back exactly, run after run, while the
code changes.  On the simulated rig the world is already a function of (world, seed); a
fault file adds the faults to that function: every fault is an event at a world time on
the rig's kernel, and every random draw a fault makes comes from a generator seeded with
the run's seed and the fault's index, so the same file and seed give the same run, byte
for byte.

A file is a list of ``[[fault]]`` tables, each ``kind``, that kind's parameters and an
optional window ``t0``/``t1`` (world seconds; default: the whole run).
:meth:`FaultPlan.load` reads and checks the whole file before anything runs: an unknown
kind or key, a value of the wrong type or out of range, an empty or inverted window, two
faults that would fight over one setting (the same cable unplugged twice at once) — each
is one :class:`~actimap.host.errors.InputError` line naming the file, the fault and what
to fix.  :meth:`FaultPlan.apply` schedules the faults on a
:class:`~actimap.tools.simtime.rig.SimulatedRig`.
"""

from __future__ import annotations

import hashlib
import math
import os
import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from actimap.host import validate
from actimap.host.errors import InputError
from actimap.tools.emulators.rig import NODES
from actimap.tools.emulators.xbee import BurstLoss
from actimap.tools.simtime.kernel import ORDER, Kernel


class FaultTarget(Protocol):
    """What a fault plan acts on: :class:`~actimap.tools.simtime.rig.SimulatedRig` is one.
    Spelled out here because the rig imports this module to run its plan; naming the rig
    back would make the two modules a circle."""

    seed: int
    kernel: Kernel
    #: ``simtime.rig.RigDevices``: the network, the nodes, the camera and the pluggable ports.
    devices: Any

    def lines(self) -> dict[str, list]:
        """The rig's cables by the names fault files give them."""

    def stall_agent(self, seconds: float) -> None:
        """Hold the agent's pipeline for ``seconds`` of world time."""


#: Limits (docs/faults.md): a fault file is a short list written by hand or by a script.
MAX_FILE_BYTES = 256 * 1024
MAX_FAULTS = 1000
#: World seconds: a week, far beyond any script (a day at most) and its run.
MAX_T_S = 7 * 86400.0
MAX_BURST_FRAMES = 1e6
#: Bytes per second to corrupt: beyond the camera link's 100 Mbit/s nothing is left.
MAX_BYTES_PER_S = 1e7
#: A reboot's power-off and a stall: an hour is already no longer a hiccup.
MAX_OFF_S = 3600.0
MAX_STALL_S = 3600.0

#: What ``corrupt`` may name (SimulatedRig.lines) and ``unplug`` may pull.
LINKS = ("xbee", "hokuyo", "create", "camera", "vn100", "node_xbee")
DEVICES = ("xbee", "hokuyo", "create", "camera")
NODE_IDS = tuple(node_id for node_id, _ in NODES)

#: An omitted parameter that has no default.
REQUIRED = object()

Action = Callable[[], None]
#: What a fault does on a rig: its start (at t0), its end (at t1; None: nothing to undo)
#: and how often the start repeats until t1 (None: once).
Schedule = tuple[Action, Action | None, float | None]


def _choice(options: tuple[str, ...]) -> Callable[[object], str]:
    def check(value: object) -> str:
        if not isinstance(value, str) or value not in options:
            raise validate.Invalid(
                f"expected one of {', '.join(options)}, got {validate.show(value)}"
            )
        return value

    return check


def _node(value: object) -> int:
    node_id = validate.number(value, -math.inf, math.inf, integer=True)
    if node_id not in NODE_IDS:
        raise validate.Invalid(
            f"expected a node id of the rig "
            f"({', '.join(map(str, NODE_IDS))}), got {validate.show(value)}"
        )
    return node_id


def _fraction(value: object) -> float:
    return float(validate.number(value, 0.0, 1.0))


def _positive(high: float) -> Callable[[object], float]:
    return lambda value: float(validate.number(value, 0.0, high, above_low=True))


def _time(value: object) -> float:
    return float(validate.number(value, 0.0, MAX_T_S))


#: kind -> parameter -> (check, default).  ``t0``/``t1`` are every kind's but a reboot's,
#: which happens at ``t0`` and lasts ``off_s``, and a node loss's, which is for good.
PARAMETERS: dict[str, dict[str, tuple[Callable[[object], Any], Any]]] = {
    "radio_loss": {
        "node": (_node, None),
        "probability": (_fraction, REQUIRED),
        "burst": (lambda v: float(validate.number(v, 1.0, MAX_BURST_FRAMES)), None),
    },
    "corrupt": {
        "link": (_choice(LINKS), REQUIRED),
        "bytes_per_s": (_positive(MAX_BYTES_PER_S), REQUIRED),
    },
    "unplug": {"device": (_choice(DEVICES), REQUIRED)},
    "reboot": {"node": (_node, REQUIRED), "off_s": (_positive(MAX_OFF_S), 1.0)},
    "node_loss": {"node": (_node, REQUIRED)},
    "camera_drop": {"fraction": (_fraction, REQUIRED)},
    "pipeline_stall": {
        "seconds": (_positive(MAX_STALL_S), REQUIRED),
        "every": (_positive(MAX_T_S), REQUIRED),
    },
}
WINDOW_KEYS = ("t0", "t1")

#: Kinds that hold one setting of one target: two of them at once on the same target
#: would fight (the first's end undoing the second), so their windows may not overlap.
#: kind -> the parameter naming the target (None: the rig has one).
EXCLUSIVE = {
    "unplug": "device",
    "corrupt": "link",
    "camera_drop": None,
    "reboot": "node",
    "node_loss": "node",
}
#: Kinds that happen once at ``t0`` and take no ``t1``.
NO_T1 = ("reboot", "node_loss")


@dataclass(frozen=True)
class Fault:
    """One checked ``[[fault]]``: ``index`` in the file, ``kind``, its window
    ``[t0, t1)`` in world seconds (``t1`` is ``math.inf`` for "to the end"; a reboot's
    is ``t0 + off_s``) and its parameters (every one, defaults filled in)."""

    index: int
    kind: str
    t0: float
    t1: float
    params: dict[str, Any]

    @property
    def label(self) -> str:
        return f"fault[{self.index}] {self.kind!r}"


class _Problem(Exception):
    """One thing wrong with one fault: where, and what to fix."""


def _fault(index: int, table: object) -> Fault:
    """``table`` (the file's ``fault[index]``) checked and completed, or _Problem."""
    where = f"fault[{index}]"
    if not isinstance(table, dict):
        raise _Problem(
            f"{where}: expected a [[fault]] table with a kind, got {validate.show(table)}"
        )
    kind = table.get("kind", REQUIRED)
    if kind is REQUIRED:
        raise _Problem(f"{where}: needs a kind (one of {', '.join(PARAMETERS)})")
    if not isinstance(kind, str) or kind not in PARAMETERS:
        raise _Problem(
            f"{where}: unknown kind {validate.show(kind)} (kinds: {', '.join(PARAMETERS)})"
        )
    where = f"{where} {kind!r}"
    spec = PARAMETERS[kind]
    allowed = [*spec, "t0"] + (["t1"] if kind not in NO_T1 else [])
    for key in table:
        if key != "kind" and key not in allowed:
            hint = (
                {
                    "reboot": "; a reboot lasts off_s",
                    "node_loss": "; a lost node stays lost (a reboot comes back)",
                }.get(kind, "")
                if key == "t1"
                else ""
            )
            raise _Problem(
                f"{where}: unknown key {validate.show(key)} (a {kind} takes: "
                f"{', '.join(allowed)}){hint}"
            )
    params = {}
    for key, (check, default) in spec.items():
        if key not in table:
            if default is REQUIRED:
                raise _Problem(f"{where}: needs {key}")
            params[key] = default
            continue
        try:
            params[key] = check(table[key])
        except validate.Invalid as err:
            raise _Problem(f"{where}: {key}: {err}") from None
    window = {"t0": 0.0, "t1": math.inf}
    for key in WINDOW_KEYS:
        if key in table:
            try:
                window[key] = _time(table[key])
            except validate.Invalid as err:
                raise _Problem(f"{where}: {key}: {err}") from None
    t0, t1 = window["t0"], window["t1"]
    if kind == "reboot":
        t1 = t0 + params["off_s"]
    elif t1 <= t0:
        raise _Problem(
            f"{where}: t1 ({t1:g}) is not after t0 ({t0:g}); give a window "
            "with t1 > t0, or leave t1 out for the rest of the run"
        )
    if kind == "radio_loss":
        try:
            BurstLoss.rates(params["probability"], params["burst"])
        except ValueError as err:
            raise _Problem(f"{where}: {err}") from None
    if kind == "pipeline_stall" and params["seconds"] >= params["every"]:
        raise _Problem(
            f"{where}: a stall of {params['seconds']:g} s every "
            f"{params['every']:g} s never ends; make seconds < every"
        )
    return Fault(index, kind, t0, t1, params)


def _overlaps(faults: list[Fault]) -> list[str]:
    """A problem line for each exclusive fault whose window overlaps an earlier one's."""
    problems = []
    last: dict[tuple[str, Any], Fault] = {}
    for fault in sorted((f for f in faults if f.kind in EXCLUSIVE), key=lambda f: (f.t0, f.index)):
        key = EXCLUSIVE[fault.kind]
        target = (fault.kind, fault.params[key] if key else None)
        other = last.get(target)
        if other is not None and fault.t0 < other.t1:
            what = f" on {key} {fault.params[key]!r}" if key else ""
            problems.append(
                f"{fault.label}: overlaps {other.label}{what} "
                f"(from t0 = {fault.t0:g} s, before that one ends at "
                f"{other.t1:g} s); give them windows that do not overlap"
            )
        if other is None or fault.t1 > other.t1:
            last[target] = fault
    return problems


class FaultPlan:
    """The checked faults of one file (``source`` names it in errors and in the status)."""

    def __init__(self, faults: list[Fault], source: str) -> None:
        self.faults = tuple(faults)
        self.source = source
        #: per fault, how many of its events have happened (the status shows them)
        self.applied = [0] * len(self.faults)

    @classmethod
    def load(cls, path: str | os.PathLike) -> FaultPlan:
        """Read and check a fault file; an :class:`InputError` line for anything wrong."""
        text = validate.read_text(path, "fault file", "check the --faults path", MAX_FILE_BYTES)
        return cls.loads(text, os.fspath(path))

    @classmethod
    def loads(cls, text: str, source: str = "(faults)") -> FaultPlan:
        return cls.from_dict(validate.parse_toml(text, source), source)

    @classmethod
    def from_dict(cls, data: dict, source: str = "(faults)") -> FaultPlan:
        """Check a decoded file: every fault is checked, the first problem raised with
        how many more there are."""
        problems = [
            f"unknown top-level key {key!r} (a fault file holds only [[fault]] tables)"
            for key in data
            if key != "fault"
        ]
        raw = data.get("fault", [])
        faults = []
        if isinstance(raw, dict):
            problems.append("fault: a single [fault] table; write each as [[fault]]")
        elif not isinstance(raw, list):
            problems.append(f"fault: expected [[fault]] tables, got {validate.show(raw)}")
        elif len(raw) > MAX_FAULTS:
            problems.append(f"{len(raw)} faults; a fault file holds at most {MAX_FAULTS}")
        else:
            for index, table in enumerate(raw):
                try:
                    faults.append(_fault(index, table))
                except _Problem as problem:
                    problems.append(str(problem))
            problems += _overlaps(faults)
        if problems:
            more = len(problems) - 1
            tail = f" (and {more} more problem{'s' * (more > 1)} after it)" if more else ""
            raise InputError(f"{source}: {problems[0]}{tail}")
        return cls(faults, source)

    # -- on the rig ------------------------------------------------------------------------

    def apply(self, rig: FaultTarget) -> None:
        """Schedule every fault on ``rig``'s kernel (world order: before the devices and
        everything else due at the same moment).

        Every fault's end is scheduled before any fault's start, so where one window ends
        as the next begins on the same target, the end runs first (equal-time events run
        in the order they were scheduled).
        """
        actions = [(fault, _ACTIONS[fault.kind](fault, rig)) for fault in self.faults]
        for fault, (_, end, _) in actions:
            if end is not None and math.isfinite(fault.t1):
                self._at(rig.kernel, fault, fault.t1, end)
        for fault, (start, _, every) in actions:
            self._at(rig.kernel, fault, fault.t0, start, every)

    def _at(
        self, kernel: Kernel, fault: Fault, t: float, action: Action, every: float | None = None
    ) -> None:
        """Run ``action`` at ``t``, counted in the status, and then every ``every`` s
        while before the fault's end (each run scheduling the next: an open-ended window
        is not a list of events to the end of time)."""

        def run() -> None:
            self.applied[fault.index] += 1
            action()
            if every is not None and kernel.now + every < fault.t1:
                self._at(kernel, fault, kernel.now + every, action, every)

        kernel.call_at(t, run, ORDER["world"])

    def status(self) -> dict[str, Any]:
        """The plan's part of the rig's status: the file, and per fault how many of its
        events (a start, an end, each stall) have happened."""
        return {
            "file": self.source,
            "applied": [
                {"kind": fault.kind, "events": self.applied[fault.index]} for fault in self.faults
            ],
        }


def fault_seed(run_seed: int, index: int, *salt: object) -> int:
    """The seed of one fault's random draws: a function of the run's seed, the fault's
    index in its file and what draws (a node, a line), the same on any machine (not
    ``hash()``, which changes with PYTHONHASHSEED)."""
    text = ":".join(map(str, ("actimap-fault", run_seed, index, *salt)))
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big")


def _radio_loss(fault: Fault, rig: FaultTarget) -> Schedule:
    network = rig.devices.network
    node = fault.params["node"]
    models = {
        node_id: BurstLoss(
            fault.params["probability"],
            fault.params["burst"],
            random.Random(fault_seed(rig.seed, fault.index, node_id)),
        )
        for node_id in ([node] if node is not None else NODE_IDS)
    }

    def start() -> None:
        for node_id, model in models.items():
            network.add_burst_loss(node_id, model)

    def end() -> None:
        for node_id, model in models.items():
            network.remove_burst_loss(node_id, model)

    return start, end, None


def _corrupt(fault: Fault, rig: FaultTarget) -> Schedule:
    lines = rig.lines()[fault.params["link"]]

    def start() -> None:
        for k, line in enumerate(lines):
            line.set_corruption(fault.params["bytes_per_s"], fault_seed(rig.seed, fault.index, k))

    def end() -> None:
        for line in lines:
            line.set_corruption(0.0, 0)

    return start, end, None


#: What ``unplug`` pulls: the laser and the base through their emulators (the URG-04LX is
#: bus-powered, so it powers down and boots again), the others at their cable.
_PLUGS = {
    "xbee": lambda d: d.network.coordinator.link,
    "hokuyo": lambda d: d.laser,
    "create": lambda d: d.base,
    "camera": lambda d: d.camera.link,
}


def _unplug(fault: Fault, rig: FaultTarget) -> Schedule:
    device = _PLUGS[fault.params["device"]](rig.devices)
    return device.unplug, device.replug, None


def _sim_node(fault: Fault, rig: FaultTarget) -> Any:
    """The rig's node the fault names."""
    return next(n for n in rig.devices.nodes if n.node_id == fault.params["node"])


def _reboot(fault: Fault, rig: FaultTarget) -> Schedule:
    node = _sim_node(fault, rig)
    return node.stop, node.start, None


def _node_loss(fault: Fault, rig: FaultTarget) -> Schedule:
    """The node is gone from ``t0``: a battery run flat or a node fallen off the body
    sends nothing again (the recogniser's degraded modes carry on without it)."""
    return _sim_node(fault, rig).stop, None, None


def _camera_drop(fault: Fault, rig: FaultTarget) -> Schedule:
    camera = rig.devices.camera
    seed = fault_seed(rig.seed, fault.index)
    return (
        lambda: camera.set_drop(fault.params["fraction"], seed),
        lambda: camera.set_drop(0.0),
        None,
    )


def _pipeline_stall(fault: Fault, rig: FaultTarget) -> Schedule:
    seconds = fault.params["seconds"]
    return lambda: rig.stall_agent(seconds), None, fault.params["every"]


#: Per kind: the fault's (start at t0, end at t1 or None, repeat period of the start or
#: None) on a rig.
_ACTIONS: dict[str, Callable[[Fault, FaultTarget], Schedule]] = {
    "radio_loss": _radio_loss,
    "corrupt": _corrupt,
    "unplug": _unplug,
    "reboot": _reboot,
    "node_loss": _node_loss,
    "camera_drop": _camera_drop,
    "pipeline_stall": _pipeline_stall,
}
