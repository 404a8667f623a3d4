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

``faults`` (a :class:`~actimap.tools.simtime.faults.FaultPlan`, ``--faults FILE``) are
scheduled on the kernel when the rig starts; the status shows what they did: every
cable's bytes dropped and corrupted, the radio's losses, the camera's dropped frames
(and, in the drivers' and the agent's parts, disconnects, node restarts, stalls, drops).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Callable

from actimap.host.config import RobotConfig
from actimap.tools.emulators.rig import RigDevices, RigView
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World
from actimap.tools.simtime import install
from actimap.tools.simtime.faults import FaultPlan
from actimap.tools.simtime.kernel import ORDER, Kernel, SimRuntime
from actimap.tools.simtime.line import SimLine

if TYPE_CHECKING:  # the agent runs the rig; the rig only holds it for its faults
    from actimap.host.agent import Agent

#: World seconds between two pacing checks when ``--speed`` is given.
PACE_PERIOD_S = 0.05


class SimulatedRig(RigView):
    """Every device of the robot and the wearer on one kernel; see the module docstring."""

    def __init__(
        self,
        world: World | None = None,
        seed: int = 0,
        loss: float = 0.0,
        node_config: dict | None = None,
        log: Callable[[str], None] | None = None,
        faults: FaultPlan | None = None,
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
        self.faults = faults
        #: the agent, once it runs (:meth:`attach_agent`): a pipeline stall's target
        self.agent: Agent | None = None
        self._stall_pending_s = 0.0

    @property
    def clock(self) -> Callable[[], float]:
        return self.sim.clock.now

    def start(self) -> "SimulatedRig":
        self.devices.start()
        self._started = True
        if self.faults is not None:
            self.faults.apply(self)
        self._log(
            f"emulated rig (simulated time): {self.world.source or 'default world'}, "
            f"seed {self.seed}"
            + (f", radio loss {self.loss:.0%}" if self.loss else "")
            + (
                f", {len(self.faults.faults)} faults from {self.faults.source}"
                if self.faults is not None
                else ""
            )
        )
        return self

    def attach_agent(self, agent: Agent) -> None:
        """The agent (an :class:`actimap.host.agent.Agent`) now runs; a stall due before it
        existed (a fault at t0 = 0) is handed to it now."""
        self.agent = agent
        self.stall_agent(0.0)

    def stall_agent(self, seconds: float) -> None:
        """Hold the agent's pipeline for ``seconds`` (a fault's ``pipeline_stall``)."""
        self._stall_pending_s += seconds
        if self.agent is not None and self._stall_pending_s:
            self.agent.stall(self._stall_pending_s)
            self._stall_pending_s = 0.0

    def lines(self) -> dict[str, list[SimLine]]:
        """The rig's cables by the names fault files give them (docs/faults.md): the
        coordinator's USB serial, the laser's, the base's, the camera's network link, and
        every node's VN-100 and XBee UARTs."""
        d: Any = self.devices  # in simulated time every link of it is a simulated line
        return {
            "xbee": [d.network.coordinator.link.line],
            "hokuyo": [d.laser.end.link.line],
            "create": [d.base.link.line],
            "camera": [d.camera.link.line],
            "vn100": [node.vn100.link.line for node in d.nodes],
            "node_xbee": [d.network.radios[node.node_id].link.line for node in d.nodes],
        }

    @property
    def config(self) -> RobotConfig:
        if not self._started:
            raise RuntimeError("the simulated rig has not started")
        return self.robot_config(self.devices.endpoints(), f"emulated-{self.seed}")

    def status(self) -> dict:
        doc = dict(
            self.devices.status(),
            simulated=True,
            events=self.kernel.events_run,
            switches=self.kernel.switches,
        )
        # (not bytes sent: the camera's HTTP request names its line, whose number grows with
        # every rig this process has built, so that count is not a function of the run)
        doc["links"] = {
            name: {
                counter: sum(getattr(line, counter) for line in lines)
                for counter in ("bytes_dropped", "bytes_corrupted")
            }
            for name, lines in self.lines().items()
        }
        camera = self.devices.camera
        doc["camera"] = {
            "frames_served": camera.frames_served,
            "frames_dropped": camera.frames_dropped,
        }
        if self.faults is not None:
            doc["faults"] = self.faults.status()
        return {"rig": doc}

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
