"""The pose player over real DDS: messages match the motion functions; clean exits."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from std_msgs.msg import Float32

from wethair_ros.pose_player import PosePlayer
from wethair_ros.motion import make_motion
from wethair_ros.sim.transforms import quat_angle

pytestmark = pytest.mark.ros

DOMAIN = 61
REPO = Path(__file__).resolve().parents[1]
SAFETY_TIMEOUT = 30.0   # only ends a hung test; nothing asserts on time


@pytest.fixture
def ros(monkeypatch):
    """A private rclpy context on this test file's own domain, local discovery only."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(DOMAIN))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    executor = SingleThreadedExecutor(context=context)
    yield context, executor
    executor.shutdown()
    context.try_shutdown()


class Probe(Node):
    """Records everything on head_pose and wetness."""

    def __init__(self, context):
        super().__init__('pose_player_probe', context=context)
        self.poses = []
        self.wetness = []
        self.create_subscription(PoseStamped, 'head_pose', self.poses.append,
                                 qos_profile_sensor_data)
        self.create_subscription(Float32, 'wetness', self.wetness.append,
                                 QoSProfile(depth=10))


def spin_until(executor, done):
    deadline = time.monotonic() + SAFETY_TIMEOUT
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert done(), 'timed out waiting for messages'


def pose_arrays(messages):
    positions = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                          for m in messages])
    quats = np.array([[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                       m.pose.orientation.w] for m in messages])
    return positions, quats


def test_poses_and_wetness_match_the_motion_functions(ros):
    context, executor = ros
    player = PosePlayer(context=context, parameter_overrides=[
        Parameter('motion', value='shake'), Parameter('amplitude_deg', value=30.0),
        Parameter('frequency_hz', value=2), Parameter('position', value=[0.0, 0.0, 0.1]),
        Parameter('frame_id', value='test_world'), Parameter('rate_hz', value=100.0),
        Parameter('wetness_schedule', value='cycle'), Parameter('wetness_period', value=1.0),
        Parameter('wetness_rate_hz', value=50.0)])
    probe = Probe(context)
    executor.add_node(player)
    executor.add_node(probe)
    try:
        spin_until(executor, lambda: len(probe.poses) >= 80 and len(probe.wetness) >= 60)
        expected = make_motion('shake', amplitude_deg=30.0, frequency_hz=2.0,
                               position=(0.0, 0.0, 0.1))
        positions, quats = pose_arrays(probe.poses)
        times = np.array([player.motion_time(m.header.stamp) for m in probe.poses])
        assert all(m.header.frame_id == 'test_world' for m in probe.poses)
        assert np.all(np.diff(times) > 0)
        np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-12)
        for t, p, q in zip(times, positions, quats):
            p_expected, q_expected = expected(t)
            np.testing.assert_allclose(p, p_expected, atol=1e-12)
            assert quat_angle(q, q_expected) < 1e-9
        # The head really turned (the comparison above is not vacuous).
        assert np.degrees(quat_angle(quats, [0, 0, 0, 1])).max() > 20.0

        wetness = np.array([m.data for m in probe.wetness])
        assert np.all((wetness >= 0.0) & (wetness <= 1.0))
        assert wetness.min() == 0.0 and wetness.max() == 1.0   # dry, ramp, hold: all seen

        # Switching the motion at run time restarts it from time 0.
        result = player.set_parameters([Parameter('motion', value='nod')])[0]
        assert result.successful, result.reason
        del probe.poses[:]
        spin_until(executor, lambda: sum(
            player.motion_time(m.header.stamp) >= 0 for m in probe.poses) >= 30)
        nod = make_motion('nod', amplitude_deg=30.0, frequency_hz=2.0)
        fresh = [m for m in probe.poses if player.motion_time(m.header.stamp) >= 0]
        for m, q in zip(fresh, pose_arrays(fresh)[1]):
            assert quat_angle(q, nod(player.motion_time(m.header.stamp))[1]) < 1e-9

        # Bad values are refused with the parameter named; read-only ones stay.
        for name, value in (('amplitude_deg', 500.0), ('motion', 'wobble'),
                            ('frequency_hz', 'fast'), ('rate_hz', 10.0)):
            result = player.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and name in result.reason
        assert player.config['motion'] == 'nod'
    finally:
        executor.remove_node(player)
        executor.remove_node(probe)
        player.destroy_node()
        probe.destroy_node()


def start_player(*params):
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    command = [sys.executable, '-m', 'wethair_ros.pose_player', '--ros-args']
    for p in params:
        command += ['-p', p]
    return subprocess.Popen(command, cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def stop(process):
    if process.poll() is None:
        process.kill()
    return process.communicate(timeout=SAFETY_TIMEOUT)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_to_a_running_player_exits_zero(ros, signum):
    context, executor = ros
    probe = Probe(context)
    executor.add_node(probe)
    process = start_player('motion:=circle', 'radius:=0.2', 'frame_id:=lab')
    try:
        spin_until(executor, lambda: len(probe.poses) >= 5)
        positions, quats = pose_arrays(probe.poses)
        assert all(m.header.frame_id == 'lab' for m in probe.poses)
        np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(positions - [-0.2, 0.0, 0.0], axis=1), 0.2,
                                   atol=1e-12)
        process.send_signal(signum)
        process.wait(timeout=SAFETY_TIMEOUT)
    finally:
        _, err = stop(process)
        executor.remove_node(probe)
        probe.destroy_node()
    assert process.returncode == 0, err
    assert 'Traceback' not in err


def test_sigterm_ends_an_idle_player(ros):
    # With use_sim_time and no /clock no timer ever fires: the signal alone must wake it.
    context, executor = ros
    probe = Probe(context)
    executor.add_node(probe)
    process = start_player('use_sim_time:=true')
    try:
        spin_until(executor, lambda: probe.count_publishers('head_pose') > 0)
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=SAFETY_TIMEOUT)
    finally:
        _, err = stop(process)
        executor.remove_node(probe)
        probe.destroy_node()
    assert process.returncode == 0, err
    assert not probe.poses
    assert 'Traceback' not in err


def test_duration_ends_the_player_with_exit_zero(ros):
    context, executor = ros
    probe = Probe(context)
    executor.add_node(probe)
    # Long enough for discovery to pair the probe with the new player on a busy machine.
    process = start_player('motion:=walk', 'duration:=4.0', 'wetness_schedule:=wet')
    try:
        spin_until(executor, lambda: process.poll() is not None)
        assert process.returncode == 0
    finally:
        _, err = stop(process)
        executor.remove_node(probe)
        probe.destroy_node()
    assert probe.poses and probe.wetness, 'the player published before it stopped'
    assert all(m.data == 1.0 for m in probe.wetness)
    assert 'duration reached' in err


@pytest.mark.parametrize('param, name', [
    ('frequency_hz:=-3.0', 'frequency_hz'), ('motion:=wobble', 'motion'),
    ('wetness_schedule:=soggy', 'wetness_schedule'), ('rate_hz:=fast', 'rate_hz'),
    ('motion:=file', 'motion_file'),
])
def test_bad_parameters_exit_nonzero_naming_the_parameter(param, name):
    process = start_player(param)
    try:
        process.wait(timeout=SAFETY_TIMEOUT)
    finally:
        _, err = stop(process)
    assert process.returncode == 2
    assert f"'{name}'" in err or f' {name}' in err
    assert 'Traceback' not in err
