"""``actimap bench sim``: world seconds per wall second of the emulated rig in simulated
time (the default world, seed 0), and where the CPU goes.

The speed figures come from a run as ``actimap run`` makes it; the shares from a second,
instrumented run of the same world and seed (the same events, so the same work): each
kernel process's own thread CPU time (``SimProcess.cpu_s``) and the pipeline's stage
timers.  Timing every process switch costs two thread-clock reads, a system call each
(about 2.6 us on the two-core VM, so over a second for the default run's ~300 000
switches), which is why the instrumented run is not the one timed.  The components:
emulators (the device loops), the node firmware, the host drivers (their reader loops;
the camera's includes JPEG decoding), the agent (its loop, net of the pipeline stages,
listed on their own) and the output writer; "kernel" is what is left of the calling
thread's time (event callbacks, line deliveries, switching), since every process runs in
that thread.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from typing import Any

from actimap.tools.bench import Figure

#: process name → component (anything else is listed under its own name)
GROUPS = {
    "urg-emulator": "emulators",
    "create-emulator": "emulators",
    "camera-emulator": "emulators",
    "xbee air": "emulators",
    "create-driver": "drivers",
    "scip-driver": "drivers",
    "xbee coordinator": "drivers",
    "camera": "drivers",
    "agent": "agent",
    "output-writer": "writer",
}


def _group(name: str) -> str:
    if name.startswith(("vn100-", "xbee ")):
        return "emulators"
    if name.endswith("firmware"):
        return "firmware"
    return GROUPS.get(name, name)


def _measured(captured: dict):
    """The rig hook: keep the rig, and have its kernel time each process's CPU."""

    def hook(rig) -> None:
        rig.kernel.measure = True
        captured["rig"] = rig

    return hook


def _simulate(quick: bool, on_rig=None) -> tuple[dict, float, float]:
    """One run of the default world, seed 0: (summary, wall s, this thread's CPU s)."""
    from actimap.host.commands import run as run_command
    from actimap.tools.emulators.world import World

    with tempfile.TemporaryDirectory(prefix="actimap-bench-sim-") as out:
        parser = argparse.ArgumentParser()
        run_command.add_arguments(parser)
        argv = ["--out", out, "--quiet", "--no-advertise", "--seed", "0"]
        if quick:
            argv += ["--duration", "30"]
        args = parser.parse_args(argv)
        wall0, cpu0 = time.perf_counter(), time.thread_time()
        summary = run_command.simulate(args, World.default(), lambda line: None, on_rig=on_rig)
        return summary, time.perf_counter() - wall0, time.thread_time() - cpu0


def measure(quick: bool = False) -> list[Figure]:
    timed: dict[str, Any] = {}
    summary, wall_s, _ = _simulate(quick, on_rig=lambda rig: timed.setdefault("rig", rig))
    kernel = timed["rig"].kernel
    world_s = summary["world_s"]
    figures = [
        Figure(
            "simulated world s per wall s (default world)",
            world_s / wall_s,
            "x",
            f"{world_s:.0f} world s in {wall_s:.1f} wall s",
        ),
        Figure("wall seconds for the run", wall_s, "s"),
        Figure("kernel events per wall s", kernel.events_run / wall_s, "/s"),
        Figure("process switches per wall s", kernel.switches / wall_s, "/s"),
    ]
    captured: dict[str, Any] = {}
    summary, _, kernel_cpu_s = _simulate(quick, on_rig=_measured(captured))
    rig = captured["rig"]
    by_group: dict[str, float] = {}
    for name, cpu in rig.kernel.cpu_by_process().items():
        by_group[_group(name)] = by_group.get(_group(name), 0.0) + cpu
    stages = summary["stage_cpu_s"]
    by_group["agent"] = by_group.get("agent", 0.0) - sum(stages.values())
    by_group.update({f"pipeline {k}": v for k, v in stages.items()})
    by_group["kernel"] = kernel_cpu_s - sum(rig.kernel.cpu_by_process().values())
    total = sum(by_group.values())
    for name, cpu in sorted(by_group.items(), key=lambda kv: -kv[1]):
        figures.append(
            Figure(f"share: {name}", 100.0 * cpu / total if total else 0.0, "%", f"{cpu:.2f} CPU s")
        )
    return figures
