"""Reliability (issue 8): bad input, faults, signals and load never break the node or its output.

Message items run over real DDS against the node in its own process (``NodeProcess``); fault
items construct ``WetHairNode`` in this process, poison its state and spin it.
"""

import collections
import concurrent.futures
import json
import pathlib
import signal
import subprocess
import sys
import time
import types
import warnings

import numba
import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float32

from groom_files import straight_groom
from ros_helpers import NodeProcess, Probe, REPO
from wethair_ros import node as node_module, parameters
from wethair_ros.interface import diagnostic_values
from wethair_ros.messages import decode_point_cloud
from wethair_ros.node import WetHairNode
from wethair_ros.tools.processes import child_env
from wethair_ros.sim.simulator import HairSimulator
from wethair_ros.sim.transforms import quat_from_axis_angle, quat_to_matrix

pytestmark = pytest.mark.ros
RERUN = str(pathlib.Path(sys.executable).with_name('rerun'))
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
M = 12                                      # particles per strand of the small scenes
# A step simulates at most one period (max_step): these scenes test inputs and faults, and a
# busy machine must not make their steps longer.
SMALL = {'groom.strands': 60, 'groom.particles_per_strand': M, 'rate_hz': 60.0,
         'max_step': 1 / 60, 'markers.decimation': 0, 'diagnostics.period': 0.2,
         'rerun.mode': 'none'}


# --- helpers -----------------------------------------------------------------------------------

class Clouds:
    """The last ``hair/points`` message's guides, and whether every message was finite."""

    def __init__(self, probe, topic='/hair/points'):
        self.count = 0
        self.last = None
        self.last_saturation = None
        self.all_finite = True
        self.recent = collections.deque(maxlen=200)     # guides of the last clouds
        probe.node.create_subscription(PointCloud2, topic, self._on, 10)

    def _on(self, msg):
        pts = decode_point_cloud(msg)
        values = np.column_stack([pts[k] for k in ('x', 'y', 'z', 'saturation', 'density')])
        self.all_finite &= bool(np.isfinite(values).all())
        self.count += 1
        guides = pts[pts['refined'] == 0]
        self.last = np.column_stack([guides['x'], guides['y'], guides['z']]).astype(float)
        self.recent.append(self.last)
        self.last_saturation = float(guides['saturation'].mean())


class Diagnostics:
    """The values of the node's last /diagnostics status, as floats where they are numbers."""

    def __init__(self, probe):
        self.values = {}
        self.history = []
        self.level, self.message = None, None
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', self._on, 10)

    def _on(self, msg):
        for status in msg.status:
            if 'wet hair' in status.name:
                values = diagnostic_values(status)
                self.values = values
                self.level, self.message = status.level, status.message
                self.history.append(values)

    def __getitem__(self, key):
        return self.values[key]

    def fresh(self, probe):
        """Wait for a status newer than the ones seen so far; return its values."""
        n = len(self.history)
        assert probe.spin_until(lambda: len(self.history) > n, timeout=10.0)
        return dict(self.values)


def pose_msg(position, quat=(0.0, 0.0, 0.0, 1.0), frame='world', stamp=None):
    msg = PoseStamped()
    msg.header.frame_id = frame
    if stamp is not None:
        msg.header.stamp = Time(nanoseconds=int(stamp * 1e9)).to_msg()
    p = msg.pose.position
    p.x, p.y, p.z = map(float, position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = map(float, quat)
    return msg


def rest_world(params, position, quat=(0.0, 0.0, 0.0, 1.0)):
    """Rest positions of every guide particle with the head at ``position``, ``quat``."""
    groom = HairSimulator(parameters.simulator_values(params)).groom
    return groom.rest_local @ quat_to_matrix(np.asarray(quat, float)).T + np.asarray(position)


def matched_publisher(probe, msg_type, topic, qos):
    """A publisher whose subscriber (the node) has matched, so no message is lost to discovery."""
    pub = probe.node.create_publisher(msg_type, topic, qos)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, timeout=10.0)
    return pub


def send(probe, pub, msgs, gap=0.01):
    for msg in msgs:
        pub.publish(msg)
        probe.spin_for(gap)


def set_param(probe, name, value, ptype):
    client = probe.node.create_client(SetParameters, '/wethair/set_parameters')
    field = {ParameterType.PARAMETER_DOUBLE: 'double_value',
             ParameterType.PARAMETER_INTEGER: 'integer_value',
             ParameterType.PARAMETER_STRING: 'string_value',
             ParameterType.PARAMETER_BOOL: 'bool_value'}[ptype]
    result = probe.call(client, SetParameters.Request(parameters=[ParameterMsg(
        name=name, value=ParameterValue(type=ptype, **{field: value}))]))
    return result.results[0]


def new_lines(node_proc, start):
    return node_proc.output()[start:].splitlines()


def rrd_verifies(path):
    run = subprocess.run([RERUN, 'rrd', 'verify', str(path)], capture_output=True, text=True,
                         timeout=60)
    return run.returncode == 0, run.stdout + run.stderr


# --- bad input over DDS ------------------------------------------------------------------------
# One node for this group. Its Rerun sink cannot be opened (a directory that does not exist):
# that is the "failing Rerun sink" item, checked at the end of the group.
BAD_INPUT_DOMAIN = 81
BAD_SINK = '/nonexistent_wethair_dir/sub/wethair.rrd'
BAD_INPUT_PARAMS = {**SMALL, 'rerun.mode': 'file', 'rerun.path': BAD_SINK}


@pytest.fixture(scope='module')
def node():
    proc = NodeProcess(BAD_INPUT_DOMAIN, BAD_INPUT_PARAMS)
    proc.wait_ready()
    yield proc
    assert proc.stop() == 0, proc.output()


@pytest.fixture
def probe():
    p = Probe(BAD_INPUT_DOMAIN)
    yield p
    p.close()


def roots_at(clouds, params, position, quat=(0.0, 0.0, 0.0, 1.0), tol=1e-3):
    if clouds.last is None:
        return False
    anchors = rest_world(params, position, quat)[::params['groom.particles_per_strand']]
    return np.abs(clouds.last[::params['groom.particles_per_strand']] - anchors).max() < tol


def test_bad_poses_are_rejected_counted_and_warned_about(node, probe):
    clouds, diag = Clouds(probe), Diagnostics(probe)
    pub = matched_publisher(probe, PoseStamped, '/head_pose', RELIABLE)
    good = (0.05, 0.0, 0.0)
    assert probe.spin_until(lambda: pub.publish(pose_msg(good)) or roots_at(
        clouds, BAD_INPUT_PARAMS, good))
    before = diag.fresh(probe)
    start = len(node.output())
    elsewhere = (0.4, 0.0, 0.0)            # where the roots would go if a bad pose got through
    nan, inf = float('nan'), float('inf')
    send(probe, pub, [pose_msg((nan, 0, 0)), pose_msg((0, inf, 0)), pose_msg((0, 0, -inf))]
         + [pose_msg(elsewhere, (0, 0, nan, 1)), pose_msg(elsewhere, (inf, 0, 0, 1))]
         + [pose_msg(elsewhere, (0, 0, 0, 0))] * 3
         + [pose_msg(elsewhere, frame='map')] * 4
         + [pose_msg(elsewhere, stamp=time.time() + 100.0)] * 2)
    sent = {'rejected.pose_non_finite': 5, 'rejected.pose_zero_quaternion': 3,
            'rejected.pose_frame': 4, 'rejected.pose_stamp_future': 2}

    def counted():
        return all(diag[k] > before[k] for k in sent)
    assert probe.spin_until(counted, timeout=10.0), diag.values
    probe.spin_for(0.5)
    # Each kind is counted; none more often than sent (a best-effort pose stream keeps the
    # last 5 poses, so a node that was busy for a while may have dropped some: the exact
    # counting is checked in this process below).
    delta = {k: diag[k] - before[k] for k in sent}
    assert all(1 <= delta[k] <= n for k, n in sent.items()), delta
    assert diag['rejected_total'] - before['rejected_total'] == sum(delta.values())
    assert diag['teleports'] == before['teleports']
    assert clouds.all_finite and roots_at(clouds, BAD_INPUT_PARAMS, good)
    log = '\n'.join(new_lines(node, start))
    for words in ('head position is not finite', 'zero quaternion', "frame 'map' rejected",
                  'in the future'):
        assert words in log, words
    # Throttled per kind: five non-finite poses in a burst give one warning.
    assert log.count('not finite') == 1


def test_a_non_unit_quaternion_is_normalised(node, probe):
    clouds, diag = Clouds(probe), Diagnostics(probe)
    pub = matched_publisher(probe, PoseStamped, '/head_pose', RELIABLE)
    rejected = diag.fresh(probe)['rejected_total']
    position, quat = (0.0, 0.1, 0.0), quat_from_axis_angle([0, 0, 1], 0.6)
    assert probe.spin_until(lambda: pub.publish(pose_msg(position, 3.0 * quat)) or roots_at(
        clouds, BAD_INPUT_PARAMS, position, quat))
    probe.spin_for(0.3)
    assert diag['rejected_total'] == rejected


def test_stamps_that_go_backwards_are_rejected(node, probe):
    clouds, diag = Clouds(probe), Diagnostics(probe)
    pub = matched_publisher(probe, PoseStamped, '/head_pose', RELIABLE)
    here = (0.0, -0.05, 0.0)
    assert probe.spin_until(lambda: pub.publish(pose_msg(here, stamp=time.time())) or roots_at(
        clouds, BAD_INPUT_PARAMS, here))
    before = diag.fresh(probe)['rejected.pose_stamp_backwards']
    send(probe, pub, [pose_msg((0.3, 0.0, 0.0), stamp=time.time() - 2.0)] * 3, gap=0.05)
    assert probe.spin_until(lambda: diag['rejected.pose_stamp_backwards'] > before)
    probe.spin_for(0.3)
    assert 1 <= diag['rejected.pose_stamp_backwards'] - before <= 3
    probe.spin_for(0.2)
    assert roots_at(clouds, BAD_INPUT_PARAMS, here)
    # An unstamped pose is not ordered: accepted.
    assert probe.spin_until(lambda: pub.publish(pose_msg((0, 0, 0))) or roots_at(
        clouds, BAD_INPUT_PARAMS, (0, 0, 0)))


def test_a_jump_beyond_teleport_distance_resets_the_strands_at_the_new_pose(node, probe):
    clouds, diag = Clouds(probe), Diagnostics(probe)
    pub = matched_publisher(probe, PoseStamped, '/head_pose', RELIABLE)
    assert probe.spin_until(lambda: pub.publish(pose_msg((0, 0, 0))) or roots_at(
        clouds, BAD_INPUT_PARAMS, (0, 0, 0)))
    probe.spin_for(0.3)
    values = diag.fresh(probe)
    teleports, resets = values['teleports'], values['strand_resets']
    far = (2.0, 0.0, 0.5)                   # 2.06 m > pose.teleport_distance = 0.5 m
    clouds.recent.clear()
    pub.publish(pose_msg(far))
    assert probe.spin_until(lambda: roots_at(clouds, BAD_INPUT_PARAMS, far))
    # The first cloud at the new pose is the rest shape there (a few steps of sag: on a busy
    # machine the first one received may come a few steps after the reset), not strands
    # whipped across 2 m (they would trail the roots by up to 2 m). Exactly one step: below.
    m = BAD_INPUT_PARAMS['groom.particles_per_strand']
    anchors = rest_world(BAD_INPUT_PARAMS, far)
    first = next(g for g in clouds.recent if np.abs(g[::m] - anchors[::m]).max() < 1e-3)
    assert np.abs(first - anchors).max() < 0.05
    assert probe.spin_until(lambda: diag['teleports'] == teleports + 1)
    assert diag['strand_resets'] == resets
    # A smaller move is motion, not a teleport.
    pub.publish(pose_msg((2.3, 0.0, 0.5)))
    assert probe.spin_until(lambda: roots_at(clouds, BAD_INPUT_PARAMS, (2.3, 0.0, 0.5)))
    probe.spin_for(0.5)
    assert diag['teleports'] == teleports + 1
    send(probe, pub, [pose_msg((0, 0, 0))])


def test_bad_wetness_is_rejected_or_clamped(node, probe):
    clouds, diag = Clouds(probe), Diagnostics(probe)
    pub = matched_publisher(probe, Float32, '/wetness', RELIABLE)
    assert probe.spin_until(lambda: clouds.last is not None)
    before = diag.fresh(probe)
    start = len(node.output())
    send(probe, pub, [Float32(data=v) for v in (float('nan'), float('inf'), -float('inf'))])
    assert probe.spin_until(lambda: diag['rejected.wetness_non_finite']
                            - before['rejected.wetness_non_finite'] == 3)
    assert clouds.last_saturation < 0.05            # still dry: nothing got through
    send(probe, pub, [Float32(data=7.0)])           # clamped to 1: the hair gets wet
    assert probe.spin_until(lambda: clouds.last_saturation > 0.2, timeout=20.0)
    send(probe, pub, [Float32(data=-3.0)])          # clamped to 0
    assert probe.spin_until(lambda: diag['rejected.wetness_clamped']
                            - before['rejected.wetness_clamped'] == 2)
    log = '\n'.join(new_lines(node, start))
    assert 'wetness nan rejected' in log and 'wetness 7.0 is outside [0, 1]; clamped' in log
    assert clouds.all_finite


def test_run_time_parameter_changes_are_refused_with_the_reason(node, probe):
    wrong_type = set_param(probe, 'substeps', 'four', ParameterType.PARAMETER_STRING)
    assert not wrong_type.successful
    assert all(w in wrong_type.reason for w in ("'substeps'", "'four'", 'int in [1, 32]'))
    out_of_range = set_param(probe, 'substeps', 0, ParameterType.PARAMETER_INTEGER)
    assert not out_of_range.successful
    assert all(w in out_of_range.reason for w in ('substeps', '0', '32'))
    choice = set_param(probe, 'cohesion.kernel', 'cubic', ParameterType.PARAMETER_STRING)
    assert not choice.successful and 'shifted, remapped, literal' in choice.reason
    yaml_bool = set_param(probe, 'frame_id', True, ParameterType.PARAMETER_BOOL)
    assert not yaml_bool.successful and 'quote the string' in yaml_bool.reason
    read_only = set_param(probe, 'groom.particles_per_strand', 8,
                          ParameterType.PARAMETER_INTEGER)
    assert not read_only.successful and 'read-only' in read_only.reason.lower()
    assert set_param(probe, 'substeps', 3, ParameterType.PARAMETER_INTEGER).successful
    assert set_param(probe, 'substeps', 2, ParameterType.PARAMETER_INTEGER).successful


def test_a_rate_the_machine_cannot_hold_is_reported_and_warned_about(node, probe):
    diag = Diagnostics(probe)
    start = len(node.output())
    # 60 x 12 at 60 Hz holds its rate (a moment's hiccup of a shared machine may not; the
    # first period, with the start-up in it, is OK whatever its rate).
    assert probe.spin_until(lambda: diag.level == DiagnosticStatus.OK and diag[
        'steps_per_second'] >= 0.95 * SMALL['rate_hz'], timeout=10.0)
    assert diag.message == 'running'
    # 1 kHz: 1 ms for a step, its messages and the executor (this machine makes some 220).
    assert set_param(probe, 'rate_hz', 1000.0, ParameterType.PARAMETER_DOUBLE).successful
    try:
        diag.fresh(probe)                      # the period in which the rate changed
        slow = diag.fresh(probe)
        assert diag.level == DiagnosticStatus.WARN and diag.message == 'slower than real time'
        assert slow['rate_hz'] == 1000.0 and slow['steps_per_second'] < 950.0, slow
        assert probe.spin_until(lambda: any(
            'below rate_hz 1000' in line for line in new_lines(node, start)), timeout=10.0)
    finally:
        assert set_param(probe, 'rate_hz', SMALL['rate_hz'],
                         ParameterType.PARAMETER_DOUBLE).successful
    diag.fresh(probe)                          # the period in which it changed back
    assert probe.spin_until(lambda: diag.level == DiagnosticStatus.OK, timeout=10.0)


def test_a_rerun_sink_that_cannot_open_is_one_error_and_publishing_goes_on(node, probe):
    clouds = Clouds(probe)
    errors = [line for line in node.output().splitlines() if 'Rerun logging is off' in line]
    assert len(errors) == 1 and 'nonexistent_wethair_dir' in errors[0]
    assert probe.spin_until(lambda: clouds.count >= 10)
    assert clouds.all_finite


# --- throttling and fault injection in this process --------------------------------------------
FAULT_DOMAIN = 82


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=FAULT_DOMAIN)
    yield ctx
    rclpy.shutdown(context=ctx)


def capture_statuses(node):
    """The list that ``node``'s /diagnostics statuses go to from now on (not to DDS)."""
    statuses = []
    node.diag_pub.publish = lambda msg: statuses.append(msg.status[0])
    return statuses


def make_node(context, **params):
    values = {**SMALL, **params}
    return WetHairNode(context=context,
                       parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])


def test_warnings_are_throttled_per_kind_and_say_how_many_were_hidden(context, capfd,
                                                                      monkeypatch):
    node = make_node(context)
    try:
        capfd.readouterr()
        for _ in range(500):
            node._on_pose(pose_msg((float('nan'), 0, 0)))
            node._on_pose(pose_msg((0, 0, 0), frame='map'))
            node._on_wetness(Float32(data=float('nan')))
        first = capfd.readouterr().err
        assert first.count('head position is not finite') == 1
        assert first.count("frame 'map' rejected") == 1        # one kind does not hide another
        assert first.count('wetness nan rejected') == 1
        assert node.rejected['pose_non_finite'] == node.rejected['pose_frame'] == 500
        monkeypatch.setattr(node_module, 'WARN_THROTTLE_S', 0.05)
        time.sleep(0.06)
        node._on_pose(pose_msg((float('nan'), 0, 0)))
        assert '(499 more since the last such warning)' in capfd.readouterr().err
    finally:
        node.destroy_node()


def test_more_threads_than_numba_has_are_capped_with_a_warning(context, capfd):
    available = numba.config.NUMBA_NUM_THREADS
    node = make_node(context, threads=available + 3)
    try:
        err = capfd.readouterr().err
        assert f'on {available} kernel thread(s)' in err
        assert f'threads = {available + 3}, but the kernels have {available}' in err
        statuses = capture_statuses(node)
        node._publish_diagnostics()
        assert diagnostic_values(statuses[-1])['threads'] == available
        node._apply_parameters([Parameter('threads', value=1)])     # live: one thread
        node._tick()
        node._publish_diagnostics()
        assert diagnostic_values(statuses[-1])['threads'] == 1
    finally:
        node.destroy_node()


def test_packing_on_the_pair_path_is_warned_about(context, capfd):
    """``collision.packing`` needs the volume: on the pair path it is said, at start and live."""
    node = make_node(context, **{'collision.packing': True, 'interactions': 'pairs'})
    try:
        assert 'collision.packing acts on the volume path only' in capfd.readouterr().err
        node._apply_parameters([Parameter('interactions', value='volume')])
        assert 'collision.packing' not in capfd.readouterr().err
        assert node.sim.cohesion.push > 0.0
    finally:
        node.destroy_node()


def test_a_pose_in_another_frame_is_accepted_when_frame_checks_are_off(context):
    node = make_node(context, **{'pose.check_frame': False})
    try:
        node._on_pose(pose_msg((0.1, 0.0, 0.0), frame='map'))
        assert node.rejected['pose_frame'] == 0
        assert node._pending_pose[0][0] == pytest.approx(0.1)
    finally:
        node.destroy_node()


def test_a_first_pose_far_from_the_start_teleports(context):
    node = make_node(context)
    try:
        far = (3.0, 0.0, 0.0)
        node._on_pose(pose_msg(far))
        node._tick()
        assert node.teleports == 1 and node.sim.strand_resets == 0
        assert np.abs(node.sim.state.x - rest_world(SMALL, far)).max() < 0.005
    finally:
        node.destroy_node()


def test_a_clock_that_goes_back_restarts_the_stamp_order(context):
    node = make_node(context, use_sim_time=True)
    try:
        clock = node.get_clock()
        clock.set_ros_time_override(Time(seconds=100))
        node._on_pose(pose_msg((0.1, 0, 0), stamp=100.0))
        clock.set_ros_time_override(Time(seconds=100.5))
        node._on_pose(pose_msg((0.2, 0, 0), stamp=99.0))      # out of order: refused
        assert node.rejected['pose_stamp_backwards'] == 1
        assert node._pending_pose[0][0] == pytest.approx(0.1)
        clock.set_ros_time_override(Time(seconds=10))         # a replayed bag starts over
        node._on_pose(pose_msg((0.3, 0, 0), stamp=10.0))
        assert node.rejected['pose_stamp_backwards'] == 1
        assert node._pending_pose[0][0] == pytest.approx(0.3)
    finally:
        node.destroy_node()


def spin_node(node, listener, seconds=None, until=None, timeout=10.0):
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    executor.add_node(listener.node)
    deadline = time.monotonic() + (seconds if seconds is not None else timeout)
    try:
        while time.monotonic() < deadline:
            if until is not None and until():
                return True
            executor.spin_once(timeout_sec=0.02)
        return until() if until is not None else True
    finally:
        executor.remove_node(node)
        executor.remove_node(listener.node)
        executor.shutdown()


class Listener:
    """A subscriber node in the same context as the node under test."""

    def __init__(self, context):
        self.node = rclpy.create_node('listener', context=context)
        self.clouds = []
        self.node.create_subscription(PointCloud2, '/hair/points', self._on, 10)

    def _on(self, msg):
        pts = decode_point_cloud(msg)
        self.clouds.append(pts)


def cloud_is_finite(pts):
    return all(np.isfinite(pts[k]).all() for k in ('x', 'y', 'z', 'saturation', 'density'))


def test_poisoned_particles_reset_their_strand_and_nothing_non_finite_is_published(
        context, capfd):
    # One step of at most one period (the step simulates the time since the last one).
    node = make_node(context, **{'wetness.initial': 0.8, 'rate_hz': 100.0, 'max_step': 0.01})
    listener = Listener(context)
    try:
        assert spin_node(node, listener, until=lambda: len(listener.clouds) >= 5)
        st = node.sim.state
        capfd.readouterr()
        # Under the step lock: a step of the node's own step thread must not take the poison
        # first (it reset one strand of four there, on a loaded machine).
        with node._sim_lock:
            st.x[5 * M + 3] = np.nan                    # strand 5: a NaN in the middle
            st.x[7 * M + M - 1, 2] = np.inf             # strand 7: an infinite tip
            st.v[9 * M + 5] = (1e6, 0.0, 0.0)           # strand 9: absurdly fast
            st.saturation[11 * M + 4] = np.nan          # strand 11: its water
            node._step()
        assert '4 strand(s) reset to the rest pose' in capfd.readouterr().err
        statuses = capture_statuses(node)
        node._publish_diagnostics()
        assert statuses[-1].level == DiagnosticStatus.WARN
        assert statuses[-1].message == 'strands were reset'
        assert diagnostic_values(statuses[-1])['strand_resets'] == 4
        # The strands with bad particles are back at their rest shape (one step of sag); the
        # one with bad water has the wetness profile back (S = 0.8 * arc).
        assert node.sim.strand_resets == 4 and node.unpublished_non_finite == 0
        x = node.sim.state.x.reshape(-1, M, 3)
        deviation = np.abs(x - rest_world(SMALL, (0, 0, 0)).reshape(-1, M, 3)).max(axis=(1, 2))
        assert np.all(deviation[[5, 7, 9]] < 0.002)
        water = node.sim.state.saturation.reshape(-1, M)[11]
        assert np.all(np.isfinite(water))
        assert np.abs(water - 0.8 * node.sim.state.arc.reshape(-1, M)[11]).max() < 0.05
        received = len(listener.clouds)
        assert spin_node(node, listener, until=lambda: len(listener.clouds) >= received + 5)
        assert node.sim.strand_resets == 4 and node.unpublished_non_finite == 0
        assert all(cloud_is_finite(pts) for pts in listener.clouds)
        node._publish_diagnostics()                 # a period without resets: not sticky
        assert statuses[-1].message != 'strands were reset'
        assert diagnostic_values(statuses[-1])['strand_resets'] == 4
    finally:
        listener.node.destroy_node()
        node.destroy_node()


def test_a_non_finite_output_is_never_published(context):
    node = make_node(context)
    listener = Listener(context)
    try:
        assert spin_node(node, listener, until=lambda: len(listener.clouds) >= 3)
        step = node.sim.step

        def broken_step(dt, substeps):   # a fault the guard does not know about, after it
            step(dt, substeps)
            node.sim.output.density[3] = np.nan
        node.sim.step = broken_step
        received = len(listener.clouds)
        assert spin_node(node, listener, until=lambda: node.unpublished_non_finite >= 10)
        spin_node(node, listener, seconds=0.1)            # deliver anything in flight
        assert len(listener.clouds) <= received + 1       # one may have been in flight
        node.sim.step = step
        assert spin_node(node, listener, until=lambda: len(listener.clouds) >= received + 3)
        assert all(cloud_is_finite(pts) for pts in listener.clouds)
    finally:
        listener.node.destroy_node()
        node.destroy_node()


def test_messages_are_built_only_while_someone_subscribes(context, monkeypatch):
    built = collections.Counter()
    for name in ('build_point_cloud', 'build_marker_array_serialized'):
        def counting(*args, _build=getattr(node_module, name), _name=name, **kwargs):
            built[_name] += 1
            return _build(*args, **kwargs)
        monkeypatch.setattr(node_module, name, counting)
    node = make_node(context, **{'markers.decimation': 1})
    nobody = types.SimpleNamespace(node=rclpy.create_node('nobody', context=context))
    listener = None
    try:
        assert spin_node(node, nobody, until=lambda: node.sim.steps >= 20)
        assert not built                      # 20 steps, no subscriber: nothing built
        listener = Listener(context)          # hair/points only
        assert spin_node(node, listener, until=lambda: len(listener.clouds) >= 3)
        assert built['build_point_cloud'] >= 3
        assert built['build_marker_array_serialized'] == 0    # still nobody on hair/markers
    finally:
        nobody.node.destroy_node()
        if listener is not None:
            listener.node.destroy_node()
        node.destroy_node()


def test_a_rerun_sink_that_fails_while_running_stops_only_rerun(context, tmp_path, capfd):
    path = tmp_path / 'failing.rrd'
    node = make_node(context, **{'rerun.mode': 'file', 'rerun.path': str(path),
                                 'rerun.decimation': 1})
    listener = Listener(context)
    try:
        assert spin_node(node, listener, until=lambda: node.rerun.frames_logged >= 5)

        def disk_full(*args):
            raise OSError(28, 'No space left on device')
        node.rerun._log_hair = disk_full
        capfd.readouterr()
        received = len(listener.clouds)
        assert spin_node(node, listener, until=lambda: len(listener.clouds) >= received + 20)
        err = capfd.readouterr().err
        assert err.count('Rerun logging is off') == 1 and 'No space left' in err
        assert not node.rerun.active
        node.rerun.close()
        ok, text = rrd_verifies(path)      # what was written before the failure is kept
        assert ok, text
    finally:
        listener.node.destroy_node()
        node.destroy_node()


# --- parameters and hair files at startup --------------------------------------------------
STARTUP_DOMAIN = 83


def hair_files(directory):
    good = straight_groom(directory / 'good.hair', 30)     # roots on a head, as published
    data = good.read_bytes()
    (directory / 'truncated.hair').write_bytes(data[:len(data) // 2])
    (directory / 'corrupt.hair').write_bytes(b'JUNK' + data[4:])


def yaml_text(values):
    lines = ['wethair:', '  ros__parameters:']
    lines += [f'    {k}: {v}' for k, v in values.items()]
    return '\n'.join(lines) + '\n'


def params_file(directory, case, values):
    """A YAML parameter file of a small groom with ``values`` (as written in YAML)."""
    values = {'rerun.mode': 'none', 'groom.particles_per_strand': 8, **values}
    values = {k: str(v).replace('{dir}', str(directory)) for k, v in values.items()}
    path = directory / f'{case}.yaml'
    path.write_text(yaml_text(values))
    return path


@pytest.fixture(scope='module')
def hair_dir(tmp_path_factory):
    directory = tmp_path_factory.mktemp('startup')
    hair_files(directory)
    return directory


# (YAML values as written in the file, words the error must contain)
STARTUP_CASES = {
    'wrong_type': ({'rate_hz': '"fast"'}, ["'rate_hz'", "'fast'", 'double in [1.0, 1000.0]']),
    'out_of_range': ({'substeps': 0}, ["'substeps'", '= 0', 'int in [1, 32]']),
    'out_of_range_double': ({'rate_hz': 5000.0}, ["'rate_hz'", '5000.0', '[1.0, 1000.0]']),
    'not_a_number': ({'cohesion.delta': '.nan'}, ["'cohesion.delta'", 'nan', '[0.0, 10.0]']),
    'bad_choice': ({'cohesion.kernel': 'cubic'},
                   ["'cohesion.kernel'", "'cubic'", 'one of shifted, remapped, literal']),
    'yaml_bool_for_a_string': ({'frame_id': 'yes'},
                               ["'frame_id'", 'bool True', 'quote the string', 'string']),
    'no_hair_file': ({'groom.kind': 'file'}, ["'groom.file'", 'must name a .hair or USD file']),
    'missing_hair_file': ({'groom.kind': 'file', 'groom.file': '{dir}/missing.hair'},
                          ["'groom.file'", 'missing.hair', 'cannot read']),
    'truncated_hair_file': ({'groom.kind': 'file', 'groom.file': '{dir}/truncated.hair'},
                            ["'groom.file'", 'truncated.hair', 'truncated', 'bytes']),
    'corrupt_hair_file': ({'groom.kind': 'file', 'groom.file': '{dir}/corrupt.hair'},
                          ["'groom.file'", 'corrupt.hair', 'bad magic']),
}


@pytest.mark.parametrize('case', sorted(STARTUP_CASES))
def test_a_bad_parameter_file_is_refused_naming_parameter_value_and_what_is_allowed(
        hair_dir, context, case):
    config = params_file(hair_dir, case, STARTUP_CASES[case][0])
    with pytest.raises(node_module.ConfigError) as error:
        WetHairNode(context=context, cli_args=['--ros-args', '--params-file', str(config)])
    for words in STARTUP_CASES[case][1]:
        assert words in str(error.value), (words, str(error.value))


def test_the_executable_exits_2_on_a_bad_file_and_starts_on_a_good_one(hair_dir):
    """``main``: one fatal line, no traceback, exit 2; a good .hair file runs and exits 0."""
    cases = {'wrong_type': STARTUP_CASES['wrong_type'][0],
             'corrupt_hair_file': STARTUP_CASES['corrupt_hair_file'][0],
             'good_hair_file': {'groom.kind': 'file', 'groom.file': '{dir}/good.hair',
                                'groom.segment_length': 0.0}}
    procs = {}
    for case, values in cases.items():           # all at once: start-up is mostly imports
        config = params_file(hair_dir, case, values)
        log = hair_dir / f'{case}.log'
        with log.open('w') as out:
            procs[case] = (subprocess.Popen(
                [sys.executable, '-m', 'wethair_ros.node', '--ros-args', '--params-file',
                 str(config)], env=child_env(STARTUP_DOMAIN), cwd=str(REPO), stdout=out,
                stderr=subprocess.STDOUT), log)
    good, good_log = procs.pop('good_hair_file')
    try:
        wait_for(good_log, 'simulating', good)
    finally:
        good.send_signal(signal.SIGINT)
    assert good.wait(timeout=30) == 0, good_log.read_text()
    assert 'simulating 30 strands x 8 particles' in good_log.read_text()
    for case, (proc, log) in procs.items():
        code, out = proc.wait(timeout=60), log.read_text()
        fatal = [line for line in out.splitlines() if 'cannot start' in line]
        assert code == 2 and len(fatal) == 1 and 'Traceback' not in out, out
        assert all(words in fatal[0] for words in STARTUP_CASES[case][1]), fatal[0]


def test_yaml_misreads_of_allowed_strings_are_refused_with_a_hint_to_quote(tmp_path, context):
    """rcl's YAML parser turns unquoted yes/no/on/off/y/n into booleans.

    Found so far: ``groom.file_up_axis: y`` (a choice) is read as ``true``. Such a value must
    be refused at start-up with the hint to quote it (config/wethair.yaml quotes every string).
    """
    values = {}
    for param in parameters.PARAMETERS:
        if isinstance(param.default, str):
            for k, choice in enumerate(param.choices or [param.default]):
                if choice:
                    values[f'{param.name}.c{k}'] = (param, choice)
    config = tmp_path / 'strings.yaml'
    config.write_text(yaml_text({name: choice for name, (_, choice) in values.items()}))
    reader = rclpy.create_node('wethair', context=context,
                               cli_args=['--ros-args', '--params-file', str(config)],
                               automatically_declare_parameters_from_overrides=True)
    try:
        for name, (param, choice) in values.items():
            read = reader.get_parameter(name).value
            if read != choice:
                assert 'quote the string' in node_module._reason(param, read), (name, read)
    finally:
        reader.destroy_node()


# --- signals ---------------------------------------------------------------------------------
SIGNAL_DOMAIN = 84
# (signal, moment): 'running' at a random moment of the run; 'compiling' inside the kernel
# compilation (a fresh numba cache), before the node opens anything; 'starting' anywhere from
# the Rerun file's creation on; 'twice' a second signal while the first one shuts the node down.
SIGNAL_CASES = [('SIGINT', 'running'), ('SIGTERM', 'running'), ('SIGTERM', 'compiling'),
                ('SIGINT', 'compiling'), ('SIGINT', 'starting'), ('SIGINT', 'twice')]


def wait_for(path, words, proc, timeout=120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if words in path.read_text():
            return
        assert proc.poll() is None, path.read_text()
        time.sleep(0.01)
    raise TimeoutError(f'{words!r} not in the log:\n{path.read_text()}')


def signal_run(directory, name, moment, delay):
    """Start a node writing a Rerun file, signal it; ``(exit code, rrd as expected, text)``.

    The recording verifies; during the compilation none is written (nor any ``.part``).
    """
    rrd, log = directory / 'run.rrd', directory / 'node.log'
    params = {'groom.strands': 100, 'groom.particles_per_strand': 16, 'rerun.mode': 'file',
              'rerun.path': str(rrd), 'rerun.decimation': 1}
    env = child_env(SIGNAL_DOMAIN)
    if moment == 'compiling':           # the kernels really compile (tens of seconds)
        env['NUMBA_CACHE_DIR'] = str(directory / 'numba')
    cmd = [sys.executable, '-m', 'wethair_ros.node', '--ros-args']
    for key, value in params.items():
        cmd += ['-p', f'{key}:={value}']
    with log.open('w') as out:
        proc = subprocess.Popen(cmd, env=env, cwd=str(REPO), stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        wait_for(log, {'running': 'simulating', 'twice': 'simulating', 'compiling': 'compiling',
                       'starting': 'Rerun'}[moment], proc)
        time.sleep(delay)
        proc.send_signal(getattr(signal, name))
        if moment == 'twice':
            time.sleep(0.005)
            proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = log.read_text()
    if moment == 'compiling':
        if 'kernels ready' in out:
            return None, False, 'the signal came after the compilation:\n' + out
        written = sorted(p.name for p in directory.iterdir() if p.name.startswith('run.rrd'))
        return code, not written, f'{name} during the compilation: wrote {written}\n{out}'
    ok, text = rrd_verifies(rrd)
    return code, ok, f'{name} after {delay:.2f} s ({moment}): {text}\n{out}'


@pytest.fixture(scope='module')
def signal_results(tmp_path_factory):
    """Every case of ``SIGNAL_CASES`` at once, each node in its own process."""
    rng = np.random.default_rng()
    delays = {'running': (0.1, 1.5), 'twice': (0.3, 0.3), 'compiling': (0.2, 2.0),
              'starting': (0.0, 1.0)}
    with concurrent.futures.ThreadPoolExecutor(len(SIGNAL_CASES)) as pool:
        futures = {case: pool.submit(signal_run, tmp_path_factory.mktemp('signal'), *case,
                                     rng.uniform(*delays[case[1]]))
                   for case in SIGNAL_CASES}
        return {case: future.result() for case, future in futures.items()}


@pytest.mark.parametrize('name, moment', SIGNAL_CASES)
def test_a_signal_at_any_moment_exits_0_with_a_rerun_file_that_verifies(signal_results, name,
                                                                        moment):
    """Also inside numba's compiler, whose ctypes callbacks drop an exception raised there."""
    code, ok, text = signal_results[(name, moment)]
    assert code == 0, text
    assert ok, text


# --- load and soak ---------------------------------------------------------------------------
SOAK = ['-m', 'wethair_ros.tools.soak']
# Runs in real time even on a shared, busy 2-core machine (the full 1000 x 32 does not).
REAL_TIME_GROOM = ('--strands', '60', '--particles', '12')


def run_soak(tmp_path, *args, timeout=600):
    """``python -m wethair_ros.tools.soak`` with ``args``; ``(its output, its measurements)``."""
    json_path = tmp_path / 'soak.json'
    run = subprocess.run([sys.executable, *SOAK, *args, '--json', str(json_path)],
                         cwd=str(REPO), capture_output=True, text=True, timeout=timeout)
    print(run.stdout[-6000:])
    assert json_path.exists(), run.stdout[-6000:] + run.stderr[-6000:]
    return run, json.loads(json_path.read_text())


def check_soak(run, m, lag_quantile):
    """The issue's numbers: memory, rate, lag, queues, finiteness, exit code.

    Step rate and lag are judged only when the machine had a free core (soak.py reports them
    either way): on a shared, overloaded machine they measure the neighbours.
    """
    assert m['node_exit'] == 0
    assert m['non_finite_values'] == 0 and m['unpublished_non_finite'] == 0
    assert m['rss_growth'] <= 0.05
    if m['timing_checked']:
        assert abs(m['steps_per_second_mean'] - m['rate_hz']) <= 0.05 * m['rate_hz']
        assert m['lag_over_max_fraction'] <= lag_quantile
        # The pose is taken when a step starts and its roots go out when it ends: a typical
        # cloud lags by the step's own duration, plus at most half a step of waiting.
        assert m['lag_steps_median'] <= m['step_ms_mean'] * m['rate_hz'] / 1e3 + 0.5
        assert m['lag_steps_last_third'] <= m['lag_steps_first_third'] + 0.5
    else:
        warnings.warn(f"machine busy (load average {m['load_average_max']:.1f} on "
                      f"{m['cores']} cores): step rate {m['steps_per_second_mean']:.1f}/s and "
                      f"lag (p99 {m['lag_steps_p99']:.2f} steps) reported, not judged")
    # Queues: keep-last, so they cannot grow; the node sees a fresh pose every step it makes
    # (the step rate itself is judged above) and the poses it uses do not get older.
    assert m['poses_taken_per_second'] >= 0.98 * m['steps_per_second_mean']
    assert m['pose_age_ms_last_third'] <= m['pose_age_ms_first_third'] + 1e3 / m['rate_hz']
    assert m['saturation_max'] - m['saturation_min'] > 0.1     # it did wet and dry
    assert m['refined_max'] > 0                                # the refinement pool was used
    assert run.returncode == 0 and 'RESULT: PASS' in run.stdout, m['failures']


def test_soak_2_minutes_under_1khz_poses_and_500hz_wetness(tmp_path):
    """The CI soak, also the load test: 2 min of 1 kHz poses, 500 Hz wetness, wet/dry cycles.

    A neighbour on a shared runner can take a core for a moment: 1 % of the clouds may lag
    more than 2 steps (the soak's --lag-quantile; the 60 s strict run below allows none).
    """
    run, m = run_soak(tmp_path, '--minutes', '2', *REAL_TIME_GROOM, '--wetness-period', '30',
                      '--warmup', '20', '--sample', '2', '--domain', '85',
                      '--lag-quantile', '0.01')
    check_soak(run, m, lag_quantile=0.01)


def default_scene():
    """soak.py arguments for the node's default groom and rate."""
    d = parameters.defaults()
    return ('--strands', str(d['groom.strands']), '--particles',
            str(d['groom.particles_per_strand']), '--rate', str(d['rate_hz']))


@pytest.mark.slow
def test_load_60s_default_scene_holds_its_rate_and_lags_at_most_2_steps(tmp_path):
    """The issue's load test at the shipped default, judged even though the machine is busy.

    The load generator runs on the same two cores (a third of one), so this checks that the
    default leaves the node that much headroom. (1,000 x 32 at 60 Hz cannot hold its rate on
    two cores at all: the README's Limitations.)
    """
    run, m = run_soak(tmp_path, '--minutes', '1.25', '--warmup', '15', '--sample', '2',
                      *default_scene(), '--domain', '87', '--strict-timing')
    check_soak(run, m, lag_quantile=0.0)


@pytest.mark.slow
def test_soak_30_minutes_full_scene(tmp_path):
    run, m = run_soak(tmp_path, '--minutes', '30', '--domain', '88', timeout=2400)
    check_soak(run, m, lag_quantile=0.01)
