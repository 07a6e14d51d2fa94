"""Wet hair as a whole (paper II.1, figs. 1b and 3): cohesion clumps wet strands, never dry ones,
and keeps them at least R apart; the water is accounted for."""

import pathlib

import numpy as np
import pytest
import yaml

from conftest import vigorous_pose
from wethair_ros import parameters
from wethair_ros.sim.simulator import HairSimulator

DT = 1.0 / 60.0
R = 0.002          # r_a + r_b for the default hair radius of 1 mm


INTERACTIONS = ('pairs', 'volume')
# The scalp's ways too: the volume alone, its packing pressure instead of the contact lists
# (it cannot hold figure 3's 2 mm: two strands are not dense at its cells).
SCALP_PATHS = {'pairs': {'interactions': 'pairs'},
               'volume': {'interactions': 'volume', 'collision.packing': False},
               'packing': {'interactions': 'volume', 'collision.packing': True}}


def two_strands(wetness, interactions='pairs'):
    """The paper's scene as shipped in config/two_strands.yaml, at the given wetness."""
    text = (pathlib.Path(__file__).resolve().parent.parent / 'config' / 'two_strands.yaml')
    shipped = yaml.safe_load(text.read_text())['/**']['ros__parameters']
    sim_params = parameters.simulator_values(shipped)
    return HairSimulator({**sim_params, 'wetness.initial': wetness, 'adaptive.enabled': False,
                          'interactions': interactions})


def gaps(sim):
    """Distance between particle k of strand 0 and particle k of strand 1, root to tip."""
    x = sim.state.x
    return np.linalg.norm(x[:9] - x[9:], axis=1)


def min_cross_distance(sim):
    x = sim.state.x
    return np.linalg.norm(x[:9, None] - x[None, 9:], axis=2).min()


@pytest.mark.parametrize('interactions', INTERACTIONS)
def test_dry_strands_keep_their_gap(interactions):
    sim = two_strands(0.0, interactions)
    for _ in range(240):
        sim.step(DT)
    np.testing.assert_allclose(gaps(sim), 0.006, atol=1e-6)


@pytest.mark.parametrize('interactions', INTERACTIONS)
def test_wet_strands_meet_at_contact_distance_tips_first(interactions):
    sim = two_strands(1.0, interactions)
    first_touch = None
    for k in range(600):
        sim.step(DT)
        g = gaps(sim)
        assert min_cross_distance(sim) >= R * 0.97          # no overlap beyond 3 %
        if first_touch is None and g[-1] < 0.003:
            first_touch = g.copy()
    assert first_touch is not None, 'the wet tips never came together'
    # With saturation rising toward the tips (fig. 1b), the tips meet first.
    assert first_touch[4] > first_touch[-1] + 0.001
    final = gaps(sim)
    assert final[-1] < 0.0025 and final[-1] >= R * 0.97      # at contact distance, not inside
    assert final[0] == pytest.approx(0.006, abs=1e-9)       # the roots stay where they are


def lower_half_nearest_other(sim):
    """Mean distance from a particle in the lower half of the hair to the nearest particle of
    another strand (the clumping measure)."""
    st = sim.state
    lower = np.flatnonzero(st.arc > 0.5)
    d = np.linalg.norm(st.x[lower, None] - st.x[None, :], axis=2)
    d[st.strand[lower, None] == st.strand[None, :]] = np.inf
    return d.min(axis=1).mean()


def shake_and_rest(path):
    """The same scalp, settled dry, then 5 s of head motion and 2 s of rest, dry or wetted."""
    params = {'groom.strands': 200, 'groom.particles_per_strand': 32, 'groom.length': 0.25,
              'adaptive.enabled': False, **SCALP_PATHS[path]}
    runs = {}
    for name, wetness in (('dry', 0.0), ('wet', 1.0)):
        sim = HairSimulator(params)
        for _ in range(120):                                # settle under gravity, dry
            sim.step(DT)
        start = lower_half_nearest_other(sim)
        sim.set_wetness(wetness)
        for k in range(300):
            sim.set_head_pose(*vigorous_pose((k + 1) * DT, shake_hz=1.0, shake_deg=15.0,
                                             nod_deg=5.0, sway=0.01))
            sim.step(DT)
        for _ in range(120):                                # let it settle
            sim.step(DT)
        runs[name] = (start, lower_half_nearest_other(sim), sim)
    return runs


@pytest.fixture(scope='module')
def runs_by_path():
    """``shake_and_rest`` on each path of ``interactions``."""
    return {path: shake_and_rest(path) for path in SCALP_PATHS}


@pytest.fixture(scope='module')
def scalp_runs(runs_by_path):
    return runs_by_path['pairs']


@pytest.mark.parametrize('path', SCALP_PATHS)
def test_wet_scalp_clumps_and_dry_does_not(runs_by_path, path):
    runs = runs_by_path[path]
    dry_start, dry_end, _ = runs['dry']
    wet_start, wet_end, _ = runs['wet']
    assert dry_start == pytest.approx(wet_start)             # same groom, same settling
    assert dry_end == pytest.approx(dry_start, rel=0.05)     # dry hair does not clump
    assert wet_end < 0.75 * wet_start                        # wet hair clumps clearly


def test_both_paths_clump_alike(runs_by_path):
    """The wet/dry contrast of the clumping measure: the volume within 20 % of the pairs.

    Measured: pairs 0.70, volume 0.64, volume with its packing pressure 0.59.
    """
    contrast = {path: runs['wet'][1] / runs['dry'][1] for path, runs in runs_by_path.items()}
    assert contrast['volume'] == pytest.approx(contrast['pairs'], rel=0.2), contrast
    assert contrast['packing'] == pytest.approx(contrast['pairs'], rel=0.2), contrast


def test_packing_makes_no_contact_list(runs_by_path):
    """The volume alone keeps the strands apart: the minimum distance lists no contacts, and
    only the water exchange (every 0.1 s) does."""
    for name in ('dry', 'wet'):
        sim = runs_by_path['packing'][name][2]
        assert sim.separation.list_builds == 0
    assert runs_by_path['volume']['wet'][2].separation.list_builds > 100   # measured 413


def nearest_other_strand(sim):
    st = sim.state
    d = np.linalg.norm(st.x[:, None] - st.x[None, :], axis=2)
    d[st.strand[:, None] == st.strand[None, :]] = np.inf
    return d.min(axis=1)


def test_wet_scalp_keeps_strands_apart(scalp_runs):
    """Clumps do not collapse into one line: most particles keep the minimum distance R.

    The separation acts on the predicted positions before follow-the-leader, which then moves
    particles a little; so some end up closer than R (measured: 8 % below 0.9 R), few much
    closer (measured: 1 % below 0.26 R).
    """
    nearest = nearest_other_strand(scalp_runs['wet'][2])
    assert np.median(nearest) >= R
    assert np.mean(nearest >= 0.9 * R) >= 0.85
    assert np.mean(nearest < 0.5 * R) <= 0.03


def test_water_balance_and_bounds_over_1000_steps():
    sim = HairSimulator({'groom.strands': 100, 'groom.particles_per_strand': 16,
                         'wetness.initial': 0.0, 'adaptive.enabled': False,
                         'wetness.drying_rate': 0.2, 'wetness.absorption_rate': 3.0})
    water = sim.water
    stored0 = water.stored_water(sim.state)
    for k in range(1000):
        sim.set_wetness(1.0 if (k // 250) % 2 == 0 else 0.0)
        sim.set_head_pose(*vigorous_pose((k + 1) * DT, shake_hz=1.0, shake_deg=20.0))
        sim.step(DT)
        s = sim.state.saturation
        assert s.min() >= 0.0 and s.max() <= 1.0
    change = water.stored_water(sim.state) - stored0
    balance = water.absorbed - water.dripped - water.evaporated
    assert water.absorbed > 0 and water.evaporated > 0
    assert abs(balance - change) <= 1e-6 * water.absorbed


def test_a_copy_of_the_state_continues_the_same_simulation():
    """Everything that carries over between steps lives in the state, the head pose too."""
    params = {'groom.kind': 'scalp', 'groom.strands': 60, 'groom.particles_per_strand': 12,
              'wetness.initial': 1.0, 'adaptive.enabled': True, 'adaptive.hysteresis_deg': 15.0}
    sim = HairSimulator(params)
    for k in range(12):
        sim.set_head_pose(*vigorous_pose(k / 30.0))
        sim.step(1.0 / 30.0)
    assert sim.state.drip_pending.any() and sim.state.was_refined.any()   # both carried over
    twin = HairSimulator(params)
    twin.restore(sim.snapshot())        # the head pose and the clock are in the state too
    assert twin.steps == sim.steps and twin.wetness_target == sim.wetness_target
    for k in range(12, 18):
        for s in (sim, twin):
            s.set_head_pose(*vigorous_pose(k / 30.0))
            s.step(1.0 / 30.0)
    np.testing.assert_array_equal(twin.state.x, sim.state.x)
    np.testing.assert_array_equal(twin.state.saturation, sim.state.saturation)
    assert twin.output.count == sim.output.count          # refinement kept its hysteresis
    np.testing.assert_array_equal(twin.output.positions, sim.output.positions)
    assert twin.drips == sim.drips
