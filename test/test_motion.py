"""Quaternion helpers, head motions and wetness schedules."""

import math

import numpy as np
import pytest

from wethair_ros.motion import (make_motion, make_wetness_schedule, MOTIONS,
                                MotionFileError)
from wethair_ros.sim.transforms import (IDENTITY, quat_angle, quat_conjugate,
                                        quat_from_axis_angle, quat_multiply, quat_normalize,
                                        quat_rotate, quat_slerp, quat_to_matrix)

RNG = np.random.default_rng(11)


def rodrigues(axis, angle):
    """Rotation matrix about a unit axis, written independently of quaternions."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def test_axis_angle_quaternions_are_unit_and_match_rodrigues():
    axes = RNG.normal(size=(50, 3))
    angles = RNG.uniform(-2 * np.pi, 2 * np.pi, size=50)
    q = quat_from_axis_angle(axes, angles)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    matrices = quat_to_matrix(q)
    for r, axis, angle in zip(matrices, axes, angles):
        np.testing.assert_allclose(r, rodrigues(axis, angle), atol=1e-12)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)


def test_rotation_conventions():
    # A quarter turn about z takes x to y (right hand, active rotation, (x, y, z, w) order).
    q = quat_from_axis_angle([0, 0, 1], np.pi / 2)
    np.testing.assert_allclose(q, [0, 0, math.sqrt(0.5), math.sqrt(0.5)], atol=1e-15)
    np.testing.assert_allclose(quat_rotate(q, [1, 0, 0]), [0, 1, 0], atol=1e-15)
    v = RNG.normal(size=(20, 3))
    qs = quat_normalize(RNG.normal(size=(20, 4)))
    np.testing.assert_allclose(quat_rotate(qs, v), np.einsum('nij,nj->ni', quat_to_matrix(qs), v),
                               atol=1e-12)


def test_multiply_composes_like_matrices_and_conjugate_inverts():
    a = quat_normalize(RNG.normal(size=(30, 4)))
    b = quat_normalize(RNG.normal(size=(30, 4)))
    ab = quat_multiply(a, b)
    np.testing.assert_allclose(quat_to_matrix(ab), quat_to_matrix(a) @ quat_to_matrix(b),
                               atol=1e-12)
    np.testing.assert_allclose(np.abs(quat_multiply(a, quat_conjugate(a))[:, 3]), 1.0,
                               atol=1e-12)


def test_normalize_refuses_zero_and_nan():
    np.testing.assert_allclose(quat_normalize([0, 0, 0, 2.0]), IDENTITY)
    with pytest.raises(ValueError):
        quat_normalize([0, 0, 0, 0])
    with pytest.raises(ValueError):
        quat_normalize([np.nan, 0, 0, 1])


def test_slerp_endpoints_midpoint_and_short_way():
    axis = np.array([0.3, -0.5, 0.8])
    q0 = quat_from_axis_angle(axis, 0.2)
    q1 = quat_from_axis_angle(axis, 1.4)
    np.testing.assert_allclose(quat_slerp(q0, q1, 0.0), q0, atol=1e-12)
    np.testing.assert_allclose(quat_slerp(q0, q1, 1.0), q1, atol=1e-12)
    np.testing.assert_allclose(quat_slerp(q0, q1, 0.5), quat_from_axis_angle(axis, 0.8),
                               atol=1e-12)
    # Constant angular speed: equal steps of t give equal angles.
    ts = np.linspace(0.0, 1.0, 11)
    path = quat_slerp(q0, q1, ts)
    np.testing.assert_allclose(np.linalg.norm(path, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat_angle(path[:-1], path[1:]), 0.12, atol=1e-9)
    # -q1 is the same rotation: slerp still takes the 1.2 rad way, not the long one.
    mid = quat_slerp(q0, -q1, 0.5)
    assert quat_angle(mid, quat_from_axis_angle(axis, 0.8)) < 1e-9
    # Nearly equal ends do not divide by zero.
    near = quat_slerp(q0, quat_from_axis_angle(axis, 0.2 + 1e-9), 0.5)
    assert np.all(np.isfinite(near)) and quat_angle(near, q0) < 1e-8


def sample(motion, t_end=3.0, dt=1e-3, t0=0.0):
    ts = t0 + np.arange(0.0, t_end, dt)
    poses = [motion(t) for t in ts]
    return ts, np.array([p for p, _ in poses]), np.array([q for _, q in poses])


def motion_csv(tmp_path, header=True, name='track.csv'):
    """Three rows: yaw 0, 90, 180 degrees while moving along x."""
    lines = ['t,x,y,z,qx,qy,qz,qw'] if header else []
    for k, t in enumerate((2.0, 3.0, 4.0)):       # times do not start at 0
        q = quat_from_axis_angle([0, 0, 1], k * np.pi / 2)
        lines.append(','.join(str(v) for v in (t, 0.1 * k, 0.0, 0.05, *q)))
    path = tmp_path / name
    path.write_text('\n'.join(lines) + '\n')
    return path


def max_rates(kind):
    """Largest linear (m/s) and angular (rad/s) speeds of the motions below, by hand."""
    w = 2 * np.pi * 1.5
    amplitude = np.radians(25.0)
    return {'still': (0.0, 0.0), 'nod': (0.0, amplitude * w), 'shake': (0.0, amplitude * w),
            'circle': (0.2 * w, 0.0),
            'walk': (math.sqrt(0.7 ** 2 + (0.01 * w) ** 2 + (0.02 * 2 * w) ** 2), 0.0),
            'file': (0.1, np.pi / 2)}[kind]


@pytest.mark.parametrize('kind', MOTIONS)
def test_motions_are_continuous_and_start_at_the_base_pose(kind, tmp_path):
    base = np.array([0.1, -0.2, 0.3])
    motion = make_motion(kind, amplitude_deg=25.0, frequency_hz=1.5, radius=0.2, speed=0.7,
                         position=base, path=str(motion_csv(tmp_path)), loop=False)
    ts, positions, quats = sample(motion)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-12)
    v_max, w_max = max_rates(kind)
    dt = ts[1] - ts[0]
    # No jumps: every step is bounded by the largest speed of the motion.
    assert np.max(np.linalg.norm(np.diff(positions, axis=0), axis=1)) <= v_max * dt * 1.001 + 1e-15
    assert np.max(quat_angle(quats[:-1], quats[1:])) <= w_max * dt * 1.001 + 1e-12
    start = np.array([0.0, 0.0, 0.05]) if kind == 'file' else base
    np.testing.assert_allclose(positions[0], start, atol=1e-15)
    np.testing.assert_allclose(quats[0], IDENTITY, atol=1e-15)


@pytest.mark.parametrize('kind', ['nod', 'shake', 'circle', 'walk'])
def test_periodic_motions_repeat_after_one_period(kind):
    f = 1.25
    motion = make_motion(kind, frequency_hz=f, amplitude_deg=30.0, radius=0.15, speed=0.4)
    ts = RNG.uniform(0.0, 10.0, size=40)
    for t in ts:
        p0, q0 = motion(t)
        p1, q1 = motion(t + 1.0 / f)
        shift = np.array([0.4 / f, 0.0, 0.0]) if kind == 'walk' else np.zeros(3)
        np.testing.assert_allclose(p1 - p0, shift, atol=1e-12)
        assert quat_angle(q0, q1) < 1e-9


def test_nod_pitches_about_y_and_shake_yaws_about_z():
    for kind, axis in (('nod', [0, 1, 0]), ('shake', [0, 0, 1])):
        motion = make_motion(kind, amplitude_deg=30.0, frequency_hz=2.0)
        _, q = motion(0.125)        # a quarter period: the full amplitude
        np.testing.assert_allclose(q, quat_from_axis_angle(axis, np.radians(30.0)), atol=1e-12)
        _, q = motion(0.375)
        np.testing.assert_allclose(q, quat_from_axis_angle(axis, -np.radians(30.0)),
                                   atol=1e-12)


def test_circle_and_walk_geometry():
    ts, positions, quats = sample(make_motion('circle', radius=0.2, frequency_hz=0.5))
    centre = np.array([-0.2, 0.0, 0.0])
    np.testing.assert_allclose(np.linalg.norm(positions - centre, axis=1), 0.2, atol=1e-12)
    np.testing.assert_allclose(positions[:, 2], 0.0, atol=1e-15)     # horizontal
    np.testing.assert_allclose(quats, np.tile(IDENTITY, (len(ts), 1)))
    ts, positions, _ = sample(make_motion('walk', speed=0.8, frequency_hz=1.0), t_end=2.0)
    np.testing.assert_allclose(positions[:, 0], 0.8 * ts, atol=1e-12)
    assert 0.015 < np.ptp(positions[:, 2]) / 2 <= 0.02 + 1e-12      # bob
    assert 0.005 < np.ptp(positions[:, 1]) / 2 <= 0.01 + 1e-12      # sway
    # The bob has two peaks per stride (one per step), the sway one.
    assert np.sum(np.diff(np.sign(np.diff(positions[:, 2]))) < 0) == 4
    assert np.sum(np.diff(np.sign(np.diff(positions[:, 1]))) < 0) == 2


@pytest.mark.parametrize('header', [True, False])
def test_csv_replay_interpolates_loops_and_holds(tmp_path, header):
    path = str(motion_csv(tmp_path, header=header))
    loop = make_motion('file', path=path, loop=True)
    hold = make_motion('file', path=path, loop=False)
    p, q = loop(0.5)                   # file time 2.5: halfway between rows 1 and 2
    np.testing.assert_allclose(p, [0.05, 0.0, 0.05], atol=1e-12)
    np.testing.assert_allclose(q, quat_from_axis_angle([0, 0, 1], np.pi / 4), atol=1e-12)
    p, q = loop(1.75)
    np.testing.assert_allclose(p, [0.175, 0.0, 0.05], atol=1e-12)
    assert quat_angle(q, quat_from_axis_angle([0, 0, 1], 0.875 * np.pi)) < 1e-9
    # The track lasts 2 s: looping starts over, holding keeps the last pose.
    for t in (2.5, 4.5, 12.5):
        np.testing.assert_allclose(loop(t)[0], loop(0.5)[0], atol=1e-12)
    p, q = hold(7.0)
    np.testing.assert_allclose(p, [0.2, 0.0, 0.05], atol=1e-12)
    assert quat_angle(q, quat_from_axis_angle([0, 0, 1], np.pi)) < 1e-9


@pytest.mark.parametrize('body, line, words', [
    ('t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\n1,0,0,0,0,0,1\n', 3, 'expected 8 values'),
    ('0,0,0,0,0,0,0,1\n1,0,0,0,0,0,0,1\n2,0,zero,0,0,0,0,1\n', 3, 'not a number'),
    ('0,0,0,0,0,0,0,1\n\n# comment\n0,0,0,0,0,0,0,1\n', 4, 'does not increase'),
    ('0,0,0,0,0,0,0,1\n1,0,0,0,0,0,0,0\n', 2, 'zero quaternion'),
    ('0,0,0,0,0,0,0,1\n1,nan,0,0,0,0,0,1\n', 2, 'non-finite'),
])
def test_malformed_csv_names_file_and_line(tmp_path, body, line, words):
    path = tmp_path / 'bad.csv'
    path.write_text(body)
    with pytest.raises(MotionFileError, match=words) as info:
        make_motion('file', path=str(path))
    assert f"'{path}', line {line}:" in str(info.value)


def test_empty_or_missing_csv(tmp_path):
    path = tmp_path / 'empty.csv'
    path.write_text('t,x,y,z,qx,qy,qz,qw\n')
    with pytest.raises(MotionFileError, match='no data rows'):
        make_motion('file', path=str(path))
    with pytest.raises(MotionFileError, match='cannot read'):
        make_motion('file', path=str(tmp_path / 'absent.csv'))


def test_bad_motion_parameters_are_named():
    with pytest.raises(ValueError, match="'motion'"):
        make_motion('wobble')
    with pytest.raises(ValueError, match="'frequency_hz'"):
        make_motion('shake', frequency_hz=-1.0)
    with pytest.raises(ValueError, match="'radius'"):
        make_motion('circle', radius=float('nan'))
    with pytest.raises(ValueError, match="'position'"):
        make_motion('still', position=(0.0, 1.0))
    with pytest.raises(ValueError, match="'motion_file'"):
        make_motion('file')


def test_wetness_schedules():
    assert make_wetness_schedule('none')(3.0) is None
    assert make_wetness_schedule('dry')(3.0) == 0.0
    assert make_wetness_schedule('wet')(3.0) == 1.0
    with pytest.raises(ValueError, match="'wetness_schedule'"):
        make_wetness_schedule('soggy')
    with pytest.raises(ValueError, match="'wetness_period'"):
        make_wetness_schedule('cycle', period=0.0)

    period = 8.0
    schedule = make_wetness_schedule('cycle', period=period)
    ts = np.arange(0.0, 3 * period, 1e-3)
    w = np.array([schedule(t) for t in ts])
    assert np.all((w >= 0.0) & (w <= 1.0))
    assert w[0] == 0.0
    # Continuous: the ramps take period / 4 each.
    assert np.max(np.abs(np.diff(w))) <= 1e-3 / (period / 4) * 1.001
    # Phases: dry, wetting (rising), wet, drying (falling); then again.
    one = (ts >= period) & (ts < 2 * period)
    phase = (ts[one] - period) / period
    w1 = w[one]
    assert np.all(w1[phase < 0.25] == 0.0)
    assert np.all(np.diff(w1[(phase > 0.25) & (phase < 0.5)]) > 0)
    assert np.all(w1[(phase >= 0.5) & (phase < 0.75)] == 1.0)
    assert np.all(np.diff(w1[phase > 0.75]) < 0)
    np.testing.assert_allclose(w[one], w[ts < period][:one.sum()], atol=1e-9)


def test_head_rotation_follows_every_change_of_pose():
    """The head remembers two matrices; each is the pose's, however the pose was changed."""
    from wethair_ros.sim.head import Head
    head = Head(0.1)
    np.testing.assert_allclose(head.matrix(), np.eye(3), atol=1e-15)
    turn = quat_from_axis_angle([0.2, 1.0, -0.4], 0.7)
    head.set_target([0.0, 0.0, 0.1], turn)
    poses = list(head.substep_poses(3))       # interpolates, then jumps to the target
    for _, _, rot, _ in poses:
        assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(poses[-1][2], quat_to_matrix(turn), atol=1e-15)
    np.testing.assert_allclose(head.matrix(), rodrigues([0.2, 1.0, -0.4], 0.7), atol=1e-12)
    head.pose[0, 3:] = IDENTITY               # written in place, as a restored snapshot does
    np.testing.assert_allclose(head.matrix(), np.eye(3), atol=1e-15)
    other = quat_from_axis_angle([1.0, 0.0, 0.0], -1.2)
    for q in (turn, other, IDENTITY, turn):   # more quaternions than it remembers
        np.testing.assert_allclose(head.rotation(q), quat_to_matrix(q), atol=1e-15)
