"""A whole sensor node on the emulated rig: the real firmware on the real interpreter.

``FirmwareNode(sim, node_id, location, xbee_net)`` owns the node's VN-100 (with its supply
pin socket) and ADXL362 emulators (by default in a child process of their own, on the same
world clock and person, so the nodes of a rig do not share one interpreter lock), writes the node config (``node_config.json``, as
``actimap flash`` does) and the unix-HAL wiring file (``wiring.json``: ptys, pin sockets,
the SPI socket and the world clock's mapping) into its work folder, and launches
``micropython firmware/main.py`` there with ``MICROPYPATH`` set to ``firmware/lib`` and the
repository (for ``protocol``), so the unchanged firmware runs against the emulators.
``xbee_net`` must be a started ``XBeeNetworkEmulator(..., sleep_sockets=True)`` whose
nodes include ``node_id``; the firmware configures its factory radio itself.

Without a ``micropython`` binary (neither given, beside this Python, nor on PATH) the same
firmware runs under this CPython with a one-file ``micropython`` shim (``const``,
``heap_lock``): ``interpreter_name`` says which.  Nothing is restarted silently: if the
process dies, ``alive`` is False and ``returncode`` / ``stderr_tail`` say why.
"""

from __future__ import annotations

import copyreg
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from actimap.tools.emulators.adxl362 import Adxl362Emulator
from actimap.tools.emulators.sim import DeviceLoops, Simulation
from actimap.tools.emulators.vn100 import Vn100Emulator

if TYPE_CHECKING:  # the radio network is the rig's; a node only names its type
    from actimap.host.messages import ImuSample, NodeStatus
    from actimap.tools.emulators.xbee import XBeeNetworkEmulator

PACKAGE_DIR = Path(__file__).resolve().parents[2]  # the actimap package folder (holds protocol/)
FIRMWARE = PACKAGE_DIR / "firmware"

_SHIM = '''"""CPython stand-in for MicroPython's ``micropython`` module (FirmwareNode fallback)."""


def const(value):
    return value


def heap_lock():
    return 0


def heap_unlock():
    return 0
'''


def _reduce_lock(lock):
    return threading.Lock, ()


def _dump_for_child(obj, f):
    """Pickle ``obj`` for the device process.  The person's planned day holds a lock
    around its cache; the copy gets a fresh one (only this pickler is told so)."""
    pickler = pickle.Pickler(f)
    pickler.dispatch_table = copyreg.dispatch_table.copy()
    pickler.dispatch_table[type(threading.Lock())] = _reduce_lock
    pickler.dump(obj)


class _DeviceWorld(DeviceLoops):
    """What the VN-100 and ADXL362 emulators read of a Simulation: its clock and person
    (and, from :class:`DeviceLoops`, threads and ptys for their loops)."""

    def __init__(self, clock, person):
        self.clock = clock
        self.person = person


#: The VN-100 emulator skips output that is more than ``MAX_LAG_S`` (0.25 world s) late
#: rather than sending it in a burst; at 40x that is 6 ms of wall time, less than a busy
#: machine's scheduling delay.  A node's emulator gets at least this much wall time.
VN100_MAX_LAG_WALL_S = 0.05


def _tolerate_lag(vn100, speed):
    vn100.MAX_LAG_S = max(type(vn100).MAX_LAG_S, VN100_MAX_LAG_WALL_S * speed)
    return vn100


def find_micropython() -> str | None:
    """The ``micropython`` binary beside this Python (the venv's) or on PATH, else None."""
    beside = Path(sys.executable).with_name("micropython")
    if beside.exists():
        return str(beside)
    return shutil.which("micropython")


class FirmwareNode:
    """One body-worn node: emulated VN-100 + ADXL362 + the firmware process."""

    def __init__(
        self,
        sim: Simulation,
        node_id: int,
        location: str,
        xbee_net: XBeeNetworkEmulator,
        *,
        interpreter: str | None = None,
        config: Mapping[str, Any] | None = None,
        workdir: str | os.PathLike[str] | None = None,
        vn100_options: Mapping[str, Any] | None = None,
        battery_mv: int = 3900,
        entry: str | os.PathLike[str] | None = None,
        devices_process: bool = True,
    ) -> None:
        if node_id not in xbee_net.radios:
            raise ValueError("node %r has no radio in the XBee network" % (node_id,))
        self.sim = sim
        self.node_id = int(node_id)
        self.location = location
        self.xbee_net = xbee_net
        self.config: dict[str, Any] = dict(node_id=self.node_id, location=location)
        self.config.update(config or {})
        self.battery_mv = battery_mv
        self._workdir_given = workdir is not None
        self.workdir = Path(workdir) if workdir else None
        self._vn100_options = dict(vn100_options or {})
        #: the script the interpreter runs (tests run their own harness on the same HAL)
        self.entry = str(entry) if entry else str(FIRMWARE / "main.py")
        if interpreter is None:
            interpreter = find_micropython() or sys.executable
        self.interpreter = str(interpreter)
        self.interpreter_name = (
            "micropython" if "micropython" in Path(self.interpreter).name else "cpython"
        )
        #: run this node's VN-100 and ADXL362 emulators in a child process of their own
        #: (same person, same world clock), so several nodes' emulators use several cores
        #: instead of sharing one interpreter lock (default); ``vn100``/``adxl362`` are
        #: then None.  False: in this process, reachable as ``vn100``/``adxl362``
        self.devices_process = bool(devices_process)
        self.devices: subprocess.Popen[bytes] | None = None
        self.vn100: Vn100Emulator | None = None
        self.adxl362: Adxl362Emulator | None = None
        self.process: subprocess.Popen[bytes] | None = None
        self._tail: str | None = None

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> FirmwareNode:
        """Start the node; interrupted or failed part-way (a SIGTERM while the device
        process boots), it stops what it made, its folder too, before passing it on."""
        try:
            return self._start()
        except BaseException:
            self.stop()
            raise

    def _start(self):
        if self.workdir is None:
            self.workdir = Path(tempfile.mkdtemp(prefix="actimap-node%d-" % self.node_id))
        self.workdir.mkdir(parents=True, exist_ok=True)
        options = dict(power_socket=True, powered=False, node_seed=self.node_id)
        options.update(self._vn100_options)
        wall0, world0, speed = self.sim.clock.mapping()
        if self.devices_process:
            endpoints = self._start_device_process(options, (wall0, world0, speed))
        else:
            self.vn100 = _tolerate_lag(
                Vn100Emulator(self.sim, self.location, **options), speed
            ).start()
            self.adxl362 = Adxl362Emulator(self.sim, self.location, seed=self.node_id).start()
            endpoints = {
                "vn100_uart": self.vn100.endpoint,
                "vn100_power": self.vn100.power_socket,
                "adxl362_spi": self.adxl362.endpoint,
            }
        wiring = dict(endpoints)
        wiring.update(
            {
                "xbee_uart": self.xbee_net.radios[self.node_id].endpoint,
                "xbee_sleep": self.xbee_net.sleep_socket(self.node_id),
                "battery_mv": self.battery_mv,
                "clock": {
                    "wall0_us": int(round(wall0 * 1e6)),
                    "world0_us": int(round(world0 * 1e6)),
                    "speed_milli": int(round(speed * 1000)),
                },
            }
        )
        (self.workdir / "wiring.json").write_text(json.dumps(wiring, indent=1))
        (self.workdir / "node_config.json").write_text(json.dumps(self.config, indent=1))
        env = dict(os.environ)
        env["ACTIMAP_WIRING"] = str(self.workdir / "wiring.json")
        lib = [str(FIRMWARE / "lib"), str(PACKAGE_DIR)]
        if self.interpreter_name == "micropython":
            env["MICROPYPATH"] = ":".join([".frozen"] + lib)
        else:
            shim = self.workdir / "shim"
            shim.mkdir(exist_ok=True)
            (shim / "micropython.py").write_text(_SHIM)
            env["PYTHONPATH"] = ":".join([str(shim)] + lib)
            env["PYTHONDONTWRITEBYTECODE"] = "1"
        self._stdout = open(self.workdir / "stdout.txt", "wb")
        self._stderr = open(self.workdir / "stderr.txt", "wb")
        self.process = subprocess.Popen(
            [self.interpreter, self.entry],
            cwd=str(self.workdir),
            env=env,
            stdout=self._stdout,
            stderr=self._stderr,
        )
        return self

    def _start_device_process(self, vn100_options, mapping):
        spec = self.workdir / "devices.pickle"
        ready = self.workdir / "devices.json"
        with open(spec, "wb") as f:
            _dump_for_child(
                {
                    "person": self.sim.person,
                    "location": self.location,
                    "node_id": self.node_id,
                    "mapping": mapping,
                    "vn100_options": vn100_options,
                    "ready": str(ready),
                },
                f,
            )
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            [str(PACKAGE_DIR.parent)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
        )
        self._devices_log = open(self.workdir / "devices.log", "wb")
        self.devices = subprocess.Popen(
            [sys.executable, "-m", "actimap.tools.emulators.node", "--devices", str(spec)],
            cwd=str(self.workdir),
            env=env,
            stdin=subprocess.PIPE,
            stdout=self._devices_log,
            stderr=subprocess.STDOUT,
        )
        deadline = time.monotonic() + 60.0
        while not ready.exists():
            if self.devices.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(
                    "node %d device emulators did not start: %s"
                    % (self.node_id, (self.workdir / "devices.log").read_text()[-2000:])
                )
            time.sleep(0.02)
        return json.loads(ready.read_text())

    def vn100_counters(self) -> dict[str, Any]:
        """The VN-100 emulator's counters plus ``t``, the world time they were read.

        In process mode they come from the child, which publishes them every 20 ms.
        """
        if self.vn100 is not None:
            return dict(self.vn100.counters, t=self.sim.clock.now())
        path = self.workdir / "counters.json" if self.workdir else None
        if path is None or not path.exists():
            return {}
        try:
            data = json.loads(path.read_text())
            return dict(data["vn100"], t=data["t"])
        except (ValueError, KeyError, OSError):
            return {}

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    @property
    def returncode(self) -> int | None:
        return None if self.process is None else self.process.poll()

    @property
    def stderr_tail(self) -> str:
        """The last lines the firmware wrote (its traceback if it died).

        MicroPython's unix port prints an uncaught exception on stdout, CPython on stderr,
        so both files are read (stderr first).
        """
        if self._tail is not None:
            return self._tail
        if self.workdir is None:
            return ""
        lines: list[str] = []
        for name in ("stderr.txt", "stdout.txt"):
            path = self.workdir / name
            if path.exists():
                lines += path.read_text(errors="replace").splitlines()
        return "\n".join(lines[-20:])

    def stop(self) -> None:
        """Stop the firmware and the emulators, and remove the node's folder if it made it."""
        if self.process is not None:
            if self.process.poll() is None:
                self.process.terminate()
                try:
                    self.process.wait(timeout=3)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait(timeout=3)
            self._stdout.close()
            self._stderr.close()
            self._tail = self.stderr_tail
        for emulator in (self.vn100, self.adxl362):
            if emulator is not None:
                emulator.stop()
        self.vn100 = self.adxl362 = None
        if self.devices is not None:
            try:
                stdin = self.devices.stdin
                assert stdin is not None, "the device process is started with stdin=PIPE"
                stdin.close()  # the child stops when its stdin closes
                self.devices.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.devices.kill()
                self.devices.wait(timeout=5)
            self._devices_log.close()
            self.devices = None
        if not self._workdir_given and self.workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> FirmwareNode:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class CoordinatorTap:
    """The host end of the rig for tests and benchmarks: reads the coordinator's pty.

    Every chunk goes to a real ``host.drivers.xbee.XBeeCoordinator`` (``records``:
    ImuSample / NodeStatus, as the agent gets them) and, decoded again with
    ``protocol.motion``, to ``payloads``: (world t, MotionBatch | AccelBatch | NodeStatus)
    with every field of the wire format (counters included).
    """

    def __init__(self, sim: Simulation, xbee_net: XBeeNetworkEmulator) -> None:
        import serial

        from actimap.host.drivers.xbee import XBeeCoordinator
        from actimap.protocol import xbee as codec

        self.sim = sim
        self.port = serial.serial_for_url(xbee_net.endpoint, 115200, timeout=0.02)
        self.coordinator = XBeeCoordinator(xbee_net.endpoint, clock=sim.now)
        self._reader = codec.FrameReader(escaped=True)
        self.records: list[ImuSample | NodeStatus] = []
        self.payloads: list[tuple[float, Any]] = []
        self.bad_payloads = 0

    def poll(self) -> int:
        """Read what the coordinator sent (waiting up to 20 ms of wall time for a first
        byte, then taking everything there is), so arrival times are the moment of arrival,
        not the end of a read timeout."""
        from actimap.protocol import motion
        from actimap.protocol import xbee as codec

        data = self.port.read(1)
        if not data:
            return 0
        data += self.port.read(self.port.in_waiting)
        t = self.sim.now()
        self.records += self.coordinator.feed(data, t)
        for frame_data in self._reader.feed(data):
            frame = codec.decode(frame_data)
            if frame.frame_type != codec.RX16:
                continue
            try:
                self.payloads.append((t, motion.decode(frame.data)))
            except motion.MotionPayloadError:
                self.bad_payloads += 1
        return len(data)

    def run_until(self, world_t: float, node: FirmwareNode | None = None) -> None:
        """Read until world time ``world_t`` (or until ``node`` dies)."""
        while self.sim.now() < world_t and (node is None or node.alive):
            self.poll()

    def _of(self, kinds, node_id):
        return [
            (t, p)
            for t, p in self.payloads
            if isinstance(p, kinds) and (node_id is None or p.node_id == node_id)
        ]

    def batches(self, node_id: int | None = None) -> list[tuple[float, Any]]:
        """(world t, MotionBatch): the VN-100 samples."""
        from actimap.protocol import motion

        return self._of(motion.MotionBatch, node_id)

    def accel_batches(self, node_id: int | None = None) -> list[tuple[float, Any]]:
        """(world t, AccelBatch): the ADXL362 FIFO's samples sent around wakes."""
        from actimap.protocol import motion

        return self._of(motion.AccelBatch, node_id)

    def data_batches(self, node_id: int | None = None) -> list[tuple[float, Any]]:
        """Both kinds in arrival order (they share one sequence counter per node)."""
        from actimap.protocol import motion

        return self._of((motion.MotionBatch, motion.AccelBatch), node_id)

    def statuses(self, node_id: int | None = None) -> list[tuple[float, Any]]:
        """(world t, NodeStatus): the node's status messages."""
        from actimap.protocol import motion

        return self._of(motion.NodeStatus, node_id)

    def close(self) -> None:
        self.port.close()


def _serve_devices(spec_path):
    """Child process: one node's VN-100 and ADXL362 emulators until stdin closes."""
    from actimap.tools.emulators.clock import SimClock

    # a SIGTERM to the whole process group (a supervisor, a shell) reaches this child too:
    # stop as when stdin closes, so the emulators' socket folders go with it
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    with open(spec_path, "rb") as f:
        spec = pickle.load(f)
    world = _DeviceWorld(SimClock.from_mapping(*spec["mapping"]), spec["person"])
    made = []
    try:
        return _serve_devices_until_stdin_closes(world, spec, made)
    except KeyboardInterrupt:
        return 0
    finally:
        world.clock.stop()
        for emulator in made:
            emulator.stop()


def _stop_on_sigterm(signum, frame):
    raise KeyboardInterrupt


def _serve_devices_until_stdin_closes(world, spec, made):
    """Start the VN-100 and the ADXL362 (each into ``made`` as soon as it exists, so the
    caller stops what was made however this ends) and serve until stdin closes."""
    vn = _tolerate_lag(
        Vn100Emulator(world, spec["location"], **spec["vn100_options"]), world.clock.speed
    )
    made.append(vn)
    vn.start()
    adxl = Adxl362Emulator(world, spec["location"], seed=spec["node_id"])
    made.append(adxl)
    adxl.start()
    ready = Path(spec["ready"])
    tmp = ready.with_suffix(".tmp")
    tmp.write_text(
        json.dumps(
            {
                "vn100_uart": vn.endpoint,
                "vn100_power": vn.power_socket,
                "adxl362_spi": adxl.endpoint,
            }
        )
    )
    os.replace(tmp, ready)
    counters = ready.with_name("counters.json")

    def publish():
        while not world.clock.stopped:
            tmp = counters.with_suffix(".tmp")
            tmp.write_text(
                json.dumps(
                    {
                        "t": world.clock.now(),
                        "vn100": vn.counters,
                        "adxl362": {"transactions": adxl.transactions},
                    }
                )
            )
            os.replace(tmp, counters)
            world.clock.sleep(world.clock.speed * 0.02)  # every 20 ms of wall time

    threading.Thread(target=publish, daemon=True).start()
    sys.stdin.buffer.read()
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--devices":
        sys.exit(_serve_devices(sys.argv[2]))
    sys.exit("usage: python -m tools.emulators.node --devices SPEC")
