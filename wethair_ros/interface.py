"""Topics and services of the node, declared once.

The node and the pose player create their publishers, subscriptions and services from this
table (names, types, QoS), and the README's table is generated from it
(``scripts/gen_readme_tables.py``), so the three cannot drift apart. rclpy and the message
packages are imported only when an endpoint is created.
"""

from dataclasses import dataclass
import importlib


@dataclass(frozen=True)
class Qos:
    """A keep-last, volatile QoS: reliable or best effort, with a depth."""

    reliable: bool
    depth: int
    name: str = ''       # the rclpy profile it equals, for the README ('sensor data')

    def __str__(self):
        text = f"{'reliable' if self.reliable else 'best effort'}, depth {self.depth}"
        return f'{self.name} ({text})' if self.name else text

    def profile(self):
        """The ``rclpy.qos.QoSProfile``."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                          reliability=(ReliabilityPolicy.RELIABLE if self.reliable
                                       else ReliabilityPolicy.BEST_EFFORT),
                          durability=DurabilityPolicy.VOLATILE)


SENSOR_DATA = Qos(reliable=False, depth=5, name='sensor data')
LATEST = Qos(reliable=True, depth=1)         # a reader wants the newest state, not a backlog
QUEUED = Qos(reliable=True, depth=10)
SERVICES = Qos(reliable=True, depth=10, name='services default')


@dataclass(frozen=True)
class Endpoint:
    """One topic or service of the ``wethair`` node."""

    name: str
    kind: str          # 'subscription', 'publication' or 'service' (of the node)
    type: str          # 'package/msg/Name' or 'package/srv/Name'
    qos: Qos
    description: str

    def type_class(self):
        """The message or service class of ``type``."""
        package, kind, name = self.type.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), name)

    def publisher(self, node):
        """A publisher of this topic on ``node`` (the node's outputs, the player's inputs)."""
        return node.create_publisher(self.type_class(), self.name, self.qos.profile())

    def subscription(self, node, callback, **kwargs):
        """A subscription to this topic on ``node``; ``kwargs`` go to ``create_subscription``."""
        return node.create_subscription(self.type_class(), self.name, callback,
                                        self.qos.profile(), **kwargs)

    def service(self, node, callback, **kwargs):
        """This service on ``node``; ``kwargs`` go to ``create_service``."""
        return node.create_service(self.type_class(), self.name, callback,
                                   qos_profile=self.qos.profile(), **kwargs)


HEAD_POSE = Endpoint(
    'head_pose', 'subscription', 'geometry_msgs/msg/PoseStamped', SENSOR_DATA,
    'head pose in `frame_id`; roots follow it, substeps interpolate between poses')
WETNESS = Endpoint(
    'wetness', 'subscription', 'std_msgs/msg/Float32', QUEUED,
    'wetness target 0 (dry) .. 1 (soaked); NaN/Inf rejected, others clamped')
POINTS = Endpoint(
    'hair/points', 'publication', 'sensor_msgs/msg/PointCloud2', LATEST,
    'guide + refined particles: x y z saturation density (float32), strand (uint32), refined '
    '(uint8), rgb')
MARKERS = Endpoint(
    'hair/markers', 'publication', 'visualization_msgs/msg/MarkerArray', LATEST,
    "ns `strands`: LINE_LIST markers of 100 strands each coloured by saturation per vertex, "
    "expiring after 4 publish periods (1 s at least) unless refreshed; ns `head`: the head "
    "ellipsoid; a DELETEALL of ns `strands` first when their count shrinks")
RENDER_MARKERS = Endpoint(
    'hair/render_markers', 'publication', 'visualization_msgs/msg/MarkerArray', LATEST,
    'render strands (off by default: `render.markers_decimation`): ns `strands`, LINE_LIST '
    'markers of 100 render strands each coloured by saturation per vertex')
DIAGNOSTICS = Endpoint(
    '/diagnostics', 'publication', 'diagnostic_msgs/msg/DiagnosticArray', QUEUED,
    'every diagnostics.period (1 s), also during a longer step; status name `<node\'s full '
    'name>: wet hair simulation`: step time per stage, publishing time per step, rate, '
    'simulated time per wall second, particle and refined counts, rejected inputs, strand '
    'resets, mean saturation, drips')
RESET = Endpoint(
    '~/reset', 'service', 'std_srvs/srv/Trigger', SERVICES,
    'strands back to the rest pose at the current head pose')

ENDPOINTS = (HEAD_POSE, WETNESS, POINTS, MARKERS, RENDER_MARKERS, DIAGNOSTICS, RESET)


def diagnostic_values(status):
    """The key/value pairs of a ``diagnostic_msgs/DiagnosticStatus`` as a dict.

    Numbers become floats, anything else stays a string (for the readers of ``/diagnostics``:
    the benchmark, the soak, the tests).
    """
    values = {}
    for kv in status.values:
        try:
            values[kv.key] = float(kv.value)
        except ValueError:
            values[kv.key] = kv.value
    return values
