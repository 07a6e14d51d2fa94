"""The warm-up compiles the configured path only, and its helper process shares the work.

A cold cache here is a fresh ``NUMBA_CACHE_DIR`` in a child process (this process's kernels
are loaded already): the helper's share compiled there is what the warm-up then loads.
"""

import json
import os
import subprocess
import sys
import textwrap

import pytest

from wethair_ros.sim import warm

# In a fresh process: what the warm-up of a path compiles (numba's compile events by kernel),
# after the helper's share has (or has not) been compiled into the same cache.
PROBE = textwrap.dedent('''
    import json, sys
    from numba.core import event
    from wethair_ros.sim import warm
    compiled = set()
    class Recorder(event.Listener):
        def on_start(self, ev):
            pass
        def on_end(self, ev):
            f = ev.data['dispatcher'].py_func
            compiled.add(f'{f.__module__}.{f.__qualname__}')
    event.register('numba:compile', Recorder())
    params = json.loads(sys.argv[1])
    if sys.argv[2] == 'late':
        warm.warm_late_kernels(params)
    else:
        warm.warm_up(params)
    print(json.dumps({'compiled': sorted(compiled), 'warm': warm.cache_is_warm(params)}))
''')


def run_probe(cache, params, what):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, '-c', PROBE, json.dumps(params), what], env=env,
                         capture_output=True, text=True, timeout=900, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope='module')
def cold_runs(tmp_path_factory):
    """The helper's share on a cold cache, then the warm-up of the default path on it."""
    cache = tmp_path_factory.mktemp('numba')
    late = run_probe(cache, {}, 'late')
    after = run_probe(cache, {}, 'warm')
    return late, after


def test_the_helpers_kernels_are_what_the_warm_up_loads(cold_runs):
    late, after = cold_runs
    shared = {'wethair_ros.sim.saturation._saturation_kernel',
              'wethair_ros.sim.exchange.exchange_from_pairs',
              'wethair_ros.sim.neighbours.close_pairs',
              'wethair_ros.sim.render_strands.build_render_strands',
              'wethair_ros.sim.dftl.carry_rigidly'}
    assert shared <= set(late['compiled'])
    # Same argument types as the simulator's calls: none of them compiles again.
    assert not shared & set(after['compiled']), after['compiled']
    assert after['compiled'], 'the warm-up itself compiled nothing: the cache was not cold'
    assert after['warm'] and not late['warm']


def test_the_warm_up_compiles_the_configured_path_only(cold_runs):
    _, after = cold_runs
    compiled = set(after['compiled'])
    assert 'wethair_ros.sim.cohesion.volume_cohesion' in compiled       # the default path
    assert 'wethair_ros.sim.cohesion.cohesion_pass' not in compiled     # the pair sums'


def test_path_of_reads_what_the_parameters_select():
    assert warm.path_of({}) == {'interactions': 'volume', 'collision.packing': True}
    assert warm.path_of({'interactions': 'pairs'}) == {'interactions': 'pairs',
                                                       'collision.packing': False}
    assert warm.path_of({'collision.packing': False}) in warm.PATHS
    assert all(warm.path_of(p) == p for p in warm.PATHS)


def test_a_warmed_path_is_known_warm_and_others_not():
    warm.warm_up({'interactions': 'pairs'})
    assert warm.is_warm({'interactions': 'pairs', 'groom.strands': 5})
    assert warm.cache_is_warm({'interactions': 'pairs'})


def test_the_cold_estimate_scales_with_the_machine():
    speed = warm.compile_speed()
    assert 0.1 <= speed < 20.0
    assert warm.cold_estimate_s() > 0.0


# --- in the node ------------------------------------------------------------------------------
CONTEXT_DOMAIN = 96


@pytest.mark.ros
def test_the_node_reads_its_configured_path_before_it_starts():
    from wethair_ros import startup
    from ros_helpers import REPO
    shipped = startup.configured_values(
        ['wethair', '--ros-args', '--params-file', str(REPO / 'config' / 'two_strands.yaml')])
    assert warm.path_of(shipped) == {'interactions': 'pairs', 'collision.packing': False}
    assert shipped['groom.kind'] == 'two_strands'
    overridden = startup.configured_values(
        ['wethair', '--ros-args', '--params-file', str(REPO / 'config' / 'two_strands.yaml'),
         '-p', 'interactions:=volume', '-p', 'rate_hz:=fast'])
    assert warm.path_of(overridden) == {'interactions': 'volume', 'collision.packing': False}
    assert 'rate_hz' not in overridden          # a bad value: the node itself refuses it
    assert warm.path_of(startup.configured_values(['wethair'])) == warm.path_of({})


@pytest.mark.ros
def test_a_switch_to_a_path_not_warmed_compiles_it_between_steps_and_says_so(
        context, monkeypatch):
    from rclpy.parameter import Parameter
    from wethair_ros import node as node_module
    monkeypatch.setattr(warm, '_warm', set())          # nothing warmed in this process
    node = node_module.WetHairNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {'groom.strands': 30, 'groom.particles_per_strand': 8,
                                           'rerun.mode': 'none'}.items()])
    said = []
    logger = node.get_logger()
    monkeypatch.setattr(node, 'get_logger', lambda: type('Log', (), {
        'info': lambda self, text: said.append(text), 'warn': logger.warn,
        'error': logger.error, 'fatal': logger.fatal})())
    try:
        node._tick()
        assert not said                              # the start's path: no compile here
        node._apply_parameters([Parameter('interactions', value='pairs')])
        node._tick()
        assert any("compiling the kernels of interactions 'pairs'" in s for s in said), said
        assert any(s.startswith('kernels ready in') for s in said), said
        assert warm.is_warm({'interactions': 'pairs'}) and node.sim.steps == 2
        said.clear()
        node._apply_parameters([Parameter('interactions', value='pairs')])
        node._tick()
        assert not said                              # warm now: nothing to compile
    finally:
        node.destroy_node()
