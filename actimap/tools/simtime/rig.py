"""The emulated rig in simulated time: `actimap run`'s default (DESIGN §5.1).

The same devices as the live rig (:class:`actimap.tools.emulators.rig.RigDevices`: the XBee
network, the URG-04LX, the Create, the camera, three sensor nodes) on one
:class:`~actimap.tools.simtime.kernel.Kernel` in this process: every emulator loop, the node
firmware on the simulation board, every host driver and the agent are kernel processes;
every cable a :class:`~actimap.tools.simtime.line.SimLine`.  World time jumps from event to
event, so the run takes as long as its computation and its outcome is a function of
(world, seed, faults, actimap version) alone.

``--speed X`` paces world time to X× wall time for watching (:meth:`SimulatedRig.pace`);
the events, and so the outputs, are the same.
"""

from __future__ import annotations

import time
from typing import Callable

from actimap.host.config import RobotConfig
from actimap.tools.emulators.rig import RigDevices, RigView
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World
from actimap.tools.simtime import install
from actimap.tools.simtime.kernel import ORDER, Kernel, SimRuntime

#: World seconds between two pacing checks when ``--speed`` is given.
PACE_PERIOD_S = 0.05


class SimulatedRig(RigView):
    """Every device of the robot and the wearer on one kernel; see the module docstring."""

    def __init__(self, world: World | None = None, seed: int = 0, loss: float = 0.0,
                 node_config: dict | None = None, log: Callable[[str], None] | None = None
                 ) -> None:
        install()
        self.world = world if world is not None else World.default()
        self.seed = int(seed)
        self.loss = float(loss)
        self.kernel = Kernel()
        self.sim = Simulation(self.world, seed=self.seed, kernel=self.kernel)
        self.devices = RigDevices(self.sim, self.seed, self.loss, node_config)
        #: the host's drivers, the agent and its writer: world time, kernel processes
        self.runtime = SimRuntime(self.kernel, ORDER["driver"])
        self._log = log or (lambda line: None)
        self._started = False

    @property
    def clock(self) -> Callable[[], float]:
        return self.sim.clock.now

    def start(self) -> "SimulatedRig":
        self.devices.start()
        self._started = True
        self._log(f"emulated rig (simulated time): {self.world.source or 'default world'}, "
                  f"seed {self.seed}" + (f", radio loss {self.loss:.0%}" if self.loss else ""))
        return self

    @property
    def config(self) -> RobotConfig:
        if not self._started:
            raise RuntimeError("the simulated rig has not started")
        return self.robot_config(self.devices.endpoints(), f"emulated-{self.seed}")

    def status(self) -> dict:
        return {"rig": dict(self.devices.status(), simulated=True,
                            events=self.kernel.events_run, switches=self.kernel.switches)}

    def pace(self, speed: float) -> None:
        """Hold world time to ``speed``× wall time from now (watching only: the events and
        their order do not depend on it)."""
        kernel = self.kernel
        wall0, world0 = time.monotonic(), kernel.now

        def check() -> None:
            ahead_s = (kernel.now - world0) / speed - (time.monotonic() - wall0)
            if ahead_s > 0:
                time.sleep(ahead_s)
            kernel.call_later(PACE_PERIOD_S, check, ORDER["world"])

        kernel.call_later(PACE_PERIOD_S, check, ORDER["world"])

    def stop(self) -> None:
        """End every process (the agent has finished by now) and the emulators."""
        self.sim.clock.stop()
        self.kernel.close()
        self.devices.stop()
