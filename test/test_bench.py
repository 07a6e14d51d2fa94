"""The benchmark runs and reports what it promises; its baselines compute the same physics.

No timing is asserted anywhere: CI only proves that ``python -m wethair_ros.tools.bench --quick
--json --no-node`` works (run in-process, through its ``main``) and that its JSON has the
promised shape, and the baselines are checked pass by pass and step by step against the real
simulator and the brute-force references (so their timings compare equal work).
"""

import contextlib
import io
import json
import math

import numpy as np
import pytest

from references import density_reference, exchange_across_strands_reference
from wethair_ros.tools import baselines, bench, bench_robot
from wethair_ros.motion import shake
from wethair_ros.sim.simulator import HairSimulator

DT = 1.0 / 60.0
NAMES = sorted(baselines.BASELINES)


def positive(value):
    """A positive finite number (bools are not numbers here)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0)


@pytest.fixture(scope='module')
def quick_report():
    """``python -m wethair_ros.tools.bench --quick --json --no-node`` (in-process), parsed."""
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert bench.main(['--quick', '--json', '--no-node']) == 0
    return json.loads(stdout.getvalue())


def test_quick_json_has_every_scene_measure(quick_report):
    scenes = quick_report['scenes']
    assert [s['name'] for s in scenes] == list(bench.QUICK_SCENES)
    assert scenes[0]['strands'] == 2 and scenes[0]['particles_per_strand'] == 9   # figs. 3-4
    for s in scenes:
        assert s['strands'] * s['particles_per_strand'] == s['guides']
        assert s['output_particles'] >= s['guides']
        assert positive(s['step_ms_median'])
        assert s['step_ms_p10'] <= s['step_ms_median'] <= s['step_ms_p90']
        # Two strands 6 mm apart have neighbours at eq. 3's support; a scalp many more.
        assert s['eq3_neighbours_per_particle'] > (1.0 if s['strands'] == 2 else 10.0)
        # Every stage of the simulator, named as it names them, each a positive time.
        assert set(s['stages_ms']) == set(HairSimulator(bench.scalp(3, 4)).stage_ms)
        assert all(positive(ms) for ms in s['stages_ms'].values())
        assert set(s['messages_ms']) >= {'point_cloud', 'marker_array', 'rerun_frame'}
        assert all(positive(ms) for ms in s['messages_ms'].values())
        # A PointCloud2 of 32 bytes per published particle; one Rerun frame per repetition.
        assert s['message_bytes']['point_cloud'] == 32 * s['message_bytes']['points']
        assert s['message_bytes']['rerun_frames'] >= 1
        assert set(s['baselines_ms']) == set(NAMES)
        for name, ms in s['baselines_ms'].items():
            assert positive(ms)
            assert s['ratios'][name] == pytest.approx(ms / s['step_ms_median'])
            assert positive(s['ratios'][f'{name}_neighbour_stages'])
            detail = s['baselines'][name]
            assert detail['steps'] >= 1 and set(detail['stages_ms']) == set(s['stages_ms'])
            # The baseline and the simulator, stepped alike from one state, end alike.
            assert detail['first_step_difference_m'] < 1e-9
            assert detail['steps_compared'] == detail['warmup_steps'] + detail['steps']


def test_quick_json_compares_sampling_and_states_targets(quick_report):
    av = quick_report['adaptive_vs_uniform']
    assert av['fine_per_strand'] == 4 * (av['guides_per_strand'] - 1) + 1
    rows = {v['variant']: v for v in av['variants']}
    assert set(rows) == {'adaptive', 'uniform_fine', 'guides_only'}
    for v in rows.values():
        assert positive(v['step_ms_median']) and positive(v['buffer_bytes'])
        assert positive(v['max_turn_deg_median'])
        assert v['max_turn_deg_median'] <= v['max_turn_deg_worst'] <= 180.0
    # The fine groom really has 4x the segments, and refinement only adds particles.
    assert rows['uniform_fine']['guides'] == av['strands'] * av['fine_per_strand']
    assert rows['uniform_fine']['buffer_bytes'] > rows['guides_only']['buffer_bytes']
    assert rows['adaptive']['output_particles_median'] >= rows['guides_only']['guides']
    assert rows['guides_only']['output_particles_median'] == rows['guides_only']['guides']
    assert 'node' not in quick_report            # --no-node
    machine = quick_report['machine']
    assert machine['cpu'] and machine['cores'] >= 1
    for target in quick_report['targets']:
        assert target['result'] == ('PASS' if target['ok'] else 'FAIL')


def test_markdown_has_one_table_per_concern_with_command_and_machine(quick_report):
    text = bench.markdown(quick_report)
    for title in ('Simulation step', 'Messages', 'Baselines',
                  'Adaptive against uniform fine sampling'):
        section = text.split(f'#### {title}')[1].split('####')[0]
        assert quick_report['command'] in section
        assert quick_report['machine']['cpu'] in section
        assert '|---' in section
    for s in quick_report['scenes']:
        assert f"| {s['name']} |" in text


def test_targets_pass_and_fail_on_the_issue_limits():
    scene = {'name': 'scalp_1000x32', 'step_ms_median': 10.0,
             'messages_ms': {'point_cloud': 1.0, 'marker_array': 4.0},
             'ratios': {'numpy': 30.0, 'naive_numba': 4.0}}
    big = {'name': 'scalp_4000x32'}
    volume = {'name': 'scalp_1000x32_volume', 'step_ms_median': 20.0}
    moonshot = {'name': 'scalp_10000x16_volume', 'step_ms_median': 30.0}
    default = {'name': 'scalp_1000x32_packing', 'step_ms_median': 7.5}
    node = {'strands': 1000, 'particles_per_strand': 32, 'steps_per_second_median': 57.5,
            'rss_mb_max': 420.0, 'warm_first_message_s': None,
            'shipped': {'strands': 1000, 'particles_per_strand': 12, 'cores': 2,
                        'steps_per_second_median': 56.0, 'cpu_percent': 120.0}}
    report = {'scenes': [scene, big, volume, moonshot, default],
              'scaling': {'scalp_4000x32 / scalp_1000x32': 4.0,
                          'scalp_4000x32_volume / scalp_1000x32_volume': 4.6}, 'node': node}
    result = {t['target']: t['ok'] for t in bench.check_targets(report)}
    assert result == {
        'step at 1000x32 (pairs), median ms <= 16.7': True,
        'PointCloud2 at 1000x32, median ms <= 2': True,
        'MarkerArray at 1000x32, median ms <= 3': False,
        'NumPy baseline / step at 1000x32 >= 20': True,
        'naive numba / step at 1000x32 >= 5': False,
        'step at 1000x32 (volume), median ms <= 16.7': False,
        'step at 1000x32 (packing), median ms <= 16.7': True,
        'step at 1000x32 (packing), median ms <= 8 (aim)': True,
        'step scalp_4000x32 / scalp_1000x32 <= 4.5': True,
        'step scalp_4000x32_volume / scalp_1000x32_volume <= 4.5': False,
        '10000x16 (volume): steps/s >= 30 (moonshot)': True,
        'node at 1000x32, 60 Hz, publishing: steps/s (median) >= 57': True,
        'node RSS, max MB <= 400': False,
        'node first message, warm cache, s <= 5': False,      # measured nothing: fails
        'node as shipped (1000x12, soaked), 60 Hz: steps/s (median) >= 57': False,
        'node as shipped: CPU % <= 140 (30 % of the cores left)': True,
    }
    assert bench.check_targets({'scenes': []}) == []


def test_scaling_table_explains_the_pair_work():
    small = {'name': 'a', 'guides': 1000, 'eq3_neighbours_per_particle': 100.0}
    big = {'name': 'b', 'guides': 4000, 'eq3_neighbours_per_particle': 175.0}
    work = bench.work_ratios(big, small)
    assert work == pytest.approx({'particles': 4.0, 'neighbours': 1.75, 'pair_terms': 7.0})
    report = {'command': 'c', 'quick': False, 'load_start': '0', 'load_end': '0',
              'machine': {'summary': 'm', 'cpu': 'cpu', 'cores': 2, 'numba_threads': 2},
              'wall_s': 1.0, 'scenes': [], 'scaling': {'b / a': 6.9},
              'scaling_spread': {'b / a': [6.5, 7.2]}, 'scaling_separate': {'b / a': 7.4},
              'scaling_work': {'b / a': work}, 'scaling_rounds': 8}
    text = bench.markdown(report)
    assert '| b / a | 6.90 [6.50-7.20] | 7.40 | 4.00 | 1.75 | 7.00 |' in text
    assert 'side by side: 8 rounds' in text


def test_scaling_ratios_are_timed_side_by_side(monkeypatch):
    settings = bench.Settings(True, bench.parse_args(['--quick']))
    kept, scenes = {}, []
    for name in ('two_strands', 'scalp_100x16'):
        params, kind = bench.QUICK_SCENES[name]
        sim, motion = HairSimulator(params), bench.make_motion(kind)
        bench.advance(sim, motion, 3)
        kept[name] = (sim, motion)
        scenes.append({'name': name, 'step_ms_median': 1.0, 'guides': sim.state.n,
                       'eq3_neighbours_per_particle': 1.0})
    monkeypatch.setattr(bench, 'SCALING', (('scalp_100x16', 'two_strands'),))
    steps_before = {name: sim.steps for name, (sim, _) in kept.items()}
    out = bench.scaling_ratios({'scenes': scenes}, kept, settings)
    key = 'scalp_100x16 / two_strands'
    lo, hi = out['scaling_spread'][key]
    # 1,600 guides against 18: each round's block of the bigger scene takes longer.
    assert lo <= out['scaling'][key] <= hi and lo > 1.0
    assert out['scaling_separate'][key] == 1.0 and out['scaling_rounds'] == 3
    assert out['scaling_work'][key]['particles'] == pytest.approx(1600 / 18)
    for name, (sim, _) in kept.items():   # every round stepped both scenes
        assert sim.steps - steps_before[name] >= 3 * bench.MIN_TIMED_STEPS


def test_command_line_picks_scenes():
    args = bench.parse_args(['--strands', '50', '--particles', '8'])
    scenes = bench.pick_scenes(args)
    assert list(scenes) == ['scalp_50x8']
    params, motion = scenes['scalp_50x8']
    assert (params['groom.strands'], params['groom.particles_per_strand']) == (50, 8)
    assert params['head.radius'] == 0.1 and params['groom.length'] == 0.25
    assert params['wetness.initial'] == 1.0 and motion == 'shake'
    assert list(bench.pick_scenes(bench.parse_args([]))) == list(bench.SCENES)
    with pytest.raises(SystemExit):
        bench.pick_scenes(bench.parse_args(['--scenes', 'nowhere']))


# --- the baselines compute what the real passes compute ---------------------------------------

@pytest.fixture(scope='module')
def moving_sim():
    """A small wet scalp after half a second of head shaking (strands close to each other)."""
    sim = HairSimulator({'groom.strands': 100, 'groom.particles_per_strand': 12,
                         'wetness.initial': 1.0, 'interactions': 'pairs'})   # the baselines'
    motion = shake()
    for k in range(30):
        sim.set_head_pose(*motion((k + 1) * DT))
        sim.step(DT)
    return sim


@pytest.mark.parametrize('name', NAMES)
def test_baseline_density_and_cohesion_equal_the_simulator(moving_sim, name):
    st = moving_sim.state
    pipeline = baselines.make_baseline(name, moving_sim)
    bst = pipeline.state
    bst.density[:] = 0.0
    pipeline.neighbours()
    pipeline.density()
    # The simulator's density of this very state (computed at the end of its last step).
    assert np.allclose(bst.density, st.density, rtol=1e-9, atol=0.0)
    assert np.allclose(bst.density_other, st.density_other, rtol=1e-9, atol=1e-18)
    assert np.allclose(pipeline.rho_cohesion, moving_sim.density_pass.rho_cohesion,
                       rtol=1e-9, atol=0.0)
    rho, rho_other = density_reference(st.x, st.mass, st.strand, 4.0 * st.d0)
    assert np.allclose(bst.density, rho, rtol=1e-9, atol=0.0)
    assert rho_other.max() > 0.0          # strands really are near each other
    # Eq. 1 against the real pass and the brute-force reference on the same state, with the
    # simulator's cap on rho.
    rho_capped = pipeline.capped_rho().copy()
    assert np.allclose(rho_capped, np.minimum(moving_sim.density_pass.rho_cohesion,
                                              moving_sim.params['cohesion.rho_max'] * st.mass),
                       rtol=1e-9, atol=0.0)
    # Eq. 1's implicit step on predicted positions (moved from x, so the drag acts too).
    p = moving_sim.params
    h = DT / p['substeps']
    predicted = st.x + 1e-3 * np.random.default_rng(3).standard_normal(st.x.shape)
    predicted[st.strand_offset] = st.x[st.strand_offset]
    real = predicted.copy()
    moving_sim.cohesion.attract(real, st, rho_capped, h, p['cohesion.drag'])
    mine = predicted.copy()
    pipeline.attract(mine, h, -1.0)
    scale = np.abs(real - predicted).max()
    assert scale > 1e-6                   # wet strands really pull
    assert np.allclose(mine, real, rtol=0.0, atol=1e-9 * scale)


def overlapping(sim):
    """Positions of ``sim`` with up to 60 pairs of particles of different strands made to overlap.

    Of each close pair, the second particle is put at ``R / 2`` from the first, in the
    direction it was (its root is never moved).
    """
    st = sim.state
    p = st.x.copy()
    i, j = baselines.NumpyPipeline(sim).pairs
    used = set()
    for a, b in zip(i, j):
        if a in used or b in used or st.is_root[b]:
            continue
        used.update((a, b))
        d = p[b] - p[a]
        p[b] = p[a] + 0.5 * (st.radius[a] + st.radius[b]) * d / np.linalg.norm(d)
        if len(used) >= 120:
            break
    assert len(used) >= 20
    return p


@pytest.mark.parametrize('name', NAMES)
def test_baseline_separation_and_exchange_equal_the_real_passes(moving_sim, name):
    st = moving_sim.state
    pipeline = baselines.make_baseline(name, moving_sim)
    bst = pipeline.state
    p = overlapping(moving_sim)
    rng = np.random.default_rng(1)
    # Strand separation of the same predicted positions.
    real = baselines.clone_simulator(moving_sim)
    expected = p.copy()
    real.separation.run(expected, real.state)
    assert np.abs(expected - p).max() > 1e-4            # overlaps were resolved
    moved = p.copy()
    pipeline.separate(moved)
    assert np.allclose(moved, expected, rtol=0.0, atol=1e-12)
    # Water exchange between the strands touching at p.
    saturation = rng.uniform(size=st.n)
    for s in (bst, real.state):
        s.x[:] = p
        s.saturation[:] = saturation
    pipeline.prepare()                                  # the neighbours of the new positions
    pipeline.exchange(DT, 0.05)
    cap = real.water.water_capacity
    real.exchange.run(real.state, DT, 0.05, cap)
    brute = exchange_across_strands_reference(p, saturation, cap, st.strand, st.radius, 0.05,
                                              DT)
    assert np.abs(brute - saturation).max() > 1e-6
    assert np.allclose(bst.saturation, real.state.saturation, rtol=0.0, atol=1e-12)
    assert np.allclose(bst.saturation, brute, rtol=0.0, atol=1e-12)
    assert np.dot(bst.saturation, cap) == pytest.approx(np.dot(saturation, cap), rel=1e-12)


def test_baselines_step_exactly_as_the_simulator(moving_sim):
    real = baselines.clone_simulator(moving_sim)
    pipelines = [baselines.make_baseline(name, real) for name in NAMES]
    motion = shake()
    for k in range(5):
        pose = motion((real.steps + 1) * DT)
        for sim in [real] + pipelines:
            sim.set_head_pose(*pose)
            sim.step(DT)
    st = real.state
    assert np.abs(st.x - moving_sim.state.x).max() > 1e-3      # the head did move the hair
    assert real.stage_ms['cohesion'] > 0.0                     # cohesion pulled
    for pipeline in pipelines:
        b = pipeline.state
        assert pipeline.steps == real.steps
        assert set(pipeline.stage_ms) == set(real.stage_ms)
        assert np.allclose(b.x, st.x, rtol=0.0, atol=1e-9)
        assert np.allclose(b.v, st.v, rtol=0.0, atol=1e-9)
        assert np.allclose(b.saturation, st.saturation, rtol=0.0, atol=1e-9)
        assert np.allclose(b.mass, st.mass, rtol=1e-9, atol=0.0)
        assert np.allclose(b.density, st.density, rtol=1e-9, atol=0.0)
        assert pipeline.output.count == real.output.count
        assert np.allclose(pipeline.output.positions, real.output.positions, rtol=0.0,
                           atol=1e-9)


@pytest.mark.slow
@pytest.mark.ros
def test_quick_node_measurement(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '93')
    report = bench.run(bench.parse_args(['--quick', '--node-only']))
    node = report['node']
    assert node['exit_code'] == 0
    for key in ('warm_first_message_s', 'steps_per_second_median', 'points_per_second',
                'markers_per_second', 'cpu_percent', 'rss_mb_max'):
        assert positive(node[key]), key
    # Markers go out every second step, points every step.
    assert node['markers_per_second'] < node['points_per_second']


def test_render_strands_are_timed_and_their_target_checked(quick_report):
    for s in quick_report['scenes']:
        sim = HairSimulator(bench.QUICK_SCENES[s['name']][0])
        assert s['render_strands'] == sim.render.n_strands > 0
        assert s['render_points'] == sim.render_output.count
        assert s['render_ms_p10'] <= s['render_ms_median'] <= s['render_ms_p90']
        assert s['message_bytes']['render_markers'] > 0
    assert '#### Render strands' in bench.markdown(quick_report)
    assert bench.SCENES['scalp_1000x32'][0]['render.strands_per_guide'] == 20   # 20,000 x 32
    scene = {'name': 'scalp_1000x32', 'step_ms_median': 10.0, 'render_strands': 20000,
             'messages_ms': {'point_cloud': 1.0, 'marker_array': 1.0}}
    target = 'render strands at 1000x32 (20,000 x 32), median ms <= 3'
    for ms, ok in ((2.9, True), (3.1, False)):
        rows = bench.check_targets({'scenes': [{**scene, 'render_ms_median': ms}]})
        assert {t['target']: t['ok'] for t in rows}[target] is ok


def test_node_set_reads_the_node_s_parameters_and_refuses_bad_ones():
    args = bench.parse_args(['--node-set', 'interactions=volume', '--node-set',
                             'collision.packing=true', '--node-set', 'rate_hz=30'])
    assert args.node_set == {'interactions': 'volume', 'collision.packing': True,
                             'rate_hz': 30.0}
    for bad in ('collision.packing=yes', 'interactions=grid', 'no_such.name=1', 'rate_hz'):
        with pytest.raises(SystemExit):
            bench.parse_args(['--node-set', bad])


def test_cpu_model_names_the_generation_of_the_first_processor(tmp_path):
    info = tmp_path / 'cpuinfo'
    block = 'processor\t: {n}\nvendor_id\t: AuthenticAMD\ncpu family\t: {f}\nmodel\t\t: 2\n' \
            'model name\t: AMD EPYC\nflags\t\t: fpu sse2\n\n'
    info.write_text(block.format(n=0, f=26) + block.format(n=1, f=25))
    assert bench.cpu_model(str(info)) == 'AMD EPYC (family 26, model 2)'
    info.write_text('processor\t: 0\nmodel name\t: Some CPU\n\n')
    assert bench.cpu_model(str(info)) == 'Some CPU'
    assert bench.cpu_model(str(tmp_path / 'absent')) == ''


def test_the_node_as_shipped_is_tabled_with_the_cores_it_leaves(quick_report):
    node = {'strands': 200, 'particles_per_strand': 16, 'rate_hz': 60.0, 'substeps': 1,
            'rerun_mode': 'none', 'steps_per_second_median': 59.0,
            'shipped': {'strands': 1000, 'particles_per_strand': 12, 'rate_hz': 60.0,
                        'substeps': 1, 'rerun_mode': 'file', 'config': 'wethair.yaml',
                        'cores': 2, 'steps_per_second_median': 58.4, 'cpu_percent': 90.0,
                        'measured_s': 30.0}}
    text = bench.markdown({**quick_report, 'node': node})
    section = text.split('#### The node as shipped')[1].split('####')[0]
    assert '--params-file config/wethair.yaml' in section and '1000 x 12' in section
    # 90 % of one core on two cores leaves 55 % of them.
    assert '| 58.4, n/a | n/a | n/a | n/a | 90 | n/a, n/a, n/a | 55 | n/a |' in section


@pytest.mark.ros
def test_quick_robot_rows_measure_the_node_beside_its_simulator(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '94')
    report = bench.run(bench.parse_args(['--quick', '--robot-only', '--robot-seconds', '3']))
    rows = {r['condition']: r for r in report['robot']['conditions']}
    assert set(rows) == set(bench_robot.QUICK_CONDITIONS)
    for row in rows.values():
        assert row['node']['exit_code'] == 0
        assert positive(row['node']['steps_per_second_median'])
        assert positive(row['simulator']['steps_per_second'])
        assert row['simulator_steps_per_second_capped'] <= report['robot']['rate_hz']
        assert positive(row['node_over_simulator'])
    assert rows['busy core']['simulator_threads'] == 1        # the simulator on the free core
    names = [t['target'] for t in report['targets']]
    assert any('busy core' in n for n in names) and any('(alone)' in n for n in names)
    text = bench.markdown(report)
    assert '#### What a robot sees' in text and '| busy core |' in text


def test_robot_targets_compare_the_node_with_its_simulator_and_the_flood_with_its_decoy():
    def row(name, node_rate, ratio):
        return {'condition': name, 'node': {'steps_per_second_median': node_rate},
                'node_over_simulator': ratio}
    robot = {'conditions': [row('alone', 57.0, 0.95), row('busy core', 40.0, 0.8),
                            row('flood', 50.0, 0.83), row('decoy flood', 56.0, 0.93),
                            row('threads 1', 55.0, 0.92), row('threads 2', 58.0, 0.97)]}
    rows = []
    bench_robot.robot_targets(robot, lambda target, value, limit, at_most=True: rows.append(
        (target, value, (value <= limit) if at_most else (value >= limit))))
    got = {target: (value, ok) for target, value, ok in rows}
    assert got['node as shipped / its simulator (alone) >= 0.9'] == (0.95, True)
    assert got['node as shipped / its simulator (busy core) >= 0.9'] == (0.8, False)
    lost, ok = got['1 kHz pose + 500 Hz wetness flood: rate lost, % <= 5']
    assert lost == pytest.approx(100 * (1 - 50 / 56)) and not ok
    slower, ok = got['threads auto vs the better of 1 and 2 (alone): % slower <= 5']
    assert slower == pytest.approx(100 * (1 - 57 / 58)) and ok
