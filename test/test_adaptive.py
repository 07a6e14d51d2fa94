"""Adaptive Bezier sampling (paper II.2, eq. 4): the three conditions, the budget, C1 joins."""

import numpy as np
import pytest

from wethair_ros.sim.adaptive import (AdaptiveSampler, bezier_point, corner_deviation_bound,
                                      max_turn_angle)

D0 = 0.008


def polyline(turns_deg, d0=D0, origin=(0.0, 0.0, 0.0), plane_angle=0.0):
    """A strand hanging along -z whose joints turn by ``turns_deg`` (signed, in one plane)."""
    heading = np.radians(np.concatenate(([0.0], np.cumsum(turns_deg))))
    side = np.array([np.cos(plane_angle), np.sin(plane_angle), 0.0])
    steps = d0 * (np.sin(heading)[:, None] * side + np.cos(heading)[:, None] * [0, 0, -1.0])
    return np.vstack(([0.0, 0.0, 0.0], np.cumsum(steps, axis=0))) + origin


def strands(*lines):
    """Pack polylines into (x, strand_offset, strand_count)."""
    count = np.array([len(p) for p in lines], dtype=np.int32)
    offset = np.concatenate(([0], np.cumsum(count)[:-1])).astype(np.int32)
    return np.vstack(lines), offset, count


def run(x, offset, count, saturation=None, density_other=None, v=None, sampler=None, **kw):
    """Run a (new or given) sampler on wet, isolated strands unless told otherwise."""
    n = x.shape[0]
    sampler = sampler or AdaptiveSampler(n, len(count), kw.pop('max_per_segment', 4),
                                         kw.pop('budget', 100000),
                                         backend=kw.pop('backend', 'numba'))
    saturation = np.ones(n) if saturation is None else saturation
    density_other = np.zeros(n) if density_other is None else density_other
    v = np.zeros((n, 3)) if v is None else v
    out = sampler.run(x, v, saturation, density_other, offset, count, **kw)
    return sampler, out


def distance_to_polyline(points, line):
    """Distance of each point to a polyline."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.einsum('pki,ki->pk', points[:, None, :] - a, ab) / np.einsum('ki,ki->k', ab, ab)
    closest = a + np.clip(t, 0.0, 1.0)[..., None] * ab
    return np.min(np.linalg.norm(points[:, None, :] - closest, axis=2), axis=1)


def random_scalp(rng, n_strands=60, n_per=16, bent_fraction=0.3):
    """Random wavy strands, partly wet, with other-strand densities rising and falling."""
    lines = []
    for s in range(n_strands):
        turns = rng.normal(0.0, 4.0, n_per - 1)
        bent = rng.random(n_per - 1) < bent_fraction
        turns[bent] = rng.choice([-1, 1], bent.sum()) * rng.uniform(10.0, 60.0, bent.sum())
        lines.append(polyline(turns, origin=(0.05 * s, 0, 0), plane_angle=rng.uniform(0, 6)))
    x, offset, count = strands(*lines)
    x += rng.normal(0.0, 1e-4, x.shape)   # out of plane as well
    n = x.shape[0]
    saturation = np.where(rng.random(n) < 0.8, rng.random(n), 0.0)
    density = np.where(rng.random(n) < 0.3, 0.0, rng.random(n) * 1e-6)
    return x, offset, count, saturation, density


# --- the three conditions -------------------------------------------------------------------

def test_no_refinement_below_the_angle_threshold():
    below = polyline([9.9] * 8)
    above = polyline([10.1] * 8, origin=(0.1, 0, 0))
    x, offset, count = strands(below, above)
    sampler, out = run(x, offset, count, angle_deg=10.0, hysteresis_deg=2.0)
    assert not np.any(sampler.accept_k[:offset[1]])
    assert np.all(sampler.accept_k[offset[1] + 1:offset[1] + 9] > 0)   # every corner of `above`
    assert np.all(out.strand[out.refined == 1] == 1)


def test_dry_hair_is_never_refined():
    x, offset, count = strands(polyline([40.0, -35.0, 30.0] * 3))
    dry = np.zeros(x.shape[0])
    sampler, out = run(x, offset, count, saturation=dry)
    assert out.refined_count == 0 and sampler.wanted == 0
    partly = dry.copy()
    partly[[3, 6]] = 0.2
    sampler, out = run(x, offset, count, saturation=partly)
    assert np.array_equal(np.flatnonzero(sampler.accept_k), [3, 6])


def test_density_condition_compares_with_the_next_particle():
    x, offset, count = strands(polyline([30.0] * 7))
    # Corners 1, 2, 4 are sparser than their successor; 3, 5 (equal), 6 are not; corner 7 has
    # no other-strand neighbour at all (the sparsest possible).
    rho = np.array([0.0, 1e-7, 2e-7, 3e-7, 1e-7, 5e-7, 5e-7, 0.0, 0.0])
    sampler, _ = run(x, offset, count, density_other=rho)
    refined = set(np.flatnonzero(sampler.accept_k))
    assert refined == {1, 2, 4, 7}


def test_isolated_wet_strand_refines_and_clumped_does_not():
    """Fig. 5: a strand with no other-strand neighbours counts as the sparsest possible."""
    x, offset, count = strands(polyline([25.0] * 7))
    _, out = run(x, offset, count, density_other=np.zeros(9))
    assert out.refined_count > 0
    clump = np.linspace(1e-6, 1e-7, 9)          # densest at the root side, falling to the tip
    _, out = run(x, offset, count, density_other=clump)
    assert out.refined_count == 0


# --- counts, budget -------------------------------------------------------------------------

def test_sharper_bends_get_more_particles():
    angles = [12.0, 25.0, 35.0, 45.0, 90.0]
    x, offset, count = strands(*[polyline([0.0, a, 0.0], origin=(0.1 * j, 0, 0))
                                 for j, a in enumerate(angles)])
    sampler, _ = run(x, offset, count, angle_deg=10.0, max_per_segment=4)
    k = sampler.accept_k[offset + 2]
    assert list(k) == [1, 2, 3, 4, 4]          # ceil(angle/10) - 1, capped at 4
    assert np.all(np.diff(k) >= 0)


def test_budget_is_never_exceeded_and_the_sharpest_win():
    rng = np.random.default_rng(3)
    x, offset, count, sat, rho = random_scalp(rng)
    free, out_free = run(x, offset, count, sat, rho)
    assert free.refused == 0 and free.wanted == out_free.refined_count
    for budget in (0, 1, 7, 50, free.wanted // 2, free.wanted - 1):
        s, out = run(x, offset, count, sat, rho, budget=budget)
        assert out.refined_count <= budget
        assert s.wanted == free.wanted
        assert s.refused == s.wanted - out.refined_count > 0
        assert budget - out.refined_count < 4 + 2     # stopped at the first corner that misfit
        accepted = s.accept_k > 0
        refused = (s.want_k > 0) & ~accepted
        assert refused.any()
        if accepted.any():
            assert s.angle[accepted].min() >= s.angle[refused].max()
        assert s.refused_corners == refused.sum()


def test_budget_picks_the_sharpest_corner():
    x, offset, count = strands(*[polyline([0.0, a, 0.0], origin=(0.1 * j, 0, 0))
                                 for j, a in enumerate([19.0, 39.0, 29.0])])
    # Each corner costs k + 2 midpoints; k = 1, 3, 2 -> costs 3, 5, 4. Budget 5: only 40 deg.
    sampler, out = run(x, offset, count, budget=5)
    assert np.array_equal(np.flatnonzero(sampler.accept_k), [offset[1] + 2])
    assert out.refined_count == 5 and sampler.refused == 3 + 4


def test_turning_refinement_off_gives_back_the_guides():
    rng = np.random.default_rng(5)
    x, offset, count, sat, rho = random_scalp(rng)
    v = rng.normal(size=x.shape)
    sampler, out = run(x, offset, count, sat, rho, v=v)
    assert out.refined_count > 0
    out = sampler.run(x, v, sat, rho, offset, count, 10.0, 2.0, 4, False)
    assert out.count == x.shape[0] and out.refined_count == 0
    assert np.array_equal(out.positions, x) and np.array_equal(out.velocity, v)
    assert np.array_equal(out.saturation, sat) and np.array_equal(out.density, rho)
    assert np.array_equal(out.curve_index, np.arange(x.shape[0]))
    assert np.array_equal(out.curve_offset, offset)
    assert np.array_equal(out.curve_count, count)
    assert np.array_equal(out.strand, np.repeat(np.arange(len(count)), count))
    assert not sampler.was_refined.any()


def test_output_layout_is_consistent():
    rng = np.random.default_rng(11)
    x, offset, count, sat, rho = random_scalp(rng)
    sampler, out = run(x, offset, count, sat, rho)
    guides = out.refined == 0
    assert np.array_equal(out.positions[guides], x)     # guides in order, unchanged
    corner_guides = np.flatnonzero(guides)[sampler.accept_k > 0]
    expected_curve = np.setdiff1d(np.arange(out.count), corner_guides)
    assert np.array_equal(out.curve_index, expected_curve)
    assert np.array_equal(np.cumsum(out.curve_count)[:-1], out.curve_offset[1:])
    per_strand = np.bincount(out.strand, minlength=len(count))
    assert np.array_equal(out.curve_count, per_strand - np.add.reduceat(
        (sampler.accept_k > 0).astype(int), offset))
    # Each strand's curve starts at its root and ends at its tip.
    first = out.curve_index[out.curve_offset]
    last = out.curve_index[out.curve_offset + out.curve_count - 1]
    assert np.array_equal(out.positions[first], x[offset])
    assert np.array_equal(out.positions[last], x[offset + count - 1])


def test_refined_particles_carry_interpolated_fields():
    """Fields linear in position stay linear: the weights of eq. 4 sum to one."""
    rng = np.random.default_rng(2)
    x, offset, count, sat, rho = random_scalp(rng)
    sat = 0.5 + 0.5 * x[:, 2] + 0.1 * x[:, 0]
    assert sat.min() > 0
    matrix = rng.normal(size=(3, 3))
    v = x @ matrix.T + [0.1, -0.2, 0.3]
    sampler, out = run(x, offset, count, sat, rho, v=v, density=3.0 * x[:, 0] + 1.0)
    r = out.refined == 1
    assert r.sum() > 50
    assert np.allclose(out.velocity[r], out.positions[r] @ matrix.T + [0.1, -0.2, 0.3],
                       atol=1e-12)
    assert np.allclose(out.density[r], 3.0 * out.positions[r, 0] + 1.0, atol=1e-12)
    assert np.allclose(out.saturation[r], 0.5 + 0.5 * out.positions[r, 2]
                       + 0.1 * out.positions[r, 0], atol=1e-12)


# --- geometry -------------------------------------------------------------------------------

def test_curve_is_tangent_to_the_guide_segments_at_the_joins():
    rng = np.random.default_rng(7)
    for _ in range(20):
        p0, p1, p2 = rng.normal(size=(3, 3))
        eps = 1e-7
        start = (bezier_point(p0, p1, p2, eps) - bezier_point(p0, p1, p2, 0.0)) / eps
        end = (bezier_point(p0, p1, p2, 1.0) - bezier_point(p0, p1, p2, 1.0 - eps)) / eps
        for tangent, segment in ((start, p1 - p0), (end, p2 - p1)):
            cos = tangent @ segment / np.linalg.norm(tangent) / np.linalg.norm(segment)
            assert cos > 1.0 - 1e-10
        assert np.allclose(bezier_point(p0, p1, p2, 0.0), (p0 + p1) / 2)
        assert np.allclose(bezier_point(p0, p1, p2, 1.0), (p1 + p2) / 2)


@pytest.mark.parametrize('theta', [15.0, 30.0, 60.0])
def test_refined_strand_is_smooth_kinks_shrink_with_more_particles(theta):
    """A C0 corner would keep its kink; the C1 curve's turns shrink like angle / (k + 1)."""
    x, offset, count = strands(polyline([theta] * 7))
    assert max_turn_angle(run(x, offset, count, enabled=False)[1]) == pytest.approx(theta)
    for k in (1, 2, 4, 8):
        _, out = run(x, offset, count, max_per_segment=k, angle_per_particle_deg=1e-3)
        # Chord turns are at most (max tangent speed 2 tan(theta/2)) * (1/(k+1)) (rad);
        # a join adds two half steps, one from each side.
        bound = np.degrees(2.0 * np.tan(np.radians(theta) / 2.0)) / (k + 1)
        assert max_turn_angle(out) <= bound + 1e-9
        assert max_turn_angle(out) >= theta / (k + 1) * 0.9


def test_curve_stays_within_the_stated_distance_of_the_guides():
    rng = np.random.default_rng(9)
    t = np.linspace(0.0, 1.0, 401)
    for _ in range(50):
        p = rng.normal(size=(3, 3)) * rng.uniform(0.1, 2.0, (3, 1))
        curve = bezier_point(p[0], p[1], p[2], t)
        bound = corner_deviation_bound(p[0], p[1], p[2])
        assert bound == pytest.approx(np.linalg.norm(p[1] - curve[200]))   # |P_i - B(1/2)|
        assert distance_to_polyline(curve, p).max() <= bound + 1e-12
    # Symmetric corner: the bound is tight up to cos(theta/2).
    for theta in (10.0, 40.0, 90.0):
        p = polyline([theta])
        curve = bezier_point(p[0], p[1], p[2], t)
        ratio = distance_to_polyline(curve, p).max() / corner_deviation_bound(*p)
        assert np.cos(np.radians(theta) / 2) - 1e-3 <= ratio <= 1.0


def test_output_particles_lie_within_the_bound_of_their_corner():
    angles = [12.0, 33.0, 70.0, 120.0]
    lines = [polyline([0, 0, a, 0, 0], origin=(0.1 * j, 0, 0)) for j, a in enumerate(angles)]
    x, offset, count = strands(*lines)
    _, out = run(x, offset, count, max_per_segment=8)
    for s, line in enumerate(lines):
        mine = out.positions[(out.strand == s) & (out.refined == 1)]
        assert len(mine) >= 3
        bound = corner_deviation_bound(line[2], line[3], line[4])
        assert distance_to_polyline(mine, line).max() <= bound + 1e-12


# --- frame to frame -------------------------------------------------------------------------

def test_hysteresis_prevents_flicker():
    n_frames = 12
    wobble = [11.0 if f % 2 == 0 else 9.0 for f in range(n_frames)]
    for hysteresis, expect_steady in ((2.0, True), (0.0, False)):
        sampler = AdaptiveSampler(6, 1, 4, 1000)
        states = []
        for angle in wobble:
            x, offset, count = strands(polyline([0.0, angle, 0.0, 0.0]))
            run(x, offset, count, sampler=sampler, angle_deg=10.0, hysteresis_deg=hysteresis)
            states.append(bool(sampler.accept_k[2]))
        assert states[0]
        assert all(states) == expect_steady
    # Below angle_deg - hysteresis it switches off, and needs angle_deg to come back.
    sampler = AdaptiveSampler(6, 1, 4, 1000)
    for angle, on in ((11.0, True), (8.5, True), (7.9, False), (9.0, False), (10.0, True)):
        x, offset, count = strands(polyline([0.0, angle, 0.0, 0.0]))
        _, out = run(x, offset, count, sampler=sampler, angle_deg=10.0, hysteresis_deg=2.0)
        assert bool(sampler.accept_k[2]) == on
        assert (out.refined_count > 0) == on


def test_refinement_follows_the_conditions_from_frame_to_frame():
    sampler = AdaptiveSampler(9, 1, 4, 1000)
    bent, straight = strands(polyline([30.0] * 7))[0], strands(polyline([0.0] * 7))[0]
    offset, count = np.array([0], np.int32), np.array([9], np.int32)
    wet, dry = np.ones(9), np.zeros(9)
    counts = []
    for x, sat in ((bent, wet), (straight, wet), (bent, wet), (bent, dry), (bent, wet)):
        _, out = run(x, offset, count, saturation=sat, sampler=sampler)
        counts.append(out.refined_count)
        assert out.count == 9 + out.refined_count
    assert counts[0] > 0 and counts[1] == 0 and counts[2] == counts[0]
    assert counts[3] == 0 and counts[4] == counts[0]


def test_numba_agrees_with_the_numpy_reference():
    rng = np.random.default_rng(1)
    x, offset, count, sat, rho = random_scalp(rng, n_strands=80, n_per=20)
    n = x.shape[0]
    v = rng.normal(size=x.shape)
    density = rng.random(n)
    for budget in (100000, 300):
        fast = AdaptiveSampler(n, len(count), 5, budget, backend='numba')
        slow = AdaptiveSampler(n, len(count), 5, budget, backend='numpy')
        for frame in range(6):
            moved = x + rng.normal(0.0, 4e-4, x.shape) * frame   # angles cross the threshold
            outs = [s.run(moved, v, sat, rho, offset, count, 10.0, 3.0, None, frame != 4,
                          density=density) for s in (fast, slow)]
            assert fast.wanted == slow.wanted and fast.refused == slow.refused
            assert np.array_equal(fast.accept_k, slow.accept_k)
            assert np.array_equal(fast.was_refined, slow.was_refined)
            np.testing.assert_allclose(fast.angle, slow.angle, rtol=0, atol=1e-9)
            for name in ('positions', 'velocity', 'saturation', 'density'):
                np.testing.assert_allclose(getattr(outs[0], name), getattr(outs[1], name),
                                           rtol=0, atol=1e-9)
            for name in ('strand', 'refined', 'curve_index', 'curve_offset', 'curve_count'):
                assert np.array_equal(getattr(outs[0], name), getattr(outs[1], name)), name
        assert fast.refused > 0 or budget > 1000


def test_outputs_are_views_of_preallocated_buffers():
    rng = np.random.default_rng(4)
    x, offset, count, sat, rho = random_scalp(rng)
    sampler = AdaptiveSampler(x.shape[0], len(count), 4, 5000)
    buffers = sampler.positions, sampler.curve_index
    _, out = run(x, offset, count, sat, rho, sampler=sampler)
    assert np.shares_memory(out.positions, buffers[0])
    assert np.shares_memory(out.curve_index, buffers[1])
    assert sampler.positions is buffers[0]
