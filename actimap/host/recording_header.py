"""What both recording formats share: what a header says it is, and what a message may
hold beyond its fields' types (the largest frame, arrays shaped as the pipeline takes them,
finite odometry).

Both formats (``host.recording``, ``host.rosbag``) write and check this header, and
``host.recording.open_recording`` opens either; the pair lives here so the bag module
need not import the JSON Lines one back.
"""

import math
from typing import Any

import numpy as np

from actimap.host.messages import CameraFrame, LaserScan, Odometry

FORMAT = "actimap-recording"
VERSION = 1
#: The largest camera frame a recording of either format may hold (docs/limits.md).
MAX_IMAGE_PIXELS = 4096 * 4096


def value_problem(message: Any) -> str | None:
    """What is wrong with a decoded input message the pipeline would choke on, or None.
    An array of any shape passes a field's type (np.ndarray): a scan of rows or a grey
    image was an internal error deep in SLAM or the tracker, and so was an odometry heading
    of infinity (NaN positions were caught only when a scan came to be placed)."""
    if isinstance(message, Odometry):
        for name in ("x", "y", "yaw", "v_mps", "w_rps"):
            if not math.isfinite(getattr(message, name)):
                return f"Odometry.{name} is not finite"
    elif isinstance(message, LaserScan) and message.ranges.ndim != 1:
        return f"LaserScan.ranges has shape {message.ranges.shape}, not one row"
    elif isinstance(message, CameraFrame):
        image = message.image
        if (
            image.dtype != np.uint8
            or image.ndim != 3
            or image.shape[2] != 3
            or not 0 < image.shape[0] * image.shape[1] <= MAX_IMAGE_PIXELS
        ):
            return (
                f"CameraFrame.image is {image.dtype} of shape {image.shape}, not a colour "
                f"image (height x width x 3 bytes, at most {MAX_IMAGE_PIXELS} pixels)"
            )
    return None
