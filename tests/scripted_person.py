"""A person whose motion is a known script, for device-emulator tests.

The real ``tools.emulators.person.Person`` plans a whole day in the apartment; a test that
must know exactly when the wearer is still or moving uses this one instead, inside the real
``tools.emulators.sim.Simulation`` (``Simulation(person=ScriptedPerson(...))``).  It has the
sensor interface emulators read (docs/architecture.md): ``imu(t, location)`` → VN-100
reading (NED body, degrees, gauss, m/s², rad/s) and ``accel_g(t, location)`` → ADXL362 (g,
z up).  Still, level and facing 30° east of north, except inside the ``moving`` windows,
where the body shakes at 2 Hz.
"""

import math

from actimap.tools.emulators.motion import ImuReading
from actimap.tools.emulators.sim import Simulation

G_MPS2 = 9.80665


class ScriptedPerson:
    def __init__(self, moving=(), shake_g=0.5, yaw_deg=30.0):
        self.moving = tuple(moving)
        self.shake_g = shake_g
        self.yaw_deg = yaw_deg

    def _shake(self, t):
        for start, end in self.moving:
            if start <= t < end:
                return self.shake_g * math.sin(2 * math.pi * 2.0 * (t - start))
        return 0.0

    def accel_g(self, t, location):
        """The same force as :meth:`imu`'s in the ADXL362's axes (x forward, y left, z up:
        the board's 180 degrees about x from the VN-100, ``motion.adxl_readings``)."""
        shake = self._shake(t)
        return (shake, -0.5 * shake, 1.0 + 0.25 * shake)

    def imu(self, t, location):
        shake = self._shake(t)
        yaw = self.yaw_deg + 10.0 * shake
        accel = (shake * G_MPS2, 0.5 * shake * G_MPS2, -(1.0 + 0.25 * shake) * G_MPS2)
        gyro = (0.1 * shake, -0.2 * shake, 0.3 * shake)
        return ImuReading(yaw, 1.5, -2.0, (0.21, 0.05, 0.42), accel, gyro)


def scripted_simulation(speed=1.0, moving=()):
    """The real Simulation (clock, world, robot) around a :class:`ScriptedPerson`."""
    return Simulation(speed=speed, person=ScriptedPerson(moving=moving))
