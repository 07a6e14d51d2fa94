"""The head: a rigid body whose pose is set from outside before each step.

Roots follow it kinematically; particles collide with its ellipsoid (semi-axes in the head
frame, plus the hair radius). Poses are validated here so that nothing non-finite ever reaches
the kernels.
"""

import bisect
from collections import deque
import math

import numpy as np

from .state import HEAD_NOW, HEAD_TARGET
from .transforms import quat_slerp, quat_to_matrix


class PoseError(ValueError):
    """A head pose that cannot be used (non-finite, zero quaternion)."""


def checked_pose(position, quaternion):
    """``(position, unit quaternion)`` as float arrays, or ``PoseError`` saying what is wrong.

    A non-unit quaternion is normalised; NaN/Inf anywhere or a zero quaternion is refused.
    The checks are scalar Python: the node runs this on every pose of a stream of up to a kHz,
    where the call overhead of NumPy's reductions on 3 and 4 values would dominate.
    """
    position = np.asarray(position, dtype=np.float64).reshape(3)
    quaternion = np.asarray(quaternion, dtype=np.float64).reshape(4)
    values = quaternion.tolist()
    if not all(map(math.isfinite, position.tolist())):
        raise PoseError(f'head position is not finite: {position.tolist()}')
    if not all(map(math.isfinite, values)):
        raise PoseError(f'head orientation is not finite: {values}')
    norm = math.sqrt(sum(v * v for v in values))   # as np.linalg.norm: in order, rounded once
    if norm < 1e-9:
        raise PoseError('head orientation is a zero quaternion')
    return position, quaternion / norm


def _pose_view(row, columns, doc):
    return property(lambda head: head.pose[row, columns], doc=doc)


class Head:
    """Pose of the head now (end of the last step) and the pose it moves to next.

    The two poses live in ``pose`` (2, 7) (a ``HairState.head_pose``, so that they are part of
    the simulation's state): rows ``HEAD_NOW`` and ``HEAD_TARGET``, each position then unit
    quaternion.
    """

    def __init__(self, radius, scale_x=1.0, scale_y=1.0, pose=None):
        self.semi_axes = radius * np.array([scale_x, scale_y, 1.0])
        self.pose = np.array([[0.0] * 6 + [1.0]] * 2) if pose is None else pose
        self.path = None      # poses at the end of each substep of the next step, or None
        self._rotations = []  # (quaternion bytes, matrix) of the last two rotations asked for

    position = _pose_view(HEAD_NOW, slice(0, 3), 'Position now (a view into ``pose``).')
    quaternion = _pose_view(HEAD_NOW, slice(3, 7), 'Orientation now (x, y, z, w; a view).')
    target_position = _pose_view(HEAD_TARGET, slice(0, 3),
                                 'Position at the end of the next step (a view).')
    target_quaternion = _pose_view(HEAD_TARGET, slice(3, 7),
                                   'Orientation at the end of the next step (a view).')

    def set_target(self, position, quaternion):
        """Pose the head reaches at the end of the next step (validated)."""
        self._set_target(*checked_pose(position, quaternion))

    def _set_target(self, position, quaternion):
        self.pose[HEAD_TARGET, :3] = position
        self.pose[HEAD_TARGET, 3:] = quaternion

    def jump_to_target(self):
        """Make the target the current pose (no motion in between)."""
        self.pose[HEAD_NOW] = self.pose[HEAD_TARGET]

    def set_path(self, positions, quaternions):
        """Poses the head passes at the end of each substep of the next step (validated).

        The last one becomes the target; the path is used once, by the next step.
        """
        path = [checked_pose(p, q) for p, q in zip(positions, quaternions)]
        if not path:
            raise PoseError('an empty head path')
        self._set_target(*path[-1])
        self.path = path

    def substep_poses(self, substeps):
        """Yield ``(rot_prev, trans_prev, rot, trans)`` for each substep.

        The poses follow the path (``set_path``, one pose per substep) or else interpolate from
        the current pose to the target (lerp + slerp); afterwards the target is the current
        pose.
        """
        path, self.path = self.path, None
        if path is not None and len(path) != substeps:
            raise ValueError(f'the head path has {len(path)} poses for {substeps} substeps')
        prev_rot = self.rotation(self.quaternion)
        prev_trans = self.position.copy()
        for k in range(1, substeps + 1):
            if path is not None:
                trans, quat = path[k - 1]
            else:
                t = k / substeps
                trans = (1.0 - t) * self.position + t * self.target_position
                quat = quat_slerp(self.quaternion, self.target_quaternion, t)
            rot = self.rotation(quat)
            yield prev_rot, prev_trans, rot, trans
            prev_rot, prev_trans = rot, trans
        self.jump_to_target()

    def matrix(self):
        """Rotation matrix of the current pose (shared: do not modify it)."""
        return self.rotation(self.quaternion)

    def rotation(self, quaternion):
        """``quat_to_matrix(quaternion)``, remembered for the last two quaternions asked for.

        A step asks for the pose now and the next one some five times in all; built in NumPy
        from 4 numbers, each matrix costs more than some kernels. Shared: do not modify it.
        """
        key = np.asarray(quaternion, dtype=np.float64).tobytes()
        for known, matrix in self._rotations:
            if known == key:
                return matrix
        matrix = quat_to_matrix(quaternion)
        self._rotations = [(key, matrix)] + self._rotations[:1]
        return matrix

    def to_world(self, local):
        """Head-frame points ``(n, 3)`` in the world under the current pose."""
        return local @ self.matrix().T + self.position


class PoseTrack:
    """Stamped head poses, for the pose at any time between them (lerp + slerp).

    Before the first pose the first holds, after the last the last (no extrapolation). Keeps at
    most ``capacity`` poses; ``forget_before(t)`` drops those no longer needed from ``t`` on.
    """

    def __init__(self, capacity=4096):
        self.times = deque(maxlen=capacity)
        self.poses = deque(maxlen=capacity)

    def __len__(self):
        return len(self.times)

    def add(self, t, position, quaternion):
        """A pose at time ``t`` (s); one older than the last replaces the track."""
        if self.times and t < self.times[-1]:
            self.clear()
        self.times.append(float(t))
        self.poses.append((np.asarray(position, dtype=np.float64),
                           np.asarray(quaternion, dtype=np.float64)))

    def clear(self, keep_last=False):
        """Forget every pose (but the newest with ``keep_last``)."""
        last = (self.times[-1], self.poses[-1]) if keep_last and self.times else None
        self.times.clear()
        self.poses.clear()
        if last is not None:
            self.times.append(last[0])
            self.poses.append(last[1])

    def at(self, t):
        """``(position, quaternion)`` at time ``t``; raises ``IndexError`` when empty."""
        times = self.times
        if not times:
            raise IndexError('no pose yet')
        k = bisect.bisect_right(times, t)
        if k == 0:
            return self.poses[0]
        if k == len(times):
            return self.poses[-1]
        t0, t1 = times[k - 1], times[k]
        (p0, q0), (p1, q1) = self.poses[k - 1], self.poses[k]
        u = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        return (1.0 - u) * p0 + u * p1, quat_slerp(q0, q1, u)

    def forget_before(self, t):
        """Drop poses older than the last one at or before ``t`` (they are not needed)."""
        while len(self.times) > 1 and self.times[1] <= t:
            self.times.popleft()
            self.poses.popleft()
