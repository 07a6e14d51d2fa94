"""Topics and services of the node, declared once (README tables are generated from here)."""

from dataclasses import dataclass


@dataclass(frozen=True)
class Endpoint:
    """One topic or service of the ``wethair`` node."""

    name: str
    kind: str          # 'subscription', 'publication' or 'service'
    type: str
    qos: str
    description: str


HEAD_POSE = 'head_pose'
WETNESS = 'wetness'
POINTS = 'hair/points'
MARKERS = 'hair/markers'
RENDER_MARKERS = 'hair/render_markers'
DIAGNOSTICS = '/diagnostics'
RESET = '~/reset'

ENDPOINTS = (
    Endpoint(HEAD_POSE, 'subscription', 'geometry_msgs/msg/PoseStamped',
             'sensor data (best effort, depth 5)',
             'head pose in `frame_id`; roots follow it, substeps interpolate between poses'),
    Endpoint(WETNESS, 'subscription', 'std_msgs/msg/Float32', 'reliable, depth 10',
             'wetness target 0 (dry) .. 1 (soaked); NaN/Inf rejected, others clamped'),
    Endpoint(POINTS, 'publication', 'sensor_msgs/msg/PointCloud2', 'reliable, depth 1',
             'guide + refined particles: x y z saturation density (float32), strand '
             '(uint32), refined (uint8), rgb'),
    Endpoint(MARKERS, 'publication', 'visualization_msgs/msg/MarkerArray', 'reliable, depth 1',
             "ns `strands`: LINE_LIST markers of 100 strands each coloured by saturation per "
             "vertex, expiring after 4 publish periods (1 s at least) unless refreshed; ns "
             "`head`: the head ellipsoid; a DELETEALL of ns `strands` first when their count "
             "shrinks"),
    Endpoint(RENDER_MARKERS, 'publication', 'visualization_msgs/msg/MarkerArray',
             'reliable, depth 1',
             'render strands (off by default: `render.markers_decimation`): ns `strands`, '
             'LINE_LIST markers of 100 render strands each coloured by saturation per vertex'),
    Endpoint(DIAGNOSTICS, 'publication', 'diagnostic_msgs/msg/DiagnosticArray',
             'reliable, depth 10',
             'every diagnostics.period (1 s), also during a longer step; status name '
             '`<node\'s full name>: wet hair simulation`: step time per stage, rate, simulated '
             'time per wall second, particle and refined counts, rejected inputs, strand '
             'resets, mean saturation, drips'),
    Endpoint(RESET, 'service', 'std_srvs/srv/Trigger', 'services default',
             'strands back to the rest pose at the current head pose'),
)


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
