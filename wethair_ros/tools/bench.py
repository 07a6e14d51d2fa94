"""The benchmark: ``python -m wethair_ros.tools.bench [--quick] [--json] [--no-node] [options]``.

For every scene (the paper's two strands; scalp caps of 500 x 16, 1000 x 32 and 4000 x 32,
head radius 0.1 m, hair 0.25 m, soaked, head shaking 20 deg at 1 Hz; or ``--strands/
--particles``):

* the full simulation step (1/60 s in one DFTL substep, ``SUBSTEPS``) and each stage the
  simulator times (``HairSimulator.stage_ms``, read as the simulator names them), median and
  p10-p90 over the timed steps, after warm-up steps (numba compile or cache load, hair set in
  motion);
* the render strands (built after each step, on the read of ``HairSimulator.render_output``,
  timed apart from it: ``HairSimulator.render_ms``; 20 per guide at 1000 x 32, the issue's
  20,000 x 32) and their ``hair/render_markers``;
* building the ``hair/points`` PointCloud2 and the ``hair/markers`` MarkerArray (the CDR bytes
  the node publishes; also the message object and the obvious reference builder), and logging
  one Rerun frame to a file;
* the same scene state (a clone taken after the warm-up) through the baselines of
  :mod:`wethair_ros.tools.baselines`: a vectorised NumPy pipeline and the paper's naive method
  compiled with numba, both computing the simulator's physics; their median step, the ratios
  to the real step (whole step, and the neighbour stages ``cohesion + neighbours + density``
  alone), and, as proof that they did the same work, the largest position difference from the
  real simulator stepped as often from the same state. Each baseline runs a fixed number of
  steps or a time budget, whichever ends first (the NumPy baseline only a few steps on the big
  scenes: the count is reported).

Then adaptive sampling against uniform fine sampling (every guide segment cut in 4) on the same
groom and motion: time, memory and smoothness (largest angle between consecutive output
segments); and the node itself (``python -m wethair_ros.node`` in a subprocess, driven by the
pose player, on a private ROS namespace with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``):
achieved step rate, CPU, resident memory, time from start to the first published message with
a warm numba cache and with a cold one (a fresh ``NUMBA_CACHE_DIR``).

``--json`` prints one JSON object (``scenes``: name, strands, particles_per_strand,
step_ms_median, stages_ms, messages_ms, baselines_ms, ...; ``targets``: PASS/FAIL of each target
of the issue); otherwise Markdown tables ready for the README, one per concern. Progress goes to
stderr. ``--quick`` is a small version for CI (well under a minute without the node): it proves
the benchmark works, its numbers mean little. Every phase has a time budget, so that the full
run stays within about 8 minutes on 2 cores.
"""

import argparse
import json
import math
import os
import pathlib
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np

from . import baselines, bench_robot
from .. import parameters
from ..interface import diagnostic_values
from .processes import child_env, cpu_seconds, stop_process
from ..sim.adaptive import max_turn_angle
from ..motion import circle, shake
from ..sim.neighbours import SpatialHash
from ..sim.simulator import HairSimulator

REPO = pathlib.Path(__file__).resolve().parents[2]
SHIPPED_CONFIG = REPO / 'config' / 'wethair.yaml'
DT = 1.0 / 60.0
NEIGHBOUR_STAGES = ('cohesion', 'neighbours', 'density')
MIN_TIMED_STEPS = 3          # a time budget never cuts a measurement below this

# Every scene soaked (wetness 1) with the head moving, stepped at 60 Hz in one DFTL substep:
# substeps of 1/60 s, as the shipped config's (60 Hz x 1), on which the physics tests hold too.
SUBSTEPS = 1
# The scenes name their path: the pair sums with the minimum distance unless they say so
# (the baselines are of that path); the node runs the default path.
PAIRS = {'interactions': 'pairs', 'collision.packing': False}
HEAD = {'head.radius': 0.1, 'groom.length': 0.25, 'wetness.initial': 1.0, 'substeps': SUBSTEPS,
        **PAIRS}


def scalp(strands, particles):
    """Parameters of a scalp cap of ``strands`` x ``particles`` (the benchmark's groom)."""
    return {**HEAD, 'groom.kind': 'scalp', 'groom.strands': int(strands),
            'groom.particles_per_strand': int(particles)}


PACKING = {'interactions': 'volume', 'collision.packing': True}

SCENES = {
    'two_strands': ({**HEAD, 'groom.kind': 'two_strands', 'groom.particles_per_strand': 9},
                    'circle'),        # the paper's figs. 3-4: two strands of 9 guides
    'scalp_500x16': (scalp(500, 16), 'shake'),
    'scalp_1000x32': ({**scalp(1000, 32), 'render.strands_per_guide': 20}, 'shake'),
    'scalp_4000x32': (scalp(4000, 32), 'shake'),
    # The same hair per area on a head of twice the radius.
    'scalp_4000x32_wide': ({**scalp(4000, 32), 'head.radius': 0.2}, 'shake'),
    # interactions = volume (eqs. 1 and 3 between strands from a splatted volume).
    'scalp_1000x32_volume': ({**scalp(1000, 32), 'render.strands_per_guide': 20,
                              'interactions': 'volume'}, 'shake'),
    'scalp_4000x32_volume': ({**scalp(4000, 32), 'interactions': 'volume'}, 'shake'),
    'scalp_4000x32_wide_volume': ({**scalp(4000, 32), 'head.radius': 0.2,
                                   'interactions': 'volume'}, 'shake'),
    'scalp_10000x16_volume': ({**scalp(10000, 16), 'interactions': 'volume'}, 'shake'),
    # The volume alone: its packing pressure instead of the contact lists (collision.packing).
    'scalp_1000x32_packing': ({**scalp(1000, 32), 'render.strands_per_guide': 20, **PACKING},
                              'shake'),
    'scalp_4000x32_packing': ({**scalp(4000, 32), **PACKING}, 'shake'),
    'scalp_4000x32_wide_packing': ({**scalp(4000, 32), 'head.radius': 0.2, **PACKING},
                                   'shake'),
    'scalp_10000x16_packing': ({**scalp(10000, 16), **PACKING}, 'shake'),
}
NO_BASELINES = {name for name in SCENES if name.endswith(('_wide', '_volume', '_packing'))}
# Step time ratios the targets bound: (numerator, denominator) scenes.
SCALING = (('scalp_4000x32', 'scalp_1000x32'), ('scalp_4000x32_wide', 'scalp_1000x32'),
           ('scalp_4000x32_volume', 'scalp_1000x32_volume'),
           ('scalp_4000x32_wide_volume', 'scalp_1000x32_volume'),
           ('scalp_4000x32_packing', 'scalp_1000x32_packing'),
           ('scalp_4000x32_wide_packing', 'scalp_1000x32_packing'))
QUICK_SCENES = {
    'two_strands': SCENES['two_strands'],
    'scalp_100x16': (scalp(100, 16), 'shake'),
}


class Settings:
    """How long to measure (full or ``--quick``); ``*_seconds`` are time budgets."""

    def __init__(self, quick, args):
        q = bool(quick)
        self.quick = q
        self.warmup = args.warmup if args.warmup is not None else (5 if q else 60)
        self.warmup_seconds = 5.0 if q else 15.0
        self.steps = args.steps if args.steps is not None else (10 if q else 300)
        self.scene_seconds = 4.0 if q else 25.0
        self.message_reps = 3 if q else 40
        self.ratio_rounds = 3 if q else 8           # side-by-side blocks of a scaling ratio
        self.ratio_block_seconds = 0.2 if q else 1.5
        self.reference_reps = 1 if q else 3
        self.baseline_warmup = {'numpy': 1, 'naive_numba': 1 if q else 2}   # >= 1
        self.baseline_steps = {'numpy': 2 if q else 10, 'naive_numba': 3 if q else 60}
        self.baseline_seconds = {'numpy': 4.0 if q else 25.0, 'naive_numba': 3.0 if q else 15.0}
        self.adaptive_scene = (60, 12) if q else (1000, 32)
        self.adaptive_warmup = 3 if q else 30
        self.adaptive_steps = 4 if q else 120
        self.adaptive_seconds = 3.0 if q else 15.0
        self.node_scene = (200, 16) if q else (1000, 32)
        self.node_seconds = args.node_seconds if args.node_seconds is not None else (
            5.0 if q else 30.0)
        self.shipped_node = not q           # the node on config/wethair.yaml as well
        self.robot_seconds = args.robot_seconds if args.robot_seconds is not None else (
            4.0 if q else 20.0)


# ------------------------------------------------------------------------------------------
# Statistics and stepping
# ------------------------------------------------------------------------------------------

def spread(values):
    """``(median, p10, p90)`` of a non-empty sequence of numbers."""
    a = np.asarray(values, dtype=np.float64)
    return tuple(float(v) for v in np.percentile(a, [50, 10, 90]))


def _fmt(median, p10=None, p90=None, digits=2):
    if median is None:
        return 'n/a'
    text = f'{median:.{digits}f}'
    if p10 is not None:
        text += f' [{p10:.{digits}f}-{p90:.{digits}f}]'
    return text


def _log(text):
    print(text, file=sys.stderr, flush=True)


def make_motion(kind):
    """The head motion of a scene: the pose player's 'shake' (20 deg, 1 Hz) or a circle."""
    return shake(20.0, 1.0) if kind == 'shake' else circle(0.1, 1.0)


def advance(sim, motion, steps, seconds=None):
    """Step ``sim`` (a simulator or a baseline) along ``motion``; return the steps taken.

    Stops early after ``seconds`` (at least one step).
    """
    t_end = None if seconds is None else time.monotonic() + seconds
    for k in range(steps):
        sim.set_head_pose(*motion((sim.steps + 1) * DT))
        sim.step(DT)
        if t_end is not None and time.monotonic() > t_end:
            return k + 1
    return steps


def timed_steps(sim, motion, steps, seconds=None, min_steps=MIN_TIMED_STEPS, render=None):
    """Step along ``motion``; per step the total and per-stage times (ms).

    Stops early after ``seconds``, but not before ``min_steps`` steps. A list ``render``
    collects the render strands' build time of every step.
    """
    totals, stages = [], {}
    t_end = None if seconds is None else time.monotonic() + seconds
    for _ in range(steps):
        sim.set_head_pose(*motion((sim.steps + 1) * DT))
        sim.step(DT)
        totals.append(sim.step_ms)
        for name, ms in sim.stage_ms.items():
            stages.setdefault(name, []).append(ms)
        if render is not None and sim.render_output is not None:   # the read builds them
            render.append(sim.render_ms)
        if t_end is not None and time.monotonic() > t_end and len(totals) >= min_steps:
            break
    return totals, stages


def stage_table(stages):
    """Median, p10, p90 of every stage that ran (positive time), in the simulator's order."""
    med, lo, hi = {}, {}, {}
    for name, values in stages.items():
        if max(values) <= 0.0:
            continue                    # a stage that did not run
        med[name], lo[name], hi[name] = spread(values)
    return med, lo, hi


# ------------------------------------------------------------------------------------------
# Messages and Rerun
# ------------------------------------------------------------------------------------------

def _time_call(fn, reps):
    times, result = [], None
    for _ in range(reps):
        t0 = time.perf_counter()
        result = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return times, result


def time_messages(sim, motion, settings, tmpdir):
    """Build times (ms) of the node's messages and of one Rerun frame, on fresh steps.

    Returns ``({name: (median, p10, p90)}, sizes)``.
    """
    from builtin_interfaces.msg import Time
    from ..messages import (build_marker_array, build_marker_array_reference,
                            build_marker_array_serialized, build_point_cloud, HeadShape,
                            marker_count)
    from ..rerun_log import RerunLogger

    p = parameters.validate(sim.params)    # the node's values for the rest: its defaults
    stamp = Time(sec=1, nanosec=0)
    previous = marker_count(sim.state.n_strands, p['markers.max_strands'])
    rec = RerunLogger(mode='file', path=os.path.join(tmpdir, 'bench.rrd'), decimation=1,
                      max_strands=p['rerun.max_strands'], hair_radius=p['groom.hair_radius'],
                      head_radius=p['head.radius'],
                      max_render_strands=p['rerun.max_render_strands'])
    rec.log_head_shape(sim.head.semi_axes)
    times = {'point_cloud': [], 'marker_array': [], 'rerun_frame': []}
    sizes = {}
    if sim.render is not None:
        times['render_markers'] = []
    for _ in range(settings.message_reps):
        advance(sim, motion, 1)
        out, render = sim.output, sim.render_output     # the read builds the render strands
        head = HeadShape(sim.head.position, sim.head.quaternion, sim.head.semi_axes)
        t, msg = _time_call(lambda: build_point_cloud(out, stamp, 'world'), 1)
        times['point_cloud'] += t
        sizes['point_cloud'] = len(msg.data)
        sizes['points'] = out.count
        t, data = _time_call(lambda: build_marker_array_serialized(
            out, stamp, 'world', head=head, max_strands=p['markers.max_strands'],
            previous_count=previous), 1)
        times['marker_array'] += t
        sizes['marker_array'] = len(data)
        if sim.render is not None:
            t, data = _time_call(lambda: build_marker_array_serialized(
                render, stamp, 'world',
                max_strands=p['render.markers_max_strands']), 1)
            times['render_markers'] += t
            sizes['render_markers'] = len(data)
        stats = sim.stats()
        t, _ = _time_call(lambda: rec.log_frame(sim.steps, sim.sim_time, None, sim.head.position,
                                                sim.head.quaternion, out, stats, render), 1)
        times['rerun_frame'] += t
    sizes['rerun_frames'] = rec.frames_logged
    out = sim.output
    head = HeadShape(sim.head.position, sim.head.quaternion, sim.head.semi_axes)
    times['marker_array_object'], _ = _time_call(lambda: build_marker_array(
        out, stamp, 'world', head=head, max_strands=p['markers.max_strands']),
        settings.reference_reps)
    times['marker_array_reference'], _ = _time_call(lambda: build_marker_array_reference(
        out, stamp, 'world', head=head, max_strands=p['markers.max_strands']),
        settings.reference_reps)
    rec.close()
    return {k: spread(v) for k, v in times.items()}, sizes


# ------------------------------------------------------------------------------------------
# One scene
# ------------------------------------------------------------------------------------------

def run_scene(name, params, motion_kind, settings, tmpdir, with_baselines=True, keep=None):
    """Time one scene; returns its JSON record. ``keep``: a dict that gets (sim, motion)."""
    motion = make_motion(motion_kind)
    sim = HairSimulator(params)
    st = sim.state
    _log(f'[{name}] {st.n_strands} strands x {st.strand_count[0]} particles: warm-up')
    warm = advance(sim, motion, settings.warmup, settings.warmup_seconds)
    # The baselines start from this state (cloned now), the real step is timed from it.
    start = baselines.clone_simulator(sim) if with_baselines else None
    _log(f'[{name}] timing up to {settings.steps} steps')
    render_ms = []
    totals, stages = timed_steps(sim, motion, settings.steps, settings.scene_seconds,
                                 render=render_ms)
    med, p10, p90 = spread(totals)
    st_med, st_lo, st_hi = stage_table(stages)
    record = {
        'name': name, 'strands': int(st.n_strands),
        'particles_per_strand': int(st.strand_count[0]), 'guides': int(st.n),
        'output_particles': int(sim.output.count), 'refined': int(sim.output.refined_count),
        'motion': motion_kind, 'steps': len(totals), 'warmup_steps': warm,
        'step_ms_median': med, 'step_ms_p10': p10, 'step_ms_p90': p90,
        'stages_ms': st_med, 'stages_ms_p10': st_lo, 'stages_ms_p90': st_hi,
    }
    # The work of an exact pair sum at eq. 3's support (what the pairs path evaluates).
    grid = SpatialHash(st.n, sim.density_pass.h)
    grid.build(st.x, st.n)
    record['eq3_neighbours_per_particle'] = float(
        grid.neighbour_counts(sim.density_pass.h).mean())
    if sim.render is not None:
        out = sim.render_output
        record['render_strands'] = int(out.n_strands)
        record['render_points'] = int(out.count)
        record['render_ms_median'], record['render_ms_p10'], record['render_ms_p90'] = \
            spread(render_ms)
    _log(f'[{name}] step {_fmt(med, p10, p90)} ms over {len(totals)} steps; messages')
    msg, sizes = time_messages(sim, motion, settings, tmpdir)
    record['messages_ms'] = {k: v[0] for k, v in msg.items()}
    record['messages_ms_p10'] = {k: v[1] for k, v in msg.items()}
    record['messages_ms_p90'] = {k: v[2] for k, v in msg.items()}
    record['message_bytes'] = sizes
    if with_baselines:
        record.update(run_baselines(name, start, st_med, med, motion, settings))
    if keep is not None:
        keep[name] = (sim, motion)
    return record


def side_by_side(big, small, settings):
    """``big``'s step time over ``small``'s, timed in alternating blocks in this process.

    ``big``, ``small``: warm (simulator, motion) pairs. Each round times a block of each,
    one right after the other (``settings.ratio_block_seconds``, at least
    ``MIN_TIMED_STEPS`` steps); a round's ratio is of its two block medians, so a drift of
    the machine's speed over minutes (the scenes' own rows are minutes apart) slows both
    alike. Returns (median, p10, p90) of the rounds' ratios.
    """
    ratios = []
    for _ in range(settings.ratio_rounds):
        medians = []
        for sim, motion in (big, small):
            totals, _ = timed_steps(sim, motion, settings.steps, settings.ratio_block_seconds)
            medians.append(float(np.median(totals)))
        ratios.append(medians[0] / medians[1])
    return spread(ratios)


def scaling_ratios(report, kept, settings):
    """The ``SCALING`` ratios of the scenes in ``kept``, side by side and of the rows."""
    by_name = {s['name']: s for s in report['scenes']}
    ratio, spreads, separate, work = {}, {}, {}, {}
    for a, b in SCALING:
        if a not in kept or b not in kept:
            continue
        key = f'{a} / {b}'
        _log(f'[scaling] {key}: {settings.ratio_rounds} rounds side by side')
        ratio[key], p10, p90 = side_by_side(kept[a], kept[b], settings)
        spreads[key] = [p10, p90]
        separate[key] = by_name[a]['step_ms_median'] / by_name[b]['step_ms_median']
        work[key] = work_ratios(by_name[a], by_name[b])
    return {'scaling': ratio, 'scaling_spread': spreads, 'scaling_separate': separate,
            'scaling_work': work, 'scaling_rounds': settings.ratio_rounds}


def work_ratios(big, small):
    """Ratios of the particles, of the eq. 3 neighbours per particle, and of their product."""
    particles = big['guides'] / small['guides']
    neighbours = big['eq3_neighbours_per_particle'] / small['eq3_neighbours_per_particle']
    return {'particles': particles, 'neighbours': neighbours,
            'pair_terms': particles * neighbours}


def run_baselines(scene, start, real_stages, real_step, motion, settings):
    """Time the baselines from the state ``start``; their medians, ratios and agreement."""
    results, detail, ratios = {}, {}, {}
    real_nb = sum(real_stages.get(s, 0.0) for s in NEIGHBOUR_STAGES)
    for name in baselines.BASELINES:
        _log(f'[{scene}] baseline {name}')
        pipeline = baselines.make_baseline(name, start)
        # The real simulator stepped as often from the same state: same physics, same result
        # (after one step to round-off; later, contact decisions may amplify round-off).
        check = baselines.clone_simulator(start)
        advance(pipeline, motion, 1)                   # untimed: numba compile, first touch
        advance(check, motion, 1)
        first = float(np.abs(pipeline.state.x - check.state.x).max())
        warm = 1 + advance(pipeline, motion, max(settings.baseline_warmup[name] - 1, 0))
        totals, stages = timed_steps(pipeline, motion, settings.baseline_steps[name],
                                     settings.baseline_seconds[name], min_steps=2)
        med, p10, p90 = spread(totals)
        st_med, _, _ = stage_table(stages)
        advance(check, motion, pipeline.steps - check.steps)
        difference = float(np.abs(pipeline.state.x - check.state.x).max())
        results[name] = med
        detail[name] = {'steps': len(totals), 'warmup_steps': warm, 'step_ms_median': med,
                        'step_ms_p10': p10, 'step_ms_p90': p90, 'stages_ms': st_med,
                        'first_step_difference_m': first,
                        'max_position_difference_m': difference,
                        'steps_compared': pipeline.steps - start.steps}
        ratios[name] = med / real_step
        base_nb = sum(st_med.get(s, 0.0) for s in NEIGHBOUR_STAGES)
        ratios[f'{name}_neighbour_stages'] = base_nb / real_nb if real_nb > 0.0 else None
        _log(f'[{scene}]   {_fmt(med, p10, p90)} ms over {len(totals)} steps '
             f'({ratios[name]:.1f}x the real step; positions agree to {first:.1e} m after '
             f'one step, {difference:.1e} m after {pipeline.steps - start.steps})')
        del pipeline, check
    return {'baselines_ms': results, 'baselines': detail, 'ratios': ratios}


# ------------------------------------------------------------------------------------------
# Adaptive sampling against uniform fine sampling
# ------------------------------------------------------------------------------------------

def array_bytes(root):
    """Bytes of every NumPy buffer reachable from ``root`` through wethair_ros objects.

    Views are counted once, by their base.
    """
    seen, buffers, total = set(), set(), 0
    stack = [root]
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, np.ndarray):
            base = obj
            while isinstance(base.base, np.ndarray):
                base = base.base
            if id(base) not in buffers:
                buffers.add(id(base))
                total += base.nbytes
        elif isinstance(obj, (list, tuple)):
            stack.extend(obj)
        elif isinstance(obj, dict):
            stack.extend(obj.values())
        elif type(obj).__module__.startswith('wethair_ros') and hasattr(obj, '__dict__'):
            stack.extend(vars(obj).values())
    return total


def turn_angles(output):
    """Angles (degrees) between consecutive segments of every output curve."""
    points = output.positions[output.curve_index]
    owner = np.repeat(np.arange(output.curve_count.shape[0]), output.curve_count)
    seg = points[1:] - points[:-1]
    ok = (owner[1:] == owner[:-1]) & (np.linalg.norm(seg, axis=1) > 1e-15)
    both = ok[:-1] & ok[1:]
    a, b = seg[:-1][both], seg[1:][both]
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    return np.degrees(np.arctan2(cross, np.einsum('ij,ij->i', a, b)))


def sampling_variant(label, params, settings):
    """Time, memory and smoothness of one sampling of the groom."""
    motion = make_motion('shake')
    tracemalloc.start()
    sim = HairSimulator(params)
    _, built_peak = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    advance(sim, motion, 2)
    _, step_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    advance(sim, motion, settings.adaptive_warmup, settings.warmup_seconds)
    totals, worst, p99, counts = [], [], [], []
    t_end = time.monotonic() + settings.adaptive_seconds
    for _ in range(settings.adaptive_steps):
        advance(sim, motion, 1)
        totals.append(sim.step_ms)
        worst.append(max_turn_angle(sim.output))
        p99.append(float(np.percentile(turn_angles(sim.output), 99)))
        counts.append(sim.output.count)
        if time.monotonic() > t_end and len(totals) >= MIN_TIMED_STEPS:
            break
    med, p10, p90 = spread(totals)
    points = float(np.median(counts))
    return {'variant': label, 'particles_per_strand': int(sim.state.strand_count[0]),
            'guides': int(sim.state.n), 'steps': len(totals),
            'output_particles_median': points, 'refined_median': points - sim.state.n,
            'step_ms_median': med, 'step_ms_p10': p10, 'step_ms_p90': p90,
            'buffer_bytes': array_bytes(sim), 'construct_peak_bytes': int(built_peak),
            'step_alloc_peak_bytes': int(step_peak),
            'point_cloud_bytes': int(points) * 32,
            'max_turn_deg_median': float(np.median(worst)),
            'max_turn_deg_worst': float(np.max(worst)),
            'turn_p99_deg_median': float(np.median(p99))}


def adaptive_vs_uniform(settings):
    """Adaptive (M guides + Bezier) against 4x uniform sampling and the bare guides."""
    strands, m = settings.adaptive_scene
    fine = 4 * (m - 1) + 1           # every guide segment cut in 4: the guides are fine nodes
    variants = (('adaptive', scalp(strands, m), True),
                ('uniform_fine', scalp(strands, fine), False),
                ('guides_only', scalp(strands, m), False))
    rows = []
    for label, params, adaptive in variants:
        _log(f'[adaptive vs uniform] {label}')
        rows.append(sampling_variant(label, {**params, 'adaptive.enabled': adaptive},
                                     settings))
    return {'strands': strands, 'guides_per_strand': m, 'fine_per_strand': fine,
            'variants': rows}


# ------------------------------------------------------------------------------------------
# The node
# ------------------------------------------------------------------------------------------

def _proc_rss_mb(pid):
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


def _ros_env(domain_id, log_dir, numba_cache=None, threads=None):
    """Environment of a node process: isolated on ``domain_id`` and on this host."""
    env = child_env(domain_id, log_dir)
    if threads:
        env['NUMBA_NUM_THREADS'] = str(threads)
    if numba_cache is not None:
        env['NUMBA_CACHE_DIR'] = numba_cache
    return env


class NodeRun:
    """``python -m wethair_ros.node`` in a subprocess, with a probe counting its output."""

    def __init__(self, probe, domain_id, params, tmpdir, numba_cache=None, threads=None,
                 params_file=None):
        self.probe = probe
        self.log_path = os.path.join(tmpdir, f'node_{time.monotonic_ns()}.log')
        args = ['--params-file', str(params_file)] if params_file else []   # -p wins over it
        for key, value in params.items():
            value = ('true' if value else 'false') if isinstance(value, bool) else value
            args += ['-p', f'{key}:={value}']
        self.log = open(self.log_path, 'w')
        # An earlier run's last messages may still sit in the probe's queues (its process has
        # exited): taken first, they would count as this run's first message.
        probe.spin_until(lambda: False, 0.5)
        probe.reset()
        self.t_start = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'wethair_ros.node', '--ros-args', *args,
             '-r', f'__ns:={probe.namespace}'],
            env=_ros_env(domain_id, tmpdir, numba_cache, threads), stdout=self.log,
            stderr=subprocess.STDOUT, cwd=str(REPO))

    def wait_first_message(self, timeout):
        """Seconds from the process start to the first hair/points message (None: none)."""
        ok = self.probe.spin_until(lambda: self.probe.first_points is not None or
                                   self.proc.poll() is not None, timeout)
        if not ok or self.probe.first_points is None:
            return None
        return self.probe.first_points - self.t_start

    def kernels_ready_s(self):
        """The node's own 'kernels ready in X s' (compile or cache load), if logged."""
        for line in pathlib.Path(self.log_path).read_text().splitlines():
            if 'kernels ready in' in line:
                try:
                    return float(line.split('kernels ready in')[1].split()[0])
                except (IndexError, ValueError):
                    return None
        return None

    def stop(self):
        """SIGINT, then wait (kill after 30 s); returns the exit code."""
        code = stop_process(self.proc, 30.0)
        self.log.close()
        return code


class Probe:
    """An rclpy node that counts the node's messages and reads its /diagnostics.

    It subscribes to hair/points and hair/markers (raw bytes) in a namespace private to this
    run, so that another node on the same domain (a test, another benchmark) is never counted.
    """

    def __init__(self, domain_id, namespace):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import PointCloud2
        from visualization_msgs.msg import MarkerArray
        self._rclpy = rclpy
        self.namespace = namespace
        self.hardware_id = f'{namespace}/wethair'      # the node's fully qualified name
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('wethair_bench_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        # raw=True: count the bytes, never deserialise 70k points in Python.
        self.node.create_subscription(PointCloud2, f'{namespace}/hair/points', self._on_points,
                                      qos, raw=True)
        self.node.create_subscription(MarkerArray, f'{namespace}/hair/markers',
                                      self._on_markers, qos, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.reset()

    def reset(self):
        """Forget what was received."""
        self.first_points = None
        self.points = []            # arrival times
        self.markers = []
        self.diagnostics = []       # (time, {key: value})

    def _on_points(self, data):
        now = time.monotonic()
        if self.first_points is None:
            self.first_points = now
        self.points.append(now)

    def _on_markers(self, data):
        self.markers.append(time.monotonic())

    def _on_diag(self, msg):
        for status in msg.status:
            if status.hardware_id != self.hardware_id:
                continue
            values = diagnostic_values(status)
            if 'steps_per_second' in values:
                self.diagnostics.append((time.monotonic(), values))

    def spin_until(self, predicate, timeout):
        """Spin until ``predicate()``; return whether it became true in ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def close(self):
        """Destroy the node and its context."""
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def _rate(times, t0, t1):
    inside = [t for t in times if t0 <= t <= t1]
    return (len(inside) - 1) / (inside[-1] - inside[0]) if len(inside) > 2 else 0.0


def warm_numba_cache():
    """Compile (or load) here every kernel the node warms at its start: its cache is warm."""
    from ..startup import warm_up   # ROS only where the node is measured
    from ..sim import warm
    warm.warm_up(paths=warm.PATHS)      # the scenes run every path
    warm_up()


def _start_player(probe, domain_id, tmpdir):
    return subprocess.Popen(
        [sys.executable, '-m', 'wethair_ros.pose_player', '--ros-args', '-p', 'motion:=shake',
         '-p', 'amplitude_deg:=20.0', '-p', 'frequency_hz:=1.0',
         '-r', f'__ns:={probe.namespace}'],
        env=_ros_env(domain_id, tmpdir), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        cwd=str(REPO))


def _stop_player(player):
    stop_process(player, 15.0)


def _measure_running(run, probe, seconds):
    """Rate, CPU and memory of a node that has published, over ``seconds``."""
    pid = run.proc.pid
    t0, cpu0 = time.monotonic(), cpu_seconds(pid)
    rss = [(t0, _proc_rss_mb(pid))]
    t_end = t0 + seconds
    while time.monotonic() < t_end and run.proc.poll() is None:
        probe.spin_until(lambda: False, min(1.0, max(t_end - time.monotonic(), 0.01)))
        if run.proc.poll() is None:
            rss.append((time.monotonic(), _proc_rss_mb(pid)))
    t1 = time.monotonic()
    cpu1 = cpu_seconds(pid) if run.proc.poll() is None else cpu0
    diag = [v for t, v in probe.diagnostics if t0 + 1.5 <= t <= t1]   # full windows only
    rates = [v['steps_per_second'] for v in diag]
    step_ms = [v['step_ms'] for v in diag if 'step_ms' in v]
    ratios = [v['sim_time_ratio'] for v in diag if 'sim_time_ratio' in v]
    publish_ms = [v['publish_ms'] for v in diag if 'publish_ms' in v]
    chosen = [v['threads.chosen'] for v in diag if v.get('threads.chosen')]
    rss_t = np.array([t for t, _ in rss]) - t0
    rss_mb = np.array([r for _, r in rss])
    slope = float(np.polyfit(rss_t, rss_mb, 1)[0] * 60.0) if len(rss) > 2 else 0.0
    return {
        'measured_s': t1 - t0,
        'diagnostics_windows': len(rates),
        'steps_per_second_median': float(np.median(rates)) if rates else None,
        'steps_per_second_min': float(np.min(rates)) if rates else None,
        'diagnostics_step_ms_median': float(np.median(step_ms)) if step_ms else None,
        'sim_time_ratio_median': float(np.median(ratios)) if ratios else None,
        'publish_ms_median': float(np.median(publish_ms)) if publish_ms else None,
        'threads_chosen': chosen[-1] if chosen else None,
        'points_per_second': _rate(probe.points, t0, t1),
        'markers_per_second': _rate(probe.markers, t0, t1),
        'cpu_percent': 100.0 * (cpu1 - cpu0) / (t1 - t0),
        'rss_mb_start': float(rss_mb[0]), 'rss_mb_end': float(rss_mb[-1]),
        'rss_mb_max': float(rss_mb.max()), 'rss_mb_per_minute': slope,
    }


def _warm_run(probe, domain_id, params, tmpdir, threads, seconds, params_file=None):
    """A node started with its kernels cached: first message, then ``seconds`` measured."""
    result = {}
    run = NodeRun(probe, domain_id, params, tmpdir, threads=threads, params_file=params_file)
    try:
        first = run.wait_first_message(120.0)
        if first is None:
            raise RuntimeError('the node published nothing:\n'
                               + pathlib.Path(run.log_path).read_text()[-3000:])
        result['warm_first_message_s'] = first
        result['warm_kernels_ready_s'] = run.kernels_ready_s()
        result.update(_measure_running(run, probe, seconds))
    finally:
        result['exit_code'] = run.stop()
    return result


def measure_node(settings, domain_id, rerun_mode, cold, tmpdir, threads=None, overrides=None):
    """The node at ``settings.node_scene`` and 60 Hz: rate, CPU, memory, start-up times.

    ``overrides``: more node parameters (``--node-set``), e.g. the path of ``interactions``.

    First a warm start (kernels cached by this process), measured for ``node_seconds`` while
    it publishes hair/points every step and hair/markers every second step; then, unless
    ``cold`` is false, a start with an empty ``NUMBA_CACHE_DIR`` (everything compiled). In a
    full run also the node as shipped (``config/wethair.yaml``, soaked), under ``shipped``.
    """
    strands, m = settings.node_scene
    params = {**{k: v for k, v in scalp(strands, m).items() if k not in PAIRS},
              'rate_hz': 60.0, 'rerun.mode': rerun_mode,
              'rerun.path': os.path.join(tmpdir, 'node.rrd'), **(overrides or {})}
    result = {'strands': strands, 'particles_per_strand': m, 'rate_hz': 60.0,
              'overrides': dict(overrides or {}),
              'substeps': params['substeps'], 'rerun_mode': rerun_mode,
              'points_decimation': 1, 'markers_decimation': 2,
              'seconds': settings.node_seconds, 'domain_id': domain_id,
              'numba_threads': threads or int(os.environ.get('NUMBA_NUM_THREADS', 0))
              or os.cpu_count()}
    _log('[node] warming the numba cache')
    warm_numba_cache()
    probe = Probe(domain_id, f'/wethair_bench_{os.getpid()}')
    player = _start_player(probe, domain_id, tmpdir)
    try:
        _log(f'[node] warm start, then {settings.node_seconds:g} s at 60 Hz')
        result.update(_warm_run(probe, domain_id, params, tmpdir, threads,
                                settings.node_seconds))
        if settings.shipped_node:
            _log(f'[node] as shipped ({SHIPPED_CONFIG.name}, soaked), '
                 f'{settings.node_seconds:g} s')
            result['shipped'] = measure_shipped(probe, domain_id, tmpdir, threads,
                                                settings.node_seconds)
        if cold:
            cache = tempfile.mkdtemp(prefix='wethair_numba_cold_', dir=tmpdir)
            _log('[node] cold start (empty NUMBA_CACHE_DIR: every kernel compiled)')
            run = NodeRun(probe, domain_id, params, tmpdir, numba_cache=cache,
                          threads=threads)
            try:
                result['cold_first_message_s'] = run.wait_first_message(300.0)
                result['cold_kernels_ready_s'] = run.kernels_ready_s()
            finally:
                result['cold_exit_code'] = run.stop()
                shutil.rmtree(cache, ignore_errors=True)
    finally:
        _stop_player(player)
        probe.close()
    return result


def measure_shipped(probe, domain_id, tmpdir, threads, seconds):
    """The node as a user starts it, on ``config/wethair.yaml``, with the hair soaked.

    Its default scene and rate, Rerun as configured (into ``tmpdir``); only the wetness is
    set, to 1, the hardest case of the shipped scene. What it leaves of the cores is checked.
    """
    values = parameters.defaults()
    result = {'strands': values['groom.strands'],
              'particles_per_strand': values['groom.particles_per_strand'],
              'rate_hz': values['rate_hz'], 'substeps': values['substeps'],
              'rerun_mode': values['rerun.mode'], 'config': SHIPPED_CONFIG.name,
              'cores': os.cpu_count() or 1}
    params = {'wetness.initial': 1.0, 'rerun.path': os.path.join(tmpdir, 'shipped.rrd')}
    result.update(_warm_run(probe, domain_id, params, tmpdir, threads, seconds,
                            params_file=SHIPPED_CONFIG))
    return result


# ------------------------------------------------------------------------------------------
# Targets, tables, main
# ------------------------------------------------------------------------------------------

def check_targets(report):
    """The targets of the issue this run measured: ``[{target, value, limit, ok, result}]``.

    A target whose part did not run is left out; one that ran but gave no number fails.
    """
    scenes = {s['name']: s for s in report['scenes']}
    rows = []

    def add(target, value, limit, at_most=True):
        if value is None or not math.isfinite(value):
            ok, value = False, None
        else:
            ok = value <= limit if at_most else value >= limit
        rows.append({'target': target, 'value': value, 'limit': limit,
                     'ok': bool(ok), 'result': 'PASS' if ok else 'FAIL'})

    mid = scenes.get('scalp_1000x32')
    if mid:
        add('step at 1000x32 (pairs), median ms <= 16.7', mid['step_ms_median'], 16.7)
        add('PointCloud2 at 1000x32, median ms <= 2', mid['messages_ms']['point_cloud'], 2.0)
        add('MarkerArray at 1000x32, median ms <= 3', mid['messages_ms']['marker_array'], 3.0)
        if mid.get('ratios'):
            add('NumPy baseline / step at 1000x32 >= 20', mid['ratios'].get('numpy'), 20.0,
                at_most=False)
            add('naive numba / step at 1000x32 >= 5', mid['ratios'].get('naive_numba'), 5.0,
                at_most=False)
    if mid and mid.get('render_strands'):
        add(f"render strands at 1000x32 ({mid['render_strands']:,} x 32), median ms <= 3",
            mid['render_ms_median'], 3.0)
    for path in ('volume', 'packing'):
        scene = scenes.get(f'scalp_1000x32_{path}')
        if scene:
            add(f'step at 1000x32 ({path}), median ms <= 16.7', scene['step_ms_median'], 16.7)
    default = scenes.get('scalp_1000x32_packing')        # the node's default path
    if default:
        add('step at 1000x32 (packing), median ms <= 8 (aim)', default['step_ms_median'], 8.0)
    for ratio, value in report.get('scaling', {}).items():
        add(f'step {ratio} <= 4.5', value, 4.5)
    for path in ('volume', 'packing'):
        big = scenes.get(f'scalp_10000x16_{path}')
        if big:
            add(f'10000x16 ({path}): steps/s >= 30 (moonshot)', 1e3 / big['step_ms_median'],
                30.0, at_most=False)
    node = report.get('node')
    if node and (node['strands'], node['particles_per_strand']) == (1000, 32):
        add('node at 1000x32, 60 Hz, publishing: steps/s (median) >= 57',
            node.get('steps_per_second_median'), 57.0, at_most=False)
        add('node RSS, max MB <= 400', node.get('rss_mb_max'), 400.0)
        add('node first message, warm cache, s <= 5', node.get('warm_first_message_s'), 5.0)
    if report.get('robot'):
        bench_robot.robot_targets(report['robot'], add)
    shipped = (node or {}).get('shipped')
    if shipped:
        scene = f"{shipped['strands']}x{shipped['particles_per_strand']}"
        add(f'node as shipped ({scene}, soaked), 60 Hz: steps/s (median) >= 57',
            shipped.get('steps_per_second_median'), 57.0, at_most=False)
        add(f"node as shipped: CPU % <= {70 * shipped['cores']} (30 % of the cores left)",
            shipped.get('cpu_percent'), 70.0 * shipped['cores'])
    return rows


def _section(report, title, note=''):
    m = report['machine']
    lines = ['', f'#### {title}', '',
             f"`{report['command']}` on {m['cpu']} ({m['cores']} cores, numba "
             f"{m['numba_threads']} threads){'; quick run' if report['quick'] else ''}.  "]
    if note:
        lines.append(note)
    return lines + ['']


def _node_path(overrides):
    """The node's path of ``interactions`` and the other parameters it was given."""
    values = {**parameters.defaults(), **overrides}
    shown = {'interactions': values['interactions'],
             'collision.packing': str(values['collision.packing']).lower(), **{
                 k: v for k, v in overrides.items() if k not in PAIRS}}
    return ', '.join(f'`{k}: {v}`' for k, v in shown.items())


def _substeps(count):
    return f"{count} DFTL substep{'s' if count != 1 else ''}"


def markdown(report):
    """The report as Markdown: one table per concern, each with its command and machine."""
    m = report['machine']
    lines = [f"Benchmark: `{report['command']}`  ", f"Machine: {m['summary']}  ",
             f"Load average (1/5/15 min) at start {report['load_start']}, at end "
             f"{report['load_end']}; wall time {report['wall_s']:.0f} s."]
    scenes = report['scenes']
    if scenes:
        stages = []
        for s in scenes:
            stages += [k for k in s['stages_ms'] if k not in stages]
        lines += _section(report, 'Simulation step', 'ms per step of 1/60 s in '
                          f'{_substeps(SUBSTEPS)}, median [p10-p90]; soaked hair, head '
                          'shaking 20 deg at 1 Hz (two strands: circling).')
        lines += ['| scene | guides | output particles | steps | step | '
                  + ' | '.join(stages) + ' |', '|---' * (5 + len(stages)) + '|']
        for s in scenes:
            cells = [_fmt(s['stages_ms'][k], s['stages_ms_p10'][k], s['stages_ms_p90'][k])
                     if k in s['stages_ms'] else '-' for k in stages]
            lines.append(f"| {s['name']} | {s['guides']} | {s['output_particles']} | "
                         f"{s['steps']} | "
                         f"{_fmt(s['step_ms_median'], s['step_ms_p10'], s['step_ms_p90'])} | "
                         + ' | '.join(cells) + ' |')
        msgs = (('point_cloud', 'PointCloud2'), ('marker_array', 'MarkerArray (CDR bytes)'),
                ('rerun_frame', 'Rerun frame (file)'),
                ('marker_array_object', 'MarkerArray object'),
                ('marker_array_reference', 'MarkerArray, reference builder'))
        lines += _section(report, 'Messages', 'ms to build, median [p10-p90]; the node '
                          'publishes the PointCloud2 and the MarkerArray as CDR bytes.')
        lines += ['| scene | ' + ' | '.join(t for _, t in msgs)
                  + ' | PointCloud2 kB | MarkerArray kB |', '|---' * (3 + len(msgs)) + '|']
        for s in scenes:
            ms, b = s['messages_ms'], s['message_bytes']
            lines.append(f"| {s['name']} | " + ' | '.join(
                _fmt(ms[k], s['messages_ms_p10'][k], s['messages_ms_p90'][k]) for k, _ in msgs)
                + f" | {b['point_cloud'] / 1024:.0f} | {b['marker_array'] / 1024:.0f} |")
    rendered = [s for s in scenes if s.get('render_strands')]
    if rendered:
        lines += _section(report, 'Render strands', 'Built after every step from the guides, '
                          'the saturation and the head pose (not part of the step time): ms, '
                          'median [p10-p90] over the timed steps; hair/render_markers: ms to '
                          'build the CDR bytes, and their size.')
        lines += ['| scene | guides | render strands | points | build ms | hair/render_markers '
                  'ms | hair/render_markers kB |', '|---' * 7 + '|']
        for s in rendered:
            ms, b = s['messages_ms'], s['message_bytes']
            lines.append(f"| {s['name']} | {s['strands']} | {s['render_strands']} | "
                         f"{s['render_points']} | "
                         f"{_fmt(s['render_ms_median'], s['render_ms_p10'], s['render_ms_p90'])}"
                         f" | {_fmt(ms.get('render_markers'))} | "
                         f"{b.get('render_markers', 0) / 1024:.0f} |")
    with_base = [s for s in scenes if s.get('baselines_ms')]
    if with_base:
        lines += _section(report, 'Baselines', 'The same physics on the same scene state '
                          '(`wethair_ros/tools/baselines.py`): median ms per step (steps timed), '
                          'ratio to the real step, ratio of the neighbour stages (cohesion + '
                          'neighbours + density) alone, and the largest position difference '
                          'from the real simulator stepped alike from the same state, after one '
                          'step (round-off) and after all of the baseline\'s steps (contact '
                          'decisions can amplify round-off).')
        lines += ['| scene | real | NumPy (steps) | naive numba (steps) | NumPy / real | '
                  'naive / real | neighbour stages: NumPy / real | naive / real | '
                  'agreement after 1 step, NumPy / naive (m) | after all steps (m) |',
                  '|---' * 10 + '|']
        for s in with_base:
            b, r, d = s['baselines_ms'], s['ratios'], s['baselines']

            def ratio(key, digits):
                return 'n/a' if r.get(key) is None else f'{r[key]:.{digits}f}x'
            lines.append(
                f"| {s['name']} | {s['step_ms_median']:.2f} | {b['numpy']:.1f} "
                f"({d['numpy']['steps']}) | {b['naive_numba']:.2f} "
                f"({d['naive_numba']['steps']}) | {ratio('numpy', 0)} | "
                f"{ratio('naive_numba', 1)} | {ratio('numpy_neighbour_stages', 0)} | "
                f"{ratio('naive_numba_neighbour_stages', 1)} | "
                f"{d['numpy']['first_step_difference_m']:.0e} / "
                f"{d['naive_numba']['first_step_difference_m']:.0e} | "
                f"{d['numpy']['max_position_difference_m']:.0e} / "
                f"{d['naive_numba']['max_position_difference_m']:.0e} |")
    if report.get('scaling'):
        lines += _section(report, 'Scaling')
        lines += ['Each ratio of step times is timed side by side: '
                  f"{report.get('scaling_rounds', 'several')} rounds, each a "
                  'block of steps of one scene right after a block of the other, in one '
                  "process; the value is the median of the rounds' ratios [p10-p90], so a "
                  "drift of the machine's speed slows both alike (the scenes' own rows above "
                  'are minutes apart: their ratio is the column after). An exact pair sum '
                  'costs particles x neighbours: the last columns are the ratios of the '
                  'particles and of the mean eq. 3 neighbours per particle (other particles '
                  'within h, at the end of the timed steps) of the two scenes, and their '
                  'product, the ratio of the pair terms.', '',
                  '| ratio of step times | side by side | of the rows above | particles | '
                  'eq. 3 neighbours per particle | pair terms |', '|---' * 6 + '|']
        work = report.get('scaling_work', {})
        spreads = report.get('scaling_spread', {})
        separate = report.get('scaling_separate', {})
        for k, v in report['scaling'].items():
            w = work.get(k)
            extra = (f" {w['particles']:.2f} | {w['neighbours']:.2f} | {w['pair_terms']:.2f} |"
                     if w else ' - | - | - |')
            lo_hi = spreads.get(k)
            side = _fmt(v, *lo_hi) if lo_hi else _fmt(v)
            rows = _fmt(separate.get(k))
            lines.append(f'| {k} | {side} | {rows} |' + extra)
    av = report.get('adaptive_vs_uniform')
    if av:
        lines += _section(report, 'Adaptive against uniform fine sampling',
                          f"{av['strands']} strands, soaked, shaking: {av['guides_per_strand']}"
                          f" guides per strand + Bezier refinement against "
                          f"{av['fine_per_strand']} particles per strand (every segment cut "
                          "in 4) and the bare guides. Buffers: every array the simulator "
                          "holds; build peak: Python-traced allocation while constructing; "
                          "turn: largest angle between consecutive output segments.")
        lines += ['| variant | guides | particles out | step ms | buffers MB | build peak MB '
                  '| point cloud kB | max turn deg (median / worst) | turn p99 deg |',
                  '|---' * 9 + '|']
        for v in av['variants']:
            lines.append(
                f"| {v['variant']} | {v['guides']} | {v['output_particles_median']:.0f} | "
                f"{_fmt(v['step_ms_median'], v['step_ms_p10'], v['step_ms_p90'])} | "
                f"{v['buffer_bytes'] / 2 ** 20:.1f} | {v['construct_peak_bytes'] / 2 ** 20:.1f} "
                f"| {v['point_cloud_bytes'] / 1024:.0f} | {v['max_turn_deg_median']:.1f} / "
                f"{v['max_turn_deg_worst']:.1f} | {v['turn_p99_deg_median']:.1f} |")
    node = report.get('node')
    if node:
        lines += _section(report, 'The node', f"`python -m wethair_ros.node` at "
                          f"{node['strands']} x {node['particles_per_strand']}, "
                          f"{node['rate_hz']:g} Hz in {_substeps(node['substeps'])} a step, "
                          + _node_path(node.get('overrides', {})) + ', '
                          'driven by the pose player (shake), '
                          f"hair/points every step, hair/markers every 2nd, Rerun "
                          f"{node['rerun_mode']}, measured {node.get('measured_s', 0):.0f} s; "
                          'first message: from process start to the first hair/points '
                          'received.')
        lines += ['| steps/s (median, min) | points/s | markers/s | step ms | CPU % | '
                  'RSS MB (start, max, MB/min) | first message, warm (s) | kernels ready, '
                  'warm (s) | first message, cold (s) | kernels ready, cold (s) |',
                  '|---' * 10 + '|']
        lines.append(
            f"| {_running_cells(node)} | {_rss_cell(node)} | "
            f"{_fmt(node.get('warm_first_message_s'))} | "
            f"{_fmt(node.get('warm_kernels_ready_s'), digits=1)} | "
            f"{_fmt(node.get('cold_first_message_s'), digits=1)} | "
            f"{_fmt(node.get('cold_kernels_ready_s'), digits=1)} |")
    shipped = (node or {}).get('shipped')
    if shipped:
        lines += _section(report, 'The node as shipped',
                          f"`python -m wethair_ros.node --ros-args --params-file "
                          f"config/{shipped['config']}` ({shipped['strands']} x "
                          f"{shipped['particles_per_strand']}, {shipped['rate_hz']:g} Hz in "
                          f"{_substeps(shipped['substeps'])} a step, Rerun "
                          f"{shipped['rerun_mode']}), soaked (`wetness.initial: 1.0`), "
                          'driven by the pose player (shake), measured '
                          f"{shipped.get('measured_s', 0):.0f} s. CPU %: of one core; the "
                          f"{shipped['cores']} cores are {100 * shipped['cores']} %.")
        lines += ['| steps/s (median, min) | points/s | markers/s | step ms | CPU % | '
                  'RSS MB (start, max, MB/min) | cores left % | first message, warm (s) |',
                  '|---' * 8 + '|']
        left = (None if shipped.get('cpu_percent') is None
                else 100.0 - shipped['cpu_percent'] / shipped['cores'])
        lines.append(f"| {_running_cells(shipped)} | {_rss_cell(shipped)} | "
                     f"{_fmt(left, digits=0)} | {_fmt(shipped.get('warm_first_message_s'))} |")
    robot = report.get('robot')
    if robot:
        about = bench_robot.__doc__.split('\n\n')[1].replace('\n', ' ').replace('``', '`')
        about += f" {robot['seconds']:g} s each; steps/s of the node from its /diagnostics."
        lines += _section(report, 'What a robot sees', about)
        lines += bench_robot.markdown_rows(robot)
    if report.get('targets'):
        lines += _section(report, 'Targets')
        lines += ['| target | measured | result |', '|---|---|---|']
        for t in report['targets']:
            lines.append(f"| {t['target']} | {_fmt(t['value'])} | {t['result']} |")
    return '\n'.join(lines)


def _running_cells(run):
    """Table cells of a measured node run: steps/s, points/s, markers/s, step ms, CPU %."""
    return (f"{_fmt(run.get('steps_per_second_median'), digits=1)}, "
            f"{_fmt(run.get('steps_per_second_min'), digits=1)} | "
            f"{_fmt(run.get('points_per_second'), digits=1)} | "
            f"{_fmt(run.get('markers_per_second'), digits=1)} | "
            f"{_fmt(run.get('diagnostics_step_ms_median'))} | "
            f"{_fmt(run.get('cpu_percent'), digits=0)}")


def _rss_cell(run):
    """The resident memory of a node run: start, max, growth per minute."""
    return (f"{_fmt(run.get('rss_mb_start'), digits=0)}, {_fmt(run.get('rss_mb_max'), digits=0)}"
            f", {_fmt(run.get('rss_mb_per_minute'))}")


def cpu_model(cpuinfo='/proc/cpuinfo'):
    """The CPU's model name with its family and model numbers ('' where ``cpuinfo`` says none).

    The numbers tell CPU generations apart where the name does not: these machines report
    'AMD EPYC' for every generation, 1.8-2x apart on the same step.
    """
    fields = {}
    try:
        with open(cpuinfo) as f:
            for line in f:
                key, _, value = line.partition(':')
                key = key.strip()
                if not key:
                    break                       # the first processor's block ends
                fields.setdefault(key, value.strip())
    except OSError:
        return ''
    name = fields.get('model name', '')
    numbers = ', '.join(f'{label} {fields[key]}' for key, label in
                        (('cpu family', 'family'), ('model', 'model')) if key in fields)
    return f'{name} ({numbers})' if name and numbers else name


def _machine():
    model = cpu_model()
    import numba
    cores = os.cpu_count()
    usable = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else cores
    threads = numba.get_num_threads()
    try:
        layer = numba.threading_layer()      # known once a parallel kernel has run
    except ValueError:
        layer = numba.config.THREADING_LAYER
    wait = os.environ.get('OMP_WAIT_POLICY', '')
    model = model or platform.processor() or 'unknown CPU'
    summary = (f'{model}, {cores} cores ({usable} usable), Python {platform.python_version()}, '
               f'NumPy {np.__version__}, numba {numba.__version__} ({threads} threads, layer '
               f'{layer}{", OMP_WAIT_POLICY " + wait if wait else ""})')
    return {'cpu': model, 'cores': cores, 'usable_cores': usable,
            'python': platform.python_version(), 'numpy': np.__version__,
            'numba': numba.__version__, 'numba_threads': threads, 'threading_layer': layer,
            'omp_wait_policy': wait, 'summary': summary}


def _load():
    return [round(v, 2) for v in os.getloadavg()]


def _default_domain_id():
    value = os.environ.get('ROS_DOMAIN_ID', '')
    return int(value) if value.isdigit() else 10 + os.getpid() % 90


def node_parameter(text):
    """``NAME=VALUE`` -> ``(name, value)`` of the node's parameter table, checked."""
    name, sep, value = text.partition('=')
    if not (sep and name and value):
        raise ValueError(f"--node-set takes NAME=VALUE, got '{text}'")
    if name not in parameters.BY_NAME:
        raise ValueError(f"--node-set: unknown parameter '{name}'")
    kind = type(parameters.BY_NAME[name].default)
    if kind is bool:
        if value.lower() not in ('true', 'false'):
            raise ValueError(f"--node-set: {name} takes true or false, got '{value}'")
        value = value.lower() == 'true'
    elif kind in (int, float):
        value = kind(value)
    parameters.validate({name: value})
    return name, value


def parse_args(argv):
    """Command line of the benchmark."""
    ap = argparse.ArgumentParser(prog='python -m wethair_ros.tools.bench',
                                 description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='small scenes, few steps (CI)')
    ap.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    ap.add_argument('--scenes', help='comma list of scene names (default: all; '
                    f"full: {', '.join(SCENES)}; quick: {', '.join(QUICK_SCENES)})")
    ap.add_argument('--strands', type=int, help='one scalp scene of this many strands')
    ap.add_argument('--particles', type=int, help='particles per strand of that scene')
    ap.add_argument('--steps', type=int, help='timed steps per scene (default 300; quick 10)')
    ap.add_argument('--warmup', type=int, help='untimed steps before timing (60; quick 5)')
    ap.add_argument('--no-baselines', action='store_true', help='skip the baselines')
    ap.add_argument('--no-adaptive', action='store_true', help='skip adaptive vs uniform')
    ap.add_argument('--no-node', action='store_true', help='skip the node measurement')
    ap.add_argument('--node-only', action='store_true', help='only measure the node')
    ap.add_argument('--no-cold', action='store_true', help='skip the cold-cache node start '
                    '(always skipped with --quick)')
    ap.add_argument('--robot', action='store_true', help='what a robot sees (the node as '
                    'shipped beside its simulator, under load: bench_robot.py); in a full run '
                    'unless --no-robot')
    ap.add_argument('--no-robot', action='store_true', help='skip what a robot sees')
    ap.add_argument('--robot-only', action='store_true', help='only what a robot sees')
    ap.add_argument('--robot-seconds', type=float, help='each robot condition (20; quick 4)')
    ap.add_argument('--node-seconds', type=float, help='node measurement (default 30; quick 5)')
    ap.add_argument('--node-rerun', default='none', choices=('none', 'file'),
                    help="node's rerun.mode (file: a temporary .rrd)")
    ap.add_argument('--node-set', action='append', default=[], metavar='NAME=VALUE',
                    help='a node parameter for the node measurement (repeatable), e.g. '
                    'interactions=volume')
    ap.add_argument('--threads', type=int,
                    help="numba threads here and in the node (default: numba's, one per core)")
    ap.add_argument('--domain-id', type=int, default=_default_domain_id(),
                    help='ROS_DOMAIN_ID of the node measurement (default: $ROS_DOMAIN_ID, '
                    'else a private one)')
    args = ap.parse_args(argv)
    if args.robot_only:
        args.node_only = args.no_node = args.robot = True
    try:
        args.node_set = dict(node_parameter(text) for text in args.node_set)
    except ValueError as err:
        ap.error(str(err))
    if (args.strands is not None and args.strands < 1) or (
            args.particles is not None and args.particles < 3):
        ap.error('--strands must be >= 1 and --particles >= 3')
    return args


def pick_scenes(args):
    """``{name: (params, motion)}`` of the scenes to run."""
    if args.strands or args.particles:
        s = args.strands or 1000
        m = args.particles or 32
        return {f'scalp_{s}x{m}': (scalp(s, m), 'shake')}
    table = QUICK_SCENES if args.quick else SCENES
    if not args.scenes:
        return table
    everything = {**SCENES, **QUICK_SCENES}
    names = [n.strip() for n in args.scenes.split(',') if n.strip()]
    unknown = [n for n in names if n not in everything]
    if unknown:
        raise SystemExit(f"unknown scene(s) {', '.join(unknown)}; known: "
                         f"{', '.join(everything)}")
    return {n: everything[n] for n in names}


def run(args, command='python -m wethair_ros.tools.bench'):
    """Run what ``args`` asks for; return the report dict."""
    t_start = time.monotonic()
    settings = Settings(args.quick, args)
    if args.threads:
        import numba
        numba.set_num_threads(max(1, min(args.threads, numba.config.NUMBA_NUM_THREADS)))
    report = {'command': command, 'quick': bool(args.quick), 'load_start': _load(),
              'dt_s': DT, 'substeps': SUBSTEPS, 'scenes': []}
    with tempfile.TemporaryDirectory(prefix='wethair_bench_') as tmpdir:
        if not args.node_only:
            # Every kernel compiled (or loaded) first: one a scene first calls late (the water
            # exchange, a rebuild) would otherwise compile inside its timed steps, seconds on
            # a cold cache (a new clone), when its warm-up had run out of time before.
            _log('warming the numba cache')
            warm_numba_cache()
            scaled = {name for pair in SCALING for name in pair}
            kept = {}       # the scaling ratios' scenes, timed again side by side at the end
            for name, (params, motion) in pick_scenes(args).items():
                # The baselines are the pair path's physics: compared with that path only,
                # on the scenes of the head radius they were measured on.
                baselines_too = not args.no_baselines and name not in NO_BASELINES
                report['scenes'].append(run_scene(name, params, motion, settings, tmpdir,
                                                  baselines_too,
                                                  kept if name in scaled else None))
            report.update(scaling_ratios(report, kept, settings))
            kept.clear()
            if not args.no_adaptive:
                report['adaptive_vs_uniform'] = adaptive_vs_uniform(settings)
        if not args.no_node:
            report['node'] = measure_node(settings, args.domain_id, args.node_rerun,
                                          cold=not (args.quick or args.no_cold), tmpdir=tmpdir,
                                          threads=args.threads, overrides=args.node_set)
        if args.robot or not (args.quick or args.no_robot or args.no_node):
            _log('[robot] warming the numba cache')
            warm_numba_cache()
            report['robot'] = bench_robot.measure_robot(
                settings, args.domain_id, tmpdir, child_env(args.domain_id, tmpdir))
    report['load_end'] = _load()
    report['wall_s'] = time.monotonic() - t_start
    report['machine'] = _machine()
    report['targets'] = check_targets(report)
    return finite_or_none(report)


def finite_or_none(value):
    """``value`` with NumPy scalars made Python numbers and NaN/inf made None (JSON-safe)."""
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def main(argv=None):
    """Entry point; prints the report (JSON or Markdown) and returns the exit status 0."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    report = run(args, ' '.join(['python -m wethair_ros.tools.bench'] + argv))
    for t in report['targets']:
        _log(f"{t['result']}: {t['target']} (measured {_fmt(t['value'])})")
    if args.json:
        print(json.dumps(report, indent=1, allow_nan=False))
    else:
        print(markdown(report))
    return 0


if __name__ == '__main__':
    sys.exit(main())
