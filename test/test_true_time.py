"""Time that stays true: a node that cannot hold rate_hz simulates the head's real motion.

The node runs in this process on a clock of the test's own (its wall clock and its ROS clock
advance together, by exactly what the test says), so "a machine that manages 3 steps per
second" is the same scene stepped every 0.33 s: nothing here depends on this machine's speed.
"""

import time
import types

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from rclpy.time import Time

from wethair_ros import node as node_module, startup
from wethair_ros.interface import diagnostic_values
from wethair_ros.sim.transforms import quat_angle, quat_from_axis_angle, quat_to_matrix

pytestmark = pytest.mark.ros
CONTEXT_DOMAIN = 93
SCENE = {'groom.strands': 80, 'groom.particles_per_strand': 16, 'rate_hz': 30.0,
         'substeps': 2, 'markers.decimation': 0, 'points.decimation': 0, 'rerun.mode': 'none',
         'use_sim_time': True}
NOD_DEG, NOD_HZ = 20.0, 1.0
POSE_HZ = 100.0
START = 1000.0          # ROS time (s) at the start of the motion


def nod(t):
    """The head's orientation at time ``t``: a 20 degree, 1 Hz nod about y."""
    return quat_from_axis_angle([0.0, 1.0, 0.0],
                                np.radians(NOD_DEG) * np.sin(2.0 * np.pi * NOD_HZ * t))


def pose_msg(t):
    msg = PoseStamped()
    msg.header.frame_id = 'world'
    msg.header.stamp = Time(nanoseconds=int(round(t * 1e9))).to_msg()
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = map(float, nod(t - START))
    return msg


class FakeClock:
    """The node's wall clock (``time.monotonic``) and ROS clock, moved by the test."""

    def __init__(self, node, monkeypatch):
        self.t = START
        self.node = node
        monkeypatch.setattr(node_module, 'time', types.SimpleNamespace(
            monotonic=lambda: self.t, perf_counter=time.perf_counter, sleep=time.sleep))
        self.set(START)

    def set(self, t):
        self.t = t
        self.node.get_clock().set_ros_time_override(Time(nanoseconds=int(round(t * 1e9))))


def run(context, monkeypatch, step_period, seconds=4.0, **params):
    """Nod for ``seconds`` with a step every ``step_period`` s of wall time.

    Returns the mean distance (m) of the tips from their rest place in the head frame over
    the last 2.5 s, the head's largest error from the nod at the step ends (rad), and the
    diagnostics' ``sim_time_ratio``.
    """
    node = node_module.WetHairNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {**SCENE, **params}.items()])
    try:
        clock = FakeClock(node, monkeypatch)
        # A fast machine: every substep affordable, so max_step alone bounds the slow steps
        # (a slow one caps them at what fits a period: 0.25 instead of 0.3 s per s under load).
        ticks = iter(range(10 ** 9))
        monkeypatch.setattr(node_module.time, 'perf_counter', lambda: next(ticks) * 1e-6)
        statuses = []
        node.diag_pub.publish = lambda msg: statuses.append(msg.status[0])
        node._pacer.last_tick = START
        st = node.sim.state
        tips = st.strand_offset + st.strand_count - 1
        rest = st.rest_local[tips]
        next_pose, t, strays, head_error = START, START, [], 0.0
        node._publish_diagnostics()                 # the window starts with the motion
        while t < START + seconds:
            t += step_period
            while next_pose <= t:                   # the poses that came during the step
                clock.set(next_pose)
                node._on_pose(pose_msg(next_pose))
                next_pose += 1.0 / POSE_HZ
            clock.set(t)
            node._tick()
            head_error = max(head_error, quat_angle(node.sim.head.quaternion, nod(t - START)))
            if t > START + seconds - 2.5:
                rot = quat_to_matrix(node.sim.head.quaternion)
                local = (st.x[tips] - node.sim.head.position) @ rot
                strays.append(np.linalg.norm(local - rest, axis=1).mean())
        node._publish_diagnostics()
        assert node.sim.strand_resets == 0 and np.isfinite(st.x).all()
        return float(np.mean(strays)), head_error, diagnostic_values(statuses[-1])
    finally:
        node.destroy_node()


def test_a_slow_scene_nods_at_the_true_frequency(context, monkeypatch):
    """At 3 steps/s (a scene the machine cannot hold) the tips stray from rest as at 30."""
    light, light_head, light_diag = run(context, monkeypatch, 1 / 30)
    slow, slow_head, slow_diag = run(context, monkeypatch, 1 / 3)
    # The head is where the nod is at every step's end, on either machine, but for the time
    # since the newest pose (no extrapolation): at most the nod's turn in one pose period.
    newest = 2.0 * np.pi * NOD_HZ * np.radians(NOD_DEG) / POSE_HZ
    assert light_head <= newest and slow_head <= newest
    # A nod simulated 10x too fast (every step 1/30 s of physics for 1/3 s of motion) whips
    # the tips several times further; simulated true, they stray about as far.
    print(f'tips from rest: {1e3 * light:.1f} mm at 30 steps/s, {1e3 * slow:.1f} mm at 3')
    assert 0.4 * light <= slow <= 1.5 * light
    assert light_diag['sim_time_ratio'] == pytest.approx(1.0, abs=0.03)
    assert light_diag['publish_ms'] > 0.0            # the time the messages took, per step
    # Each slow step simulates max_step (0.1 s) of its 0.33 s: behind the wall clock, reported.
    assert slow_diag['sim_time_ratio'] == pytest.approx(0.3, abs=0.03)


def test_a_step_takes_the_substeps_the_real_time_needs(context, monkeypatch):
    """Whole nominal substeps 1/(rate_hz x substeps), as many as the time needs, to max_step."""
    node = node_module.WetHairNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {**SCENE, 'max_step': 0.25}.items()])
    try:
        clock = FakeClock(node, monkeypatch)
        # A fast machine: every substep affordable (a slow one caps them, the next test).
        ticks = iter(range(10 ** 9))
        monkeypatch.setattr(node_module.time, 'perf_counter', lambda: next(ticks) * 1e-6)
        node._pacer.last_tick = START
        taken = []
        step = node.sim.step

        def counting_step(dt, substeps):
            taken.append((dt, substeps))
            step(dt, substeps)
        node.sim.step = counting_step
        t = START
        for wall in (1 / 30, 0.05, 0.2, 1.0):
            t += wall
            clock.set(t)
            node._tick()
        nominal = 1 / 60
        assert taken == [(pytest.approx(1 / 30), 2), (pytest.approx(0.05), 3),
                         (pytest.approx(0.2), 12), (pytest.approx(0.25), 15)]
        assert all(dt / n == pytest.approx(nominal) for dt, n in taken)
        assert node.sim.sim_time == pytest.approx(1 / 30 + 0.05 + 0.2 + 0.25)
    finally:
        node.destroy_node()


def test_a_machine_too_slow_for_the_scene_takes_the_substeps_that_fit_a_period(
        context, monkeypatch):
    """Substeps that cost 20 ms at 30 Hz (a period of 33 ms): one a step, not max_step's six.

    The wall clock moves 0.1 s a step (3 steps/s would be all the machine managed with six
    substeps of 20 ms). The first step, whose cost is not known yet, takes what the time
    needs; after it each step takes the one substep that fits its period, the rest of the
    time is carried with the head, and the messages keep their rate. A cheap scene still
    catches up in full (the test above).
    """
    node = node_module.WetHairNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in SCENE.items()])
    try:
        clock = FakeClock(node, monkeypatch)
        cpu = [0.0]
        node_module.time.perf_counter = lambda: cpu[0]   # the step's cost, as the test says
        node._pacer.last_tick = START
        taken, carried = [], []
        step, carry = node.sim.step, node.sim.carry_to

        def costly_step(dt, substeps):
            taken.append(substeps)
            cpu[0] += 0.020 * substeps
            step(dt, substeps)
        node.sim.step = costly_step
        node.sim.carry_to = lambda *pose: (carried.append(pose), carry(*pose))
        node._on_pose(pose_msg(START))
        t = START
        for _ in range(6):
            t += 0.1
            clock.set(t)
            node._on_pose(pose_msg(t))
            node._tick()
        assert taken == [6, 6, 1, 1, 1, 1]          # steps 1 and 2: no cost measured yet
        assert len(carried) == 4                    # each short step, carried to its start
        assert node.sim.sim_time == pytest.approx(12 / 60 + 4 / 60)
        assert np.isfinite(node.sim.state.x).all() and node.sim.strand_resets == 0
        node._window.t0 = START
        statuses = []
        node.diag_pub.publish = lambda msg: statuses.append(msg.status[0])
        node._publish_diagnostics()
        values = diagnostic_values(statuses[-1])
        assert values['substeps_per_step'] == pytest.approx(16 / 6, abs=1e-3)   # 4 digits
    finally:
        node.destroy_node()


def test_diagnostics_keep_their_period_while_one_step_takes_longer(context):
    """A step of 2 s (its kernels' time stands in for a huge scene) and diagnostics every
    0.25 s: they go on coming, from the node's own executor, during that step."""
    node = node_module.WetHairNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {**SCENE, 'use_sim_time': False,
                                           'diagnostics.period': 0.25}.items()])
    times, long_step = [], []
    step = node.sim.step

    def slow_step(dt, substeps):
        if not long_step:
            long_step.append(time.monotonic())
            time.sleep(2.0)
            long_step.append(time.monotonic())
        step(dt, substeps)
    node.sim.step = slow_step
    node.diag_pub.publish = lambda msg: times.append(time.monotonic())
    executor = startup.make_executor(context=context)   # as the node's main()
    executor.add_node(node)
    deadline = time.monotonic() + 3.0
    try:
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(node)
        node.destroy_node()      # after the step in flight
        executor.shutdown()
    during = [t for t in times if long_step[0] < t < long_step[1]]
    assert len(during) >= 4, (len(during), times, long_step)    # 8 on time; none before


def test_a_step_that_raises_stops_the_node_with_its_traceback(context, capfd):
    """A bug in a step ends the node (FATAL, exit status 1), as an exception in a callback."""
    node = node_module.WetHairNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {**SCENE, 'use_sim_time': False}.items()])

    def broken_step(dt, substeps):
        raise ZeroDivisionError('a bug in the step')
    node.sim.step = broken_step
    try:
        node._step_wanted.set()                 # what the step timer does
        node._step_thread.join(timeout=10.0)
        assert not node._step_thread.is_alive()
        assert node.step_failed and not context.ok()
        err = capfd.readouterr().err
        assert 'the step failed' in err and 'ZeroDivisionError: a bug in the step' in err
    finally:
        node.destroy_node()
