"""Input messages straight from the simulated world: a session without devices.

What the drivers would deliver, produced without ports, so agent tests and
``actimap bench pipeline`` run as fast as the pipeline can: the three nodes' ImuSample records (the person's VN-100 readings in
REP-103 SI, 20 Hz), URG-04LX-shaped LaserScan records and the base's Odometry (10 Hz,
the robot parked at its start pose), and CameraFrame records rendered by the camera
emulator (5 Hz).  ``messages(t0, t1)`` yields them in time order.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from actimap.host.drivers.vn100 import ymr_to_si
from actimap.host.messages import CameraFrame, ImuSample, InputMessage, LaserScan, Odometry
from actimap.tools.emulators.camera import CameraEmulator
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World

NODES = ((1, "waist"), (2, "thigh"), (3, "hand"))
URG_STEPS = 682
URG_INCREMENT = 2 * math.pi / 1024
URG_ANGLE_MIN = (44 - 384) * URG_INCREMENT


class SimFeed:
    """Messages of one simulated session with a parked robot; see the module docstring."""

    def __init__(
        self, world: World | None = None, seed: int = 0, camera_size: tuple[int, int] = (320, 240)
    ) -> None:
        self.sim = Simulation(world, seed=seed)
        width, height = camera_size
        self.camera = CameraEmulator(self.sim, width=width, height=height, rate_hz=5.0, seed=seed)
        self._angles = URG_ANGLE_MIN + URG_INCREMENT * np.arange(URG_STEPS)

    def messages(self, t0: float, t1: float) -> Iterator[InputMessage]:
        """The session's messages stamped in [``t0``, ``t1``) world seconds, in time order."""
        events: list[tuple[float, int, int]] = []
        k0, k1 = int(math.ceil(t0 / 0.05)), int(t1 / 0.05)
        for k in range(k0, k1):
            t = k * 0.05
            events.append((t, 0, k))
            if k % 2 == 0:
                events.append((t + 0.001, 1, k))
            if k % 4 == 0:
                events.append((t + 0.002, 2, k))
        for t, kind, k in sorted(events):
            if kind == 0:
                yield from self._imu(t, k)
            elif kind == 1:
                yield Odometry(t=t, x=0.0, y=0.0, yaw=0.0)
                ranges = self.sim.scan(self._angles, 5.6, t)
                yield LaserScan(
                    t=t,
                    angle_min=URG_ANGLE_MIN,
                    angle_increment=URG_INCREMENT,
                    time_increment=0.1 / 1024,
                    scan_time=0.1,
                    range_min=0.02,
                    range_max=5.6,
                    ranges=ranges,
                )
            else:
                yield CameraFrame(t=t, image=self.camera.render(t))

    def _imu(self, t: float, k: int) -> Iterator[ImuSample]:
        for node_id, location in NODES:
            r = self.sim.person.imu(t, location)
            attitude, accel, gyro, mag = ymr_to_si(
                (r.yaw_deg, r.pitch_deg, r.roll_deg), r.mag_gauss, r.accel_mps2, r.gyro_rps
            )
            yield ImuSample(
                t=t,
                node_id=node_id,
                location=location,
                accel_mps2=accel,
                gyro_rps=gyro,
                mag_t=mag,
                attitude_rad=attitude,
                seq=k & 0xFFFF,
                node_t_ms=int(round(t * 1000)),
            )
