"""The emulated rig of ``actimap run``: one world, every device emulated, the node firmware
running on the real ``micropython`` binary (DESIGN §1, §5).

``EmulatedRig(world, seed, speed, loss)`` runs, in a child process of its own
(``python -m tools.emulators.rig SPEC``) on real byte streams:

- the XBee network (coordinator pty for the host; one radio per node, ``loss`` per frame),
- three sensor nodes (waist 1, thigh 2, right hand 3), each a
  :class:`~tools.emulators.node.FirmwareNode`: the unchanged firmware with its unix HAL,
  wired to its own VN-100 and ADXL362 emulators and its XBee radio,
- the URG-04LX (pty), the Create (pty) and the camera (MJPEG over HTTP on 127.0.0.1).

Why a child process: the emulators are dozens of small real-time Python loops (the
Create's 15 ms stream, the radios, the laser, the camera's renderer and HTTP stream).  In
the agent's own process they took the interpreter lock from the pipeline thread so often
that at 4x the agent dropped most scans and camera frames on a quiet 2-core machine; on a
real robot the devices are not in the agent's process either.  The child follows this
process's world clock (:meth:`SimClock.mapping`) and builds the same person from the same
world file and seed, so the parent keeps what only needs the script: ``rig.clock``,
``rig.end_t`` (when the script is over, plus a moment to walk off) and ``rig.truth()`` (the
ground truth the run is scored against).  ``rig.config`` is a
:class:`host.config.RobotConfig` naming the child's endpoints, so the agent opens them
exactly as it opens a real robot's ports; ``rig.status()`` is the child's last counters.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from typing import IO, Any, Callable

from actimap.host.config import (
    AgentConfig,
    CameraConfig,
    CreateConfig,
    DeviceConfig,
    NodeConfig,
    RobotConfig,
)
from actimap.host.geometry import to_parent
from actimap.host.signals import uninterrupted
from actimap.tools.emulators.process import SWITCH_INTERVAL_S, repo_env
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World

NODES = ((1, "waist"), (2, "thigh"), (3, "hand"))

#: The rig's camera: small frames at a modest rate keep rendering cheap at N× speed and
#: are plenty for a shirt-sized blob (docs/camera.md).
CAMERA: dict[str, Any] = {
    "width": 320,
    "height": 240,
    "hfov_deg": 90.0,
    "height_m": 1.0,
    "rate_hz": 5.0,
}

#: World seconds after the script's last activity before the run ends.
END_MARGIN_S = 8.0

#: Wall seconds the child may take to start every device (three interpreters boot).
READY_TIMEOUT_S = 120.0
#: How often (wall s) the child rewrites its counters for :meth:`EmulatedRig.status`.
STATUS_PERIOD_S = 0.5


class RigView:
    """What a rig tells about its world without asking its devices: the script's end,
    the ground truth, the robot's start (shared by the live and the simulated rig)."""

    #: live, a Simulation on the scaled wall clock; simulated, on a kernel's clock
    sim: Any
    world: World

    @property
    def end_t(self) -> float:
        """World time when the script is over (the last activity ended, plus a margin)."""
        return self.sim.person.duration_s + END_MARGIN_S

    def truth(self) -> list[dict[str, Any]]:
        """Ground truth: per script step (furniture name, type, place x/y in the world)."""
        return [
            {
                "furniture": step.furniture_name,
                "type": step.furniture_type,
                "x": step.place[0],
                "y": step.place[1],
                "activity": step.activity,
            }
            for step in self.sim.person.steps
        ]

    def map_to_world(self, x: float, y: float) -> tuple[float, float]:
        """A point of the agent's map (origin = where the robot started) in world axes."""
        return to_parent(self.world.robot_start, x, y)

    def robot_config(self, endpoints: dict[str, str], agent_id: str) -> RobotConfig:
        """The robot config naming this rig's endpoints, as the agent opens a robot's."""
        return RobotConfig(
            xbee=DeviceConfig(port=endpoints["xbee"], baud=115200),
            nodes=tuple(NodeConfig(n, loc) for n, loc in NODES),
            hokuyo=DeviceConfig(port=endpoints["hokuyo"], baud=115200),
            create=CreateConfig(port=endpoints["create"], model="create2", baud=115200),
            camera=CameraConfig(
                port=endpoints["camera"],
                hfov_deg=CAMERA["hfov_deg"],
                width=CAMERA["width"],
                height=CAMERA["height"],
            ),
            agent=AgentConfig(id=agent_id),
            source="(emulated rig)",
        )


def node_config_overrides(pairs: Sequence[str] | None) -> dict[str, int]:
    """``--node-config KEY=VALUE`` pairs as firmware config for every emulated node.

    A run compares firmware settings on the same world and seeds this way (e.g. the
    duty-cycled radio against ``radio_duty=0``).  KEY is one of the firmware's own config
    keys (``node.DEFAULTS``, docs/firmware.md) but ``node_id`` and ``location``, which the
    rig gives each node; VALUE is an integer.  Anything else is an InputError naming it.
    """
    from actimap.host.errors import InputError
    from actimap.tools.simtime import board as board_hal
    from actimap.tools.simtime.firmware_loader import load_firmware

    keys = sorted(set(load_firmware(board_hal).node.DEFAULTS) - {"node_id", "location"})
    config = {}
    for pair in pairs or ():
        key, equals, value = pair.partition("=")
        if key not in keys or not equals:
            raise InputError(
                f"--node-config {pair!r}: want KEY=VALUE with KEY one of {', '.join(keys)}"
            )
        try:
            config[key] = int(value)
        except ValueError:
            raise InputError(f"--node-config {pair!r}: the value must be an integer") from None
    return config


class EmulatedRig(RigView):
    """Every device of the robot and the wearer, emulated in a child process; see the
    module docstring.  ``node_config`` (extra firmware config) and ``interpreter`` (the
    firmware's interpreter; default ``micropython`` where installed) go to the nodes."""

    def __init__(
        self,
        world: World | None = None,
        seed: int = 0,
        speed: float = 4.0,
        loss: float = 0.0,
        node_config: dict[str, int] | None = None,
        interpreter: str | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.world = world if world is not None else World.default()
        if not os.path.isfile(self.world.source):
            raise ValueError(
                f"the emulated rig loads its world from a file; {self.world.source!r} is not one"
            )
        self.seed = int(seed)
        self.loss = float(loss)
        # The clock and the person's script; the devices' own copy lives in the child.
        self.sim = Simulation(self.world, seed=self.seed, speed=speed)
        self._log = log or (lambda line: None)
        self._node_config = dict(node_config or {})
        self._interpreter = interpreter
        self._folder: str | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._console: IO[bytes] | None = None
        self._ready: dict[str, Any] | None = None

    @property
    def clock(self) -> Callable[[], float]:
        return self.sim.clock.now

    def _path(self, name):
        return os.path.join(self._folder, name)

    def start(self) -> "EmulatedRig":
        """Start the child and wait until every device is serving; a child that fails to
        start is a RuntimeError carrying the end of its output.

        The folder and the child are made and noted with Ctrl-C held back (a signal
        between making one and noting it would leave it for :meth:`stop` to miss); the
        wait for the child is interruptible."""
        with uninterrupted():
            self._folder = tempfile.mkdtemp(prefix="actimap-rig-")
        spec = {
            "world": os.path.abspath(self.world.source),
            "seed": self.seed,
            "loss": self.loss,
            "mapping": self.sim.clock.mapping(),
            "node_config": self._node_config,
            "interpreter": self._interpreter,
            "ready": self._path("ready.json"),
            "status": self._path("status.json"),
        }
        with open(self._path("spec.json"), "w") as f:
            json.dump(spec, f)
        with uninterrupted():
            self._console = open(self._path("console.txt"), "wb")
            self._process = subprocess.Popen(
                [sys.executable, "-m", "actimap.tools.emulators.rig", self._path("spec.json")],
                stdin=subprocess.PIPE,
                stdout=self._console,
                stderr=subprocess.STDOUT,
                env=repo_env(),
            )
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not os.path.exists(spec["ready"]):
            if self._process.poll() is not None or time.monotonic() > deadline:
                tail = self._tail()
                self.stop()
                raise RuntimeError("the emulated rig did not start: " + tail)
            time.sleep(0.02)
        with open(spec["ready"]) as f:
            self._ready = json.load(f)
        self._log(
            f"emulated rig: {self.world.source or 'default world'}, seed {self.seed}, "
            f"{self.sim.clock.speed:g}x, nodes on {self._ready['interpreter']}"
            + (f", radio loss {self.loss:.0%}" if self.loss else "")
        )
        return self

    def _tail(self):
        try:
            with open(self._path("console.txt"), errors="replace") as f:
                return f.read()[-3000:]
        except OSError:
            return ""

    def stop(self) -> None:
        """Stop the child (it stops its devices when its stdin closes) and remove the
        folder; idempotent.  A Ctrl-C or SIGTERM meanwhile (a second one, a supervisor's
        after the shell's) is acted on once everything is removed, so it cannot leave the
        folder or the child behind; the wait is bounded (then the child is killed)."""
        with uninterrupted():
            self._stop()

    def _stop(self):
        self.sim.clock.stop()
        if self._process is not None:
            try:
                self._process.stdin.close()
                self._process.wait(timeout=20)
            except (OSError, subprocess.TimeoutExpired):
                self._process.kill()
                self._process.wait()
            if self._process.returncode not in (0, None):
                self._log(
                    f"emulated rig: its process exited {self._process.returncode}: " + self._tail()
                )
            self._process = None
        if self._console is not None:
            self._console.close()
            self._console = None
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)
            self._folder = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    @property
    def config(self) -> RobotConfig:
        """The robot config of this rig: every port an emulator endpoint (after start)."""
        if self._ready is None:
            raise RuntimeError("the emulated rig has not started")
        return self.robot_config(self._ready, f"emulated-{self.seed}")

    def status(self) -> dict[str, Any]:
        """Rig-side counters for the agent's status document (the child's latest)."""
        doc = {}
        if self._folder is not None:
            try:
                with open(self._path("status.json")) as f:
                    doc = json.load(f)
            except (OSError, ValueError):
                pass
        doc["process_alive"] = self._process is not None and self._process.poll() is None
        return {"rig": doc}


class RigDevices:
    """The child's side: every emulator of the rig on one :class:`Simulation`."""

    def __init__(
        self,
        sim: Simulation,
        seed: int,
        loss: float,
        node_config: dict[str, int] | None = None,
        interpreter: str | None = None,
    ) -> None:
        from actimap.tools.emulators.camera import CameraEmulator
        from actimap.tools.emulators.create import CreateEmulator
        from actimap.tools.emulators.hokuyo import UrgEmulator
        from actimap.tools.emulators.xbee import XBeeNetworkEmulator

        self.sim = sim
        self.seed = int(seed)
        # the node firmware reaches SLEEP_RQ over a socket live, by a call when simulated
        self.network = XBeeNetworkEmulator(
            sim,
            nodes=[n for n, _ in NODES],
            loss=loss,
            seed=self.seed,
            sleep_sockets=sim.kernel is None,
        )
        self.laser = UrgEmulator(sim, seed=self.seed)
        self.base = CreateEmulator(sim, model="create2")
        self.camera = CameraEmulator(
            sim,
            port=0,
            seed=self.seed,
            width=CAMERA["width"],
            height=CAMERA["height"],
            hfov_deg=CAMERA["hfov_deg"],
            height_m=CAMERA["height_m"],
            rate_hz=CAMERA["rate_hz"],
        )
        self._node_config = dict(node_config or {})
        self._interpreter = interpreter
        self.nodes: list[Any] = []
        self._started: list[Any] = []

    def start(self) -> "RigDevices":
        try:
            for emulator in (self.network, self.laser, self.base, self.camera):
                emulator.start()
                self._started.append(emulator)
            for node_id, location in NODES:
                node = self._node(node_id, location)
                node.start()
                self._started.append(node)
                self.nodes.append(node)
        except BaseException:
            self.stop()
            raise
        return self

    def _node(self, node_id, location):
        """One sensor node: the firmware on ``micropython`` over ptys live, in this process
        on the simulation board when simulated (the same firmware source)."""
        if self.sim.kernel is not None:
            from actimap.tools.simtime.node import SimNode

            return SimNode(
                self.sim, self.network, node_id, location, config=self._node_config or None
            )
        from actimap.tools.emulators.node import FirmwareNode

        return FirmwareNode(
            self.sim,
            node_id,
            location,
            self.network,
            interpreter=self._interpreter,
            config=self._node_config,
        )

    def endpoints(self) -> dict[str, str]:
        return {
            "xbee": self.network.endpoint,
            "hokuyo": self.laser.url,
            "create": self.base.endpoint,
            "camera": self.camera.url,
            "interpreter": self.nodes[0].interpreter_name,
        }

    def status(self) -> dict[str, Any]:
        return {
            "world_t": round(self.sim.now(), 2),
            "radio": dict(self.network.stats),
            "nodes_alive": [node.alive for node in self.nodes],
        }

    def stop(self) -> None:
        self.sim.clock.stop()
        for emulator in reversed(self._started):
            try:
                emulator.stop()
            except Exception:  # shutting down: one stuck emulator must not keep the rest
                pass
        self._started = []


def _write_json(path, doc):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(doc, f)
    os.replace(tmp, path)


def _serve(spec_path):
    """The child of :class:`EmulatedRig`: serve every device until stdin closes."""
    from actimap.tools.emulators.clock import SimClock

    closed = threading.Event()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    # A SIGTERM to the whole process group reaches this child too: stop cleanly, as when
    # stdin closes, so the nodes' folders and sockets go with it.  It only raises the flag:
    # raised as an exception it could land while the devices are built (before anything
    # could stop them: an xbee- folder left) or half-way through stopping them.
    signal.signal(signal.SIGTERM, lambda signum, frame: closed.set())
    sys.setswitchinterval(SWITCH_INTERVAL_S)  # many small real-time loops, as emulate's
    with open(spec_path) as f:
        spec = json.load(f)
    sim = Simulation(
        World.load(spec["world"]), seed=spec["seed"], clock=SimClock.from_mapping(*spec["mapping"])
    )

    def watch_stdin():
        sys.stdin.buffer.read()
        closed.set()

    threading.Thread(target=watch_stdin, name="rig-stdin", daemon=True).start()
    devices = RigDevices(sim, spec["seed"], spec["loss"], spec["node_config"], spec["interpreter"])
    try:
        devices.start()
        _write_json(spec["status"], devices.status())
        _write_json(spec["ready"], devices.endpoints())
        while not closed.wait(STATUS_PERIOD_S):
            _write_json(spec["status"], devices.status())
    finally:
        devices.stop()
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m tools.emulators.rig SPEC (actimap run's rig process)")
    sys.exit(_serve(sys.argv[1]))
