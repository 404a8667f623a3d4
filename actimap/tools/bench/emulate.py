"""``actimap bench emulate``: how much world time the full emulated rig produces per wall second.

The rig is ``actimap emulate rig`` itself (three VN-100s, three ADXL362s, the XBee network,
the URG-04LX, the Create, the camera, on the paper's apartment), started as its own
process the way a robot's devices are separate from the agent reading them.  This process
is that agent: a consumer on every endpoint the rig prints,

- camera: an HTTP client reading the MJPEG stream (frames counted, not decoded), first
  with the rig's own camera (the agent's: 320x240 at 5 Hz), then with the standalone
  camera's 640x480 at 15 Hz (``--camera``), each figure naming which;
- hokuyo: the SCIP driver streaming ``MD`` scans;
- create: the Create driver reading the 15 ms sensor stream;
- vn100 x3: a serial reader counting async output sentences (the factory 40 Hz);
- xbee: each node radio sent a 40-byte packet every 100 ms of world time (what a sensor
  node's batches look like on the air, in transparent mode), the coordinator's API frames
  counted.  The ADXL362s only answer SPI transfers, so they produce nothing unasked.

Each stream's output is counted over a window of wall time and converted to the world
time it covers (frames x frame period).  The rig's figure at a requested speed is the
*slowest* stream's: world seconds per wall second it actually delivered.  Asked to run
faster than it can, a stream falls behind and drops (as the real devices would), so
"maximum speed" is the best figure over a ladder of requested speeds (goal >= 10x), climbed
until the slowest stream delivers less than ``BEHIND`` of what was asked.  Each figure also
gives the rig's CPU time per wall second (its processes, not this one): above 1 it is using
more than one core.
"""

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

import serial

from actimap.tools.bench import Figure, Stopwatch

XBEE_PACKET = bytes(range(40))
XBEE_PERIOD_S = 0.1
#: Requested speeds, climbed until the rig clearly falls behind (it only gets worse above).
SPEEDS = (5.0, 10.0, 20.0, 40.0, 80.0)
BEHIND = 0.75
READY_TIMEOUT_S = 120.0
SERIAL_READ_WALL_S = 0.02


class _Stream:
    """One device stream: a consumer counting outputs of ``period_s`` world seconds."""

    def __init__(self, name, period_s, count, stop=None) -> None:
        self.name = name
        self.period_s = period_s
        self._count = count
        self._stop = stop or (lambda: None)

    @property
    def count(self):
        return self._count()

    def stop(self) -> None:
        self._stop()


def _reader(name, period_s, read, marker):
    """A thread calling ``read()`` for bytes and counting ``marker`` occurrences."""
    counted = [0]
    running = threading.Event()
    running.set()

    def loop() -> None:
        tail = b""
        while running.is_set():
            data = read()
            if data:
                chunk = tail + data
                counted[0] += chunk.count(marker) - tail.count(marker)
                tail = chunk[-(len(marker) - 1) :] if len(marker) > 1 else b""

    thread = threading.Thread(target=loop, name=f"bench-{name}", daemon=True)
    thread.start()
    return _Stream(name, period_s, lambda: counted[0], lambda: (running.clear(), thread.join(2.0)))


def _camera(endpoint, rate_hz):
    host, port = endpoint.rsplit(":", 1)
    conn = socket.create_connection((host, int(port)), timeout=1.0)
    conn.sendall(b"GET /stream.mjpg HTTP/1.0\r\nHost: bench\r\n\r\n")

    def read():
        try:
            return conn.recv(65536)
        except socket.timeout:
            return b""
        except OSError:
            time.sleep(0.05)
            return b""

    stream = _reader("camera", 1.0 / rate_hz, read, b"--actimapframe")
    stop = stream.stop
    stream.stop = lambda: (conn.close(), stop())
    return stream


def _serial(name, path, baud, period_s, marker):
    """Counting needs no low latency: read what has arrived every ``SERIAL_READ_WALL_S``,
    not on every sentence (a 40 Hz sensor at 40x would wake the reader 1600 times a
    second, and this process shares the machine with the rig it measures)."""
    port = serial.Serial(path, baud, timeout=0)

    def read():
        time.sleep(SERIAL_READ_WALL_S)
        return port.read(port.in_waiting)

    stream = _reader(name, period_s, read, marker)
    stop = stream.stop
    stream.stop = lambda: (stop(), port.close())
    return stream


def _xbee_senders(clock, paths):
    """Node-side writers: one packet per node every XBEE_PERIOD_S world seconds."""
    running = threading.Event()
    running.set()
    ports = [serial.Serial(path, 9600, timeout=0) for path in paths]

    def loop() -> None:
        next_t = clock.now()
        while running.is_set():
            if not clock.sleep_until(next_t):
                return
            for port in ports:
                port.write(XBEE_PACKET)
                port.reset_input_buffer()
            next_t = max(next_t + XBEE_PERIOD_S, clock.now() - XBEE_PERIOD_S)

    thread = threading.Thread(target=loop, name="bench-xbee-nodes", daemon=True)
    thread.start()

    def stop() -> None:
        running.clear()
        thread.join(2.0)
        for port in ports:
            port.close()

    return stop


def _consumers(clock, endpoints, camera_rate_hz):
    """A consumer on every stream of the rig's ``endpoints`` ({ready label: endpoint})."""
    from actimap.host.drivers.create import CreateDriver
    from actimap.host.drivers.scip import ScipDriver
    from actimap.tools.emulators.cli import NODES
    from actimap.tools.emulators.vn100 import FACTORY

    streams = [_camera(endpoints["camera"], camera_rate_hz)]
    for location in NODES.values():
        label = f"vn100 {location}"
        streams.append(_serial(label, endpoints[label], 115200, 1.0 / FACTORY[7], b"\n"))
    driver = ScipDriver(endpoints["hokuyo"], clock=clock.now).open().start()
    streams.append(_Stream("hokuyo", 0.1, lambda d=driver: d.scans, driver.close))
    base = CreateDriver(endpoints["create"], clock=clock.now).open().start()
    streams.append(_Stream("create", 0.015, lambda d=base: d.frames, base.close))
    stop_senders = _xbee_senders(clock, [endpoints[f"xbee node {n}"] for n in NODES])
    coordinator = _serial("xbee", endpoints["xbee"], 115200, XBEE_PERIOD_S / len(NODES), b"\x7e")
    stop = coordinator.stop
    coordinator.stop = lambda: (stop_senders(), stop())
    streams.append(coordinator)
    return streams


def _rig_labels():
    """The ready lines ``actimap emulate rig`` prints, by label."""
    from actimap.tools.emulators.cli import NODES

    where = list(NODES.values())
    return (
        [f"vn100 {w}" for w in where]
        + [f"adxl362 {w}" for w in where]
        + ["xbee"]
        + [f"xbee node {n}" for n in NODES]
        + ["hokuyo", "create", "camera"]
    )


def _tree_cpu_s(pid):
    """CPU seconds (user + system) of process ``pid`` and its live descendants (Linux)."""
    tick = os.sysconf("SC_CLK_TCK")
    stats = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            stats[int(entry)] = (int(fields[1]), int(fields[11]) + int(fields[12]))
    tree, total = {pid}, 0
    for _ in range(len(stats)):
        grown = {p for p, (ppid, _) in stats.items() if ppid in tree} - tree
        if not grown:
            break
        tree |= grown
    for p in tree:
        total += stats.get(p, (0, 0))[1]
    return total / tick


class _Rig:
    """``actimap emulate rig`` as a child process, its endpoints read from its ready lines."""

    def __init__(self, speed, camera, seed) -> None:
        from actimap.tools.emulators.process import repo_env

        self.folder = tempfile.mkdtemp(prefix="actimap-bench-rig-")
        command = [
            sys.executable,
            "-m",
            "actimap.host.cli",
            "emulate",
            "rig",
            "--speed",
            repr(speed),
            "--seed",
            str(seed),
            "--link",
            self.folder,
        ]
        if camera:
            command += ["--camera", camera]
        self._log = open(os.path.join(self.folder, "stderr.txt"), "w+")
        self.proc = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=self._log, text=True, env=repo_env()
        )
        self.endpoints: dict[str, str] = {}
        watchdog = threading.Timer(READY_TIMEOUT_S, self.proc.kill)
        watchdog.start()
        assert self.proc.stdout is not None  # stdout=PIPE
        try:
            wanted = set(_rig_labels())
            while not wanted <= set(self.endpoints):
                line = self.proc.stdout.readline()
                if not line:
                    self._log.seek(0)
                    raise RuntimeError(
                        f"actimap emulate rig ended before it was ready: {self._log.read()[-2000:]}"
                    )
                label, _, endpoint = line.rstrip("\n").partition(" ready: ")
                self.endpoints[label] = endpoint
        except BaseException:
            self.close()
            raise
        finally:
            watchdog.cancel()

    def cpu_s(self):
        return _tree_cpu_s(self.proc.pid)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        assert self.proc.stdout is not None
        self.proc.stdout.close()
        self._log.close()
        shutil.rmtree(self.folder, ignore_errors=True)


def camera_mode(camera: str | None) -> tuple[dict[str, Any], str]:
    """(CameraEmulator keywords, label) of the rig's camera for ``--camera camera``."""
    from actimap.tools.emulators.cli import camera_options

    options = camera_options(argparse.Namespace(device="rig", camera=camera))
    return options, f"camera {options['width']}x{options['height']} @ {options['rate_hz']:g} Hz"


def run_rig(
    speed: float, window_s: float, warmup_s: float = 1.0, seed: int = 0, camera: str | None = None
) -> tuple[dict[str, float], str, float]:
    """At ``speed``: ({stream: world s per wall s delivered}, the camera's label, the rig's
    CPU seconds per wall second).  ``camera``: ``"WxH@HZ"``, or None for the rig's own
    camera (the one ``actimap run``'s emulated rig has)."""
    from actimap.tools.emulators.clock import SimClock

    options, label = camera_mode(camera)
    rig = _Rig(speed, camera, seed)
    streams = []
    try:
        streams = _consumers(SimClock(speed=speed), rig.endpoints, options["rate_hz"])
        time.sleep(warmup_s)
        before = {s.name: s.count for s in streams}
        cpu_before = rig.cpu_s()
        with Stopwatch() as watch:
            time.sleep(window_s)
        after = {s.name: s.count for s in streams}
        cpu = rig.cpu_s() - cpu_before
    finally:
        for stream in streams:
            stream.stop()
        rig.close()
    delivered = {
        s.name: (after[s.name] - before[s.name]) * s.period_s / watch.seconds for s in streams
    }
    return delivered, label, cpu / watch.seconds


def _ladder(camera, speeds, window_s):
    """Figures of one rig (one camera mode) over ``speeds``, then its best."""
    figures, best, label = [], 0.0, None
    for speed in speeds:
        delivered, label, cpu = run_rig(speed, window_s, camera=camera)
        slowest = min(delivered, key=delivered.get)
        factor = delivered[slowest]
        best = max(best, factor)
        detail = ", ".join(f"{name} {value:.1f}" for name, value in sorted(delivered.items()))
        figures.append(
            Figure(
                f"rig world s per wall s, asked for {speed:g}x",
                factor,
                "x",
                f"{label}; slowest: {slowest}; {detail}; rig CPU {cpu:.2f} s per s",
            )
        )
        if factor < BEHIND * speed:
            break
    figures.append(
        Figure("rig maximum speed (world s per wall s)", best, "x", f"{label}; goal >= 10x")
    )
    return figures


def measure(quick: bool = False) -> list[Figure]:
    """The rig as ``actimap emulate rig`` starts it (its camera is the agent's), then the
    same rig with the camera at its standalone 640x480 @ 15 Hz."""
    speeds = (10.0,) if quick else SPEEDS
    window_s = 2.0 if quick else 5.0
    return _ladder(None, speeds, window_s) + _ladder("640x480@15", speeds, window_s)
