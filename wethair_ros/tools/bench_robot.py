"""What a robot sees: the node as shipped beside its own simulator, in one run, under load.

``python -m wethair_ros.tools.bench --robot`` (part of the benchmark; ``--quick`` in tests).
Each condition measures the node as a user starts it (``config/wethair.yaml``, soaked, a
Rerun file, the pose player at 60 Hz, a client taking ``hair/points`` and ``hair/markers``
raw and blocking in its executor) and, right before it, the same scene's simulator stepped
back to back in this process (steps/s capped at ``rate_hz``):

* ``alone``: nothing else runs;
* ``busy core``: beside a process that keeps one core busy (``while True: pass``), against
  the simulator on the free core (one thread);
* ``flood`` / ``decoy flood``: 1 kHz ``head_pose`` and 500 Hz ``wetness`` from another process,
  to the node's topics or to topics nobody reads (its cost is the rate between the two);
* ``threads`` 1, 2 and auto, alone and beside the busy core.

The flood's publisher is this module too: ``python -m wethair_ros.tools.bench_robot flood NS``.
"""

import argparse
import contextlib
import os
import subprocess
import sys
import time

import numpy as np

from .. import parameters
from .processes import stop_process

FLOOD_POSE_HZ = 1000.0
FLOOD_WETNESS_HZ = 500.0


@contextlib.contextmanager
def busy_core():
    """A process that keeps one core busy while the block runs."""
    proc = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    try:
        time.sleep(0.5)
        yield proc
    finally:
        proc.kill()
        proc.wait()


@contextlib.contextmanager
def flood(env, namespace, decoy):
    """The 1 kHz pose + 500 Hz wetness publisher, to the node's topics or (decoy) others."""
    proc = subprocess.Popen([sys.executable, '-m', 'wethair_ros.tools.bench_robot', 'flood',
                             namespace] + (['--decoy'] if decoy else []), env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        yield proc
    finally:
        stop_process(proc, 10.0)


def shipped_simulator_values(threads):
    """The simulator's parameters of ``config/wethair.yaml`` (its defaults), soaked."""
    values = parameters.simulator_values(parameters.defaults())
    return {**values, 'wetness.initial': 1.0, 'threads': threads}


def simulator_rate(threads, seconds, motion):
    """Steps/s of the shipped scene's simulator stepped back to back here (capped later)."""
    from ..sim.simulator import HairSimulator
    from .bench import advance, DT
    sim = HairSimulator(shipped_simulator_values(threads))
    advance(sim, motion, 30)                    # in motion, soaked, kernels loaded
    steps_ms = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        sim.set_head_pose(*motion((sim.steps + 1) * DT))
        t0 = time.perf_counter()
        sim.step(DT)
        steps_ms.append((time.perf_counter() - t0) * 1e3)
    median = float(np.median(steps_ms))
    return {'step_ms_median': median, 'steps_per_second': 1e3 / median}


def node_rate(probe, domain_id, tmpdir, threads, seconds):
    """The node as shipped (soaked, Rerun file): its measured rate, from bench's machinery."""
    from .bench import _warm_run, SHIPPED_CONFIG
    params = {'wetness.initial': 1.0, 'threads': threads,
              'rerun.path': os.path.join(tmpdir, f'robot_{time.monotonic_ns()}.rrd')}
    return _warm_run(probe, domain_id, params, tmpdir, None, seconds,
                     params_file=SHIPPED_CONFIG)


CONDITIONS = (
    # (name, threads of the node, the simulator's threads, load)
    ('alone', 'auto', 0, None),
    ('busy core', 'auto', 1, 'busy'),
    ('flood', 'auto', 0, 'flood'),
    ('decoy flood', 'auto', 0, 'decoy'),
    ('threads 1', 1, 1, None),
    ('threads 2', 2, 2, None),
    ('threads 1, busy core', 1, 1, 'busy'),
    ('threads 2, busy core', 2, 2, 'busy'),
)
QUICK_CONDITIONS = ('alone', 'busy core')


def measure_robot(settings, domain_id, tmpdir, env):
    """Every condition: the simulator alone, then the node, under the same load."""
    from .bench import _log, _start_player, _stop_player, make_motion, Probe
    rate_hz = parameters.defaults()['rate_hz']
    names = QUICK_CONDITIONS if settings.quick else [c[0] for c in CONDITIONS]
    seconds = settings.robot_seconds
    rows = []
    probe = Probe(domain_id, f'/wethair_robot_{os.getpid()}')
    try:
        for name, node_threads, sim_threads, load in CONDITIONS:
            if name not in names:
                continue
            _log(f'[robot] {name}: the simulator alone, then the node, {seconds:g} s each')
            with contextlib.ExitStack() as stack:
                # The flood moves the head itself (the player's motion at 1 kHz); otherwise
                # the pose player does, at 60 Hz.
                if load != 'flood':
                    player = _start_player(probe, domain_id, tmpdir)
                    stack.callback(_stop_player, player)
                if load == 'busy':
                    stack.enter_context(busy_core())
                elif load in ('flood', 'decoy'):
                    stack.enter_context(flood(env, probe.namespace, load == 'decoy'))
                sim = simulator_rate(sim_threads, min(seconds, 8.0), make_motion('shake'))
                node = node_rate(probe, domain_id, tmpdir, node_threads, seconds)
            capped = min(sim['steps_per_second'], rate_hz)
            rows.append({'condition': name, 'node_threads': node_threads,
                         'simulator_threads': sim_threads, 'simulator': sim,
                         'simulator_steps_per_second_capped': capped, 'node': node,
                         'node_over_simulator': (node.get('steps_per_second_median') or 0.0)
                         / capped})
    finally:
        probe.close()
    return {'rate_hz': rate_hz, 'seconds': seconds, 'conditions': rows}


def robot_targets(robot, add):
    """The issue's targets on the rows that ran (``add(target, value, limit, at_most)``)."""
    rows = {r['condition']: r for r in robot['conditions']}
    for name in ('alone', 'busy core'):
        if name in rows:
            add(f'node as shipped / its simulator ({name}) >= 0.9',
                rows[name]['node_over_simulator'], 0.9, at_most=False)
    if 'flood' in rows and 'decoy flood' in rows:
        hit = rows['flood']['node'].get('steps_per_second_median') or 0.0
        base = rows['decoy flood']['node'].get('steps_per_second_median') or 0.0
        add('1 kHz pose + 500 Hz wetness flood: rate lost, % <= 5',
            100.0 * (1.0 - hit / base) if base else None, 5.0)
    for suffix, auto in (('', 'alone'), (', busy core', 'busy core')):
        ones, twos = rows.get(f'threads 1{suffix}'), rows.get(f'threads 2{suffix}')
        if ones and twos and auto in rows:
            best = max(r['node'].get('steps_per_second_median') or 0.0 for r in (ones, twos))
            mine = rows[auto]['node'].get('steps_per_second_median') or 0.0
            add(f'threads auto vs the better of 1 and 2 ({auto}): % slower <= 5',
                100.0 * (1.0 - mine / best) if best else None, 5.0)


def markdown_rows(robot):
    """The rows as a Markdown table."""
    lines = ['| condition | simulator alone, steps/s (capped) | node, steps/s (min) | node / '
             'simulator | sim_time_ratio | step ms | publish ms | node CPU % | threads |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in robot['conditions']:
        node, sim = r['node'], r['simulator']
        lines.append(
            f"| {r['condition']} | {sim['steps_per_second']:.1f} "
            f"({r['simulator_steps_per_second_capped']:.1f}, {r['simulator_threads'] or 'all'} "
            f"thr.) | {_num(node.get('steps_per_second_median'))} "
            f"({_num(node.get('steps_per_second_min'))}) | {r['node_over_simulator']:.2f} | "
            f"{_num(node.get('sim_time_ratio_median'), 2)} | "
            f"{_num(node.get('diagnostics_step_ms_median'), 2)} | "
            f"{_num(node.get('publish_ms_median'), 2)} | {_num(node.get('cpu_percent'), 0)} | "
            f"{r['node_threads']}{_chosen(node)} |")
    return lines


def _num(value, digits=1):
    return 'n/a' if value is None else f'{value:.{digits}f}'


def _chosen(node):
    chosen = node.get('threads_chosen')
    return f' (chose {chosen})' if chosen else ''


# --- the flood's publisher ----------------------------------------------------------------
def run_flood(namespace, decoy, pose_hz=FLOOD_POSE_HZ, wetness_hz=FLOOD_WETNESS_HZ):
    """Publish until SIGINT/SIGTERM: poses (sensor data QoS) and wetness, on schedule."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import Float32
    rclpy.init()
    node = rclpy.create_node('wethair_flood')
    prefix = f'{namespace}/decoy_' if decoy else f'{namespace}/'
    poses = node.create_publisher(PoseStamped, prefix + 'head_pose', qos_profile_sensor_data)
    wetness = node.create_publisher(Float32, prefix + 'wetness', 10)
    from ..motion import shake
    motion = shake(20.0, 1.0)                   # the pose player's, at the flood's rate
    msg = PoseStamped()
    msg.header.frame_id = 'world'
    t0 = time.monotonic()
    every = max(1, round(pose_hz / wetness_hz))
    period, k = 1.0 / pose_hz, 0
    next_time = time.monotonic()
    try:
        while rclpy.ok():
            position, quat = motion(time.monotonic() - t0)
            p, o = msg.pose.position, msg.pose.orientation
            p.x, p.y, p.z = map(float, position)
            o.x, o.y, o.z, o.w = map(float, quat)
            msg.header.stamp = node.get_clock().now().to_msg()
            poses.publish(msg)
            if k % every == 0:
                wetness.publish(Float32(data=1.0))
            k += 1
            next_time += period
            pause = next_time - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            elif pause < -0.1:
                next_time = time.monotonic()
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv=None):
    """``flood NAMESPACE [--decoy]``: the flood's publisher (the benchmark starts it)."""
    ap = argparse.ArgumentParser(prog='python -m wethair_ros.tools.bench_robot')
    ap.add_argument('what', choices=('flood',))
    ap.add_argument('namespace')
    ap.add_argument('--decoy', action='store_true', help='to topics the node does not read')
    args = ap.parse_args(argv)
    run_flood(args.namespace, args.decoy)
    return 0


if __name__ == '__main__':
    sys.exit(main())
