"""The one conversion from the VN-100's readings to the host's REP-103 body frame.

The VN-100 reports vectors in its NED body frame (x forward, y right, z down) and the
magnetic field in gauss; host records (``host.messages.ImuSample``) carry REP-103 body
axes (x forward, y left, z up) in SI.  The XBee driver converts live samples
(``protocol.motion.motion_to_si`` does the same flip); training converts the synthetic
VN-100 readings here, so models see exactly what the running recogniser sees.
"""

import numpy as np
from numpy.typing import ArrayLike

#: NED body (x fwd, y right, z down) -> REP-103 body (x fwd, y left, z up).
NED_TO_FLU = np.array([1.0, -1.0, -1.0])
TESLA_PER_GAUSS = 1e-4


def vn100_to_rep103(
    accel_mps2: ArrayLike,
    gyro_rps: ArrayLike,
    mag_gauss: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(accel m/s², gyro rad/s, field T) in REP-103 body axes from VN-100 NED-body arrays (..., 3).

    At rest upright the VN-100 reads about -9.81 on z; the result reads +9.81, as ROS
    ``sensor_msgs/Imu`` expects.
    """
    accel = np.asarray(accel_mps2, float) * NED_TO_FLU
    gyro = np.asarray(gyro_rps, float) * NED_TO_FLU
    mag = None if mag_gauss is None else np.asarray(mag_gauss, float) * NED_TO_FLU * TESLA_PER_GAUSS
    return accel, gyro, mag
