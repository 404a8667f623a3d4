"""Planar geometry shared by SLAM, the follower, the drivers and the emulators (REP-103).

A pose is ``(x, y, yaw)``: metres and radians, yaw counter-clockwise from +x.  Points and
poses move between a child frame (the robot, the laser, a piece of furniture) and its
parent (odom, map, world) with the same few formulas everywhere; keeping them here means
a sign convention is decided once.

Two angle wraps, because their results differ in the last bits and at the boundary and
recorded runs must stay byte-identical at every call site:

- :func:`wrap` — ``atan2(sin a, cos a)``, in ``(−π, π]``: SLAM, the follower, the host.
- :func:`wrap_mod` — ``(a + π) mod 2π − π``, in ``[−π, π)``, element-wise on numpy arrays:
  the Create driver's odometry and the person's motion model.

Every function works on floats; :func:`wrap_mod`, :func:`wrap_degrees`, :func:`to_parent`
and :func:`to_frame` also work element-wise on numpy arrays (``math.cos`` of the pose's
scalar yaw, array coordinates).
"""

import math
from typing import Any

Pose = tuple[float, float, float]
#: A float, or a numpy array where a function says it works element-wise.
Scalar = Any


def wrap(angle: float) -> float:
    """``angle`` in ``(−π, π]``, as ``atan2(sin, cos)``: the host's wrap, for floats only."""
    return math.atan2(math.sin(angle), math.cos(angle))


def wrap_mod(angle: Scalar) -> Scalar:
    """``angle`` in ``[−π, π)`` by floor modulo; element-wise on arrays, where ``wrap`` is
    not (kept distinct from :func:`wrap` because the two differ in the last bits)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def wrap_degrees(angle: Scalar) -> Scalar:
    """``angle`` (degrees) in ``[−180, 180)``, element-wise: the VN-100's yaw and roll range."""
    return (angle + 180.0) % 360.0 - 180.0


def to_parent(pose: Pose, x: Scalar, y: Scalar) -> tuple[Scalar, Scalar]:
    """The point ``(x, y)`` of ``pose``'s frame in the frame ``pose`` is expressed in."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return pose[0] + c * x - s * y, pose[1] + s * x + c * y


def to_frame(pose: Pose, x: Scalar, y: Scalar) -> tuple[Scalar, Scalar]:
    """The point ``(x, y)`` of the parent frame in ``pose``'s frame (``to_parent``'s inverse)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = x - pose[0], y - pose[1]
    return c * dx + s * dy, -s * dx + c * dy


def compose(a: Pose, b: Pose) -> Pose:
    """Pose ``a ⊕ b``: ``b`` expressed in ``a``'s frame, taken to ``a``'s parent frame."""
    x, y = to_parent(a, b[0], b[1])
    return (x, y, wrap(a[2] + b[2]))


def inverse(a: Pose) -> Pose:
    """The pose ``a⁻¹`` such that ``a ⊕ a⁻¹`` is the identity."""
    ca, sa = math.cos(a[2]), math.sin(a[2])
    return (-ca * a[0] - sa * a[1], sa * a[0] - ca * a[1], wrap(-a[2]))


def between(a: Pose, b: Pose) -> Pose:
    """The pose of ``b`` in ``a``'s frame: ``a⁻¹ ⊕ b``."""
    return compose(inverse(a), b)
