"""The head: a rigid body whose pose is set from outside before each step.

Roots follow it kinematically; particles collide with its ellipsoid (semi-axes in the head
frame, plus the hair radius). Poses are validated here so that nothing non-finite ever reaches
the kernels.
"""

import numpy as np

from .transforms import quat_normalize, quat_slerp, quat_to_matrix


class PoseError(ValueError):
    """A head pose that cannot be used (non-finite, zero quaternion)."""


def checked_pose(position, quaternion):
    """``(position, unit quaternion)`` as float arrays, or ``PoseError`` saying what is wrong.

    A non-unit quaternion is normalised; NaN/Inf anywhere or a zero quaternion is refused.
    """
    position = np.asarray(position, dtype=np.float64).reshape(3)
    quaternion = np.asarray(quaternion, dtype=np.float64).reshape(4)
    if not np.all(np.isfinite(position)):
        raise PoseError(f'head position is not finite: {position.tolist()}')
    if not np.all(np.isfinite(quaternion)):
        raise PoseError(f'head orientation is not finite: {quaternion.tolist()}')
    if np.linalg.norm(quaternion) < 1e-9:
        raise PoseError('head orientation is a zero quaternion')
    return position, quat_normalize(quaternion)


class Head:
    """Pose of the head now (end of the last step) and the pose it moves to next."""

    def __init__(self, radius, scale_x=1.0, scale_y=1.0):
        self.semi_axes = radius * np.array([scale_x, scale_y, 1.0])
        self.position = np.zeros(3)
        self.quaternion = np.array([0.0, 0.0, 0.0, 1.0])
        self.target_position = self.position.copy()
        self.target_quaternion = self.quaternion.copy()

    def set_target(self, position, quaternion):
        """Pose the head reaches at the end of the next step (validated)."""
        self.target_position, self.target_quaternion = checked_pose(position, quaternion)

    def jump_to_target(self):
        """Make the target the current pose (no motion in between)."""
        self.position = self.target_position.copy()
        self.quaternion = self.target_quaternion.copy()

    def substep_poses(self, substeps):
        """Yield ``(rot_prev, trans_prev, rot, trans)`` for each substep.

        The poses interpolate from the current pose to the target (lerp + slerp); afterwards
        the target is the current pose.
        """
        prev_rot = quat_to_matrix(self.quaternion)
        prev_trans = self.position.copy()
        for k in range(1, substeps + 1):
            t = k / substeps
            trans = (1.0 - t) * self.position + t * self.target_position
            rot = quat_to_matrix(quat_slerp(self.quaternion, self.target_quaternion, t))
            yield prev_rot, prev_trans, rot, trans
            prev_rot, prev_trans = rot, trans
        self.jump_to_target()

    def matrix(self):
        """Rotation matrix of the current pose."""
        return quat_to_matrix(self.quaternion)

    def to_world(self, local):
        """Head-frame points ``(n, 3)`` in the world under the current pose."""
        return local @ self.matrix().T + self.position
