"""ROS 2 node ``wethair_pose_player``: plays a head motion and a wetness schedule.

Publishes ``head_pose`` (geometry_msgs/PoseStamped, sensor-data QoS) at ``rate_hz`` and, unless
``wetness_schedule`` is 'none', ``wetness`` (std_msgs/Float32, reliable, depth 10) at
``wetness_rate_hz``. The motions and schedules are the pure functions of
``wethair_ros.motion``; motion time 0 is the first timer tick (``start_time``), so the pose
stamped ``s`` is ``motion(s - start_time)``. Timers run on the node's clock: wall time, or
/clock with ``use_sim_time``. Changing a motion or wetness parameter at run time restarts that
motion (or schedule) from time 0.

Run: ``python -m wethair_ros.pose_player --ros-args -p motion:=shake -p frequency_hz:=2.0``.
Exits 0 after ``duration`` seconds (0 = run forever), on Ctrl-C or on SIGTERM; exits 2 with a
message naming the parameter when a parameter value is bad.
"""

import math
import sys

from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.time import Time
from std_msgs.msg import Float32

from wethair_ros import interface
from wethair_ros.parameters import Param
from wethair_ros.ros_main import run_node
from wethair_ros.ros_params import descriptor
from wethair_ros.motion import (make_motion, make_wetness_schedule, MOTIONS,
                                MotionFileError, WETNESS_SCHEDULES)

NODE_NAME = 'wethair_pose_player'

PLAYER_PARAMETERS = (
    Param('motion', 'still', 'head motion', choices=MOTIONS),
    Param('motion_file', '', "CSV t,x,y,z,qx,qy,qz,qw replayed when motion is 'file'"),
    Param('motion_loop', True, "replay motion_file in a loop (false: hold the last pose)"),
    Param('amplitude_deg', 20.0, 'nod and shake amplitude', (0.0, 180.0), unit='deg'),
    Param('frequency_hz', 1.0, 'nod/shake oscillations, circle turns or walk strides per second',
          (0.0, 50.0), unit='Hz'),
    Param('radius', 0.1, 'radius of the circle motion', (0.0, 100.0), unit='m'),
    Param('speed', 0.5, 'forward speed of the walk motion', (-10.0, 10.0), unit='m/s'),
    Param('rate_hz', 100.0, 'head_pose messages per second', (1.0, 1000.0), read_only=True,
          unit='Hz'),
    Param('frame_id', 'world', 'header.frame_id of head_pose'),
    Param('wetness_schedule', 'none', "wetness command: none (not published), dry, wet or "
          "cycle (dry, wetting, wet, drying)", choices=WETNESS_SCHEDULES),
    Param('wetness_period', 40.0, 'period of the cycle wetness schedule', (0.1, 1e6), unit='s'),
    Param('wetness_rate_hz', 10.0, 'wetness messages per second', (0.1, 1000.0),
          read_only=True, unit='Hz'),
    Param('duration', 0.0, 'stop and exit 0 after this long (0 = run forever)', (0.0, 1e9),
          read_only=True, unit='s'),
)
BY_NAME = {p.name: p for p in PLAYER_PARAMETERS}
POSITION = 'position'   # double[3], base position of the motion (m); not in the table
MOTION_KEYS = ('motion', 'motion_file', 'motion_loop', 'amplitude_deg', 'frequency_hz',
               'radius', 'speed', POSITION)
WETNESS_KEYS = ('wetness_schedule', 'wetness_period')


def checked_value(name, value):
    """``value`` of player parameter ``name`` converted to its type, or ``ValueError``."""
    if name == POSITION:
        ok = (isinstance(value, (list, tuple)) and len(value) == 3
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
              and all(math.isfinite(v) for v in value))
        if not ok:
            raise ValueError(f"parameter 'position' must be 3 finite numbers [x, y, z] (m), "
                             f"got {value!r}")
        return [float(v) for v in value]
    param = BY_NAME[name]
    reason = param.check(value)
    if reason is not None:
        raise ValueError(reason)
    if name == 'frame_id' and not value:
        raise ValueError("parameter 'frame_id' must not be empty")
    return float(value) if isinstance(param.default, float) else value


def build_motion(config):
    """The motion callable of a player configuration (a ``{name: value}`` dict)."""
    if config['motion'] == 'file' and not config['motion_file']:
        raise ValueError("parameter 'motion_file' must name a CSV when motion is 'file'")
    try:
        return make_motion(config['motion'], amplitude_deg=config['amplitude_deg'],
                           frequency_hz=config['frequency_hz'], radius=config['radius'],
                           speed=config['speed'], position=config[POSITION],
                           path=config['motion_file'], loop=config['motion_loop'])
    except MotionFileError as e:
        raise ValueError(f"parameter 'motion_file': {e}") from None


def build_schedule(config):
    """The wetness schedule callable of a player configuration."""
    return make_wetness_schedule(config['wetness_schedule'], period=config['wetness_period'])


class PosePlayer(Node):
    """Publishes ``head_pose`` and ``wetness`` from ``wethair_ros.motion``."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        try:
            self.config = self._declare_parameters()
            self.motion = build_motion(self.config)
            self.schedule = build_schedule(self.config)
        except Exception:
            self.destroy_node()
            raise
        # Set on the first timer tick (see _elapsed); motions restart from there.
        self.start_time = None
        self.motion_start = None
        self.schedule_start = None

        self.pose_pub = interface.HEAD_POSE.publisher(self)
        self.pose_timer = self.create_timer(1.0 / self.config['rate_hz'], self._publish_pose)
        self.wetness_pub = interface.WETNESS.publisher(self)
        self.wetness_timer = self.create_timer(1.0 / self.config['wetness_rate_hz'],
                                               self._publish_wetness)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f"motion '{self.config['motion']}' at {self.config['rate_hz']:g} Hz in frame "
            f"'{self.config['frame_id']}', wetness schedule '{self.config['wetness_schedule']}'"
            + (f", for {self.config['duration']:g} s" if self.config['duration'] > 0 else ''))

    def _declare_parameters(self):
        config = {}
        for param in PLAYER_PARAMETERS:
            value = self.declare_parameter(param.name, param.default, descriptor(param)).value
            config[param.name] = checked_value(param.name, value)
        position = self.declare_parameter(POSITION, [0.0, 0.0, 0.0], ParameterDescriptor(
            description='base position [x, y, z] of the motion (m)', dynamic_typing=True)).value
        config[POSITION] = checked_value(POSITION, list(position))
        return config

    def _on_set_parameters(self, parameters):
        config = dict(self.config)
        try:
            for p in parameters:
                if p.name not in config:
                    continue   # use_sim_time and other parameters of every node
                value = list(p.value) if p.name == POSITION else p.value
                config[p.name] = checked_value(p.name, value)
            names = {p.name for p in parameters}
            motion = build_motion(config) if names & set(MOTION_KEYS) else None
            schedule = build_schedule(config) if names & set(WETNESS_KEYS) else None
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        self.config = config
        # Restart from time 0 now (or at the first tick if there was none yet).
        now = None if self.start_time is None else self.get_clock().now()
        if motion is not None:
            self.motion, self.motion_start = motion, now
            self.get_logger().info(f"motion is now '{config['motion']}'")
        if schedule is not None:
            self.schedule, self.schedule_start = schedule, now
        return SetParametersResult(successful=True)

    def _elapsed(self, now):
        """Seconds since the first tick; a clock that jumps back (sim time) restarts at 0."""
        if self.start_time is None or now < self.start_time:
            self.start_time = self.motion_start = self.schedule_start = now
        return (now - self.start_time).nanoseconds * 1e-9

    def motion_time(self, stamp):
        """Motion time (s) of a message stamped ``stamp`` (builtin_interfaces/Time).

        Negative for messages of a motion replaced since; None before the first tick.
        """
        if self.motion_start is None:
            return None
        stamp = Time.from_msg(stamp, clock_type=self.get_clock().clock_type)
        return (stamp - self.motion_start).nanoseconds * 1e-9

    def _publish_pose(self):
        now = self.get_clock().now()
        elapsed = self._elapsed(now)
        duration = self.config['duration']
        if duration > 0.0 and elapsed >= duration:
            self.get_logger().info('stopping: duration reached')
            self.context.try_shutdown()   # as a signal does: rclpy.spin returns
            return
        position, quat = self.motion((now - self.motion_start).nanoseconds * 1e-9)
        msg = PoseStamped()
        msg.header.stamp = now.to_msg()
        msg.header.frame_id = self.config['frame_id']
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = map(float, quat)
        self.pose_pub.publish(msg)

    def _publish_wetness(self):
        now = self.get_clock().now()
        self._elapsed(now)
        value = self.schedule((now - self.schedule_start).nanoseconds * 1e-9)
        if value is not None:
            self.wetness_pub.publish(Float32(data=float(value)))


def main(args=None):
    """Entry point of ``wethair_pose_player``; returns the exit status (0, or 2: bad parameter)."""
    return run_node(PosePlayer, SingleThreadedExecutor, NODE_NAME, args,
                    config_errors=(ValueError, ParameterException))


if __name__ == '__main__':
    sys.exit(main())
