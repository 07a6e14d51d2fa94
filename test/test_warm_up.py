"""The node's warm-up compiles every kernel a run calls: none compiles mid-run after it."""

import importlib
import pkgutil

from geometry_msgs.msg import PoseStamped
import numpy as np
from numba.core.dispatcher import Dispatcher
import pytest
from rclpy.parameter import Parameter

from conftest import vigorous_pose
import wethair_ros.sim
from wethair_ros import node as node_module, startup

pytestmark = pytest.mark.ros
CONTEXT_DOMAIN = 95
# Scenes whose runs call other passes: soaked and shaking (cohesion, water exchange, head
# collision, refinement, render strands), the volume density, a scalp groom, the messages.
SCENES = [{'groom.kind': 'scalp', 'groom.strands': 60, 'groom.particles_per_strand': 12},
          {'groom.strands': 40, 'groom.particles_per_strand': 8, 'interactions': 'volume',
           'collision.packing': False},
          {'groom.strands': 40, 'groom.particles_per_strand': 8, 'interactions': 'pairs'}]


def compiled():
    """``{kernel: its compiled signatures}`` of every numba kernel of the package."""
    modules = [importlib.import_module(m.name) for m in pkgutil.iter_modules(
        wethair_ros.sim.__path__, 'wethair_ros.sim.')] + [importlib.import_module(
            'wethair_ros.messages')]
    return {f'{module.__name__}.{name}': list(kernel.signatures) for module in modules
            for name, kernel in vars(module).items() if isinstance(kernel, Dispatcher)}


def shake(node, steps=12):
    """Steps of the node with the head shaking (unstamped poses, taken as they come)."""
    for k in range(steps):
        position, quat = vigorous_pose(0.05 * k)
        msg = PoseStamped()
        msg.header.frame_id = 'world'
        p, o = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = map(float, position)
        o.x, o.y, o.z, o.w = map(float, quat)
        node._on_pose(msg)
        node._tick()


@pytest.mark.parametrize('scene', range(len(SCENES)))
def test_after_the_warm_up_a_run_compiles_no_kernel(context, scene):
    startup.warm_up(SCENES[scene])       # the scene's path only
    before = compiled()
    params = {'rerun.mode': 'none', 'wetness.initial': 1.0, 'markers.decimation': 1,
              'points.decimation': 1, 'max_step': 0.05, **SCENES[scene]}
    node = node_module.WetHairNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])
    try:
        shake(node)
        node.sim.carry_to(np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 0.0, 1.0]))
        assert node.sim.output.refined_count > 0 and np.isfinite(node.sim.state.x).all()
    finally:
        node.destroy_node()
    assert compiled() == before
