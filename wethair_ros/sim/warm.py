"""Compiling the kernels before a run: the configured path only, on two processes.

numba compiles a kernel on its first call and caches the machine code on disk; a cache that
is cold (the first start after an install at a new path) makes the first call take seconds.
A run calls the kernels of one way of letting strands interact (``PATHS``: the pair sums, the
volume with the minimum distance, the volume alone), so only that path is compiled before a
run (``warm_up``); the others compile when a parameter switches to them (``is_warm`` tells).
Compiling is single-threaded Python: a second process (``python -m wethair_ros.sim.warm``)
compiles the kernels a tiny run reaches last (``warm_late_kernels``) while this one compiles
the rest (``warm_up_in_parallel``), both into numba's one cache, and this process then loads
what the other compiled. The second process only saves time: this one compiles anything the
other did not finish.
"""

import argparse
import json
import math
import os
import pathlib
import subprocess
import sys
import time

import numpy as np

from . import dftl
from .config import SimConfig
from .exchange import MAX_PERIOD, WaterExchange
from .head import Head
from .model import HairModel
from .render_strands import RenderStrands
from .saturation import SaturationPass, WetnessRates
from .simulator import HairSimulator, MASS_DRY
from .state import HairState
from .groom import from_config as groom_from_config

# Every way strands interact: each calls kernels of its own.
PATHS = ({'interactions': 'pairs', 'collision.packing': False},
         {'interactions': 'volume', 'collision.packing': False},
         {'interactions': 'volume', 'collision.packing': True})
# A tiny scene that reaches every kernel of a path: two soaked strands thick enough to touch,
# refined and drawn with render strands, on a head that turns (head collision, refinement).
TINY = {'groom.kind': 'two_strands', 'groom.particles_per_strand': 9,
        'groom.hair_radius': 0.004, 'wetness.initial': 1.0, 'adaptive.enabled': True,
        'render.strands_per_guide': 2}
_warm = set()       # the paths warmed in this process


def path_of(values):
    """The path (an entry of ``PATHS``) that a flat dict of parameters runs."""
    config = values if isinstance(values, SimConfig) else SimConfig.from_flat(
        {k: v for k, v in (values or {}).items() if k in ('interactions', 'collision.packing')})
    packing = bool(config.collision.packing and config.interactions == 'volume')
    return {'interactions': config.interactions, 'collision.packing': packing}


def _key(path):
    return (path['interactions'], path['collision.packing'])


def is_warm(values):
    """Whether this process has warmed the path of ``values`` (its kernels are loaded)."""
    return _key(path_of(values)) in _warm


def _turning_pose(k):
    angle = 0.3 * (k + 1)
    return np.zeros(3), np.array([0.0, np.sin(angle), 0.0, np.cos(angle)])


def warm_up(params=None, paths=None):
    """Compile (or load from the cache) the kernels of ``paths`` (default: the configured one).

    Kernels are compiled per argument type, not size or value, so a tiny scene is all a real
    groom needs. A dry first step skips cohesion and the water exchange, and still hair skips
    the head collision and refinement: the tiny scene (``TINY``) steps long enough for two
    water exchanges, draws its render strands, then carries the hair rigidly (``carry_to``,
    what a node behind real time calls). Returns the last tiny simulator, for warming what
    reads its output.
    """
    params = params or {}
    for path in paths if paths is not None else (path_of(params),):
        tiny = HairSimulator({**params, **TINY, **path})
        # Two water exchanges: the second checks the drift of the first one's contact list.
        for k in range(2 * math.ceil(MAX_PERIOD * 60.0) + 1):
            tiny.set_head_pose(*_turning_pose(k))
            tiny.step(1.0 / 60.0)
        tiny.render_output
        tiny.carry_to(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
        _warm.add(_key(path))
    return tiny


def warm_late_kernels(params=None):
    """Call, in the order a tiny run reaches them last, the kernels of the passes around DFTL.

    Meant for a second process while this one runs ``warm_up``: the same calls with the same
    argument types as the simulator's (through the passes' own methods), on the tiny scene's
    state, so that what they compile is what ``warm_up`` then finds in the cache. Its own
    results are thrown away.
    """
    c = SimConfig.from_flat({**(params or {}), **TINY, **path_of(params)})
    groom = groom_from_config(c)
    st = HairState(HairModel(groom.rest_local, groom.strand_offset, groom.strand_count,
                             c.groom.hair_radius, MASS_DRY))
    head = Head(c.head.radius, c.head.scale_x, c.head.scale_y, pose=st.head_pose)
    head.set_target(*_turning_pose(0))
    head.jump_to_target()
    st.x[:] = head.to_world(st.rest_local)
    st.saturation[:] = 1.0
    axes = head.semi_axes + c.groom.hair_radius
    water = SaturationPass(st)
    water.run(st, 1.0, 1.0 / 60.0, WetnessRates.from_config(c))
    exchange = WaterExchange(st)
    for _ in range(2):          # the second checks the drift of the first one's contact list
        exchange.run(st, 1.0 / 60.0, 1.0, water.water_capacity,
                     frame=(head.matrix(), head.position))
    render = RenderStrands.for_state(st, c.render.strands_per_guide, c.groom.seed,
                                     axes if groom.collide_with_head else None)
    render.build(st.x, st.saturation, st.strand_offset, st.strand_count, head.matrix(),
                 head.position, axes, bool(groom.collide_with_head), c.render.gather)
    old_rot, old_position = head.matrix(), head.position.copy()
    dftl.carry_rigidly(st.x, st.v, head.matrix() @ old_rot.T, old_position, head.position)


def start_helper(params=None):
    """``warm_late_kernels`` in a second process (its ``Popen``), or None if it cannot start.

    It imports this same package (its directory first on ``PYTHONPATH``) and shares numba's
    cache through the environment (``NUMBA_CACHE_DIR`` or the package's ``__pycache__``).
    """
    env = dict(os.environ)
    root = str(pathlib.Path(__file__).resolve().parents[2])
    env['PYTHONPATH'] = os.pathsep.join(p for p in (root, env.get('PYTHONPATH')) if p)
    try:
        return subprocess.Popen([sys.executable, '-m', 'wethair_ros.sim.warm',
                                 json.dumps(params or {})], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def warm_up_in_parallel(params=None, helper=True):
    """``warm_up`` of the configured path, with ``warm_late_kernels`` in a second process.

    Returns the tiny simulator of ``warm_up``. The helper is waited for (its kernels are then
    loaded here from the cache), or stopped if this process finished first.
    """
    proc = start_helper(params) if helper else None
    try:
        tiny = warm_up(params)
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
        if proc is not None:
            proc.wait()
    return tiny


def cache_is_warm(params=None):
    """Whether numba's cache holds the configured path's heaviest kernel (a guess; no compile).

    Reads the cache's index as numba does (an index from other sources counts as empty);
    False when it cannot tell.
    """
    from .cohesion import volume_cohesion       # the slowest compile of the default path
    from .neighbours import close_pairs
    kernel = volume_cohesion if path_of(params)['interactions'] == 'volume' else close_pairs
    try:
        return bool(kernel._cache._cache_file._load_index())
    except Exception:       # numba's internals moved: say nothing rather than guess wrong
        return False


def compile_speed():
    """This machine's speed at the Python work of compiling, as a multiple of the reference.

    The reference (1.0) is the 2-core AMD EPYC of family 26 the cold-start time was measured
    on (``COLD_SECONDS``); older CPUs take 2-3x as long. A few hundredths of a second.
    """
    best = math.inf
    for _ in range(3):          # the fastest of three: a preempted loop says nothing
        t0 = time.perf_counter()
        total = 0
        for i in range(100_000):
            total += i % 7
        best = min(best, time.perf_counter() - t0)
    return max(0.1, best / REFERENCE_LOOP_S)


# The configured path's first compile on a cold cache, with the helper process, on the
# reference machine (docs/benchmark.md has the measured rows), and the reference loop's time.
COLD_SECONDS = 50.0
REFERENCE_LOOP_S = 0.0058


def cold_estimate_s():
    """Seconds the first compile of the configured path will take here (an estimate)."""
    return COLD_SECONDS * compile_speed()


def main(argv=None):
    """``python -m wethair_ros.sim.warm [PARAMS_JSON]``: the helper's share, then exit 0."""
    ap = argparse.ArgumentParser(prog='python -m wethair_ros.sim.warm',
                                 description=warm_late_kernels.__doc__.split('\n')[0])
    ap.add_argument('params', nargs='?', default='{}', help='parameters as a JSON object')
    args = ap.parse_args(argv)
    warm_late_kernels(json.loads(args.params))
    return 0


if __name__ == '__main__':
    sys.exit(main())
