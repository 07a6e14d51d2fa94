"""Eqs. 1 and 3 from the splatted volume (``interactions = volume``) against the exact pair
passes."""

import numba
import numpy as np
import pytest

from conftest import vigorous_pose
from test_density import make_state, random_strands
from references import own_strand_share_reference, splat_reference
from wethair_ros.sim.cohesion import CohesionPass, volume_cohesion, VolumeCohesionPass
from wethair_ros.sim.density import capped_rho, DensityPass
from wethair_ros.sim.simulator import HairSimulator
from wethair_ros.sim import volume
from wethair_ros.sim.volume import compare, MAX_CELLS, relative_error, VolumePass


def exact_fields(st, h):
    """``(density, density_other)`` of the pair pass on ``st.x``."""
    DensityPass(st, h).run(st)
    return st.density.copy(), st.density_other.copy()


def volume_fields(st, h, rot=np.eye(3), trans=np.zeros(3)):
    """``(density, density_other)`` of the volume pass on ``st.x``, grid in the given frame."""
    vol = VolumePass(st, h)
    vol.grid.set_frame(rot, trans)
    vol.run(st)
    return st.density.copy(), st.density_other.copy()


@pytest.fixture(scope='module')
def shaken():
    """A wet 300 x 16 scalp after half a second of the vigorous shake, volume method."""
    sim = HairSimulator({'groom.strands': 300, 'groom.particles_per_strand': 16,
                         'wetness.initial': 1.0, 'interactions': 'volume'})
    for k in range(30):
        sim.set_head_pose(*vigorous_pose((k + 1) / 60))
        sim.step(1 / 60)
    return sim


@pytest.fixture(scope='module')
def random_state():
    rng = np.random.default_rng(3)
    x, counts = random_strands(rng, 600, 16, 0.12, 0.004)
    return make_state(x, counts), 0.016


def test_random_state_matches_the_pair_sum(random_state):
    st, h = random_state
    rho, other = exact_fields(st, h)
    est = volume_fields(st, h)
    stats = compare(rho, other, *est, st.strand_offset, st.strand_count)
    assert stats['other_median'] < 0.06 and stats['other_p95'] < 0.3, stats
    assert stats['density_median'] < 0.05 and stats['density_p95'] < 0.15, stats
    assert stats['refine_alike'] >= 0.85, stats


def test_shaken_scalp_matches_the_pair_sum(shaken):
    sim = shaken
    st = sim.state
    est = st.density.copy(), st.density_other.copy()   # the simulator's own volume pass
    rho, other = exact_fields(st, sim.density_pass.h)
    stats = compare(rho, other, *est, st.strand_offset, st.strand_count)
    assert stats['other_median'] < 0.06 and stats['other_p95'] < 0.13, stats
    assert stats['density_median'] < 0.06 and stats['density_p95'] < 0.13, stats
    assert stats['refine_alike'] >= 0.85, stats


def test_scalp_at_rest_matches_and_rho_cohesion_is_the_mass():
    sim = HairSimulator({'groom.strands': 300, 'groom.particles_per_strand': 16,
                         'interactions': 'volume'})
    st = sim.state
    np.testing.assert_allclose(sim.density_pass.rho_cohesion, st.mass, rtol=1e-9)
    est = st.density.copy(), st.density_other.copy()
    rho, other = exact_fields(st, sim.density_pass.h)
    stats = compare(rho, other, *est, st.strand_offset, st.strand_count)
    assert stats['other_median'] < 0.06 and stats['other_p95'] < 0.12, stats


def test_own_strand_part_is_exact(shaken):
    st = shaken.state
    own = st.density - st.density_other
    rho, other = exact_fields(st, shaken.density_pass.h)
    np.testing.assert_allclose(own, rho - other, rtol=1e-12, atol=0.0)


def test_eq1_own_strand_share_matches_plain_loops(shaken):
    """The own strand's share of eq. 1's volume (each pair evaluated once for both particles),
    as volume_cohesion takes it out, equals the per-particle sums, on a shaken scalp with
    random channel values."""
    st = shaken.state
    vol = shaken.cohesion
    grid = vol.grid
    grid.build(st.x, st.n)
    values = np.random.default_rng(5).uniform(0.5, 2.0, (st.n, 2))
    grid.splat(values)
    own, out = np.full((st.n, 8), np.nan), np.zeros((st.n, 3))
    volume_cohesion(st.strand_offset, st.strand_count, grid.base, grid.weights, grid.padded,
                    grid.inside, grid.field, grid.box_dims, values, st.saturation,
                    grid.inv_cell, 1.0, -1.0, vol.packed, vol.big_r, st.inv_mass, 0.0,
                    grid.stencil_window, 0.0, own, out)
    expected = own_strand_share_reference(grid.base, grid.weights, grid.inside,
                                          st.strand_offset, st.strand_count, values,
                                          grid.stencil_window)
    assert np.all(expected[grid.inside, 0] > 0.0)          # the self term at least
    np.testing.assert_allclose(own[:, :7], expected, rtol=1e-10,
                               atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize('channels', [1, 2])
def test_splat_matches_plain_loops_on_any_thread_count(shaken, channels):
    """The splat (runs of particles in index order, each into a copy of the field, the copies
    summed) adds every particle's 27 weights once, writes every cell of the box, on a shaken
    scalp and on hair bunched into a few x columns, with 1 and 2 threads alike to the bit."""
    st = shaken.state
    grid = volume.VolumeGrid(st, channels=channels)
    grid.set_cell_size(shaken.density_pass.h)
    assert grid.splat_parts == min(4, numba.config.NUMBA_NUM_THREADS)
    values = np.random.default_rng(7).uniform(0.5, 2.0, (st.n, channels))
    bunched = st.x.copy()
    bunched[:, 0] = st.x[0, 0] + 0.02 * (bunched[:, 0] - st.x[0, 0])  # x squeezed 50x
    caller = numba.get_num_threads()
    try:
        for x in (st.x, bunched):
            grid.build(x, st.n)
            expected = splat_reference(grid.base, grid.weights, grid.inside, values,
                                       grid.box_dims)
            fields = []
            for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
                numba.set_num_threads(threads)
                grid.field[:] = np.nan                 # every cell must be written
                grid.scratch[:] = np.nan               # and every copy zeroed first
                grid.splat(values)
                fields.append(grid.field.copy())
            assert expected.max() > 0.0
            np.testing.assert_allclose(fields[0], expected, rtol=1e-12, atol=1e-15)
            np.testing.assert_array_equal(fields[0], fields[1])
    finally:
        numba.set_num_threads(caller)
    assert grid.box_dims[0] < 8                         # the bunched hair: a few columns


def test_build_counts_bases_from_the_box_the_stencils_touch(shaken):
    """After a build every inside particle's base is counted from the box's first cell, and
    the box is the tightest that holds every stencil: the same on 1 and 2 threads."""
    st = shaken.state
    grid = volume.VolumeGrid(st, channels=2)
    grid.set_cell_size(0.4 * shaken.density_pass.h)
    caller = numba.get_num_threads()
    results = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            grid.build(st.x, st.n)
            results.append((grid.base.copy(), grid.box_first.copy(), grid.box_dims.copy()))
    finally:
        numba.set_num_threads(caller)
    base, first, dims = results[0]
    assert grid.inside.all()
    local = (st.x - grid.trans) @ grid.rot
    lattice = np.floor((local - grid.origin) * grid.inv_cell).astype(np.int64) - 1
    np.testing.assert_array_equal(base + first, lattice)
    assert base.min() == 0 and np.all(base.max(axis=0) + 3 == dims)   # tight box
    assert grid.field.size == np.prod(dims) * 2
    for a, b in zip(results[0], results[1]):
        np.testing.assert_array_equal(a, b)


def test_translation_with_the_head_frame_changes_nothing(random_state):
    st, h = random_state
    base = volume_fields(st, h)[1]
    cell = VolumePass(st, h).grid.cell_size
    shift = np.array([0.3, 0.45, 0.2]) * cell
    x0 = st.x.copy()
    st.x[:] = x0 + shift
    anchored = volume_fields(st, h, trans=shift)[1]
    loose = volume_fields(st, h)[1]            # grid left behind: cells cut the hair elsewhere
    st.x[:] = x0
    keep = base > 0.01 * np.median(base)
    assert np.median(relative_error(anchored, base)) < 1e-9
    assert np.median(relative_error(loose, base)) > 100 * np.median(
        relative_error(anchored, base)) + 1e-4
    assert keep.mean() > 0.5


def test_nan_and_far_particles_stay_local(random_state):
    st, h = random_state
    x0 = st.x.copy()
    clean = volume_fields(st, h)
    st.x[5] = np.nan
    st.x[40] = [1e6, -1e6, 1e9]
    st.x[41] = [np.inf, 0.0, 0.0]
    rho, other = volume_fields(st, h)
    st.x[:] = x0
    assert np.all(np.isfinite(rho)) and np.all(np.isfinite(other))
    for i in (5, 40, 41):
        assert other[i] == 0.0 and rho[i] >= st.mass[i]
    far = np.linalg.norm(x0 - x0[[5, 40, 41]][:, None], axis=2).min(axis=0) > 3 * h
    np.testing.assert_array_equal(other[far], clean[1][far])


def test_a_long_groom_is_not_clipped_and_holds_memory_for_its_hair_only():
    """Hair of 1.5 m: the reachable box is 3 m wide, the hair hangs in a fraction of it."""
    sim = HairSimulator({'groom.strands': 300, 'groom.particles_per_strand': 32,
                         'groom.length': 1.5, 'wetness.initial': 1.0,
                         'interactions': 'volume'})
    for k in range(3):
        sim.set_head_pose(*vigorous_pose((k + 1) / 60))
        sim.step(1 / 60)
    for grid in (sim.density_pass.grid, sim.cohesion.grid):
        assert grid.clipped_builds == 0
        assert grid.inside[:sim.state.n].all()               # every particle has its terms
    grid = sim.cohesion.grid                                  # 6.1 mm cells (eq. 1's support)
    assert int(np.prod(grid.dims)) * grid.channels > 10 * MAX_CELLS   # would never fit whole
    assert grid.field.size < MAX_CELLS                        # the hair's box fits
    assert np.all(sim.state.density_other > 0.0)


def test_hair_spread_beyond_the_grid_s_memory_is_clipped_not_lost(random_state, monkeypatch):
    """More occupied cells than the grid may hold: the box is clipped about its middle."""
    st, h = random_state
    free = VolumePass(st, h)
    free.run(st)
    cells = int(np.prod(free.grid.box_dims))
    monkeypatch.setattr(volume, 'MAX_CELLS', cells // 2)
    clipped = VolumePass(st, h)
    clipped.run(st)
    grid = clipped.grid
    assert grid.clipped_builds > 0 and int(np.prod(grid.box_dims)) <= cells // 2
    inside = grid.inside[:st.n]
    assert 0 < inside.sum() < st.n                            # some hair left out
    assert np.all(grid.base[inside] >= 0) and np.all(grid.base[inside] + 3 <= grid.box_dims)
    assert np.all(grid.weights[:st.n][~inside] == 0.0)           # they splat nothing
    assert np.all(np.isfinite(grid.field))
    assert np.all(np.isfinite(st.density_other)) and np.all(st.density_other[~inside] == 0.0)
    assert np.all(st.density[~inside] >= st.mass[~inside])    # the own strand's term stays


def test_the_simulator_counts_clipped_grids(monkeypatch):
    sim = HairSimulator({'groom.strands': 50, 'groom.particles_per_strand': 8,
                         'wetness.initial': 1.0, 'interactions': 'volume'})
    sim.step(1 / 60)
    assert sim.stats()['volume_clipped'] == 0
    monkeypatch.setattr(volume, 'MAX_CELLS', 64)
    sim.step(1 / 60)
    assert sim.stats()['volume_clipped'] >= 2                 # eq. 3's grid and eq. 1's
    assert np.all(np.isfinite(sim.state.x)) and np.all(np.isfinite(sim.state.density))
    pairs = HairSimulator({'groom.strands': 50, 'groom.particles_per_strand': 8,
                           'interactions': 'pairs'})
    pairs.step(1 / 60)
    assert pairs.stats()['volume_clipped'] == 0


def test_one_and_two_threads_agree(random_state):
    st, h = random_state
    caller = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = volume_fields(st, h)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = volume_fields(st, h)
    finally:
        numba.set_num_threads(caller)
    np.testing.assert_array_equal(one[0], two[0])
    np.testing.assert_array_equal(one[1], two[1])


def test_method_switches_live():
    sim = HairSimulator({'groom.strands': 20, 'groom.particles_per_strand': 8,
                         'interactions': 'pairs'})
    assert isinstance(sim.density_pass, DensityPass) and sim.density_pass.method == 'pairs'
    assert isinstance(sim.cohesion, CohesionPass)
    sim.update_params({'interactions': 'volume'})
    assert isinstance(sim.density_pass, VolumePass)
    assert isinstance(sim.cohesion, VolumeCohesionPass)
    sim.step(1 / 30)
    assert np.all(np.isfinite(sim.state.density))
    with pytest.raises(ValueError):
        sim.update_params({'interactions': 'grid'})


def test_packing_switches_live_and_only_on_the_volume_path():
    """``collision.packing`` on: no contact list; off again: the minimum distance lists them;
    on the pair path it has no volume to act from."""
    sim = HairSimulator({'groom.strands': 60, 'groom.particles_per_strand': 16,
                         'wetness.initial': 1.0, 'interactions': 'volume',
                         'collision.packing': True})
    for k in range(10):
        sim.set_head_pose(*vigorous_pose((k + 1) / 60))
        sim.step(1 / 60)
    assert sim.cohesion.push > 0.0 and sim.separation.list_builds == 0
    sim.update_params({'collision.packing': False})
    sim.step(1 / 60)
    assert sim.cohesion.push == 0.0 and sim.separation.list_builds > 0
    sim.update_params({'collision.packing': True, 'interactions': 'pairs'})
    assert sim.cohesion.push == 0.0
    sim.update_params({'interactions': 'volume'})
    assert sim.cohesion.push > 0.0
    assert np.all(np.isfinite(sim.state.x))
    with pytest.raises(ValueError, match='needs the volume'):
        CohesionPass(sim.state).set_packing(True)


# --- eq. 1 ----------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def settled_wet():
    """A 300 x 32 scalp settled dry, then soaked at once (no clumps yet), and eq. 1's rho."""
    sim = HairSimulator({'groom.strands': 300, 'groom.particles_per_strand': 32})
    for _ in range(60):
        sim.step(1 / 60)
    st = sim.state
    st.saturation[:] = 1.0
    rho = np.zeros(st.n)
    capped_rho(st.rho_cohesion, st.mass, sim.params['cohesion.rho_max'], rho)
    return sim, rho


def volume_forces(sim, rho):
    """Eq. 1 from the volume on the simulator's state, grid in the head frame."""
    vol = VolumeCohesionPass(sim.state, sim.params['cohesion.h'])
    return vol.forces(sim.state, rho, frame=(sim.head.matrix(), sim.head.position))


def test_volume_pull_follows_the_pair_sum(settled_wet):
    """Where strands are loose, the gradient of the other strands' wet hair is eq. 1's sum.

    Measured: direction cosine 0.983 in the median (0.84 at p10), magnitude 0.79 of the pair
    sum's (0.54-1.29 at p10-p90), with the analytic strength (no fitted constant). (The p10
    was 0.57 while the grid's box was clipped and hair beyond it felt no pull.)
    """
    sim, rho = settled_wet
    exact = CohesionPass(sim.state, sim.params['cohesion.h']).forces(sim.state, rho)
    estimate = volume_forces(sim, rho)
    magnitude = np.linalg.norm(exact, axis=1)
    keep = magnitude > 0.01 * np.median(magnitude[magnitude > 0])
    est = np.linalg.norm(estimate[keep], axis=1)
    cosine = (np.sum(exact[keep] * estimate[keep], axis=1)
              / np.maximum(magnitude[keep] * est, 1e-300))   # 0 where the volume has none
    assert np.median(cosine) > 0.9
    assert np.percentile(cosine, 10) > 0.7
    assert 0.6 < np.median(est / magnitude[keep]) < 1.3
    # Not pair by pair, so not cancelling to round-off as the pair sum does; nearly.
    assert np.linalg.norm(estimate.sum(axis=0)) < 0.03 * np.linalg.norm(estimate, axis=1).sum()


def test_volume_pull_is_zero_when_dry(settled_wet):
    sim, rho = settled_wet
    saturation = sim.state.saturation.copy()
    try:
        sim.state.saturation[:] = 0.0
        assert not np.any(volume_forces(sim, rho))
        sim.state.saturation[:] = saturation
        sim.state.saturation[sim.state.strand % 2 == 0] = 0.0   # half the strands dry:
        forces = volume_forces(sim, rho)                       # they are still pulled
        assert np.any(forces[sim.state.strand % 2 == 0])        # (the pair mean of S)
    finally:
        sim.state.saturation[:] = saturation


def test_volume_pull_ignores_the_own_strand():
    """One strand alone, bent into a hook: its own particles never pull each other."""
    sim = HairSimulator({'groom.kind': 'two_strands', 'groom.particles_per_strand': 9,
                         'wetness.initial': 1.0})
    st = sim.state
    rho = st.mass.copy()
    one = st.strand == 0
    st.x[~one] += 1.0                   # the other strand far away, beyond any stencil
    forces = volume_forces(sim, rho)
    np.testing.assert_allclose(forces[one], 0.0, atol=1e-12 * np.abs(forces).max() + 1e-18)


def packing_moves(st, push):
    """The packing pressure's moves of a dry ``st`` (eq. 1 has nothing to pull)."""
    vol = VolumeCohesionPass(st, 0.016)
    vol.push = push
    p = st.x.copy()
    vol.attract(p, st, st.mass.copy(), 1 / 60, pull=False)
    return p - st.x


def test_packing_pushes_dense_hair_down_its_gradient_and_leaves_loose_hair():
    """``collision.packing``: in a bundle denser than where the pull ends, particles move away
    from the bundle's axis, never more than ``push``; roots stay; a loose cloud is left alone."""
    rng = np.random.default_rng(7)
    x, counts = random_strands(rng, 400, 16, 0.004, 0.0005)     # 400 strands in 4 mm
    x[:, 2] += 0.004 * np.tile(np.arange(16), 400)              # along z, 4 mm apart
    dense = make_state(x, counts)
    push = 0.0002
    moves = packing_moves(dense, push)
    size = np.linalg.norm(moves, axis=1)
    assert np.mean(size > 0.0) > 0.5                            # most of the bundle is pushed
    assert size.max() <= push * (1.0 + 1e-9)
    assert not np.any(moves[dense.strand_offset])               # roots never move
    outward = dense.x[:, :2] - dense.x[:, :2].mean(axis=0)
    pushed = size > 0.5 * push
    assert np.mean(np.sum(moves[pushed, :2] * outward[pushed], axis=1) > 0.0) > 0.9
    loose_x, loose_counts = random_strands(rng, 40, 16, 0.3, 0.004)   # 40 strands in 30 cm
    assert not np.any(packing_moves(make_state(loose_x, loose_counts), push))
