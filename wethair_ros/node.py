"""ROS 2 node ``wethair``: a thin adapter around ``wethair_ros.sim.HairSimulator``.

Inputs (``head_pose``, ``wetness``, parameters) -> one simulator step per tick of a fixed-rate
wall-clock timer -> outputs (``hair/points``, ``hair/markers``, ``/diagnostics``, Rerun).
Every input is validated here; what is rejected is counted in the diagnostics and warned
about (throttled). Nothing non-finite is ever published.
"""

import contextlib
import math
import os
import signal
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.time import Time
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float32
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from wethair_ros import parameters
from wethair_ros.messages import (build_marker_array_serialized, build_point_cloud, HeadShape,
                                  marker_count)
from wethair_ros.rerun_log import RerunLogger
from wethair_ros.ros_params import descriptor
from wethair_ros.sim.hairfile import HairFileError
from wethair_ros.sim.head import checked_pose, PoseError
from wethair_ros.sim.simulator import compile_kernels, HairSimulator

NODE_NAME = 'wethair'
WARN_THROTTLE_S = 5.0
RATE_TOLERANCE = 0.05     # fewer steps per second than (1 - this) * rate_hz is "not holding it"
NODE_LEVEL = ('rate_hz', 'frame_id', 'points.', 'markers.', 'diagnostics.', 'pose.', 'rerun.',
              'render.markers_')


class ConfigError(ValueError):
    """A parameter value the node cannot start with."""


class WetHairNode(Node):
    """Simulates wet hair on the head given by ``head_pose`` and publishes it."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.config = self._declare_parameters()
        self.rejected = {'pose_non_finite': 0, 'pose_zero_quaternion': 0, 'pose_frame': 0,
                         'pose_stamp_backwards': 0, 'pose_stamp_future': 0,
                         'wetness_non_finite': 0, 'wetness_clamped': 0}
        self.teleports = 0
        self.unpublished_non_finite = 0
        self._warned = {}               # kind of warning -> (time shown, how many not shown)
        self._pending_pose = None       # latest accepted (position, quaternion, stamp)
        self._pose_fresh = False        # a pose arrived since the last step
        self._last_pose_stamp = None
        self._teleport_pending = False
        self._received = {'poses': 0, 'wetness': 0}
        self._max_pose_age = 0.0
        self.finished = Future()

        # Rerun first: a signal during the kernel compilation (seconds, minutes on a cold cache)
        # still leaves a recording that verifies.
        self._open_rerun()
        try:
            self._build_simulator()
        except BaseException:
            with STOPPER.deferred():
                self.rerun.close()
            raise
        # Compared with each new pose: a first pose far from the start teleports too.
        self._last_position = self.sim.head.position.copy()
        if self.rerun.active:
            self.rerun.log_head_shape(self.sim.head.semi_axes)

        self.points_pub = self.create_publisher(PointCloud2, 'hair/points', 1)
        self.markers_pub = self.create_publisher(MarkerArray, 'hair/markers', 1)
        self.render_markers_pub = self.create_publisher(MarkerArray, 'hair/render_markers', 1)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(PoseStamped, 'head_pose', self._on_pose,
                                 qos_profile_sensor_data)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(Float32, 'wetness', self._on_wetness, reliable)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        # Wall-clock timers: the simulation keeps its own pace even with use_sim_time.
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._step_timer = None
        self._start_step_timer()
        self._diag_timer = self.create_timer(self.config['diagnostics.period'],
                                             self._publish_diagnostics, clock=self._wall)
        self._previous_markers = None
        self._previous_render_markers = None
        self._window = {'steps': 0, 'step_ms': 0.0, 't0': time.monotonic()}
        self._windows = 0             # diagnostics periods completed (the first one has start-up)
        self._faults_reported = 0     # strand resets + unpublished steps at the last status
        self.total_step_ms = 0.0
        self.first_publish_time = None
        self.start_time = time.monotonic()
        self.get_logger().info(
            f"simulating {self.sim.state.n_strands} strands x "
            f"{self.config['groom.particles_per_strand']} particles at "
            f"{self.config['rate_hz']:g} Hz ({self.config['substeps']} substeps) in frame "
            f"'{self.config['frame_id']}' on {self.sim.threads} kernel thread(s)")
        self._check_threads()

    # --- set-up -------------------------------------------------------------------------------
    def _declare_parameters(self):
        config = {}
        for param in parameters.PARAMETERS:
            try:
                value = self.declare_parameter(param.name, param.default,
                                               descriptor(param)).value
            except ParameterException as e:   # the descriptor's range, checked by rclpy
                override = self._parameter_overrides.get(param.name)
                reason = _reason(param, override.value) if override is not None else None
                raise ConfigError(f'{reason or e.args[0]}; allowed: {_allowed(param)}') from None
            reason = _reason(param, value)
            if reason is not None:
                raise ConfigError(f'{reason}; allowed: {_allowed(param)}')
            config[param.name] = float(value) if isinstance(param.default, float) else value
        if config['groom.kind'] == 'file' and not config['groom.file']:
            raise ConfigError("parameter 'groom.file' must name a .hair file when groom.kind "
                              "is 'file'")
        if not config['frame_id']:
            raise ConfigError("parameter 'frame_id' must not be empty")
        return config

    def _build_simulator(self):
        self.get_logger().info('compiling the numba kernels (seconds on the first run, then '
                               'cached) ...')
        t0 = time.monotonic()
        try:
            self.sim = HairSimulator(self.config)
        except HairFileError as e:            # missing, truncated or corrupt
            raise ConfigError(f"parameter 'groom.file': {e}; allowed: a Cem Yuksel .hair "
                              "file") from None
        except (OSError, ValueError) as e:   # a groom that cannot be built
            raise ConfigError(str(e)) from None
        compile_kernels(self.config)
        self.sim.step(1.0 / self.config['rate_hz'])    # and the real groom's first step
        self._build_messages(self.sim.output)           # and the message builders' kernels
        self.sim.reset()
        self.sim.steps, self.sim.sim_time = 0, 0.0
        self.get_logger().info(f'kernels ready in {time.monotonic() - t0:.1f} s')

    def _build_messages(self, output):
        """Build both messages once, unpublished: their numba kernels load (or compile) now."""
        stamp = self.get_clock().now().to_msg()
        build_point_cloud(output, stamp, self.config['frame_id'])
        build_marker_array_serialized(output, stamp, self.config['frame_id'],
                                      max_strands=self.config['markers.max_strands'])

    def _open_rerun(self):
        c = self.config
        with STOPPER.deferred():    # a signal here would leave a half-written file header
            self._make_rerun_logger(c)
        if self.rerun.active:
            self.get_logger().info(f"Rerun: {c['rerun.mode']} -> {self.rerun.target}")

    def _make_rerun_logger(self, c):
        self.rerun = RerunLogger(
            mode=c['rerun.mode'], path=c['rerun.path'], url=c['rerun.url'], bind=c['rerun.bind'],
            decimation=c['rerun.decimation'], max_strands=c['rerun.max_strands'],
            hair_radius=c['groom.hair_radius'], head_radius=c['head.radius'],
            log_error=self.get_logger().error, max_render_strands=c['rerun.max_render_strands'])

    def _start_step_timer(self):
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
        self._step_timer = self.create_timer(1.0 / self.config['rate_hz'], self._tick,
                                             clock=self._wall)

    def _check_threads(self):
        requested = self.config['threads']
        if requested > self.sim.threads:
            self._warn('threads', f'threads = {requested}, but the kernels have '
                       f'{self.sim.threads} (one per core numba found): using {self.sim.threads}')

    # --- inputs -------------------------------------------------------------------------------
    def _warn(self, kind, text):
        """Warn at most once per ``WARN_THROTTLE_S`` for each ``kind`` of warning.

        The next warning says how many were not shown. (rclpy's own throttle is per call site:
        one kind would hide all others.)
        """
        now = time.monotonic()
        shown, hidden = self._warned.get(kind, (None, 0))
        if shown is not None and now - shown < WARN_THROTTLE_S:
            self._warned[kind] = (shown, hidden + 1)
            return
        if hidden:
            text += f' ({hidden} more since the last such warning)'
        self._warned[kind] = (now, 0)
        self.get_logger().warn(text)

    def _on_pose(self, msg):
        self._received['poses'] += 1
        c = self.config
        frame = msg.header.frame_id
        if c['pose.check_frame'] and frame and frame != c['frame_id']:
            self.rejected['pose_frame'] += 1
            self._warn('pose_frame', f"head_pose in frame '{frame}' rejected: the node works in "
                       f"'{c['frame_id']}' (no tf lookup; set pose.check_frame false to accept)")
            return
        p, o = msg.pose.position, msg.pose.orientation
        try:
            position, quat = checked_pose((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
        except PoseError as e:
            key = 'pose_zero_quaternion' if 'zero' in str(e) else 'pose_non_finite'
            self.rejected[key] += 1
            self._warn(key, f'head_pose rejected: {e}')
            return
        stamp = Time.from_msg(msg.header.stamp, clock_type=self.get_clock().clock_type)
        if stamp.nanoseconds > 0 and not self._stamp_ok(stamp):
            return
        if (c['pose.teleport_distance'] > 0.0
                and np.linalg.norm(position - self._last_position) > c['pose.teleport_distance']):
            self._teleport_pending = True
        self._last_position = position
        self._pending_pose = (position, quat, stamp)
        self._pose_fresh = True

    def _stamp_ok(self, stamp):
        """Refuse a stamp far in the future, or older than the last pose's.

        When the clock itself went back behind the last pose (a replayed bag starting over),
        the sequence starts over instead.
        """
        max_future = self.config['pose.max_future']
        now = self.get_clock().now()
        ahead = (stamp - now).nanoseconds * 1e-9
        if ahead > max_future:
            self.rejected['pose_stamp_future'] += 1
            self._warn('pose_stamp_future', f'head_pose rejected: stamped {ahead:.3f} s in the '
                       f'future (pose.max_future = {max_future} s)')
            return False
        last = self._last_pose_stamp
        if last is not None and stamp < last:
            if (last - now).nanoseconds * 1e-9 > max_future:
                self._warn('clock_back', 'the clock went back behind the last head_pose: '
                           'accepting poses from the new time on')
            else:
                self.rejected['pose_stamp_backwards'] += 1
                self._warn('pose_stamp_backwards', 'head_pose rejected: its stamp is older '
                           'than the last pose')
                return False
        self._last_pose_stamp = stamp
        return True

    def _on_wetness(self, msg):
        self._received['wetness'] += 1
        value = float(msg.data)
        if not math.isfinite(value):
            self.rejected['wetness_non_finite'] += 1
            self._warn('wetness_non_finite', f'wetness {value} rejected: not a finite number')
            return
        if not 0.0 <= value <= 1.0:
            self.rejected['wetness_clamped'] += 1
            self._warn('wetness_clamped', f'wetness {value} is outside [0, 1]; clamped')
            value = min(1.0, max(0.0, value))
        self.sim.set_wetness(value)

    def _on_reset(self, request, response):
        self.sim.reset()
        response.success = True
        response.message = f'{self.sim.state.n_strands} strands reset to the rest pose'
        self.get_logger().info(response.message)
        return response

    # --- parameters ---------------------------------------------------------------------------
    def _check_parameters(self, params):
        changes = {}
        for p in params:
            spec = parameters.BY_NAME.get(p.name)
            if spec is None:
                continue            # use_sim_time and the other parameters every node has
            reason = _reason(spec, p.value)
            if reason is not None:
                return SetParametersResult(successful=False,
                                           reason=f'{reason}; allowed: {_allowed(spec)}')
            changes[p.name] = p.value
        if changes.get('frame_id', 'x') == '':
            return SetParametersResult(successful=False, reason="frame_id must not be empty")
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params):
        changes = {p.name: p.value for p in params if p.name in parameters.BY_NAME}
        for name, value in changes.items():
            self.config[name] = float(value) if isinstance(
                parameters.BY_NAME[name].default, float) else value
        sim_changes = {k: self.config[k] for k in changes if not k.startswith(NODE_LEVEL)}
        if sim_changes:
            self.sim.update_params(sim_changes)
        if 'rate_hz' in changes:
            self._start_step_timer()
        if 'threads' in changes:
            self._check_threads()
        if 'rerun.decimation' in changes:
            self.rerun.decimation = self.config['rerun.decimation']
        if 'rerun.max_strands' in changes:
            self.rerun.max_strands = self.config['rerun.max_strands']
        if 'rerun.max_render_strands' in changes:
            self.rerun.max_render_strands = self.config['rerun.max_render_strands']
        if 'diagnostics.period' in changes:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(self.config['diagnostics.period'],
                                                 self._publish_diagnostics, clock=self._wall)

    # --- the step -----------------------------------------------------------------------------
    def _tick(self):
        dt = 1.0 / self.config['rate_hz']
        if self._pending_pose is not None:
            position, quat, stamp = self._pending_pose
            self.sim.set_head_pose(position, quat)
            if self._pose_fresh and stamp.nanoseconds > 0:
                age = (self.get_clock().now() - stamp).nanoseconds * 1e-9
                self._max_pose_age = max(self._max_pose_age, age)
            self._pose_fresh = False
            if self._teleport_pending:
                self._teleport_pending = False
                self.teleports += 1
                self.sim.reset()
                self._warn('teleport', 'head_pose jumped further than pose.teleport_distance: '
                           'strands reset at the new pose')
        resets = self.sim.strand_resets
        self.sim.step(dt)
        if self.sim.strand_resets > resets:
            self._warn('strand_reset', f'{self.sim.strand_resets - resets} strand(s) reset to '
                       'the rest pose: a particle was not finite or faster than '
                       f"dynamics.max_speed = {self.config['dynamics.max_speed']:g} m/s")
        self.total_step_ms += self.sim.step_ms
        self._window['steps'] += 1
        self._window['step_ms'] += self.sim.step_ms
        self._publish(self.sim.steps)

    def _publish(self, step):
        c, out = self.config, self.sim.output
        if not (np.isfinite(out.positions).all() and np.isfinite(out.saturation).all()
                and np.isfinite(out.density).all()):
            self.unpublished_non_finite += 1     # the fault guard should make this impossible
            self._warn('unpublished', 'non-finite particle state: nothing published this step')
            return
        stamp = self.get_clock().now().to_msg()
        frame = c['frame_id']
        if c['points.decimation'] and step % c['points.decimation'] == 0:
            self.points_pub.publish(build_point_cloud(out, stamp, frame))
            self._first_published()
        if c['markers.decimation'] and step % c['markers.decimation'] == 0:
            head = HeadShape(self.sim.head.position, self.sim.head.quaternion,
                             self.sim.head.semi_axes)
            # Serialised with numpy: a MarkerArray object of 30k+ Points costs ~100 ms to
            # publish, its CDR bytes ~1 ms (messages.py; a test proves them identical).
            self.markers_pub.publish(build_marker_array_serialized(
                out, stamp, frame, head=head, max_strands=c['markers.max_strands'],
                previous_count=self._previous_markers))
            self._previous_markers = marker_count(self.sim.state.n_strands,
                                                  c['markers.max_strands'])
            self._first_published()
        render = self.sim.render_output
        if render is not None and c['render.markers_decimation'] \
                and step % c['render.markers_decimation'] == 0:
            self.render_markers_pub.publish(build_marker_array_serialized(
                render, stamp, frame, max_strands=c['render.markers_max_strands'],
                previous_count=self._previous_render_markers))
            self._previous_render_markers = marker_count(
                render.n_strands, c['render.markers_max_strands'], head=False)
        if self.rerun.active:
            self.rerun.log_frame(step, self.sim.sim_time, self.get_clock().now().nanoseconds,
                                 self.sim.head.position, self.sim.head.quaternion, out,
                                 self.sim.stats(), render)

    def _first_published(self):
        if self.first_publish_time is None:
            self.first_publish_time = time.monotonic()

    def _publish_diagnostics(self):
        w = self._window
        elapsed = max(time.monotonic() - w['t0'], 1e-9)
        rate = w['steps'] / elapsed
        mean_ms = w['step_ms'] / w['steps'] if w['steps'] else 0.0
        self._window = {'steps': 0, 'step_ms': 0.0, 't0': time.monotonic()}
        self._windows += 1
        received, self._received = self._received, {'poses': 0, 'wetness': 0}
        pose_age, self._max_pose_age = self._max_pose_age, 0.0
        stats = self.sim.stats()
        rate_hz = self.config['rate_hz']
        period_ms = 1e3 / rate_hz
        status = DiagnosticStatus(name=f'{self.get_name()}: wet hair simulation',
                                  hardware_id=self.get_fully_qualified_name())
        # A step longer than the period, or (after the start-up period) too few steps: the
        # machine is too slow or too busy for this scene at this rate.
        slow = mean_ms > period_ms or (
            self._windows > 1 and rate < (1.0 - RATE_TOLERANCE) * rate_hz)
        if slow:
            self._warn('slow', f'{rate:.1f} steps/s, below rate_hz {rate_hz:g} (a step takes '
                       f'{mean_ms:.1f} ms of its {period_ms:.1f}): fewer groom.strands or '
                       'substeps, a lower rate_hz, or more free cores would hold it')
        faults = self.sim.strand_resets + self.unpublished_non_finite
        if faults > self._faults_reported:
            # Faults in this period only (the counters below keep the totals); before slowness.
            status.level, status.message = DiagnosticStatus.WARN, 'strands were reset'
        elif slow:
            status.level, status.message = DiagnosticStatus.WARN, 'slower than real time'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'running'
        self._faults_reported = faults
        values = {'step_ms': mean_ms, 'steps_per_second': rate, 'rate_hz': rate_hz,
                  'threads': self.sim.threads,
                  'particles': stats['particles'], 'guides': stats['guides'],
                  'refined': stats['refined'], 'refined_refused': stats['refined_refused'],
                  'saturation_mean': stats['saturation_mean'], 'drips': stats['drips'],
                  'strand_resets': self.sim.strand_resets, 'teleports': self.teleports,
                  'unpublished_non_finite': self.unpublished_non_finite,
                  'rejected_total': sum(self.rejected.values()),
                  'poses_per_second': received['poses'] / elapsed,
                  'wetness_per_second': received['wetness'] / elapsed,
                  'pose_age_ms': 1e3 * pose_age, 'render_ms': stats['render_ms']}
        values.update({f'stage_ms.{k}': v for k, v in stats['stage_ms'].items()})
        values.update({f'rejected.{k}': v for k, v in self.rejected.items()})
        status.values = [KeyValue(key=k, value=_fmt(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    # --- shutdown -----------------------------------------------------------------------------
    def stop(self, why):
        """Make ``main`` return (exit 0)."""
        if not self.finished.done():
            self.get_logger().info(f'stopping: {why}')
            self.finished.set_result(why)

    def summary(self):
        """One line about the run, for the console at shutdown."""
        steps = self.sim.steps
        ms = self.total_step_ms / steps if steps else 0.0
        out = self.sim.output
        return (f'{steps} steps, {ms:.2f} ms per step, {out.count} particles '
                f'({out.refined_count} refined), {sum(self.rejected.values())} inputs rejected, '
                f'{self.sim.strand_resets} strand resets')

    def close(self):
        """Flush the Rerun sink (safe to call twice)."""
        self.rerun.close()


def _allowed(param):
    if param.choices:
        return 'one of ' + ', '.join(param.choices)
    if param.range is not None:
        return f'{param.type_name} in [{param.range[0]}, {param.range[1]}]'
    return param.type_name


def _reason(param, value):
    """Why ``value`` is not allowed for ``param`` (None if it is), with a hint for YAML."""
    reason = param.check(value)
    if reason is not None and isinstance(param.default, str) and not isinstance(value, str):
        reason += (' (YAML reads unquoted yes/no/on/off/y/n/true/false as a bool and a bare '
                   'number as a number: quote the string)')
    return reason


def _fmt(value):
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


class _Stopper:
    """SIGINT/SIGTERM handler of ``main``: stops the running node, or aborts its start-up.

    While the node runs, a signal completes ``node.finished``, so the spin ends between
    callbacks (no callback runs into a shut-down context) and the Rerun file is closed. Before
    that (parameters, kernel compilation) it raises ``KeyboardInterrupt``, except inside
    ``deferred()``, which raises it on leaving. During shutdown signals are ignored: the
    recording is being finished.
    """

    def __init__(self):
        self.node = None
        self.shutting_down = False
        self._deferring = False
        self._pending = None

    def __call__(self, signum, frame):
        name = signal.Signals(signum).name
        if self.shutting_down:
            return
        if self.node is not None:
            self.node.stop(name)
            return
        self._pending = name
        if not self._deferring:
            self._signal_again(signum)
            raise KeyboardInterrupt(name)

    def _signal_again(self, signum, delay=0.5):
        """Repeat the signal soon if the start-up goes on.

        An exception raised inside a ctypes callback (numba's compiler calls some) is printed
        and dropped, so this ``KeyboardInterrupt`` may be lost; the next one lands elsewhere.
        """
        def again():
            if self.node is None and not self.shutting_down:
                os.kill(os.getpid(), signum)
        timer = threading.Timer(delay, again)
        timer.daemon = True
        timer.start()

    def attach(self, node):
        """From now on signals stop ``node``; one that arrived during start-up does now."""
        self.node = node
        if self._pending is not None:
            node.stop(f'{self._pending} during start-up')

    @contextlib.contextmanager
    def deferred(self):
        """Hold back a start-up abort until the block is done."""
        self._deferring, self._pending = True, None
        try:
            yield
        finally:
            self._deferring = False
        if self._pending is not None:
            raise KeyboardInterrupt(self._pending)


STOPPER = _Stopper()


def _spin_until_stopped(node):
    """Run the node's callbacks until ``node.finished`` is done (by ``node.stop``).

    Not ``rclpy.spin_until_future_complete``: in Jazzy each of its iterations adds a
    done-callback to the future that is never removed, one per callback run. Under 1 kHz poses
    that leaked ~100 kB/s (found by scripts/soak.py: +15 % resident memory in 5 minutes).
    """
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not node.finished.done() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def main(args=None):
    """Entry point of ``wethair_node``; returns the exit status (0, or 2 on a bad config)."""
    # Our own SIGINT/SIGTERM handlers (STOPPER), installed before anything else, so that a
    # signal at any moment from here on ends in exit 0 with a Rerun file that verifies.
    STOPPER.node, STOPPER.shutting_down, STOPPER._pending = None, False, None
    # OpenMP workers that spin while they wait for work take the cores that the rest of the
    # robot (and this node's other thread) needs: on a busy 2-core machine spinning cut the
    # step rate from 60 to 10-20 steps/s. Read when numba starts its thread pool (the first
    # kernel call); a value set by the user wins.
    os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, STOPPER)
    node = None
    status = 0
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = WetHairNode()
        STOPPER.attach(node)
        _spin_until_stopped(node)
    except KeyboardInterrupt as e:
        rclpy.logging.get_logger(NODE_NAME).info(f'stopping during start-up: {e or "SIGINT"}')
    except ExternalShutdownException:
        pass
    except ConfigError as e:
        rclpy.logging.get_logger(NODE_NAME).fatal(f'cannot start: {e}')
        status = 2
    finally:
        STOPPER.shutting_down = True
        if node is not None:
            node.close()
            rclpy.logging.get_logger(NODE_NAME).info(node.summary())
            node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    return status


if __name__ == '__main__':
    sys.exit(main())
