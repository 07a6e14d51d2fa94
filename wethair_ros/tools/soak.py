"""Soak and load the node: a shaking head at 1 kHz, wetness at 500 Hz, wetting/drying cycles.

Starts ``wethair_ros.node`` in its own process on a private DDS domain and, from this process,
publishes ``head_pose`` at ``--pose-hz`` (a yaw shake plus a slow drift along x, so that the
published roots tell which pose they were simulated with) and ``wetness`` at ``--wetness-hz``
(dry -> wet -> dry every ``--wetness-period`` s). It listens to ``hair/points`` (every x, y, z,
saturation and density must be finite; the roots give the lag behind the latest pose) and to
``/diagnostics`` (step rate, refined and refused particles, resets, inputs taken per second),
samples the node's resident memory from ``/proc`` and prints a report: memory over time and
its growth after the warm-up, refinement pool use, step rate, lag, non-finite values.

Exits 1 if, after the warm-up, the memory grew by more than ``--max-growth``, the node saw
fewer than one fresh pose or wetness message per step, the poses it used got older during the
run, any published value was non-finite, or the node died or did not exit with 0 on SIGINT.
Also if the step rate was off ``rate_hz`` by more than ``--rate-tolerance`` or more than
``--lag-quantile`` of the clouds lagged the latest pose by more than ``--max-lag`` steps, but
these two are only judged when the machine was not busy (1-minute load average below the
number of cores) or with ``--strict-timing``. ``--json FILE`` writes the numbers for tests.

Run: ``python -m wethair_ros.tools.soak --minutes 30`` (1000 x 32; CI: ``--minutes 2`` with a
groom that runs in real time on the CI machine).
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float32

from wethair_ros import parameters
from wethair_ros.interface import diagnostic_values
from wethair_ros.messages import decode_point_cloud
from wethair_ros.tools.processes import child_env, stop_process
from wethair_ros.sim.config import SimConfig
from wethair_ros.sim.groom import from_config as groom_from_config
from wethair_ros.sim.transforms import quat_from_axis_angle

REPO = pathlib.Path(__file__).resolve().parents[2]

CHECKED_FIELDS = ('x', 'y', 'z', 'saturation', 'density')
DRIFT_SPEED = 0.02          # m/s along x: encodes the pose's time in the roots' position
SHAKE_HZ, SHAKE_DEG = 2.0, 30.0


def parse_args(argv=None):
    """Command line options."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=30.0,
                        help='length of the soak, warm-up included')
    parser.add_argument('--strands', type=int, default=1000)
    parser.add_argument('--particles', type=int, default=32, help='particles per strand')
    parser.add_argument('--rate', type=float, default=60.0, help='rate_hz of the node')
    parser.add_argument('--pose-hz', type=float, default=1000.0)
    parser.add_argument('--wetness-hz', type=float, default=500.0)
    parser.add_argument('--wetness-period', type=float, default=40.0,
                        help='seconds of one dry -> wet -> dry cycle')
    parser.add_argument('--sample', type=float, default=5.0, help='seconds between RSS samples')
    parser.add_argument('--warmup', type=float, default=None,
                        help='seconds before the memory baseline (default: one wetness cycle, '
                             'at most a third of the run)')
    parser.add_argument('--max-growth', type=float, default=0.05,
                        help='allowed RSS growth after the warm-up (fraction)')
    parser.add_argument('--rate-tolerance', type=float, default=0.05,
                        help='allowed deviation of the mean step rate from rate_hz (fraction)')
    parser.add_argument('--max-lag', type=float, default=2.0,
                        help='steps the published roots may lag the latest pose')
    parser.add_argument('--lag-quantile', type=float, default=0.0,
                        help='fraction of clouds allowed beyond --max-lag (0: none)')
    parser.add_argument('--strict-timing', action='store_true',
                        help='judge step rate and lag even when the machine is busy (load '
                             'average at or above the number of cores)')
    parser.add_argument('--domain', type=int, default=88, help='ROS_DOMAIN_ID')
    parser.add_argument('--rerun', default='none', choices=('none', 'file'),
                        help="rerun.mode of the node ('file' writes soak.rrd in the log dir)")
    parser.add_argument('--json', default=None, help='write the measurements to this file')
    return parser.parse_args(argv)


def start_node(params, domain, log_path):
    """``python -m wethair_ros.node --ros-args -p ...`` with its output in ``log_path``."""
    cmd = [sys.executable, '-m', 'wethair_ros.node', '--ros-args']
    for name, value in params.items():
        cmd += ['-p', f'{name}:={value}']
    with open(log_path, 'w') as log:
        return subprocess.Popen(cmd, env=child_env(domain), cwd=str(REPO), stdout=log,
                                stderr=subprocess.STDOUT)


def wait_for_line(proc, log_path, words, timeout=300.0):
    """Wait until ``words`` appear in the log of ``proc`` (which must keep running)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if words in pathlib.Path(log_path).read_text():
            return
        if proc.poll() is not None:
            raise RuntimeError(f'{log_path} exited with {proc.returncode}:\n'
                               f'{pathlib.Path(log_path).read_text()}')
        time.sleep(0.1)
    raise TimeoutError(f'no {words!r} in {log_path} after {timeout} s')


def rss_mib(pid):
    """Resident memory of process ``pid`` in MiB."""
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f'no VmRSS for process {pid} (a zombie?)')


def stop(proc, timeout=60.0):
    """SIGINT, then the exit code (None if it had to be killed)."""
    return stop_process(proc, timeout)


def head_pose(t):
    """Head pose at ``t`` s after the start: a yaw shake and a drift along x."""
    yaw = np.radians(SHAKE_DEG) * np.sin(2 * np.pi * SHAKE_HZ * t)
    return np.array([DRIFT_SPEED * t, 0.0, 0.0]), quat_from_axis_angle([0.0, 0.0, 1.0], yaw)


def wetness(t, period):
    """Wetness command at ``t``: 0 (dry) -> 1 (soaked) -> 0 once per ``period``."""
    return 0.5 - 0.5 * np.cos(2 * np.pi * t / period)


class LoadPublisher(threading.Thread):
    """``head_pose`` at ``pose_hz`` (stamped with the wall clock), ``wetness`` at ``wetness_hz``.

    Its own rclpy context, in a thread: messages go out on time while the main thread decodes
    clouds. ``stamps`` keeps the stamp of every pose sent (s since the epoch).
    """

    def __init__(self, domain, pose_hz, wetness_hz, wetness_period):
        super().__init__(daemon=True)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('wethair_soak_publisher', context=self.context)
        self.poses = self.node.create_publisher(PoseStamped, 'head_pose',
                                                qos_profile_sensor_data)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.wetness = self.node.create_publisher(Float32, 'wetness', reliable)
        self.period = 1.0 / pose_hz
        self.wetness_every = max(1, round(pose_hz / wetness_hz))
        self.wetness_period = wetness_period
        self.t0 = time.time()
        self.stamps = []
        self.wetness_sent = 0
        self.done = threading.Event()

    def matched(self):
        """The node subscribes to both topics."""
        return self.poses.get_subscription_count() > 0 and \
            self.wetness.get_subscription_count() > 0

    def run(self):
        """Send until ``done`` is set, on schedule (no catching up after a stall)."""
        msg = PoseStamped()
        msg.header.frame_id = 'world'
        next_time = time.monotonic()
        k = 0
        while not self.done.is_set():
            now = time.time()
            position, quat = head_pose(now - self.t0)
            msg.header.stamp = Time(nanoseconds=int(now * 1e9)).to_msg()
            p, o = msg.pose.position, msg.pose.orientation
            p.x, p.y, p.z = map(float, position)
            o.x, o.y, o.z, o.w = map(float, quat)
            self.poses.publish(msg)
            self.stamps.append(now)
            if k % self.wetness_every == 0:
                self.wetness.publish(Float32(data=float(wetness(now - self.t0,
                                                                self.wetness_period))))
                self.wetness_sent += 1
            k += 1
            next_time += self.period
            pause = next_time - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            elif pause < -0.1:          # far behind (the machine stalled): do not burst
                next_time = time.monotonic()

    def close(self):
        """Stop sending and shut the context down."""
        self.done.set()
        if self.is_alive():
            self.join(5.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def rigid_translation(rest, moved):
    """Translation ``t`` of the rigid motion ``moved ~ rest @ R.T + t`` (Kabsch)."""
    rest_mean, moved_mean = rest.mean(axis=0), moved.mean(axis=0)
    u, _, vt = np.linalg.svd((rest - rest_mean).T @ (moved - moved_mean))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return moved_mean - rotation @ rest_mean


class Listener:
    """Checks every cloud for non-finite values and for the pose its roots were simulated with.

    ``clouds`` holds ``(receive time (monotonic), publish stamp (s), pose time used (s since
    the publisher's t0))`` per cloud; ``diagnostics`` every status of the node.
    """

    def __init__(self, domain, rest_roots, particles):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('wethair_soak', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.rest_roots = rest_roots
        self.particles = particles
        self.clouds = []
        self.points = 0
        self.non_finite = 0
        self.diagnostics = []
        self.node.create_subscription(PointCloud2, 'hair/points', self._on_cloud, 2)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _on_cloud(self, msg):
        pts = decode_point_cloud(msg)
        values = np.column_stack([pts[k] for k in CHECKED_FIELDS])
        self.non_finite += int(values.size - np.count_nonzero(np.isfinite(values)))
        self.points += len(pts)
        guides = pts[pts['refined'] == 0]
        roots = np.column_stack([guides[k] for k in 'xyz'])[::self.particles].astype(float)
        pose_time = rigid_translation(self.rest_roots, roots)[0] / DRIFT_SPEED
        stamp = Time.from_msg(msg.header.stamp).nanoseconds * 1e-9
        self.clouds.append((time.monotonic(), stamp, pose_time))

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if 'wet hair' not in status.name:
                continue
            values = diagnostic_values(status)
            values['t'] = time.monotonic()
            self.diagnostics.append(values)

    def spin_for(self, seconds):
        """Take messages for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(), 0)))

    def close(self):
        """Destroy the node and its context."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def memory_growth(samples, warmup):
    """``(baseline, end, growth)``: medians of the first and last 3 samples after ``warmup``."""
    after = [rss for t, rss in samples if t >= warmup]
    if len(after) < 2:
        raise ValueError('too few memory samples after the warm-up: run longer')
    k = min(3, len(after) // 2)
    baseline, end = float(np.median(after[:k])), float(np.median(after[-k:]))
    return baseline, end, (end - baseline) / baseline


def lag_steps(clouds, stamps, t0, rate_hz):
    """Per cloud: steps between the latest pose sent before it was published and its pose."""
    if not clouds:
        return np.zeros(0)
    stamps = np.asarray(stamps)
    published = np.array([c[1] for c in clouds])
    used = np.array([c[2] for c in clouds]) + t0
    latest = stamps[np.clip(np.searchsorted(stamps, published, side='right') - 1, 0, None)]
    return (latest - used) * rate_hz


def nearest_status(diagnostics, t):
    """The diagnostics status received closest to monotonic time ``t`` (or None)."""
    if not diagnostics:
        return None
    return min(diagnostics, key=lambda d: abs(d['t'] - t))


def print_timeline(samples, diagnostics, t0, warmup, lines=40):
    """Memory over time, with the node's rate, step time, refined particles and wetness."""
    step = max(1, int(np.ceil(len(samples) / lines)))
    rows = samples[::step] + ([samples[-1]] if (len(samples) - 1) % step else [])
    print('      t s   RSS MiB   steps/s   step ms   refined   saturation')
    for t, rss in rows:
        d = nearest_status(diagnostics, t0 + t)
        numbers = ('        -' * 4 if d is None else
                   f"{d['steps_per_second']:9.1f} {d['step_ms']:9.2f} {d['refined']:9.0f} "
                   f"{d['saturation_mean']:12.3f}")
        print(f"  {t:7.1f} {rss:9.1f} {numbers}{'  (warm-up)' if t < warmup else ''}")


def summarise(args, samples, listener, publisher, t0, warmup, seconds):
    """The measurements of the run after the warm-up, as a flat dict."""
    diags = [d for d in listener.diagnostics if d['t'] >= t0 + warmup]
    diags = diags[1:] or diags          # the first window straddles the end of the warm-up
    budget = parameters.BY_NAME['adaptive.budget'].default
    baseline, end, growth = memory_growth(samples, warmup)
    clouds = [c for c in listener.clouds if c[0] >= t0 + warmup]
    lag = lag_steps(clouds, publisher.stamps, publisher.t0, args.rate)
    third = max(1, len(lag) // 3)
    measured = seconds - warmup
    sent = np.asarray(publisher.stamps)
    sent_after = np.count_nonzero(sent >= sent[-1] - measured) if len(sent) else 0

    def series(key):
        return np.array([d[key] for d in diags]) if diags else np.zeros(1)
    rate, refined = series('steps_per_second'), series('refined')
    last = listener.diagnostics[-1] if listener.diagnostics else {}
    return {
        'strands': args.strands, 'particles': args.particles, 'rate_hz': args.rate,
        'seconds': seconds, 'warmup': warmup,
        'rss_baseline_mib': baseline, 'rss_end_mib': end, 'rss_growth': growth,
        'rss_peak_mib': max(rss for _, rss in samples),
        'steps_per_second_mean': float(rate.mean()), 'steps_per_second_min': float(rate.min()),
        'step_ms_mean': float(series('step_ms').mean()),
        'step_ms_worst_period': float(series('step_ms').max()),
        'poses_sent_per_second': sent_after / measured,
        'poses_taken_per_second': float(series('poses_per_second').mean()),
        'wetness_sent_per_second': sent_after / measured / publisher.wetness_every,
        'wetness_taken_per_second': float(series('wetness_per_second').mean()),
        'pose_age_ms_max': float(series('pose_age_ms').max()),
        'pose_age_ms_first_third': float(np.median(series('pose_age_ms')[:third])),
        'pose_age_ms_last_third': float(np.median(series('pose_age_ms')[-third:])),
        'clouds': len(clouds), 'clouds_per_second': len(clouds) / measured,
        'lag_steps_median': float(np.median(lag)) if len(lag) else float('nan'),
        'lag_steps_p99': float(np.percentile(lag, 99)) if len(lag) else float('nan'),
        'lag_steps_max': float(lag.max()) if len(lag) else float('nan'),
        'lag_over_max_fraction': float(np.mean(lag > args.max_lag)) if len(lag) else 1.0,
        'lag_steps_first_third': float(np.median(lag[:third])) if len(lag) else float('nan'),
        'lag_steps_last_third': float(np.median(lag[-third:])) if len(lag) else float('nan'),
        'refined_max': float(refined.max()), 'refined_mean': float(refined.mean()),
        'refinement_budget': budget, 'refined_refused_max': float(series('refined_refused').max()),
        'saturation_min': float(series('saturation_mean').min()),
        'saturation_max': float(series('saturation_mean').max()),
        'drips': last.get('drips', 0.0), 'strand_resets': last.get('strand_resets', 0.0),
        'unpublished_non_finite': last.get('unpublished_non_finite', 0.0),
        'rejected_total': last.get('rejected_total', 0.0),
        'non_finite_values': listener.non_finite,
        'points_per_cloud': listener.points / max(len(listener.clouds), 1),
    }


def print_report(m, args):
    """The numbers of ``summarise`` for a reader."""
    print(f"memory: {m['rss_baseline_mib']:.1f} MiB after the warm-up, {m['rss_end_mib']:.1f} "
          f"MiB at the end, growth {100 * m['rss_growth']:+.2f} % (limit "
          f"{100 * args.max_growth:g} %), peak {m['rss_peak_mib']:.1f} MiB")
    print(f"refinement pool: up to {m['refined_max']:.0f} of {m['refinement_budget']} refined "
          f"particles ({100 * m['refined_max'] / m['refinement_budget']:.1f} %), mean "
          f"{m['refined_mean']:.0f}; refused at most {m['refined_refused_max']:.0f}")
    print(f"wetness: mean saturation from {m['saturation_min']:.3f} to "
          f"{m['saturation_max']:.3f}, {m['drips']:.0f} drips")
    print(f"steps/s: mean {m['steps_per_second_mean']:.2f}, min {m['steps_per_second_min']:.2f}"
          f" (rate_hz {args.rate:g}); step {m['step_ms_mean']:.2f} ms mean, "
          f"{m['step_ms_worst_period']:.2f} ms worst period")
    print(f"inputs: poses sent {m['poses_sent_per_second']:.0f}/s, taken "
          f"{m['poses_taken_per_second']:.0f}/s; wetness sent {m['wetness_sent_per_second']:.0f}"
          f"/s, taken {m['wetness_taken_per_second']:.0f}/s; pose age at the step: median "
          f"{m['pose_age_ms_first_third']:.1f} ms (first third) -> "
          f"{m['pose_age_ms_last_third']:.1f} ms (last third), max {m['pose_age_ms_max']:.1f} ms")
    print(f"lag of the roots behind the latest pose, steps: median {m['lag_steps_median']:.2f},"
          f" p99 {m['lag_steps_p99']:.2f}, max {m['lag_steps_max']:.2f}, over {args.max_lag:g}:"
          f" {100 * m['lag_over_max_fraction']:.2f} % of {m['clouds']} clouds; median first "
          f"third {m['lag_steps_first_third']:.2f} -> last third {m['lag_steps_last_third']:.2f}")
    print(f"faults: {m['strand_resets']:.0f} strand resets, {m['unpublished_non_finite']:.0f} "
          f"unpublished non-finite steps, {m['rejected_total']:.0f} rejected inputs")
    print(f"clouds: {m['clouds_per_second']:.1f} per s, {m['points_per_cloud']:.0f} points "
          f"each on average")
    print(f"non-finite values: {m['non_finite_values']}")


def timing_failures(m, args):
    """What the run did wrong in keeping time (empty: nothing)."""
    failures = []
    if abs(m['steps_per_second_mean'] - args.rate) > args.rate_tolerance * args.rate:
        failures.append(f"{m['steps_per_second_mean']:.2f} steps/s, rate_hz {args.rate:g}")
    if m['lag_over_max_fraction'] > args.lag_quantile:
        failures.append(f"{100 * m['lag_over_max_fraction']:.2f} % of the clouds lagged more "
                        f"than {args.max_lag:g} steps")
    return failures


def failures_of(m, args):
    """What the run did wrong (empty: it passed)."""
    failures = []
    if m['rss_growth'] > args.max_growth:
        failures.append(f"memory grew by {100 * m['rss_growth']:.2f} %")
    # The input queues are keep-last: they cannot grow, a busy node drops the oldest messages
    # (only the latest pose and wetness matter). It must still see a fresh one every step it
    # makes (compared with the steps made, not rate_hz: a node that cannot hold the rate on a
    # busy machine is judged by the timing checks), and the poses it uses must not get older.
    for kind in ('poses', 'wetness'):
        needed = min(m['steps_per_second_mean'], 0.9 * m[f'{kind}_sent_per_second'])
        if m[f'{kind}_taken_per_second'] < 0.98 * needed:
            failures.append(f"the node took {m[f'{kind}_taken_per_second']:.0f} {kind} "
                            f"messages per second, fewer than one per step")
    if m['pose_age_ms_last_third'] > m['pose_age_ms_first_third'] + 1e3 / args.rate:
        failures.append('the poses used got older during the run')
    if m['non_finite_values']:
        failures.append(f"{m['non_finite_values']} non-finite values published")
    if m['clouds'] == 0:
        failures.append('no hair/points received')
    return failures


def soak(args):
    """Run the soak of ``args``; print the report; return the exit status."""
    seconds = 60.0 * args.minutes
    warmup = args.warmup if args.warmup is not None else min(args.wetness_period, seconds / 3)
    workdir = pathlib.Path(tempfile.mkdtemp(prefix='wethair_soak_'))
    node_params = {'groom.strands': args.strands, 'groom.particles_per_strand': args.particles,
                   'rate_hz': args.rate, 'rerun.mode': args.rerun, 'markers.decimation': 0,
                   'rerun.path': str(workdir / 'soak.rrd')}
    print(f'soak: {args.strands} x {args.particles} at {args.rate:g} Hz for {args.minutes:g} '
          f'min, poses {args.pose_hz:g} Hz, wetness {args.wetness_hz:g} Hz, wetness cycle '
          f'{args.wetness_period:g} s, warm-up {warmup:g} s, logs in {workdir}', flush=True)
    groom = groom_from_config(SimConfig.from_flat(parameters.simulator_values(node_params)))
    sys.setswitchinterval(5e-4)     # the publisher thread must not wait 5 ms for the GIL
    node = start_node(node_params, args.domain, workdir / 'node.log')
    publisher = listener = None
    failures, samples, loads = [], [], []
    t0 = time.monotonic()
    try:
        wait_for_line(node, workdir / 'node.log', 'simulating')
        listener = Listener(args.domain, groom.rest_local[groom.strand_offset], args.particles)
        publisher = LoadPublisher(args.domain, args.pose_hz, args.wetness_hz,
                                  args.wetness_period)
        deadline = time.monotonic() + 30.0
        while not publisher.matched() and time.monotonic() < deadline:
            listener.spin_for(0.05)
        publisher.start()
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds and node.poll() is None:
            samples.append((time.monotonic() - t0, rss_mib(node.pid)))
            loads.append(os.getloadavg()[0])
            print(f'  {samples[-1][0]:7.1f} s  {samples[-1][1]:8.1f} MiB', flush=True)
            listener.spin_for(min(args.sample, seconds - (time.monotonic() - t0)))
        if node.poll() is None:
            samples.append((time.monotonic() - t0, rss_mib(node.pid)))
        else:
            failures.append(f'the node died with exit code {node.returncode}')
    finally:
        if publisher is not None:
            publisher.close()
        node_code = stop(node)
        if listener is not None:
            listener.close()
    if node_code != 0:
        failures.append(f'the node exited with {node_code} on SIGINT')
    if not listener.diagnostics or not samples:
        print((workdir / 'node.log').read_text())
        print('RESULT: FAIL: ' + '; '.join(failures + ['no /diagnostics received']))
        return 1

    print_timeline(samples, listener.diagnostics, t0, warmup)
    m = summarise(args, samples, listener, publisher, t0, warmup, seconds)
    m['node_exit'] = node_code
    m['load_average_max'], m['cores'] = max(loads or [0.0]), os.cpu_count()
    # Step rate and lag say how this node keeps time; on a machine whose run queue is longer
    # than its cores they say how busy the neighbours were, so they are reported, not judged.
    m['timing_checked'] = m['load_average_max'] < m['cores'] or args.strict_timing
    print_report(m, args)
    print(f"exit code of the node: {node_code}; load average up to {m['load_average_max']:.1f} "
          f"on {m['cores']} cores")
    timing = timing_failures(m, args)
    if timing and not m['timing_checked']:
        print('NOT JUDGED (the machine was busy; --strict-timing judges them): '
              + '; '.join(timing))
        timing = []
    failures = failures_of(m, args) + timing + failures
    m['failures'] = failures
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(m, indent=1))
    print('RESULT: ' + ('PASS' if not failures else 'FAIL: ' + '; '.join(failures)))
    return 0 if not failures else 1


def main(argv=None):
    """Entry point; returns the exit status."""
    return soak(parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
