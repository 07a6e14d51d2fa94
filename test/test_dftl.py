"""Strand dynamics (DFTL + head collision): physical facts the simulator must keep."""

import numpy as np
import pytest

from conftest import vigorous_pose
from wethair_ros.sim import dftl
from wethair_ros.sim.simulator import HairSimulator
from wethair_ros.sim.transforms import quat_from_axis_angle, quat_to_matrix

DT = 1.0 / 60.0
PENETRATION_TOLERANCE = 2e-5   # m: the stated bound on how deep a particle may sit in the head


def segment_strain(sim):
    """Largest relative deviation of any segment from its rest length."""
    st = sim.state
    seg = np.linalg.norm(st.x[1:] - st.x[:-1], axis=1)
    rest = st.rest_length[1:]
    inner = rest > 0                     # skip the pairs that span two strands
    return np.max(np.abs(seg[inner] - rest[inner]) / rest[inner])


def penetration_depth(sim):
    """Deepest particle inside the head's collision ellipsoid (0 when none), in metres."""
    st, head = sim.state, sim.head
    local = (st.x - head.position) @ head.matrix()
    axes = head.semi_axes + sim.params['groom.hair_radius']
    r = np.linalg.norm(local / axes, axis=1)
    return max(0.0, float(np.max((1.0 - r) * axes.min())))


def test_lengths_kept_and_no_penetration_under_vigorous_motion(small_scalp):
    sim = HairSimulator(small_scalp)
    worst_strain, worst_depth = 0.0, 0.0
    for k in range(600):
        sim.set_head_pose(*vigorous_pose((k + 1) * DT))
        sim.step(DT)
        worst_strain = max(worst_strain, segment_strain(sim))
        worst_depth = max(worst_depth, penetration_depth(sim))
    assert worst_strain < 1e-4
    assert worst_depth < PENETRATION_TOLERANCE
    # The motion really moved the hair (the test is not vacuous).
    moved = np.linalg.norm(sim.state.x - sim.head.to_world(sim.state.rest_local), axis=1)
    assert moved.max() > 0.02


def test_ellipsoid_head_no_penetration(small_scalp):
    sim = HairSimulator({**small_scalp, 'head.scale_x': 0.8, 'head.scale_y': 1.2})
    for k in range(300):
        sim.set_head_pose(*vigorous_pose((k + 1) * DT))
        sim.step(DT)
        assert penetration_depth(sim) < PENETRATION_TOLERANCE
    assert segment_strain(sim) < 1e-4


def test_roots_follow_the_head(small_scalp):
    sim = HairSimulator(small_scalp)
    for k in range(120):
        sim.set_head_pose(*vigorous_pose((k + 1) * DT))
        sim.step(DT)
        roots = sim.state.x[sim.state.strand_offset]
        np.testing.assert_allclose(roots, sim.root_anchors(), atol=1e-12)


def test_carry_to_moves_the_hair_with_the_head_as_one_rigid_body(small_scalp):
    """Time a slow node skips: the hair keeps its head-frame shape and its motion turns."""
    sim = HairSimulator(small_scalp)
    for k in range(30):
        sim.set_head_pose(*vigorous_pose((k + 1) * DT))
        sim.step(DT)
    st = sim.state
    local_before = (st.x - sim.head.position) @ sim.head.matrix()
    v_local_before = st.v @ sim.head.matrix()
    assert np.abs(v_local_before).max() > 0.01          # moving hair: the velocity test bites
    turn = quat_from_axis_angle([0.3, -1.0, 0.5], 0.7)
    sim.carry_to([0.4, -0.2, 1.1], turn)
    np.testing.assert_allclose(sim.head.position, [0.4, -0.2, 1.1])
    np.testing.assert_allclose((st.x - sim.head.position) @ sim.head.matrix(), local_before,
                               atol=1e-12)
    np.testing.assert_allclose(st.v @ sim.head.matrix(), v_local_before, atol=1e-12)
    np.testing.assert_allclose(st.x[st.strand_offset], sim.root_anchors(), atol=1e-12)
    assert segment_strain(sim) < 1e-4


def test_hanging_strand_stays_at_rest():
    sim = HairSimulator({'groom.kind': 'two_strands', 'cohesion.enabled': False,
                         'adaptive.enabled': False})
    start = sim.state.x.copy()
    previous = start.copy()
    for _ in range(600):
        sim.step(DT)
        jitter = np.abs(sim.state.x - previous).max()
        assert jitter <= 1e-6
        previous = sim.state.x.copy()
    assert np.abs(sim.state.x - start).max() <= 1e-6


def test_swinging_strand_falls_back_to_hanging():
    """A strand released sideways swings down under gravity and settles below its root."""
    sim = HairSimulator({'groom.kind': 'two_strands', 'cohesion.enabled': False,
                         'adaptive.enabled': False, 'dynamics.stiffness_root': 0.0,
                         'dynamics.stiffness_tip': 0.0})
    st = sim.state
    tilt = quat_to_matrix(quat_from_axis_angle([0, 1, 0], np.radians(60)))
    st.x[:] = (st.x - st.x[st.strand_offset].repeat(st.strand_count, axis=0)) @ tilt.T \
        + st.x[st.strand_offset].repeat(st.strand_count, axis=0)
    for _ in range(600):
        sim.step(DT)
    tips = st.x[st.strand_offset + st.strand_count - 1]
    roots = st.x[st.strand_offset]
    hang = (roots - tips)[:, 2] / 0.25
    assert np.all(hang > 0.99)            # the tip is (almost) straight below the root
    assert segment_strain(sim) < 1e-4


def test_same_config_same_result(small_scalp):
    runs = []
    for _ in range(2):
        sim = HairSimulator({**small_scalp, 'groom.seed': 3})
        for k in range(60):
            sim.set_head_pose(*vigorous_pose((k + 1) * DT))
            sim.step(DT)
        runs.append(sim.state.x.copy())
    np.testing.assert_array_equal(runs[0], runs[1])
    other = HairSimulator({**small_scalp, 'groom.seed': 4})
    assert not np.allclose(other.state.rest_local, HairSimulator(
        {**small_scalp, 'groom.seed': 3}).state.rest_local)


def test_kernel_threads_change_the_speed_not_the_result(small_scalp):
    """``threads`` 1 and all (2 here) give the same wet, shaking state to the last bit.

    Every parallel pass splits its work into slices fixed at import, not per thread, so the
    order of every sum is the same. The caller's own thread count is left as it was.
    """
    numba = pytest.importorskip('numba')
    caller = numba.get_num_threads()
    runs = []
    for threads in (1, 0):
        sim = HairSimulator({**small_scalp, 'threads': threads, 'wetness.initial': 1.0})
        assert sim.threads == (1 if threads else numba.config.NUMBA_NUM_THREADS)
        for k in range(60):
            sim.set_head_pose(*vigorous_pose((k + 1) * DT))
            sim.step(DT)
            assert numba.get_num_threads() == caller
        runs.append((sim.state.x.copy(), sim.state.saturation.copy(), sim.output.positions))
    for one, every in zip(*runs):
        np.testing.assert_array_equal(one, every)
    assert runs[0][0].std() > 0.01 and (runs[0][1] > 0.1).any()    # it moved, and it is wet
    assert HairSimulator({**small_scalp, 'threads': 1000}).threads == \
        numba.config.NUMBA_NUM_THREADS


def kernel_inputs(seed=1, strands=40, m=12):
    """A random but valid state: strands near an ellipsoid head, some particles inside it."""
    rng = np.random.default_rng(seed)
    sim = HairSimulator({'groom.kind': 'scalp', 'groom.strands': strands,
                         'groom.particles_per_strand': m, 'head.scale_x': 0.9})
    st = sim.state
    x = st.x + 0.01 * rng.standard_normal(st.x.shape)
    x[st.strand_offset] = st.x[st.strand_offset]
    v = rng.standard_normal(st.x.shape)
    force = 1e-3 * rng.standard_normal(st.x.shape)
    mass = rng.uniform(0.5e-4, 2e-4, st.n)
    stiffness = rng.uniform(0.0, 0.9, st.n)
    damping = rng.uniform(0.0, 3.0, st.n)
    rot = quat_to_matrix(quat_from_axis_angle([0.3, 1.0, 0.2], 0.4))
    rot_prev = quat_to_matrix(quat_from_axis_angle([0.3, 1.0, 0.2], 0.37))
    trans, trans_prev = np.array([0.01, -0.02, 0.03]), np.array([0.012, -0.021, 0.028])
    axes = sim.head.semi_axes + 0.001
    return sim, m, x, v, force, mass, stiffness, damping, rot, trans, rot_prev, trans_prev, axes


@pytest.mark.parametrize('dt', [1.0 / 240.0, 1.0 / 60.0])   # 1/60: no power in the bend
@pytest.mark.parametrize('collide', [True, False])
def test_kernels_match_numpy_reference(collide, dt):
    sim, m, x, v, force, mass, stiff, damp, rot, trans, rot_prev, trans_prev, axes = \
        kernel_inputs()
    st = sim.state
    p = np.empty_like(x)
    v_nb = v.copy()
    keep, bend = np.empty(st.n), np.empty(st.n)
    dftl.substep_factors(stiff, np.ones(st.n), damp, 1.0, dt, keep, bend)
    dftl.predict(x, v_nb, p, force, mass, st.rest_local, bend, keep,
                 dftl.internal_friction(30.0, dt), st.strand_offset, st.strand_count, rot,
                 trans, dt, 9.81)
    p_ref, v_ref = dftl.predict_reference(x, v, force, mass, st.rest_local, stiff, damp, m,
                                          rot, trans, dt, 9.81, 30.0)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v_nb, v_ref, rtol=0, atol=1e-9)

    corr = np.empty_like(x)
    contact = np.zeros(st.n, dtype=np.bool_)
    p_in = p.copy()
    dftl.follow_the_leader(x, p, corr, contact, st.rest_length, st.strand_offset,
                           st.strand_count, rot, trans, axes, collide)
    p_ref, corr_ref, contact_ref = dftl.follow_the_leader_reference(
        x, p_in, st.rest_length, m, rot, trans, axes, collide)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(corr, corr_ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(contact, contact_ref)
    if collide:
        assert contact.any()             # the inputs exercise the collision branch

    x_nb, v_out = x.copy(), np.empty_like(x)
    dftl.update_velocities(x_nb, v_out, p, corr, contact, st.strand_offset, st.strand_count,
                           rot, trans, rot_prev, trans_prev, axes, dt, 0.9, 0.3)
    x_ref, v_ref = dftl.update_velocities_reference(x, p, corr, contact, m, rot, trans,
                                                    rot_prev, trans_prev, axes, dt, 0.9, 0.3)
    np.testing.assert_allclose(x_nb, x_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v_out, v_ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize('dt', [1.0 / 240.0, 1.0 / 60.0])
def test_substep_factors_follow_the_wet_stiffness_and_damping(dt):
    rng = np.random.default_rng(3)
    n = 1001
    profile = rng.uniform(0.0, 0.9, n)
    stiffness_scale = rng.uniform(1.0, 1.7, n)     # soaked hair is stiffer...
    damping_scale = rng.uniform(1.0, 2.5, n)       # ...and more damped
    keep, bend = np.empty(n), np.empty(n)
    dftl.substep_factors(profile, stiffness_scale, damping_scale, 2.0, dt, keep, bend)
    stiffness = np.minimum(profile * stiffness_scale, 0.999)
    np.testing.assert_allclose(keep, np.exp(-2.0 * damping_scale * dt), rtol=1e-14)
    np.testing.assert_allclose(bend, 1.0 - (1.0 - stiffness) ** (dt * 60.0), rtol=1e-12,
                               atol=1e-15)
    assert (profile * stiffness_scale > 1.0).any()   # the cap is exercised:
    assert bend.max() < 1.0                          # never rigid in one substep
    assert np.all((keep > 0.0) & (keep <= 1.0))


def test_depenetration_gives_no_outward_kick():
    """Particles found inside a still head are pushed out without being launched outward."""
    sim = HairSimulator({'groom.kind': 'scalp', 'groom.strands': 30, 'substeps': 1,
                         'groom.particles_per_strand': 24, 'dynamics.gravity': 0.0,
                         'dynamics.stiffness_root': 0.0, 'dynamics.stiffness_tip': 0.0})
    st = sim.state
    axes = sim.head.semi_axes + sim.params['groom.hair_radius']
    near = np.linalg.norm(st.x / axes, axis=1) < 1.05
    near[st.strand_offset] = False
    st.x[near] *= 0.97                   # 3 mm deep into the head
    sim.step(DT)
    assert near.sum() >= 20 and st.contact[near].sum() >= 5
    normal = st.x / axes ** 2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    outward_speed = np.sum(st.v * normal, axis=1)
    assert penetration_depth(sim) < PENETRATION_TOLERANCE
    # Without the rule the push-out alone would give 3 mm / DT = 0.18 m/s outward.
    assert outward_speed[st.contact].max() <= 1e-9


def test_fault_guard_resets_non_finite_strand(small_scalp):
    sim = HairSimulator(small_scalp)
    sim.state.x[5 * 16 + 7] = np.nan
    sim.step(DT)
    assert np.all(np.isfinite(sim.state.x))
    assert sim.strand_resets == 1


@pytest.mark.slow
def test_ten_minutes_of_shaking_stay_finite(small_scalp):
    sim = HairSimulator(small_scalp)
    for k in range(36000):
        sim.set_head_pose(*vigorous_pose((k + 1) * DT, shake_hz=3.0))
        sim.step(DT)
        if k % 600 == 0:
            assert np.all(np.isfinite(sim.state.x)) and np.all(np.isfinite(sim.state.v))
    assert np.all(np.isfinite(sim.state.x))
    assert sim.strand_resets == 0
    assert segment_strain(sim) < 1e-4
