"""Quaternion helpers used across the project (pure NumPy, no ROS).

Quaternions are stored ``(x, y, z, w)``, the order of ``geometry_msgs/Quaternion``. Every
function accepts a single quaternion ``(4,)`` or a stack ``(..., 4)`` and broadcasts.
Rotations are active: ``quat_rotate(q, v)`` turns the vector ``v`` by ``q``, so
``quat_to_matrix(q) @ v == quat_rotate(q, v)``, and ``quat_multiply(a, b)`` is "first b, then a".
"""

import numpy as np

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def quat_normalize(q):
    """Unit quaternion(s) along ``q``; raises ``ValueError`` for a zero or non-finite one."""
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
        raise ValueError('cannot normalise a zero or non-finite quaternion')
    return q / norm


def quat_conjugate(q):
    """Inverse rotation of unit quaternion(s) ``q``."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate((-q[..., :3], q[..., 3:]), axis=-1)


def quat_multiply(a, b):
    """Hamilton product ``a * b``: the rotation ``b`` followed by ``a``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack((
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ), axis=-1)


def quat_from_axis_angle(axis, angle):
    """Rotation by ``angle`` (rad, right hand) about ``axis`` (normalised here)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate((axis * np.sin(half), np.cos(half)), axis=-1)


def quat_to_matrix(q):
    """Rotation matrix/matrices ``(..., 3, 3)`` of quaternion(s) ``q`` (normalised first)."""
    x, y, z, w = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack((
        np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)), axis=-1),
        np.stack((2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)), axis=-1),
        np.stack((2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)), axis=-1),
    ), axis=-2)


def quat_rotate(q, v):
    """Vector(s) ``v`` (..., 3) turned by quaternion(s) ``q``."""
    q = quat_normalize(q)
    v = np.asarray(v, dtype=np.float64)
    u = q[..., :3]
    w = q[..., 3:]
    # v' = v + 2 u x (u x v + w v), the expanded form of q v q*.
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def quat_slerp(q0, q1, t):
    """Spherical linear interpolation from ``q0`` (t = 0) to ``q1`` (t = 1), shortest arc.

    ``t`` may be an array; the result has shape ``broadcast(q0, q1, t[..., None])``.
    """
    q0 = quat_normalize(q0)
    q1 = quat_normalize(q1)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    # q and -q are the same rotation: flip one end so we take the short way round.
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    close = sin_theta < 1e-6   # nearly equal: sin(theta) -> 0, fall back to lerp
    safe = np.where(close, 1.0, sin_theta)
    w0 = np.where(close, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(close, t, np.sin(t * theta) / safe)
    return quat_normalize(w0 * q0 + w1 * q1)


def quat_angle(a, b):
    """Angle (rad, in [0, pi]) of the rotation taking ``a`` to ``b``."""
    # atan2 of the relative rotation keeps precision for tiny angles, where arccos does not.
    r = quat_multiply(quat_conjugate(quat_normalize(a)), quat_normalize(b))
    return 2.0 * np.arctan2(np.linalg.norm(r[..., :3], axis=-1), np.abs(r[..., 3]))
