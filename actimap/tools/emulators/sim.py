"""One emulated rig's world state: the clock, the person and the robot, shared by every
device emulator of the rig (docs/architecture.md, "The simulated world").

The person's day is fixed at construction (a pure function of world time); the robot
moves only as the Create emulator commands it and is integrated lazily to whatever world
time an emulator asks about.  Every accessor here is safe to call from any emulator thread.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from actimap.host.geometry import Pose
from actimap.host.runtime import Task
from actimap.tools.emulators.clock import SimClock, WorldClock
from actimap.tools.emulators.person import Person, PersonState
from actimap.tools.emulators.robot import Robot
from actimap.tools.emulators.world import World

if TYPE_CHECKING:  # the simulated-time pieces load only when a kernel is given
    from actimap.tools.emulators.pty_link import PtyLink
    from actimap.tools.simtime.kernel import Kernel, SimEvent
    from actimap.tools.simtime.line import DeviceEnd

#: What the laser meets of a person (two legs) and what the robot bumps into (the body).
LEG_RADIUS_M = 0.06
LEG_SPREAD_M = 0.10  # each leg this far left/right of the pelvis
BODY_RADIUS_M = 0.20
#: How many recent person states are kept: the laser and the camera ask for the person at
#: their scan or frame time twice (the robot's bumpers, then their own view).
RECENT_STATES = 8
#: Runs of rays a laser sweep is cast in, each from the robot's pose at its mid time: at
#: the follower's 1 rad/s turns a run of 30 degrees spans 0.5 degrees of the robot's turn.
SWEEP_GROUPS = 8


class DeviceLoops:
    """How device loops run: threads and ptys on the wall clock, or kernel processes and
    simulated lines when ``kernel`` (an :class:`actimap.tools.simtime.kernel.Kernel`) is set.
    Every emulator starts its loop and makes its cable through these, so the loop is the same
    code in both modes."""

    kernel: Kernel | None = None
    clock: WorldClock

    def spawn(self, target: Callable[..., None], name: str, *args: Any) -> Task:
        """Run ``target(*args)`` as a device loop: a daemon thread, or a kernel process."""
        if self.kernel is not None:
            from actimap.tools.simtime.kernel import ORDER

            return self.kernel.spawn(lambda: target(*args), name, ORDER["device"])
        thread = threading.Thread(target=target, args=args, name=name, daemon=True)
        thread.start()
        return thread

    def serial_link(
        self, link: str | None = None, name: str = "serial", baud: int = 115200, usb: bool = False
    ) -> PtyLink | DeviceEnd:
        """A device's serial cable: a pty (symlinked at ``link``), or a simulated line of
        ``baud`` whose host end a driver opens as ``sim://…`` (the link's ``name``); ``usb``:
        a USB CDC device, whose bytes move at the bus rate ``baud`` at any port speed."""
        if self.kernel is None:
            from actimap.tools.emulators.pty_link import PtyLink

            return PtyLink(link)
        from actimap.tools.simtime.line import DeviceEnd, register

        return DeviceEnd(register(self.kernel, name + "-", baud=baud, usb=usb))

    def event(self) -> threading.Event | SimEvent:
        """A ``threading.Event`` for a device loop (one in world time when simulated)."""
        if self.kernel is None:
            return threading.Event()
        from actimap.tools.simtime.kernel import SimEvent

        return SimEvent(self.kernel)

    def idle(self, wall_s: float) -> None:
        """A device loop's idle pause: ``wall_s`` of wall time live, of world time when
        simulated (nothing there may wait on the wall clock)."""
        if self.kernel is None:
            time.sleep(wall_s)
        else:
            self.kernel.sleep(wall_s)

    def _time(self, t: float | None) -> float:
        return self.clock.now() if t is None else float(t)


class Simulation(DeviceLoops):
    """Clock + person + robot of one rig; ``speed`` is world seconds per wall second.

    With ``kernel`` (an :class:`actimap.tools.simtime.kernel.Kernel`) the rig runs in
    simulated time: the clock is the kernel's world time, the emulators' loops are kernel
    processes and their cables simulated lines (:meth:`spawn`, :meth:`serial_link`,
    :meth:`event`, :meth:`idle`); without it, wall-clock threads and ptys.  The device
    loops are the same code in both.

    ``person``: a :class:`Person` by default; a check may give a stand-in with only what its
    emulators ask of the wearer (``firmware_wake.ShakingPerson``, ``power_measured.TraceBody``),
    hence typed Any.
    """

    def __init__(
        self,
        world: World | None = None,
        seed: int = 0,
        speed: float = 1.0,
        model: str = "create2",
        slip: float = 0.05,
        person: Any = None,
        robot_start: Sequence[float] | None = None,
        clock: WorldClock | None = None,
        kernel: Kernel | None = None,
    ) -> None:
        self.world = world if world is not None else World.default()
        self.seed = int(seed)
        self.kernel = kernel
        self.person = person if person is not None else Person(self.world, seed=self.seed)
        if kernel is not None:
            from actimap.tools.simtime.kernel import KernelClock

            clock = KernelClock(kernel)
        # Started after planning (world time 0 = day 0), unless another process's rig
        # clock is given (SimClock.from_mapping) to follow.
        self.clock = clock if clock is not None else SimClock(speed=speed)
        self.robot = Robot(
            self.world,
            seed=self.seed,
            model=model,
            slip=slip,
            start=robot_start,
            clock=self.clock,
            obstacles=self.person_body,
        )
        self._states: OrderedDict[float, PersonState] = OrderedDict()
        self._states_lock = threading.Lock()

    def now(self) -> float:
        """Current world time (s)."""
        return self.clock.now()

    def robot_pose(self, t: float | None = None) -> Pose:
        """True robot pose (x, y, yaw) at world time ``t`` (default now; a moment ago is
        read back from the robot's recent past)."""
        return self.robot.pose_at(self._time(t))

    def set_wheel_speeds(self, left_mps: float, right_mps: float) -> None:
        """Command the robot's wheels from now on."""
        self.robot.set_wheel_speeds(left_mps, right_mps, t=self.clock.now())

    def person_state(self, t: float | None = None) -> PersonState:
        """The person's :class:`~tools.emulators.person.PersonState` at world time ``t``.

        Recent answers are kept: the person is a pure function of time, and evaluating it
        for one instant costs far more than the lookup.
        """
        t = self._time(t)
        state = self._recent_state(t)
        if state is None:
            state = self.person.state(t)
            with self._states_lock:
                self._states[t] = state
                if len(self._states) > RECENT_STATES:
                    self._states.popitem(last=False)
        return state

    def _recent_state(self, t: float) -> PersonState | None:
        with self._states_lock:
            return self._states.get(t)

    def imu(self, location: str, t: float | None = None) -> Any:
        """The person's VN-100 reading at ``location`` at world time ``t`` (default now)."""
        return self.person.imu(self._time(t), location)

    def person_legs(self, t: float) -> list[tuple[float, float, float]]:
        """Circles (cx, cy, r) the laser sees of the person at ``t`` (none while lying)."""
        state = self.person_state(t)
        if state.body_activity == "lying":
            return []
        dx, dy = -math.sin(state.yaw) * LEG_SPREAD_M, math.cos(state.yaw) * LEG_SPREAD_M
        return [
            (state.x + dx, state.y + dy, LEG_RADIUS_M),
            (state.x - dx, state.y - dy, LEG_RADIUS_M),
        ]

    def person_body(self, t: float) -> list[tuple[float, float, float]]:
        """The person as an obstacle for the robot at ``t``: one disc.

        The robot asks at every Create tick, and needs only the position: a state already
        at hand, else the pelvis's place on the floor alone (what :meth:`person_state`
        takes it from).
        """
        state = self._recent_state(t)
        if state is not None:
            return [(state.x, state.y, BODY_RADIUS_M)]
        x, y = self.person.floor_xy(t)
        return [(x, y, BODY_RADIUS_M)]

    def scan(
        self,
        angles_rad: np.ndarray | Sequence[float],
        max_range_m: float,
        t: float | None = None,
        time_increment_s: float = 0.0,
    ) -> np.ndarray:
        """Ranges (m, ``inf`` = no return) along bearings relative to the robot's heading,
        meeting walls, furniture and the person's legs.

        Ray ``i`` is measured at ``t + i * time_increment_s`` (a spinning mirror's sweep:
        the URG-04LX takes 67 ms over its 240 degrees): each of ``SWEEP_GROUPS`` runs of
        rays is cast from the robot's pose at its own time, so a turning robot's scan is
        skewed as the real sensor's is, and the host's de-skew has something true to undo.
        The person's legs are placed at mid-sweep.
        """
        t = self._time(t)
        angles = np.asarray(angles_rad, dtype=float)
        n = len(angles)
        legs = self.person_legs(t + time_increment_s * (n - 1) / 2)  # before the robot:
        # its bumpers then find the person's state at hand
        bounds = np.linspace(0, n, min(SWEEP_GROUPS, n) + 1).astype(int)
        poses = [
            self.robot_pose(t + time_increment_s * (a + b - 1) / 2)
            for a, b in zip(bounds[:-1], bounds[1:])
        ]
        if all(pose == poses[0] for pose in poses):  # still (or no sweep): one cast
            x, y, yaw = poses[0]
            return self.world.raycast(x, y, yaw + angles, max_range_m, circles=legs)
        counts = np.diff(bounds)
        xs, ys, yaws = (np.repeat(np.array(axis, dtype=float), counts) for axis in zip(*poses))
        return self.world.raycast(xs, ys, yaws + angles, max_range_m, circles=legs)

    def stop(self) -> None:
        """Wake every emulator sleeping on the clock; the rig is shutting down."""
        self.clock.stop()
