"""Shared fixtures and helpers for the test suite."""

import numpy as np
import pytest

from wethair_ros.sim.transforms import quat_from_axis_angle, quat_multiply


def vigorous_pose(t, shake_hz=3.0, shake_deg=35.0, nod_hz=1.3, nod_deg=20.0, sway=0.05):
    """Head pose at time ``t``: a 3 Hz shake, a nod and a translation, all at once."""
    yaw = quat_from_axis_angle([0, 0, 1], np.radians(shake_deg) * np.sin(2 * np.pi * shake_hz * t))
    pitch = quat_from_axis_angle([0, 1, 0], np.radians(nod_deg) * np.sin(2 * np.pi * nod_hz * t))
    position = sway * np.array([np.sin(2 * np.pi * 0.7 * t), np.sin(2 * np.pi * 1.1 * t),
                                0.5 * np.sin(2 * np.pi * 1.7 * t)])
    return position, quat_multiply(yaw, pitch)


@pytest.fixture
def small_scalp():
    """Parameters of a small scalp groom that still covers the head."""
    return {'groom.kind': 'scalp', 'groom.strands': 120, 'groom.particles_per_strand': 16,
            'adaptive.enabled': False}


@pytest.fixture
def context(request):
    """An rclpy context of its own, on the test module's ``CONTEXT_DOMAIN``; shut down after."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=getattr(request.module, 'CONTEXT_DOMAIN', 90))
    yield ctx
    ctx.try_shutdown()   # a test may have shut it down (the node stopping itself)
