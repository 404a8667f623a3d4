"""``actimap emulate DEVICE``: run one emulator (or the whole rig) standalone (DESIGN §4.1).

Serial devices get a pty (``--link PATH`` adds a symlink there) and print
``DEVICE ready: PATH``; networked ones (``hokuyo --port N`` as an Ethernet URG,
``camera`` as an MJPEG-over-HTTP IP camera) listen on 127.0.0.1 and print
``DEVICE ready: 127.0.0.1:N`` (``--port 0`` picks a free port).  ``rig`` starts every
device of the emulated robot on one world and prints one ready line per endpoint, naming
the device and which one (``vn100 waist ready: ...``); its ``--link`` is a directory that
gets one symlink per serial endpoint, and its camera is the one ``actimap run``'s emulated
rig has (320x240 at 5 Hz; ``--camera WxH@HZ`` picks another).  The rig's worn devices
(VN-100s, ADXL362s, XBee radios) run in a child process on the same world clock, the
robot's (laser, base, camera) in this one.  Everything runs until interrupted; Ctrl-C (or
SIGTERM) stops the emulators and exits 0.  A bad world file exits 2 with its error line.
``board`` is a MicroPython board that ``mpremote`` flashes (``tools.emulators.board``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import TYPE_CHECKING, Any

from actimap.host.errors import InputError
from actimap.host.signals import uninterrupted
from actimap.tools.emulators.clock import SimClock
from actimap.tools.emulators.process import SWITCH_INTERVAL_S, repo_env
from actimap.tools.emulators.pty_link import check_link

if TYPE_CHECKING:  # the world and its emulators load once a device is asked for
    from actimap.tools.emulators.sim import Simulation

HELP = "run a device emulator (or the whole emulated rig) on the simulated world"

DEVICES = ("vn100", "xbee", "hokuyo", "create", "camera", "rig", "board")
#: The paper's three sensor nodes (DESIGN §5): node id -> body location.
NODES = {1: "waist", 2: "thigh", 3: "hand"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("device", choices=DEVICES, help="which device ('rig': all of them)")
    parser.add_argument(
        "--world", metavar="FILE", help="world file (default: the paper's apartment)"
    )
    parser.add_argument(
        "--link",
        metavar="PATH",
        help="symlink to the serial port (rig: a directory for all of them)",
    )
    parser.add_argument(
        "--port",
        type=int,
        metavar="N",
        help="TCP port on 127.0.0.1 (hokuyo as an Ethernet model, camera); 0 = any free",
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="X",
        help="world seconds per wall second (default 1: real time)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the person and the noise")
    parser.add_argument(
        "--model",
        choices=("create1", "create2"),
        default="create2",
        help="which iRobot Create (default create2)",
    )
    parser.add_argument(
        "--location",
        choices=tuple(NODES.values()),
        default="waist",
        help="where the VN-100 is worn (vn100 and board; default waist)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="stop after S world seconds (default: run until interrupted)",
    )
    parser.add_argument(
        "--camera",
        metavar="WxH@HZ",
        help="camera frame size and rate (camera: default 640x480@15; rig: "
        "default the agent's emulated rig's, 320x240@5)",
    )
    parser.add_argument(
        "--fs",
        metavar="DIR",
        help="board: the folder that is its filesystem, kept (default: a "
        "temporary folder removed at exit)",
    )


def _check(args):
    if not 0 < args.speed < math.inf:  # inf: world time would race the CPU
        raise InputError(f"--speed must be > 0 and finite, got {args.speed}")
    if args.duration is not None and not 0 < args.duration < math.inf:
        raise InputError(f"--duration must be > 0 and finite, got {args.duration}")
    if args.port is not None and not 0 <= args.port <= 65535:
        raise InputError(f"--port must be 0-65535, got {args.port}")
    if args.port is not None and args.device not in ("hokuyo", "camera", "rig"):
        raise InputError(f"--port is for hokuyo (Ethernet model) and camera, not {args.device}")
    if args.device == "rig" and args.link and not os.path.isdir(args.link):
        raise InputError(
            f"--link {args.link}: for rig, give an existing directory for the symlinks"
        )
    if getattr(args, "fs", None) is not None and args.device != "board":
        raise InputError(f"--fs is for board, not {args.device}")
    if args.device == "camera" and args.link:
        raise InputError("--link is for serial devices; the camera listens on --port")
    if args.device != "board":
        for path in _link_paths(args):
            check_link(path)
    if args.camera is not None:
        if args.device not in ("camera", "rig"):
            raise InputError(f"--camera is for camera and rig, not {args.device}")
        camera_mode(args.camera)


#: The largest emulated frame side (pixels): the host drops frames over 4096 x 4096
#: (actimap.host.drivers.mjpeg.MAX_FRAME_PIXELS), and larger ones cost gigabytes to render.
MAX_CAMERA_SIDE = 4096
#: The fastest emulated frame rate (frames per second): beyond what IP and USB cameras do.
MAX_CAMERA_HZ = 240.0


def camera_mode(text: str) -> dict[str, Any]:
    """``"WxH@HZ"`` -> CameraEmulator keywords (width, height, rate_hz); InputError if bad."""
    size, _, rate = text.partition("@")
    width, _, height = size.partition("x")
    try:
        mode: dict[str, Any] | None = {
            "width": int(width),
            "height": int(height),
            "rate_hz": float(rate),
        }
    except ValueError:
        mode = None
    if mode is None or mode["width"] <= 0 or mode["height"] <= 0 or not mode["rate_hz"] > 0:
        raise InputError(
            f"--camera {text}: give width x height @ frames per second, such as 640x480@15"
        )
    if (
        mode["width"] > MAX_CAMERA_SIDE
        or mode["height"] > MAX_CAMERA_SIDE
        or not mode["rate_hz"] <= MAX_CAMERA_HZ
    ):
        raise InputError(
            f"--camera {text}: at most {MAX_CAMERA_SIDE} x {MAX_CAMERA_SIDE} "
            f"pixels (what the host's camera driver takes) and {MAX_CAMERA_HZ:g} "
            "frames per second"
        )
    return mode


def camera_options(args: argparse.Namespace) -> dict[str, Any]:
    """CameraEmulator keywords for ``args``: the rig's camera is the agent's emulated rig's
    (``tools.emulators.rig.CAMERA``), so ``emulate rig`` serves what ``actimap run`` asks
    for; ``--camera`` overrides the size and rate."""
    options: dict[str, Any] = {}
    if args.device == "rig":
        from actimap.tools.emulators.rig import CAMERA

        options.update(CAMERA)
    if getattr(args, "camera", None):
        options.update(camera_mode(args.camera))
    return options


def _link(args, name):
    """The symlink path for endpoint ``name`` of the rig (or the device's own --link)."""
    if not args.link:
        return None
    return os.path.join(args.link, name) if args.device == "rig" else args.link


def _node_link(args, node_id):
    """Node radios' symlinks: ``DIR/xbee-nodeN`` in a rig, ``PATH-nodeN`` beside ``--link``."""
    if not args.link:
        return None
    if args.device == "rig":
        return os.path.join(args.link, f"xbee-node{node_id}")
    return f"{args.link}-node{node_id}"


def _link_paths(args) -> list:
    """Every symlink ``args`` makes, checked before any is made, so a refused path never
    leaves the ones made before it behind."""
    if not args.link:
        return []
    device = args.device
    paths = []
    if device in ("vn100", "rig"):
        paths += [
            _link(args, f"vn100-{location}")
            for location in NODES.values()
            if device == "rig" or location == args.location
        ]
    if device in ("xbee", "rig"):
        paths += [_link(args, "xbee")] + [_node_link(args, node_id) for node_id in NODES]
    if device in ("hokuyo", "rig") and not (device == "hokuyo" and args.port is not None):
        paths.append(_link(args, "hokuyo"))
    if device in ("create", "rig"):
        paths.append(_link(args, "create"))
    return paths


WORN_READY_TIMEOUT_S = 120.0


def _live_clock(sim: Simulation) -> SimClock:
    """The rig's wall-clock world time: what a child process follows (SimClock.mapping)."""
    clock = sim.clock
    assert isinstance(clock, SimClock), "the emulate verb's rig runs on the wall clock"
    return clock


def build(args: argparse.Namespace, sim: Simulation) -> list[tuple[str, Any]]:
    """The emulators ``args`` asks for, as (label, emulator) pairs in ready-line order.

    For ``rig`` the worn devices, which read nothing of the world but its clock and its
    person (the VN-100s, the ADXL362s) or only its clock (the radios), run in a child
    process of their own on the same world clock (:class:`WornProcess`), so they do not
    share one interpreter lock with the laser, the base and the camera, which move with
    the robot.
    """
    if args.device == "rig":
        worn = WornProcess(args, sim)
        return worn.served + _robot_devices(args, sim)
    return _worn_devices(args, sim) + _robot_devices(args, sim)


def _worn_devices(args, sim):
    device = args.device
    built = []
    if device in ("vn100", "rig"):
        from actimap.tools.emulators.vn100 import Vn100Emulator

        for node_id, location in NODES.items():
            if device == "vn100" and location != args.location:
                continue
            emulator = Vn100Emulator(
                sim,
                location,
                link=_link(args, f"vn100-{location}"),
                node_seed=args.seed * 10 + node_id,
            )
            built.append(("vn100" if device == "vn100" else f"vn100 {location}", emulator))
    if device == "rig":
        from actimap.tools.emulators.adxl362 import Adxl362Emulator

        for node_id, location in NODES.items():
            built.append(
                (
                    f"adxl362 {location}",
                    Adxl362Emulator(sim, location, seed=args.seed * 10 + node_id),
                )
            )
    if device in ("xbee", "rig"):
        from actimap.tools.emulators.xbee import XBeeNetworkEmulator

        nodes = [{"node_id": node_id, "link": _node_link(args, node_id)} for node_id in NODES]
        network = XBeeNetworkEmulator(
            sim, nodes=nodes, seed=args.seed, coordinator_link=_link(args, "xbee")
        )
        built.append(("xbee", network))
        for node_id, radio in network.radios.items():
            built.append((f"xbee node {node_id}", radio))
    return built


def _robot_devices(args, sim):
    device = args.device
    built = []
    if device in ("hokuyo", "rig"):
        from actimap.tools.emulators.hokuyo import UrgEmulator

        if device == "hokuyo" and args.port is not None:
            built.append(("hokuyo", UrgEmulator(sim, port=args.port, seed=args.seed)))
        else:
            built.append(("hokuyo", UrgEmulator(sim, link=_link(args, "hokuyo"), seed=args.seed)))
    if device in ("create", "rig"):
        from actimap.tools.emulators.create import CreateEmulator

        built.append(("create", CreateEmulator(sim, model=args.model, link=_link(args, "create"))))
    if device in ("camera", "rig"):
        from actimap.tools.emulators.camera import CameraEmulator

        built.append(
            (
                "camera",
                CameraEmulator(sim, port=args.port or 0, seed=args.seed, **camera_options(args)),
            )
        )
    return built


class WornProcess:
    """The rig's worn devices served by ``python -m tools.emulators.cli --worn SPEC``.

    The child builds the same person from the same world file and seed, follows this
    process's world clock (:meth:`SimClock.mapping`), starts the devices and writes their
    endpoints (label order kept) to a ready file; it stops them when its stdin closes, so
    it never outlives this process.  ``served``: (label, :class:`Served`) pairs.
    """

    def __init__(self, args: argparse.Namespace, sim: Simulation) -> None:
        self.folder = tempfile.mkdtemp(prefix="actimap-worn-")
        ready = os.path.join(self.folder, "ready.json")
        spec_path = os.path.join(self.folder, "spec.json")
        with open(spec_path, "w") as f:
            json.dump(
                {
                    "world": args.world,
                    "seed": args.seed,
                    "link": args.link,
                    "mapping": _live_clock(sim).mapping(),
                    "ready": ready,
                },
                f,
            )
        self._log = open(os.path.join(self.folder, "log.txt"), "wb")
        self.process: subprocess.Popen[bytes] | None = subprocess.Popen(
            [sys.executable, "-m", "actimap.tools.emulators.cli", "--worn", spec_path],
            stdin=subprocess.PIPE,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=repo_env(),
        )
        deadline = time.monotonic() + WORN_READY_TIMEOUT_S
        while not os.path.exists(ready):
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError("the rig's worn devices did not start: " + self._tail())
            time.sleep(0.02)
        with open(ready) as f:
            self.served = [(label, Served(self, endpoint)) for label, endpoint in json.load(f)]

    def _tail(self):
        with open(self._log.name, errors="replace") as f:
            return f.read()[-2000:]

    def stop(self) -> None:
        """Close the child's stdin (it stops its devices and exits); idempotent."""
        if self.process is None:
            return
        stdin = self.process.stdin
        assert stdin is not None, "the child is started with stdin=PIPE"
        try:
            stdin.close()
            self.process.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            self.process.kill()
            self.process.wait()
        self.process = None
        self._log.close()
        shutil.rmtree(self.folder, ignore_errors=True)


class Served:
    """One endpoint of a :class:`WornProcess`: started with it, stopping it stops it."""

    def __init__(self, owner: WornProcess, endpoint: str) -> None:
        self._owner = owner
        self.endpoint = endpoint

    def start(self) -> Served:
        return self

    def stop(self) -> None:
        self._owner.stop()


def _serve_worn(spec_path):
    """The child of :class:`WornProcess`: serve the worn devices until stdin closes."""
    from actimap.tools.emulators.sim import Simulation
    from actimap.tools.emulators.world import World

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    # a SIGTERM to the whole process group (a supervisor, a shell) reaches this child too:
    # stop as when stdin closes, so its links and sockets' folders go with it
    signal.signal(signal.SIGTERM, _interrupt)
    with open(spec_path) as f:
        spec = json.load(f)
    world = World.load(spec["world"]) if spec["world"] else World.default()
    sim = Simulation(world, seed=spec["seed"], clock=SimClock.from_mapping(*spec["mapping"]))
    args = argparse.Namespace(device="rig", link=spec["link"], seed=spec["seed"])
    built = []
    try:
        # a SIGTERM while they are built is acted on once ``built`` names them all, so
        # the finally below stops every one (it left their adxl362- folders otherwise)
        with uninterrupted():
            built = _worn_devices(args, sim)
        for _label, emulator in built:
            if _startable(emulator):
                emulator.start()
        tmp = spec["ready"] + ".tmp"
        with open(tmp, "w") as f:
            json.dump([(label, emulator.endpoint) for label, emulator in built], f)
        os.replace(tmp, spec["ready"])
        sys.stdin.buffer.read()
    except KeyboardInterrupt:
        pass
    finally:
        # every device built, started or not: one made its link or folder when built
        for _label, emulator in reversed(built):
            if _startable(emulator):
                emulator.stop()
        sim.stop()
    return 0


def _startable(emulator):
    """XBee node radios are started by their network; everything else starts itself."""
    return hasattr(emulator, "start") and hasattr(emulator, "stop")


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    _check(args)
    if args.device == "board":
        from actimap.tools.emulators import board

        return board.run(args)
    from actimap.tools.emulators.sim import Simulation

    sys.setswitchinterval(SWITCH_INTERVAL_S)
    from actimap.tools.emulators.world import World

    world = World.load(args.world) if args.world else World.default()
    sim = Simulation(world, seed=args.seed, speed=args.speed)
    built = []
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        # Built with Ctrl-C and SIGTERM held back (bounded: the worn child's start-up is
        # at most WORN_READY_TIMEOUT_S), so every emulator that made a link or a folder is
        # in ``built`` when a signal is acted on; then all of them are stopped.
        with uninterrupted():
            built = build(args, sim)
        for _label, emulator in built:
            if _startable(emulator):
                emulator.start()
        for label, emulator in built:
            print(f"{label} ready: {emulator.endpoint}", flush=True)
        if any(label == "camera" for label, _ in built):
            camera = next(e for label, e in built if label == "camera")
            print(f"camera stream: {camera.url}", file=sys.stderr, flush=True)
        _wait(sim, args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        try:
            with uninterrupted():  # a second signal must not cut the clean-up short
                for _label, emulator in reversed(built):
                    if _startable(emulator):
                        emulator.stop()
                sim.clock.stop()
        finally:
            signal.signal(signal.SIGTERM, previous)
    return 0


def _wait(sim, duration_s):
    """Until interrupted, or until ``duration_s`` world seconds have passed."""
    if duration_s is None:
        while True:
            time.sleep(0.5)
    end = sim.clock.now() + duration_s
    while sim.clock.now() < end:
        time.sleep(min(0.5, max(sim.clock.wall_seconds(end - sim.clock.now()), 0.001)))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--worn":
        sys.exit(_serve_worn(sys.argv[2]))
    sys.exit("usage: python -m tools.emulators.cli --worn SPEC (the rig's child process)")
