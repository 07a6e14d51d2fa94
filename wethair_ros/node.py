"""ROS 2 node ``wethair``: a thin adapter around ``wethair_ros.sim.HairSimulator``.

Inputs (``head_pose``, ``wetness``, parameters) -> one simulator step per tick of a fixed-rate
wall-clock timer -> outputs (``hair/points``, ``hair/markers``, ``/diagnostics``, Rerun).
Every input is validated here; what is rejected is counted in the diagnostics and warned
about (throttled). Nothing non-finite is ever published.
"""

import collections
import functools
import math
import sys
import threading
import time
import traceback

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle, ParameterException
import rclpy.logging
from rclpy.node import Node
from rclpy.time import Time

from wethair_ros import interface, malloc, parameters, startup
from wethair_ros.pacing import below_rate, RateWindow, StepPacer
from wethair_ros.recording_thread import RecordingThread
from wethair_ros.messages import (build_marker_array_serialized, build_point_cloud, HeadShape,
                                  marker_count)
from wethair_ros.rerun_log import RerunLogger
from wethair_ros.ros_main import exit_on_signal, run_node
from wethair_ros.ros_params import descriptor
from wethair_ros.sim import placement as placing, warm
from wethair_ros.sim.config import SimConfig, WordOrIntParam
from wethair_ros.sim.groom import from_config as groom_from_config, is_file as groom_is_file
from wethair_ros.sim.head import checked_pose, PoseError, PoseTrack
from wethair_ros.sim.simulator import HairSimulator
from wethair_ros.sim.threads import ThreadTuner

NODE_NAME = startup.NODE_NAME
WARN_THROTTLE_S = 5.0
MARKER_LIFETIME_PERIODS = 4   # strands markers expire after this many publish periods ...
MARKER_LIFETIME_MIN = 1.0     # ... but not sooner than this (s)
# How long a thread that wants the GIL waits for the one holding it (Python's default: 5 ms).
# The step thread takes the GIL back after each of its ~25 kernels; with the executor busy on
# a fast pose stream it waited up to that long at each: under 1 kHz of poses and 500 Hz of
# wetness the default scene made 5.9 steps/s at 5 ms, 12.6 at 0.5 ms, 19.4 at 0.1 ms.
GIL_SWITCH_INTERVAL_S = 1e-4
# Executor threads: for the step, head poses, diagnostics, and the rest (wetness, parameters,
# reset).


class ConfigError(ValueError):
    """A parameter value the node cannot start with."""


def _quiet_at_shutdown(callback):
    """``callback``, ending quietly when the context is shut down under it.

    rclpy's signal handler shuts the context down from another thread: a step or diagnostics
    callback still running then fails to publish, and rclpy would print that exception.
    """
    @functools.wraps(callback)
    def run(node, *args):
        try:
            return callback(node, *args)
        except (RuntimeError, InvalidHandle):   # RCLError: context invalid; node destroyed
            if node.context.ok():
                raise
    return run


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
        self._poses = PoseTrack()       # accepted poses by time (s), for the substeps' path
        # Poses arrive on the executor thread while a step runs on its own.
        self._lock = threading.Lock()
        # Steps run on a thread of their own that the step timer wakes; every callback (poses,
        # wetness, parameters, the reset service, diagnostics) on the one executor thread, so
        # diagnostics come on time during a long step. Steps as callbacks of a
        # MultiThreadedExecutor left its thread spinning in Python on entities whose callback
        # group was busy, holding the GIL that the step needs between its kernels: the
        # default scene stepped in 0.4-0.8 s instead of 20-25 ms. Parameters and the reset
        # service wait for the step to end on this lock.
        self._sim_lock = threading.Lock()
        self._step_wanted = threading.Event()
        self._stopping = threading.Event()
        self._step_thread = threading.Thread(target=self._run_steps, name='wethair_step',
                                             daemon=True)
        self._last_pose_stamp = None
        self._teleport_pending = False
        self._warm_pending = False      # a parameter switched to a path not compiled yet
        self._received = {'poses': 0, 'wetness': 0}
        self._max_pose_age = 0.0

        # The groom first: a bad file or placement stops the start before anything is opened.
        sim_config = SimConfig.from_flat(parameters.simulator_values(self.config))
        groom = self._build_groom(sim_config)
        self.sim = HairSimulator(sim_config, groom=groom)
        # Compared with each new pose: a first pose far from the start teleports too.
        self._last_position = self.sim.head.position.copy()

        self.points_pub = interface.POINTS.publisher(self)
        self.markers_pub = interface.MARKERS.publisher(self)
        self.render_markers_pub = interface.RENDER_MARKERS.publisher(self)
        self.diag_pub = interface.DIAGNOSTICS.publisher(self)
        interface.HEAD_POSE.subscription(self, self._on_pose)
        interface.WETNESS.subscription(self, self._on_wetness)
        interface.RESET.service(self, self._on_reset)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        # Wall-clock timers: the simulation keeps its own pace even with use_sim_time.
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._step_timer = None
        self._start_step_timer()
        self._diag_timer = self._create_diag_timer()
        self._previous_markers = None
        self._marker_times = collections.deque(maxlen=2)   # when the last markers went out
        self._stats = self.sim.stats()      # of the last finished step, for the diagnostics
        self._window = RateWindow(time.monotonic())
        self._pacer = StepPacer(time.monotonic())
        self._previous_render_markers = None
        self._windows = 0             # diagnostics periods completed (the first one has start-up)
        self._faults_reported = 0     # strand resets + unpublished steps at the last status
        self.total_step_ms = 0.0
        self.start_time = time.monotonic()
        # The recording last: nothing after it can fail the start, so a start that fails
        # leaves an earlier recording as it was, and destroy_node closes any that opened.
        self.rerun = self._open_rerun(groom)
        self._recording = RecordingThread(self.rerun)     # frames written off the step thread
        counts = self.sim.state.strand_count
        per_strand = (f'x {counts[0]} particles' if counts.min() == counts.max() else
                      f'({counts.min()} to {counts.max()} particles, {counts.sum()} in all)')
        self.get_logger().info(
            f"simulating {self.sim.state.n_strands} strands {per_strand} at "
            f"{self.config['rate_hz']:g} Hz ({self.config['substeps']} substep"
            f"{'s' if self.config['substeps'] != 1 else ''} a step) in frame "
            f"'{self.config['frame_id']}' on {self.sim.threads} kernel thread(s)")
        self._tuner = None
        self._check_threads()
        self._check_packing()
        self.step_failed = False
        self._step_thread.start()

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
            config[param.name] = param.coerce(value)
        if config['groom.kind'] in ('file', 'usd') and not config['groom.file']:
            raise ConfigError("parameter 'groom.file' must name a .hair or USD file when "
                              f"groom.kind is '{config['groom.kind']}'")
        if not config['frame_id']:
            raise ConfigError("parameter 'frame_id' must not be empty")
        return config

    def _build_groom(self, sim_config):
        """The groom of the parameters; a file groom's placement is logged (and warned about)."""
        try:
            groom = groom_from_config(sim_config)
        except (OSError, ValueError) as e:   # a missing, corrupt or unplaceable file, ...
            prefix = "parameter 'groom.file': " if groom_is_file(sim_config) else ''
            raise ConfigError(f'{prefix}{e}') from None
        if groom.placement is not None:
            self._log_placement(groom)
        return groom

    def _log_placement(self, groom):
        log, placement = self.get_logger(), groom.placement
        lo, hi = groom.rest_local.min(axis=0), groom.rest_local.max(axis=0)
        counts = groom.strand_count
        lengths = np.array([placing.strand_length(groom.rest_local[o:o + c])
                            for o, c in zip(groom.strand_offset, counts)])
        size = ' x '.join(f'{v:.3f}' for v in hi - lo)
        log.info(f"groom '{self.config['groom.file']}': {groom.n_strands} strands, "
                 f'{counts.sum()} particles ({counts.min()} to {counts.max()} per strand), '
                 f'strands {1e3 * lengths.min():.0f} to {1e3 * lengths.max():.0f} mm long, '
                 f'box {size} m')
        log.info(f'groom placement: {placement.describe()}')
        if placement.off_head:
            self._warn('groom_off_head', f'{placement.off_head} of {len(placement.root_distance)} '
                       f'roots are more than {placing.WARN_HAIR_RADII:g} hair radii '
                       f"({1e3 * placing.WARN_HAIR_RADII * self.config['groom.hair_radius']:.1f} "
                       'mm) from the head surface: check groom.file_fit, groom.file_scale, '
                       'groom.file_offset and groom.file_up_axis, and head.radius')

    def _open_rerun(self, groom):
        c = self.config
        head = c['head.radius'] * np.array([c['head.scale_x'], c['head.scale_y'], 1.0])
        # The view frames the groom and the head, at the start pose (the origin).
        bounds = (np.minimum(groom.rest_local.min(axis=0), -head),
                  np.maximum(groom.rest_local.max(axis=0), head))
        rerun = RerunLogger(
            mode=c['rerun.mode'], path=c['rerun.path'], url=c['rerun.url'], bind=c['rerun.bind'],
            decimation=c['rerun.decimation'], max_strands=c['rerun.max_strands'],
            hair_radius=c['groom.hair_radius'], head_radius=c['head.radius'], bounds=bounds,
            log_error=self.get_logger().error, max_render_strands=c['rerun.max_render_strands'])
        if rerun.active:
            self.get_logger().info(f"Rerun: {c['rerun.mode']} -> {rerun.target}")
            rerun.log_head_shape(self.sim.head.semi_axes)
        return rerun

    def _start_step_timer(self):
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
        self._step_timer = self.create_timer(1.0 / self.config['rate_hz'],
                                             self._step_wanted.set, clock=self._wall)

    def _create_diag_timer(self):
        return self.create_timer(self.config['diagnostics.period'], self._publish_diagnostics,
                                 clock=self._wall)

    def _check_threads(self):
        """A tuner for ``threads: auto``; a warning for more threads than the kernels have."""
        requested = self.config['threads']
        self._tuner = ThreadTuner(self.sim.threads) if requested == 'auto' else None
        self._tuned = None          # the count the tuner last settled on, as logged
        if requested != 'auto' and requested > self.sim.threads:
            self._warn('threads', f'threads = {requested}, but the kernels have '
                       f'{self.sim.threads} (one per core numba found): using {self.sim.threads}')

    def _check_packing(self):
        if self.config['collision.packing'] and self.config['interactions'] != 'volume':
            self._warn('packing', 'collision.packing acts on the volume path only '
                       f"(interactions: volume); with {self.config['interactions']} the "
                       'minimum distance keeps strands apart (collision.strands)')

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
        with self._lock:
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
        clock = self.get_clock()
        now = clock.now()         # read once: at a kHz of poses each read costs (rclpy)
        stamp = Time.from_msg(msg.header.stamp, clock_type=clock.clock_type)
        stamped = stamp.nanoseconds > 0
        if stamped and not self._stamp_ok(stamp, now):
            return
        jump = (c['pose.teleport_distance'] > 0.0 and math.dist(
            position, self._last_position) > c['pose.teleport_distance'])
        self._last_position = position
        # On the node's clock: the stamp, or (unstamped) when it came.
        t = (stamp if stamped else now).nanoseconds * 1e-9
        with self._lock:
            self._teleport_pending |= jump
            if jump:
                self._poses.clear()
            self._poses.add(t, position, quat)
            self._pending_pose = (position, quat, stamp)
            self._pose_fresh = True

    def _stamp_ok(self, stamp, now):
        """Refuse a stamp far in the future of ``now``, or older than the last pose's.

        When the clock itself went back behind the last pose (a replayed bag starting over),
        the sequence starts over instead.
        """
        max_future = self.config['pose.max_future']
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
        with self._lock:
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
        with self._sim_lock:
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
        with self._sim_lock:
            self._apply_changes({p.name: p.value for p in params if p.name in parameters.BY_NAME})

    def _apply_changes(self, changes):
        for name, value in changes.items():
            self.config[name] = parameters.BY_NAME[name].coerce(value)
        sim_changes = parameters.simulator_values({k: self.config[k] for k in changes})
        if sim_changes:
            self.sim.update_params(sim_changes)
        if 'rate_hz' in changes:
            self._start_step_timer()
        if 'threads' in changes:
            self._check_threads()
        if 'collision.packing' in changes or 'interactions' in changes:
            self._check_packing()
            self._warm_pending = not warm.is_warm(self._simulator_values())
        if 'rerun.decimation' in changes:
            self.rerun.decimation = self.config['rerun.decimation']
        if 'rerun.max_strands' in changes:
            self.rerun.max_strands = self.config['rerun.max_strands']
        if 'rerun.max_render_strands' in changes:
            self.rerun.max_render_strands = self.config['rerun.max_render_strands']
        if 'diagnostics.period' in changes:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self._create_diag_timer()

    # --- the step -----------------------------------------------------------------------------
    def _run_steps(self):
        """The step thread: a step per tick of the step timer, back to back when late."""
        while True:
            self._step_wanted.wait()
            self._step_wanted.clear()
            if self._stopping.is_set() or not self.context.ok():
                return      # stopped, or a signal shut the context down: no step after it
            try:
                self._tick()
            except Exception:   # a bug: stop the node, as an exception in a callback would
                self.get_logger().fatal('the step failed:\n' + traceback.format_exc())
                self.step_failed = True
                self.context.try_shutdown()
                return

    @_quiet_at_shutdown
    def _tick(self):
        """One step: the real time since the last one, capped at ``max_step``."""
        if self._warm_pending:
            self._warm_new_path()
        with self._sim_lock:
            self._step()

    def _simulator_values(self):
        return parameters.simulator_values(self.config)

    def _warm_new_path(self):
        """Compile the kernels of a path a parameter just switched to, saying so.

        Between steps, on the step thread: the executor (diagnostics, parameters) goes on,
        and the time it takes is carried rigidly with the head, as for any late step.
        """
        self._warm_pending = False
        values = self._simulator_values()
        path = warm.path_of(values)
        t0 = time.monotonic()
        self.get_logger().info(
            f"compiling the kernels of interactions '{path['interactions']}'"
            + (' with packing' if path['collision.packing'] else '')
            + ('' if warm.cache_is_warm(values) else
               f' (first use after an install: about {warm.cold_estimate_s():.0f} s)')
            + ': the hair is carried with the head meanwhile')
        warm.warm_up(values)
        self.get_logger().info(f'kernels ready in {time.monotonic() - t0:.1f} s')

    def _step(self):
        c = self.config
        plan = self._pacer.plan(time.monotonic(), c['rate_hz'], c['substeps'], c['max_step'])
        dt, substeps = plan.dt, plan.substeps
        behind = plan.behind
        self._follow_poses(dt, behind, substeps)
        resets, clipped = self.sim.strand_resets, self.sim.volume_clipped
        started = time.perf_counter()
        if self._tuner is not None:
            self.sim.threads = self._tuner.threads_for_next_step()
        self.sim.step(dt, substeps)
        if self._tuner is not None:
            self._record_threads(substeps)
        if self.sim.strand_resets > resets:
            self._warn('strand_reset', f'{self.sim.strand_resets - resets} strand(s) reset to '
                       'the rest pose: a particle was not finite or faster than '
                       f"dynamics.max_speed = {self.config['dynamics.max_speed']:g} m/s")
        if self.sim.volume_clipped > clipped:
            self._warn('volume_clipped', 'the hair spreads over more cells than the volume '
                       'grid holds: hair at the far edges got no cohesion or density from '
                       'other strands this step')
        self.total_step_ms += self.sim.step_ms
        stats = self.sim.stats()
        with self._lock:
            self._stats = stats
            self._window.add_step(self.sim.step_ms, dt, substeps)
        published = time.perf_counter()
        self._publish(self.sim.steps)
        with self._lock:
            self._window.add_publish((time.perf_counter() - published) * 1e3)
        if self.sim.steps > 1:   # the first step loads the compiled kernels: not the scene's
            self._pacer.measured(time.perf_counter() - started, substeps)

    def _record_threads(self, substeps):
        """The step's cost to the tuner; its choice to the log when it changes."""
        tuner = self._tuner
        tuner.record(self.sim.threads, self.sim.step_ms * 1e-3, substeps)
        if tuner.chosen is not None and tuner.chosen != self._tuned:
            self._tuned = tuner.chosen
            self.get_logger().info(f'kernel threads {tuner.describe()}')

    def _follow_poses(self, dt, behind, substeps):
        """The head's path over this step: the stamped poses of the last ``dt`` seconds.

        A step that simulates less than the time since the last one (``max_step``) first
        carries the hair with the head to where the simulated interval begins.
        """
        with self._lock:
            if self._pending_pose is None:
                return
            position, quat, stamp = self._pending_pose
            fresh, self._pose_fresh = self._pose_fresh, False
            teleport, self._teleport_pending = self._teleport_pending, False
            end = self.get_clock().now().nanoseconds * 1e-9
            if teleport:
                self._poses.clear(keep_last=True)
            times = end - dt + dt * np.arange(1, substeps + 1) / substeps
            path = [self._poses.at(t) for t in times]
            start = self._poses.at(end - dt)
            self._poses.forget_before(end - dt)
        if fresh and stamp.nanoseconds > 0:
            age = (self.get_clock().now() - stamp).nanoseconds * 1e-9
            self._max_pose_age = max(self._max_pose_age, age)
        if teleport:
            self.teleports += 1
            self.sim.set_head_pose(position, quat)
            self.sim.reset()
            self._warn('teleport', 'head_pose jumped further than pose.teleport_distance: '
                       'strands reset at the new pose')
        elif behind:
            self.sim.carry_to(*start)
        self.sim.set_head_path(*zip(*path))

    def _publish(self, step):
        c, out = self.config, self.sim.output
        if not (np.isfinite(out.positions).all() and np.isfinite(out.saturation).all()
                and np.isfinite(out.density).all()):
            self.unpublished_non_finite += 1     # the fault guard should make this impossible
            self._warn('unpublished', 'non-finite particle state: nothing published this step')
            return
        # A topic nobody subscribes to costs nothing: its message is not built (the markers
        # ~0.9 ms every second step at 1,000 x 32; every topic is volatile, so a subscriber
        # that comes later misses nothing it would have had).
        render_markers = bool(c['render.markers_decimation']
                              and step % c['render.markers_decimation'] == 0
                              and self.render_markers_pub.get_subscription_count())
        # Render strands only for a step that draws them: building them costs ~1 ms a step.
        render = (self.sim.render_output if render_markers or self.rerun.wants_render
                  else None)
        # The recording first: a signal that shuts the context down under this step makes the
        # publishers fail, and the recording still has every step the summary counts. Its
        # thread writes the frame while this one goes on.
        if self.rerun.active:
            self._recording.log_frame(
                step, self.sim.sim_time, self.get_clock().now().nanoseconds,
                self.sim.head.position, self.sim.head.quaternion, out, self.sim.stats(), render)
        stamp = self.get_clock().now().to_msg()
        frame = c['frame_id']
        if (c['points.decimation'] and step % c['points.decimation'] == 0
                and self.points_pub.get_subscription_count()):
            self.points_pub.publish(build_point_cloud(out, stamp, frame))
        if (c['markers.decimation'] and step % c['markers.decimation'] == 0
                and self.markers_pub.get_subscription_count()):
            head = HeadShape(self.sim.head.position, self.sim.head.quaternion,
                             self.sim.head.semi_axes)
            # Serialised with numpy: a MarkerArray object of 30k+ Points costs ~100 ms to
            # publish, its CDR bytes ~1 ms (messages.py; a test proves them identical).
            self.markers_pub.publish(build_marker_array_serialized(
                out, stamp, frame, head=head, max_strands=c['markers.max_strands'],
                previous_count=self._previous_markers, lifetime=self._marker_lifetime()))
            self._previous_markers = marker_count(self.sim.state.n_strands,
                                                  c['markers.max_strands'])
        if render is not None and render_markers:
            self.render_markers_pub.publish(build_marker_array_serialized(
                render, stamp, frame, max_strands=c['render.markers_max_strands'],
                previous_count=self._previous_render_markers))
            self._previous_render_markers = marker_count(
                render.n_strands, c['render.markers_max_strands'], head=False)

    def _marker_lifetime(self):
        """Lifetime (s) of the strands markers about to go out.

        A few publish periods (the nominal or the last one, whichever is longer), at least
        ``MARKER_LIFETIME_MIN``: a reader that missed a DELETEALL drops stale strands by
        itself, and a slow node's strands do not blink.
        """
        now = time.monotonic()
        self._marker_times.append(now)
        period = self.config['markers.decimation'] / self.config['rate_hz']
        if len(self._marker_times) == 2:
            period = max(period, self._marker_times[1] - self._marker_times[0])
        return max(MARKER_LIFETIME_MIN, MARKER_LIFETIME_PERIODS * period)

    @_quiet_at_shutdown
    def _publish_diagnostics(self):
        malloc.trim()           # once a period: the pages the Rerun SDK's threads freed
        with self._lock:
            window, self._window = self._window, RateWindow(time.monotonic())
            received, self._received = self._received, {'poses': 0, 'wetness': 0}
            pose_age, self._max_pose_age = self._max_pose_age, 0.0
            stats = self._stats
        period = window.summary(time.monotonic())
        rate, mean_ms = period['steps_per_second'], period['step_ms']
        self._windows += 1
        rate_hz = self.config['rate_hz']
        # The fully qualified name: namespaced instances must not merge in an aggregator.
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}: wet hair simulation',
                                  hardware_id=self.get_fully_qualified_name())
        # After the start-up period (its first steps touch memory and load kernels for the
        # first time, slower than the scene's steady cost): the machine is too slow or too
        # busy for this scene at this rate.
        slow = self._windows > 1 and below_rate(period, rate_hz)
        if slow:
            self._warn('slow', f'{rate:.1f} steps/s, below rate_hz {rate_hz:g} (a step takes '
                       f'{mean_ms:.1f} ms of its {1e3 / rate_hz:.1f}; simulated '
                       f"{period['sim_time_ratio']:.2f} s per s): fewer groom.strands or "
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
                  'publish_ms': period['publish_ms'],
                  'sim_time_ratio': period['sim_time_ratio'],
                  'substeps_per_step': period['substeps_per_step'],
                  'threads': self.sim.threads,
                  'particles': stats['particles'], 'guides': stats['guides'],
                  'refined': stats['refined'], 'refined_refused': stats['refined_refused'],
                  'saturation_mean': stats['saturation_mean'], 'drips': stats['drips'],
                  'strand_resets': self.sim.strand_resets, 'teleports': self.teleports,
                  'volume_clipped': stats['volume_clipped'],
                  'unpublished_non_finite': self.unpublished_non_finite,
                  'rejected_total': sum(self.rejected.values()),
                  'poses_per_second': received['poses'] / period['elapsed_s'],
                  'wetness_per_second': received['wetness'] / period['elapsed_s'],
                  'pose_age_ms': 1e3 * pose_age, 'render_ms': stats['render_ms']}
        if self._tuner is not None:
            values.update(self._tuner.diagnostics)
        values.update({f'stage_ms.{k}': v for k, v in stats['stage_ms'].items()})
        values.update({f'rejected.{k}': v for k, v in self.rejected.items()})
        status.values = [KeyValue(key=k, value=_fmt(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    # --- shutdown -----------------------------------------------------------------------------
    def summary(self):
        """One line about the run, for the console at shutdown."""
        steps = self.sim.steps
        ms = self.total_step_ms / steps if steps else 0.0
        out = self.sim.output
        wall = max(time.monotonic() - self.start_time, 1e-9)
        return (f'{steps} steps, {ms:.2f} ms per step, {out.count} particles '
                f'({out.refined_count} refined), {sum(self.rejected.values())} inputs rejected, '
                f'{self.sim.strand_resets} strand resets, simulated {self.sim.sim_time:.1f} s '
                f'in {wall:.1f} s (sim_time_ratio {self.sim.sim_time / wall:.2f})')

    def destroy_node(self):
        """Close the Rerun recording once the step in flight is done, then the node."""
        self._stopping.set()
        self._step_wanted.set()
        if self._step_thread.is_alive():
            self._step_thread.join()
        with self._sim_lock:
            self._recording.close()
        super().destroy_node()
        # Not the node's logger: its /rosout publisher may have gone with the context.
        rclpy.logging.get_logger(NODE_NAME).info(self.summary())


def _allowed(param):
    if param.choices:
        return 'one of ' + ', '.join(param.choices)
    if param.range is not None:
        return f'{param.type_name} in [{param.range[0]}, {param.range[1]}]'
    return param.type_name


def _reason(param, value):
    """Why ``value`` is not allowed for ``param`` (None if it is), with a hint for YAML."""
    reason = param.check(value)
    takes_ints = isinstance(param, WordOrIntParam) and not isinstance(value, bool)
    if (reason is not None and isinstance(param.default, str) and not isinstance(value, str)
            and not takes_ints):
        reason += (' (YAML reads unquoted yes/no/on/off/y/n/true/false as a bool and a bare '
                   'number as a number: quote the string)')
    return reason


def _fmt(value):
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def main(args=None):
    """Entry point of ``wethair_node``; returns the exit status (0, or 2 on a bad config)."""
    exit_on_signal(NODE_NAME)   # the warm-up opens nothing: a signal just ends the process
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    malloc.limit_arenas()       # before any thread starts: memory stays flat (malloc.py)
    startup.warm_up(startup.configured_values(args))
    return run_node(WetHairNode, startup.make_executor, NODE_NAME, args,
                    config_errors=ConfigError)


if __name__ == '__main__':
    sys.exit(main())
