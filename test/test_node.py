"""The node over real DDS: a probe node in this process talks to the node in another."""

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float32
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ros_helpers import NodeProcess, Probe
from wethair_ros import parameters
from wethair_ros.messages import decode_point_cloud
from wethair_ros.sim.simulator import HairSimulator
from wethair_ros.sim.transforms import quat_from_axis_angle, quat_to_matrix

pytestmark = pytest.mark.ros
DOMAIN = 71
PARAMS = {'groom.strands': 60, 'groom.particles_per_strand': 12, 'rerun.mode': 'none',
          'rate_hz': 60.0, 'markers.decimation': 1}


@pytest.fixture(scope='module')
def node():
    proc = NodeProcess(DOMAIN, PARAMS)
    proc.wait_ready()
    yield proc
    assert proc.stop() == 0, proc.output()


@pytest.fixture
def probe():
    p = Probe(DOMAIN)
    yield p
    p.close()


class Latest:
    """Keeps the last message of a subscription."""

    def __init__(self, probe, msg_type, topic, qos=1):
        self.msg = None
        self.count = 0
        probe.node.create_subscription(msg_type, topic, self._on, qos)

    def _on(self, msg):
        self.msg = msg
        self.count += 1


def pose_msg(position, quat, frame='world'):
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = map(float, quat)
    return msg


def set_param(probe, name, value, ptype):
    client = probe.node.create_client(SetParameters, '/wethair/set_parameters')
    field = {ParameterType.PARAMETER_DOUBLE: 'double_value',
             ParameterType.PARAMETER_INTEGER: 'integer_value',
             ParameterType.PARAMETER_STRING: 'string_value',
             ParameterType.PARAMETER_BOOL: 'bool_value'}[ptype]
    value_msg = ParameterValue(type=ptype, **{field: value})
    result = probe.call(client, SetParameters.Request(
        parameters=[Parameter(name=name, value=value_msg)]))
    return result.results[0]


def test_point_cloud_layout_and_counts(node, probe):
    cloud = Latest(probe, PointCloud2, '/hair/points')
    assert probe.spin_until(lambda: cloud.count >= 3)
    msg = cloud.msg
    assert msg.header.frame_id == 'world'
    names = [f.name for f in msg.fields]
    assert names == ['x', 'y', 'z', 'saturation', 'density', 'strand', 'refined', 'rgb']
    pts = decode_point_cloud(msg)
    guides = 60 * 12
    assert len(pts) == msg.width == guides + int(pts['refined'].sum())
    assert np.count_nonzero(pts['refined'] == 0) == guides
    assert np.all(np.isfinite(pts['x'])) and np.all(np.isfinite(pts['saturation']))
    assert set(np.unique(pts['strand'])) == set(range(60))


def test_roots_follow_the_published_pose(node, probe):
    cloud = Latest(probe, PointCloud2, '/hair/points')
    pub = probe.node.create_publisher(PoseStamped, '/head_pose', qos_profile_sensor_data)
    position = np.array([0.3, -0.2, 0.1])
    quat = quat_from_axis_angle([0.0, 0.0, 1.0], 0.6)
    groom = HairSimulator(parameters.simulator_values(PARAMS)).groom
    anchors = groom.rest_local[groom.strand_offset] @ quat_to_matrix(quat).T + position

    def roots_match():
        pub.publish(pose_msg(position, quat))
        if cloud.msg is None:
            return False
        pts = decode_point_cloud(cloud.msg)
        guides = pts[pts['refined'] == 0]
        roots = np.column_stack([guides['x'], guides['y'], guides['z']])[::12]
        return np.abs(roots - anchors).max() < 1e-3
    assert probe.spin_until(roots_match, timeout=20.0)


def test_saturation_follows_wetness(node, probe):
    cloud = Latest(probe, PointCloud2, '/hair/points')
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = probe.node.create_publisher(Float32, '/wetness', reliable)

    def mean_saturation():
        return float(decode_point_cloud(cloud.msg)['saturation'].mean()) if cloud.msg else -1

    assert probe.spin_until(lambda: cloud.msg is not None)
    assert mean_saturation() < 0.05              # starts dry (wetness.initial = 0)
    assert probe.spin_until(lambda: pub.publish(Float32(data=1.0)) or mean_saturation() > 0.2,
                            timeout=30.0)


def test_parameters_accepted_and_rejected(node, probe):
    ok = set_param(probe, 'cohesion.delta', 0.1, ParameterType.PARAMETER_DOUBLE)
    assert ok.successful
    out_of_range = set_param(probe, 'cohesion.delta', -1.0, ParameterType.PARAMETER_DOUBLE)
    assert not out_of_range.successful and 'cohesion.delta' in out_of_range.reason
    wrong_type = set_param(probe, 'rate_hz', 'fast', ParameterType.PARAMETER_STRING)
    assert not wrong_type.successful and 'rate_hz' in wrong_type.reason
    read_only = set_param(probe, 'groom.strands', 10, ParameterType.PARAMETER_INTEGER)
    assert not read_only.successful
    bad_choice = set_param(probe, 'cohesion.kernel', 'cubic', ParameterType.PARAMETER_STRING)
    assert not bad_choice.successful and 'shifted' in bad_choice.reason
    assert set_param(probe, 'cohesion.delta', 0.08, ParameterType.PARAMETER_DOUBLE).successful


def test_reset_service_puts_strands_back(node, probe):
    # Without gravity the rest pose is an equilibrium, so "back to rest" can be checked exactly.
    assert set_param(probe, 'dynamics.gravity', 0.0, ParameterType.PARAMETER_DOUBLE).successful
    cloud = Latest(probe, PointCloud2, '/hair/points')
    pub = probe.node.create_publisher(PoseStamped, '/head_pose', qos_profile_sensor_data)
    groom = HairSimulator(parameters.simulator_values(PARAMS)).groom

    def deviation():
        pts = decode_point_cloud(cloud.msg)
        guides = pts[pts['refined'] == 0]
        return np.abs(np.column_stack([guides['x'], guides['y'], guides['z']])
                      - groom.rest_local).max()
    # Swing the head to move the hair, then back to the rest pose (best effort: said more than
    # once). How far the hair is left from rest depends on where the swing's last steps fell
    # (9 mm once, in a CI run); swing again, up to three times, until it is over 1 cm away.
    for _ in range(3):
        for k in range(40):
            pub.publish(pose_msg([0, 0, 0], quat_from_axis_angle([0, 0, 1], 0.8 * (k % 2))))
            probe.spin_for(0.03)
        for _ in range(10):
            pub.publish(pose_msg([0, 0, 0], [0, 0, 0, 1]))
            probe.spin_for(0.02)
        if deviation() > 0.01:
            break
    assert deviation() > 0.01                     # the hair really was moved
    client = probe.node.create_client(Trigger, '/wethair/reset')
    response = probe.call(client, Trigger.Request())
    assert response.success and 'reset' in response.message
    start = cloud.count
    assert probe.spin_until(lambda: cloud.count >= start + 2)   # skip one already in flight
    assert deviation() < 1e-3
    assert set_param(probe, 'dynamics.gravity', 9.81, ParameterType.PARAMETER_DOUBLE).successful


def test_markers_have_stable_ids(node, probe):
    markers = Latest(probe, MarkerArray, '/hair/markers')
    assert probe.spin_until(lambda: markers.count >= 1)
    first = [(m.ns, m.id) for m in markers.msg.markers if m.action == 0]
    n = markers.count
    assert probe.spin_until(lambda: markers.count > n)
    second = [(m.ns, m.id) for m in markers.msg.markers if m.action == 0]
    assert first == second
    assert ('head', 0) in first


def test_two_namespaced_instances_stay_apart(probe):
    a = NodeProcess(DOMAIN, {**PARAMS, 'groom.strands': 20}, namespace='/robot1')
    b = NodeProcess(DOMAIN, {**PARAMS, 'groom.strands': 30}, namespace='/robot2')
    try:
        a.wait_ready()
        b.wait_ready()
        ca = Latest(probe, PointCloud2, '/robot1/hair/points')
        cb = Latest(probe, PointCloud2, '/robot2/hair/points')
        assert probe.spin_until(lambda: ca.count >= 2 and cb.count >= 2)
        pa, pb = decode_point_cloud(ca.msg), decode_point_cloud(cb.msg)
        assert np.count_nonzero(pa['refined'] == 0) == 20 * 12
        assert np.count_nonzero(pb['refined'] == 0) == 30 * 12
        # A pose sent to robot1 moves robot1's roots only.
        pub = probe.node.create_publisher(PoseStamped, '/robot1/head_pose',
                                          qos_profile_sensor_data)

        def moved():
            pub.publish(pose_msg([1.0, 0, 0], [0, 0, 0, 1]))
            return decode_point_cloud(ca.msg)['x'][0] > 0.5
        assert probe.spin_until(moved)
        assert decode_point_cloud(cb.msg)['x'][0] < 0.5
        # Both report on the one /diagnostics, under names an aggregator keeps apart.
        names = set()
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: names.update(
            s.name for s in msg.status if s.hardware_id.startswith('/robot')), 10)
        assert probe.spin_until(lambda: len(names) >= 2, timeout=30.0)
        assert names == {'/robot1/wethair: wet hair simulation',
                         '/robot2/wethair: wet hair simulation'}
    finally:
        assert a.stop() == 0
        assert b.stop() == 0
