"""Zero allocation of the node's steady-state loop, and the compiled .mpy firmware.

The harness runs the real firmware objects (``node.Node`` on the unix HAL, wired to the
VN-100, ADXL362 and XBee emulators) under ``micropython.heap_lock()`` for >= 1,000 samples:
the VN-100 line -> sample -> batch -> TX16 frame -> UART path, TX status handling and the
periodic heartbeat.  A control run, in which each sample also makes one float, must fail
with MemoryError, so the check is live.  The FIFO path of a wake (ADXL362 FIFO reads over
SPI, resampling onto the sample grid, kind-4 batches, the wait for the VN-100's first
sample) runs under the same lock.
"""

import shutil
import subprocess
from pathlib import Path

import pytest

from tests.mpy import PACKAGE_DIR, micropython_binary
from tests.scripted_person import scripted_simulation
from actimap.tools.emulators.node import CoordinatorTap, FirmwareNode
from actimap.tools.emulators.xbee import XBeeNetworkEmulator

FIRMWARE = PACKAGE_DIR / "firmware"

HARNESS = """
import micropython, sys
import hal, node
board = hal.Board()
n = node.Node(board, node.load_config())
n.start()
for _ in range(100):
    n.step()
if %(control)r:
    add = n._add_sample
    def leaky(now):
        n.leak = now * 0.5          # one float per sample
        add(now)
    n._add_sample = leaky
start = n.samples
beats = n.status.seq
micropython.heap_lock()
try:
    while n.samples - start < %(samples)d:
        n.step()
finally:
    micropython.heap_unlock()
print("samples", n.samples - start, "batches", n.batches, "state", n.state,
      "statuses", n.status.seq - beats, "tx_ok", n.radio.tx_ok)
"""


WAKE_HARNESS = """
import micropython
import hal, node
board = hal.Board()
n = node.Node(board, node.load_config())
n.start()
for _ in range(40):
    n.step()
n.vn.power(False)               # as asleep: VN-100 off, the ADXL362 FIFO keeps filling
board.sleep_ms(2000)
n.wake_t = board.ticks_ms()
n.state = node.WAKING
n.vn.power(True)                # boots in ~1 s; its first sample ends the FIFO stream
t = -1                          # bound before the lock: a new global would allocate
micropython.heap_lock()
try:
    n._fifo_begin()
    t = n._listen(3000)
    if t >= 0:
        n._fifo_end(t)
finally:
    micropython.heap_unlock()
n.radio.flush(500)              # every frame acknowledged: at the coordinator
print("accel", n.accel_samples, "batches", n.accel_batches, "vn_ms", t - n.wake_t,
      "sets", n.sets_read)
"""


def _run_harness(tmp_path, control, samples=1000, harness=HARNESS):
    sim = scripted_simulation(speed=40.0, moving=[(0.0, 1e6)])
    net = XBeeNetworkEmulator(sim, nodes=[1], sleep_sockets=True).start()
    tap = CoordinatorTap(sim, net)
    script = tmp_path / "harness.py"
    script.write_text(harness % {"control": control, "samples": samples})
    node = FirmwareNode(sim, 1, "waist", net, entry=script, workdir=tmp_path / "work",
                        config={"heartbeat_s": 5, "inactivity_s": 600})
    try:
        node.start()
        while node.alive:
            tap.poll()
        node.process.wait(timeout=10)
        while tap.poll():               # what the coordinator got before the node ended
            pass
        out = (node.workdir / "stdout.txt").read_text()
        return node.returncode, out + node.stderr_tail, tap
    finally:
        node.stop()
        tap.close()
        net.stop()
        sim.stop()


def test_steady_state_loop_allocates_nothing_for_1000_samples(tmp_path):
    code, out, tap = _run_harness(tmp_path, control=False)
    assert code == 0, out
    words = out.split()
    assert int(words[words.index("samples") + 1]) >= 1000
    assert int(words[words.index("state") + 1]) == 0          # stayed ACTIVE
    assert int(words[words.index("statuses") + 1]) >= 5        # heartbeats sent under the lock
    # the frames went out: the host decoded them
    assert sum(b.count for _, b in tap.batches(1)) >= 1000


def test_wake_fifo_path_allocates_nothing(tmp_path):
    code, out, tap = _run_harness(tmp_path, control=False, harness=WAKE_HARNESS)
    assert code == 0, out
    words = out.split()
    value = {k: int(words[words.index(k) + 1]) for k in ("accel", "batches", "vn_ms", "sets")}
    # 1 s before the wake and the VN-100's ~1 s boot, at 20 Hz, from 100 Hz FIFO sets
    assert value["vn_ms"] >= 800 and value["accel"] >= 35, value
    assert value["sets"] >= 5 * value["accel"] and value["batches"] >= 4, value
    assert sum(b.count for _, b in tap.accel_batches(1)) == value["accel"]


def test_control_a_float_per_sample_fails_under_heap_lock(tmp_path):
    code, out, _ = _run_harness(tmp_path, control=True, samples=50)
    assert code != 0
    assert "MemoryError" in out or "memory allocation failed" in out


def _firmware_sources():
    return sorted(p for p in FIRMWARE.rglob("*.py"))


def test_mpy_cross_compiles_every_firmware_file_and_the_mpy_set_imports(tmp_path):
    beside = Path(micropython_binary()).with_name("mpy-cross")
    mpy_cross = str(beside) if beside.exists() else shutil.which("mpy-cross")
    lib = tmp_path / "lib"
    (lib / "protocol").mkdir(parents=True)
    sources = _firmware_sources()
    assert {p.name for p in sources} >= {"boot.py", "main.py", "node.py", "hal.py",
                                         "board_unix.py", "board_rp2.py", "vn100_drv.py",
                                         "adxl362_drv.py", "xbee_drv.py"}
    for src in sources + sorted((PACKAGE_DIR / "protocol").glob("*.py")):
        if src.parent.name == "protocol":
            out = lib / "protocol" / (src.stem + ".mpy")
        elif src.parent == FIRMWARE:
            out = tmp_path / (src.stem + ".mpy")
        else:
            out = lib / (src.stem + ".mpy")
        done = subprocess.run([mpy_cross, "-o", str(out), str(src)], capture_output=True,
                              text=True)
        assert done.returncode == 0, "%s: %s" % (src, done.stderr)
        assert out.stat().st_size > 0
    # only .mpy files in the folders; import every module but the RP2040 board (needs a Pico)
    script = ("import sys\nsys.path[:0] = [%r]\n"
              "import protocol.xbee, protocol.vn100, protocol.motion\n"
              "import hal, board_unix, node, vn100_drv, adxl362_drv, xbee_drv\n"
              "assert node.__file__.endswith('.mpy'), node.__file__\n"
              "assert hal.Board is board_unix.Board\n"
              "print('ok', node.__file__)\n") % str(lib)
    done = subprocess.run([micropython_binary(), "-c", script], capture_output=True,
                          text=True, env={"MICROPYPATH": ".frozen:" + str(lib)},
                          cwd=str(tmp_path), timeout=30)
    assert done.returncode == 0 and done.stdout.startswith("ok"), done.stdout + done.stderr
    # board_rp2 imports `machine`; the unix port's machine lacks UART, so it fails there
    done = subprocess.run([micropython_binary(), "-c", "import board_rp2; board_rp2.Board()"],
                          capture_output=True, text=True,
                          env={"MICROPYPATH": ".frozen:" + str(lib)}, timeout=30)
    assert done.returncode != 0 and "UART" in done.stdout + done.stderr


@pytest.mark.parametrize("name", ["boot.py", "main.py"])
def test_device_layout_files_exist(name):
    assert (FIRMWARE / name).exists()
