"""RerunLogger: what lands in the recording, read back with Rerun's own reader and CLI.

Synthetic HairOutputs are built here by hand (no simulator). Run this file as a script to write
the demo recording of the visual check: ``python test/test_rerun_log.py OUT.rrd``.
"""

import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from wethair_ros.rerun_log import (BAND_COLOURS, camera, COLOUR_LEVELS, RerunLogger,
                                   colour_runs, pick_strands, wetness_colours)
from wethair_ros.sim.output import HairOutput

REPO = Path(__file__).resolve().parents[1]
RERUN_CLI = str(Path(sys.executable).parent / 'rerun')
HEAD_RADIUS = 0.1
T0_NS = 1_700_000_000_000_000_000


# --- synthetic grooms -------------------------------------------------------------------------
def hanging_strands(n_strands=200, m=32, length=0.25, head_radius=HEAD_RADIUS, phase=0.0,
                    seed=0):
    """(S, m, 3) strands rooted on a cap of the head sphere, falling over it under gravity."""
    rng = np.random.default_rng(seed)
    k = np.arange(n_strands) + 0.5
    polar = np.arccos(1.0 - k / n_strands * (1.0 - np.cos(np.radians(100.0))))
    azimuth = np.pi * (1.0 + 5.0 ** 0.5) * k
    normal = np.stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth),
                       np.cos(polar)], axis=1)
    seg = length / (m - 1) * rng.uniform(0.85, 1.15, n_strands)
    x = np.empty((n_strands, m, 3))
    x[:, 0] = head_radius * normal
    direction = normal.copy()
    sway = 0.15 * np.array([np.sin(phase), np.cos(phase), 0.0])
    for j in range(1, m):
        direction = 0.5 * direction + 0.5 * (np.array([0.0, 0.0, -1.0]) + sway)
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        p = x[:, j - 1] + seg[:, None] * direction
        r = np.linalg.norm(p, axis=1, keepdims=True)
        outside = head_radius + 0.004
        x[:, j] = np.where(r < outside, p / r * outside, p)   # slide over the scalp
    return x


def bend_angles(strand):
    """Angle (rad) between the segments meeting at each interior vertex."""
    a = strand[1:-1] - strand[:-2]
    b = strand[2:] - strand[1:-1]
    cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def make_output(guides, saturation, refine_deg=20.0, per_corner=3):
    """HairOutput from guide strands; corners bent more than ``refine_deg`` are replaced on
    the curve by ``per_corner`` quadratic Bezier samples (the guide stays among the points)."""
    points, sat, strand_of, refined = [], [], [], []
    curve_index, curve_offset, curve_count = [], [], []

    def add(p, sj, s, is_refined):
        points.append(p)
        sat.append(sj)
        strand_of.append(s)
        refined.append(is_refined)

    for s, (xs, ss) in enumerate(zip(guides, saturation)):
        corners = set((np.flatnonzero(bend_angles(xs) > np.radians(refine_deg)) + 1).tolist())
        curve_offset.append(len(curve_index))
        for j, (p, sj) in enumerate(zip(xs, ss)):
            if j in corners:
                a, c = 0.5 * (xs[j - 1] + p), 0.5 * (p + xs[j + 1])
                for u in (np.arange(per_corner) + 1.0) / (per_corner + 1.0):
                    curve_index.append(len(points))
                    add((1 - u) ** 2 * a + 2 * u * (1 - u) * p + u ** 2 * c, sj, s, 1)
            else:
                curve_index.append(len(points))
            add(p, sj, s, 0)
        curve_count.append(len(curve_index) - curve_offset[-1])
    points = np.array(points)
    return HairOutput(positions=points, velocity=np.zeros_like(points),
                      saturation=np.array(sat), density=np.zeros(len(points)),
                      strand=np.array(strand_of, dtype=np.uint32),
                      refined=np.array(refined, dtype=np.uint8),
                      curve_index=np.array(curve_index, dtype=np.int32),
                      curve_offset=np.array(curve_offset, dtype=np.int32),
                      curve_count=np.array(curve_count, dtype=np.int32))


def wet_groom(n_strands=200, m=32, phase=0.0, wetness=1.0, seed=0):
    """Hanging strands, saturation rising toward the tips, wetter at the back of the head."""
    guides = hanging_strands(n_strands, m, phase=phase, seed=seed)
    arc = np.linspace(0.0, 1.0, m)
    back = 0.6 + 0.4 * np.clip(-guides[:, :1, 0] / HEAD_RADIUS, 0.0, 1.0)
    saturation = np.clip(wetness * back * arc ** 0.9, 0.0, 1.0)
    return make_output(guides, saturation)


def frame_args(step, output, head_z=0.0):
    """The arguments of one ``log_frame`` call at 60 Hz."""
    stats = {'stage_ms': {'density': 0.4, 'dftl': 1.5 + 0.01 * step}, 'step_ms': 2.5,
             'drips': step // 10}
    return (step, step / 60.0, T0_NS + step * 16_666_667, [0.0, 0.0, head_z],
            [0.0, 0.0, 0.0, 1.0], output, stats)


# --- reading recordings back ------------------------------------------------------------------
def read_recording(path):
    """entity path -> {'static': [record batches], 'temporal': [record batches]}."""
    import rerun.chunk
    reader = rerun.chunk.RrdReader(str(path))
    entities = {}
    for chunk in reader.stream():
        kind = 'static' if chunk.is_static else 'temporal'
        entry = entities.setdefault(chunk.entity_path, {'static': [], 'temporal': []})
        entry[kind].append(chunk.to_record_batch())
    return entities


def column(batches, name):
    """Rows of column ``name`` over all batches, ordered by the step timeline if present."""
    import pyarrow as pa
    table = pa.Table.from_batches(batches) if len({b.schema for b in batches}) == 1 else \
        pa.concat_tables([pa.Table.from_batches([b]) for b in batches], promote_options='default')
    if 'step' in table.column_names:
        table = table.sort_by('step')
    return table.column(name).combine_chunks()


def scalars(batches):
    """The Scalars of a series entity, one per logged row."""
    return column(batches, 'Scalars:scalars').flatten().to_numpy(zero_copy_only=False)


def list_lengths(col):
    return col.value_lengths().to_numpy(zero_copy_only=False)


def vectors(col, width=3):
    """All vectors of a list<fixed_size_list> column, flattened over rows."""
    return col.flatten().flatten().to_numpy(zero_copy_only=False).reshape(-1, width)


def glue_strips(strips):
    """The vertices of logged line strips, a strip that starts where the previous one ended
    (a colour change inside a strand) continuing it without repeating the shared vertex."""
    lengths = strips.values.value_lengths().to_numpy(zero_copy_only=False)
    flat = vectors(strips.values)
    pieces, start = [], 0
    for n in lengths:
        strip = flat[start:start + n]
        start += n
        continues = bool(pieces) and np.array_equal(pieces[-1][-1], strip[0])
        pieces.append(strip[1:] if continues else strip)
    return np.concatenate(pieces)


def rerun_verify(path):
    return subprocess.run([RERUN_CLI, 'rrd', 'verify', str(path)], capture_output=True,
                          text=True, timeout=60)


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def wait_for_port(port, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(('127.0.0.1', port), timeout=0.5):
                return True
        except OSError:
            time.sleep(0.1)
    return False


class Errors(list):
    """A ``log_error`` callback that remembers what it was told."""

    def __call__(self, message):
        self.append(message)


@pytest.fixture(scope='module')
def groom():
    return wet_groom(200, 32)


@pytest.fixture(scope='module')
def recording(tmp_path_factory, groom):
    """10 calls at decimation 3, all strands, closed: (path, outputs logged, errors,
    ``wants_render`` before each call)."""
    path = tmp_path_factory.mktemp('rec') / 'hair.rrd'
    errors = Errors()
    logger = RerunLogger('file', path=str(path), decimation=3, max_strands=1000,
                         hair_radius=0.001, log_error=errors)
    logger.log_head_shape([0.1, 0.12, 0.1])
    logged, wanted = [], []
    for step in range(10):
        wanted.append(logger.wants_render)
        logged.append(logger.log_frame(*frame_args(step, groom, head_z=0.001 * step)))
    logger.close()
    assert not logger.wants_render                   # closed: nothing more is logged
    return path, logged, errors, wanted


# --- pure helpers -----------------------------------------------------------------------------
def test_pick_strands_is_even_and_bounded():
    assert np.array_equal(pick_strands(5, 300), np.arange(5))
    assert pick_strands(5, 0).size == 0
    picked = pick_strands(1000, 300)
    assert picked.size == 300 and picked[0] == 0 and picked[-1] == 999
    gaps = np.diff(picked)
    assert gaps.min() >= 3 and gaps.max() <= 4          # 999 / 299 = 3.34


def test_colour_runs_redraw_each_strand_exactly_with_per_vertex_bands():
    rng = np.random.default_rng(3)
    counts = np.array([5, 1, 0, 12, 2, 30])
    saturation = np.concatenate([np.sort(rng.random(c)) for c in counts])
    order, offsets, band = colour_runs(saturation, counts)
    vertex_band = np.minimum((saturation * COLOUR_LEVELS).astype(int), COLOUR_LEVELS - 1)
    strips = [order[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
    assert all(len(s) >= 2 for s in strips)
    # Each segment is coloured by the band of its first vertex.
    for s, b in zip(strips, band):
        assert np.all(vertex_band[s[:-1]] == b)
    # Gluing the strips of a strand back together (each starts on the vertex where the one
    # before it ended) gives the strand back.
    starts = np.cumsum(counts) - counts
    rebuilt = {}
    for strip in strips:
        strand = int(np.searchsorted(starts, strip[0], side='right') - 1)
        have = rebuilt.setdefault(strand, [])
        if have:
            assert have[-1] == strip[0]
        have.extend(strip[1:] if have else strip)
    for strand, c in enumerate(counts):
        if c >= 2:
            assert rebuilt[strand] == list(range(starts[strand], starts[strand] + c))
        else:
            assert strand not in rebuilt
    # One strip per strand plus one per band change that has a segment after it.
    changes = sum(int(np.count_nonzero(np.diff(vertex_band[a:a + c][:-1]))) for a, c in
                  zip(starts, counts) if c >= 2)
    assert len(strips) == np.count_nonzero(counts >= 2) + changes


def test_colour_map_goes_from_pale_dry_to_dark_blue_wet():
    dry, wet = wetness_colours([0.0, 1.0])
    assert dry.min() > 200 and wet[2] > 3 * wet[0]      # pale when dry, blue when wet
    # Wet hair looks darker: every band darker than the one before (Rec. 709 luma) ...
    luma = BAND_COLOURS.astype(float) @ [0.2126, 0.7152, 0.0722]
    assert np.all(np.diff(luma) < 0)
    # ... and from a third of saturation on, blue dominates.
    wet_bands = BAND_COLOURS[COLOUR_LEVELS // 3:].astype(int)
    assert np.all(wet_bands[:, 2] > wet_bands[:, 0] + 50)


# --- file recordings --------------------------------------------------------------------------
def test_recording_verifies_and_has_the_entities(recording):
    path, logged, errors, _ = recording
    assert errors == []
    result = rerun_verify(path)
    assert result.returncode == 0, result.stdout + result.stderr
    entities = read_recording(path)
    expected = {'/world', '/world/head', '/world/head/shape', '/world/hair/strands',
                '/world/hair/guides', '/world/hair/refined', '/stats/step_ms/density',
                '/stats/step_ms/dftl', '/stats/step_ms/total', '/stats/particles/total',
                '/stats/particles/refined', '/stats/saturation/mean', '/stats/drips'}
    assert expected <= set(entities)
    # REP-103 on the world root, static.
    world = entities['/world']['static']
    assert world and 'ViewCoordinates:xyz' in world[0].schema.names
    import rerun as rr
    xyz = vectors(column(world, 'ViewCoordinates:xyz'))
    z_up = rr.components.ViewCoordinates.RIGHT_HAND_Z_UP.coordinates    # Right, Forward, Up
    assert xyz.tolist() == [[d.value for d in z_up]]
    shape = entities['/world/head/shape']['static']
    half = vectors(column(shape, 'Ellipsoids3D:half_sizes'))
    assert np.allclose(half, [[0.1, 0.12, 0.1]])
    strands = entities['/world/hair/strands']['temporal']
    assert {'LineStrips3D:strips', 'LineStrips3D:colors', 'LineStrips3D:radii'} <= set(
        strands[0].schema.names)
    for entity in ('/world/hair/guides', '/world/hair/refined'):
        assert 'Points3D:positions' in entities[entity]['temporal'][0].schema.names
    assert 'Scalars:scalars' in entities['/stats/drips']['temporal'][0].schema.names
    assert 'SeriesLines:names' in entities['/stats/drips']['static'][0].schema.names
    # A default blueprint travels in the file.
    import rerun.chunk
    assert len(rerun.chunk.RrdReader(str(path)).blueprints()) == 1


def test_decimation_logs_every_third_call_on_all_timelines(recording):
    path, logged, _, wanted = recording
    assert logged == [True, False, False, True, False, False, True, False, False, True]
    assert wanted == logged          # the node builds render strands for these calls only
    batches = read_recording(path)['/world/hair/guides']['temporal']
    steps = column(batches, 'step').to_numpy()
    assert steps.tolist() == [0, 3, 6, 9]
    sim = column(batches, 'sim_time').cast('int64').to_numpy()
    assert np.allclose(sim, steps / 60.0 * 1e9, atol=1.0)
    ros = column(batches, 'ros_time').cast('int64').to_numpy()
    assert ros.tolist() == [T0_NS + s * 16_666_667 for s in (0, 3, 6, 9)]


def test_logged_points_are_the_guides_and_refined_particles(recording, groom):
    path, _, _, _ = recording
    entities = read_recording(path)
    guides = column(entities['/world/hair/guides']['temporal'], 'Points3D:positions')
    refined = column(entities['/world/hair/refined']['temporal'], 'Points3D:positions')
    n_refined = groom.refined_count
    assert n_refined > 50     # the synthetic groom bends where it leaves the scalp
    assert list_lengths(guides).tolist() == [groom.count - n_refined] * 4
    assert list_lengths(refined).tolist() == [n_refined] * 4
    first = vectors(guides)[:groom.count - n_refined]
    assert np.allclose(first, groom.positions[groom.refined == 0], atol=1e-6)


def test_strands_follow_the_curves_coloured_along_their_length(recording, groom):
    path, _, _, _ = recording
    batches = read_recording(path)['/world/hair/strands']['temporal']
    strips = column(batches, 'LineStrips3D:strips')[0]           # first logged frame
    colours = column(batches, 'LineStrips3D:colors')[0].values.to_numpy(zero_copy_only=False)
    lengths = strips.values.value_lengths().to_numpy(zero_copy_only=False)
    assert colours.size == lengths.size                          # one colour per strip
    # Glued back together, the strips are exactly the strand curves, in order.
    assert np.array_equal(glue_strips(strips), groom.positions[groom.curve_index]
                          .astype(np.float32))
    # Wetness visible along a strand: the root run is dry-coloured, the tip run wet-coloured.
    rgba = colours.astype(np.uint32)
    red, blue = rgba >> 24, (rgba >> 8) & 0xFF
    assert red[0] > 200                       # first strand, at the root: pale
    assert blue[-1] > red[-1]                 # last strand, at the tip: blue
    assert lengths.size > 3 * groom.curve_count.size   # several colours per strand


def test_head_transform_and_stats_series(recording, groom):
    path, _, _, _ = recording
    entities = read_recording(path)
    head = entities['/world/head']['temporal']
    translation = vectors(column(head, 'Transform3D:translation'))
    assert np.allclose(translation, [[0, 0, 0.001 * s] for s in (0, 3, 6, 9)], atol=1e-7)
    quaternion = vectors(column(head, 'Transform3D:quaternion'), 4)
    assert np.allclose(quaternion, [[0, 0, 0, 1]] * 4)
    total = scalars(entities['/stats/particles/total']['temporal'])
    assert total.tolist() == [groom.count] * 4
    drips = scalars(entities['/stats/drips']['temporal'])
    assert drips.tolist() == [0, 0, 0, 0]
    dftl = scalars(entities['/stats/step_ms/dftl']['temporal'])
    assert np.allclose(dftl, [1.5, 1.53, 1.56, 1.59])
    mean = scalars(entities['/stats/saturation/mean']['temporal'])
    assert np.allclose(mean, groom.saturation[groom.refined == 0].mean())


def test_max_strands_logs_only_the_picked_strands(tmp_path, groom):
    path = tmp_path / 'few.rrd'
    logger = RerunLogger('file', path=str(path), decimation=1, max_strands=20)
    assert logger.log_frame(*frame_args(0, groom))
    logger.close()
    picked = pick_strands(groom.curve_count.size, 20)
    on_picked = np.isin(groom.strand, picked)
    entities = read_recording(path)
    guides = column(entities['/world/hair/guides']['temporal'], 'Points3D:positions')
    refined = column(entities['/world/hair/refined']['temporal'], 'Points3D:positions')
    assert list_lengths(guides).tolist() == [np.count_nonzero(on_picked & (groom.refined == 0))]
    assert list_lengths(refined).tolist() == [np.count_nonzero(on_picked & (groom.refined == 1))]
    strips = column(entities['/world/hair/strands']['temporal'], 'LineStrips3D:strips')[0]
    wanted = np.concatenate([groom.curve_index[o:o + c] for o, c in
                             zip(groom.curve_offset[picked], groom.curve_count[picked])])
    assert np.array_equal(glue_strips(strips), groom.positions[wanted].astype(np.float32))
    # The full-groom counts still go to the statistics.
    total = scalars(entities['/stats/particles/total']['temporal'])
    assert total.tolist() == [groom.count]


def test_a_file_written_aside_takes_its_place_only_when_committed(tmp_path, groom):
    """A start that fails leaves the recording at ``path`` as it was; one that runs replaces it."""
    path = tmp_path / 'wethair.rrd'
    path.write_bytes(b'an earlier recording')
    failed = RerunLogger('file', path=str(path), decimation=1, aside=True)
    assert failed.log_frame(*frame_args(0, groom))
    failed.close(discard=True)
    assert path.read_bytes() == b'an earlier recording'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['wethair.rrd']    # no .part left
    running = RerunLogger('file', path=str(path), decimation=1, aside=True)
    assert path.read_bytes() == b'an earlier recording'
    running.commit()                            # the node runs: the recording takes the path
    assert running.log_frame(*frame_args(1, groom))
    running.close()
    assert rerun_verify(path).returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ['wethair.rrd']


def test_the_camera_frames_the_groom_box_not_just_the_head():
    """A 2 m groom beside a 0.1 m head: the camera looks at the box's centre from far enough."""
    lo, hi = np.array([-0.1, -0.1, -0.1]), np.array([1.9, 0.3, 0.4])
    eye, target = camera(0.1, bounds=(lo, hi))
    np.testing.assert_allclose(target, 0.5 * (lo + hi))
    half_diagonal = 0.5 * np.linalg.norm(hi - lo)
    assert np.linalg.norm(eye - target) >= 2.0 * half_diagonal      # the box fits the view
    assert np.all(np.abs(eye - target) > 0.1 * half_diagonal)       # an oblique view
    head_eye, head_target = camera(0.1)
    assert np.linalg.norm(head_eye - head_target) < 0.6               # without a box: the head


@pytest.mark.parametrize('bad_path', ['/proc/forbidden/x.rrd', 'DIRECTORY'])
def test_unwritable_path_reports_once_and_goes_quiet(tmp_path, groom, bad_path):
    path = str(tmp_path) if bad_path == 'DIRECTORY' else bad_path
    errors = Errors()
    logger = RerunLogger('file', path=path, decimation=1, log_error=errors)
    assert not logger.active
    logger.log_head_shape([0.1, 0.1, 0.1])
    assert not logger.log_frame(*frame_args(0, groom))
    logger.close()
    logger.close()
    assert len(errors) == 1 and 'file' in errors[0] and 'off' in errors[0]


def test_failure_while_logging_reports_once_and_keeps_the_file_valid(tmp_path, groom):
    path = tmp_path / 'broken.rrd'
    errors = Errors()
    logger = RerunLogger('file', path=str(path), decimation=1, log_error=errors)
    assert logger.log_frame(*frame_args(0, groom))
    broken = HairOutput(**{**groom.__dict__, 'curve_index': groom.curve_index + 10**6})
    assert not logger.log_frame(*frame_args(1, broken))
    assert not logger.log_frame(*frame_args(2, groom))
    logger.close()
    assert len(errors) == 1 and not logger.active
    assert rerun_verify(path).returncode == 0
    steps = column(read_recording(path)['/world/hair/guides']['temporal'], 'step')
    assert steps.to_numpy().tolist() == [0]


def test_empty_selection_and_empty_output_are_fine(tmp_path, groom):
    path = tmp_path / 'empty.rrd'
    errors = Errors()
    logger = RerunLogger('file', path=str(path), decimation=1, max_strands=0, log_error=errors)
    empty = HairOutput(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0),
                       np.zeros(0, np.uint32), np.zeros(0, np.uint8), np.zeros(0, np.int32),
                       np.zeros(0, np.int32), np.zeros(0, np.int32))
    assert logger.log_frame(*frame_args(0, groom))
    assert logger.log_frame(*frame_args(1, empty))
    logger.close()
    assert errors == []
    guides = column(read_recording(path)['/world/hair/guides']['temporal'], 'Points3D:positions')
    assert list_lengths(guides).tolist() == [0, 0]


# --- processes: mode none, exit paths ---------------------------------------------------------
def run_script(code, cwd, timeout=60, interrupt_after=None):
    env = {**os.environ, 'PYTHONPATH': f'{REPO}{os.pathsep}{Path(__file__).parent}'}
    proc = subprocess.Popen([sys.executable, '-c', textwrap.dedent(code)], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if interrupt_after is not None:
        for line in proc.stdout:
            if line.strip() == interrupt_after:
                proc.send_signal(signal.SIGINT)
                break
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def test_mode_none_builds_nothing_and_writes_nothing(tmp_path):
    code = """
        import sys
        from test_rerun_log import wet_groom, frame_args
        from wethair_ros.rerun_log import RerunLogger
        groom = wet_groom(20, 8)
        logger = RerunLogger('none', path='should_not_exist.rrd', decimation=1)
        logger.log_head_shape([0.1, 0.1, 0.1])
        logged = [logger.log_frame(*frame_args(s, groom)) for s in range(5)]
        logger.close()
        print(logged, logger.active, 'rerun' in sys.modules)
    """
    rc, out, err = run_script(code, tmp_path)
    assert rc == 0, err
    assert out.split('\n')[0] == '[False, False, False, False, False] False False'
    assert list(tmp_path.iterdir()) == []


def test_exit_without_close_still_leaves_a_valid_file(tmp_path):
    code = """
        from test_rerun_log import wet_groom, frame_args
        from wethair_ros.rerun_log import RerunLogger
        groom = wet_groom(50, 16)
        logger = RerunLogger('file', path='exit.rrd', decimation=1)
        for s in range(20):
            logger.log_frame(*frame_args(s, groom))
    """
    rc, _, err = run_script(code, tmp_path)
    assert rc == 0, err
    assert rerun_verify(tmp_path / 'exit.rrd').returncode == 0
    steps = column(read_recording(tmp_path / 'exit.rrd')['/world/hair/guides']['temporal'],
                   'step')
    assert steps.to_numpy().tolist() == list(range(20))


def test_close_from_a_signal_handler_mid_run_leaves_a_valid_file(tmp_path):
    code = """
        import signal, sys
        from test_rerun_log import wet_groom, frame_args
        from wethair_ros.rerun_log import RerunLogger
        groom = wet_groom(50, 16)
        logger = RerunLogger('file', path='signal.rrd', decimation=1)
        def stop(signum, frame):
            logger.close()
            logger.close()
            sys.exit(0)
        signal.signal(signal.SIGINT, stop)
        step = 0
        while True:
            logger.log_frame(*frame_args(step, groom))
            step += 1
            if step == 30:
                print('running', flush=True)
    """
    rc, _, err = run_script(code, tmp_path, interrupt_after='running')
    assert rc == 0, err
    assert rerun_verify(tmp_path / 'signal.rrd').returncode == 0
    steps = column(read_recording(tmp_path / 'signal.rrd')['/world/hair/guides']['temporal'],
                   'step').to_numpy()
    assert steps.size >= 30 and np.array_equal(steps, np.arange(steps.size))


# --- network sinks ----------------------------------------------------------------------------
@pytest.fixture
def receiver(tmp_path):
    """A headless Rerun server on a free loopback port saving what it receives."""
    port = free_port()
    out = tmp_path / 'received.rrd'
    # Its own session, SIGINT at its default: the `rerun` wrapper runs the viewer binary as a
    # child, and a SIGINT ignored by the test process (inherited through exec) would leave
    # both running, the binary orphaned after a kill of the wrapper.
    proc = subprocess.Popen([RERUN_CLI, '--port', str(port), '--bind', '127.0.0.1',
                             '--save', str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert wait_for_port(port), 'rerun --save did not start listening'
        yield port, out, proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)     # the viewer binary too, if still there
        except ProcessLookupError:
            pass
        proc.wait()


def received_steps(out, proc):
    """Steps the receiver got, after interrupting it (so its file has no footer: fine)."""
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    proc.wait(10)
    with warnings.catch_warnings():
        warnings.filterwarnings('ignore', message='RRD file has no footer')
        batches = read_recording(out)['/world/hair/guides']['temporal']
    return column(batches, 'step').to_numpy().tolist()


@pytest.mark.parametrize('mode', ['connect', 'spawn'])
def test_streams_to_a_listening_viewer(receiver, groom, mode):
    port, out, proc = receiver
    errors = Errors()
    logger = RerunLogger(mode, url=f'rerun+http://127.0.0.1:{port}/proxy', port=port,
                         decimation=2, log_error=errors)
    assert logger.active, errors
    for step in range(6):
        logger.log_frame(*frame_args(step, groom))
    logger.close()
    assert errors == []
    assert received_steps(out, proc) == [0, 2, 4]


@pytest.mark.slow
def test_spawn_without_a_display_reports_once(groom, monkeypatch):
    # The viewer cannot open a window, so it never listens; Rerun waits ~10 s for it.
    for name in ('DISPLAY', 'WAYLAND_DISPLAY', 'WAYLAND_SOCKET'):
        monkeypatch.delenv(name, raising=False)
    errors = Errors()
    logger = RerunLogger('spawn', port=free_port(), log_error=errors)
    assert not logger.active and not logger.log_frame(*frame_args(0, groom))
    logger.close()
    assert len(errors) == 1 and 'did not listen' in errors[0]


def test_connect_to_nothing_reports_once(groom):
    errors = Errors()
    logger = RerunLogger('connect', url=f'rerun+http://127.0.0.1:{free_port()}/proxy',
                         log_error=errors)
    assert not logger.active and not logger.log_frame(*frame_args(0, groom))
    logger.close()
    assert len(errors) == 1 and 'no Rerun viewer listening' in errors[0]


def listening_addresses(port):
    """Local addresses (hex, as in /proc/net/tcp) listening on ``port``."""
    found = []
    for table in ('/proc/net/tcp', '/proc/net/tcp6'):
        if not os.path.exists(table):
            continue
        with open(table) as f:
            for line in f.readlines()[1:]:
                fields = line.split()
                address, hex_port = fields[1].split(':')
                if int(hex_port, 16) == port and fields[3] == '0A':
                    found.append(address)
    return found


def test_serve_listens_on_loopback_only(groom):
    port = free_port()
    errors = Errors()
    logger = RerunLogger('serve', port=port, log_error=errors)
    try:
        assert logger.active, errors
        assert logger.target == f'rerun+http://127.0.0.1:{port}/proxy'
        assert wait_for_port(port, 5.0)
        assert listening_addresses(port) == ['0100007F']      # 127.0.0.1, nothing else
        assert logger.log_frame(*frame_args(0, groom))
    finally:
        logger.close()
    assert errors == []


def test_serve_on_a_busy_port_reports_once(groom):
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        errors = Errors()
        logger = RerunLogger('serve', port=busy.getsockname()[1], log_error=errors)
        assert not logger.active and not logger.log_frame(*frame_args(0, groom))
        logger.close()
    assert len(errors) == 1 and 'cannot listen' in errors[0]


# --- recordings made by the node ------------------------------------------------------------
NODE_DOMAIN = 93
NODE_PARAMS = {'groom.strands': 80, 'groom.particles_per_strand': 16, 'rate_hz': 30.0,
               'wetness.initial': 1.0, 'adaptive.enabled': True, 'markers.decimation': 0,
               'points.decimation': 1, 'rerun.mode': 'file', 'rerun.decimation': 2,
               'rerun.max_strands': 1000}


def shaking_pose(t):
    """A 2 Hz, 40 degree shake: wet strands bend and get refined particles."""
    from geometry_msgs.msg import PoseStamped
    from wethair_ros.sim.transforms import quat_from_axis_angle
    msg = PoseStamped()
    msg.header.frame_id = 'world'
    q = quat_from_axis_angle([0.0, 0.0, 1.0], np.radians(40.0) * np.sin(2 * np.pi * 2.0 * t))
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = map(float, q)
    return msg


def run_node(params, clouds_wanted=30, timeout=60.0, sig=signal.SIGINT):
    """Start the node, shake its head, collect ``hair/points`` until ``clouds_wanted``
    arrived, then stop it with ``sig``: (exit code, node output, guide xyz bytes -> count of
    each cloud received)."""
    from ros_helpers import NodeProcess, Probe
    from sensor_msgs.msg import PointCloud2
    from rclpy.qos import qos_profile_sensor_data
    from wethair_ros.messages import decode_point_cloud
    proc = NodeProcess(NODE_DOMAIN, params)
    probe = None
    clouds = {}
    try:
        proc.wait_ready(timeout)
        probe = Probe(NODE_DOMAIN, 'rerun_probe')

        def on_cloud(msg):
            points = decode_point_cloud(msg)
            guides = points[points['refined'] == 0]
            xyz = np.stack([guides['x'], guides['y'], guides['z']], axis=1)
            clouds[np.ascontiguousarray(xyz, dtype=np.float32).tobytes()] = (
                msg.width, int(np.count_nonzero(points['refined'])))

        probe.node.create_subscription(PointCloud2, 'hair/points', on_cloud, 50)
        poses = probe.node.create_publisher(type(shaking_pose(0.0)), 'head_pose',
                                            qos_profile_sensor_data)
        t0 = time.monotonic()
        deadline = t0 + timeout
        while len(clouds) < clouds_wanted and time.monotonic() < deadline:
            poses.publish(shaking_pose(time.monotonic() - t0))
            probe.spin_for(0.02)
    finally:
        if probe is not None:
            probe.close()
        code = proc.stop(sig)
    return code, proc.output(), clouds


@pytest.fixture(scope='module')
def node_recording(tmp_path_factory):
    """A wet, shaking node recording at rerun.decimation 2, stopped by SIGINT."""
    path = tmp_path_factory.mktemp('node') / 'node.rrd'
    code, output, clouds = run_node({**NODE_PARAMS, 'rerun.path': str(path)})
    return path, code, output, clouds


def test_the_node_recording_verifies_after_sigint(node_recording):
    path, code, output, _ = node_recording
    assert code == 0, output
    assert 'Rerun: file' in output and 'Rerun logging is off' not in output
    result = rerun_verify(path)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_node_recording_has_the_entities_and_every_second_step(node_recording):
    path, _, output, _ = node_recording
    entities = read_recording(path)
    archetypes = {'/world': ('static', 'ViewCoordinates:xyz'),
                  '/world/head': ('temporal', 'Transform3D:quaternion'),
                  '/world/head/shape': ('static', 'Ellipsoids3D:half_sizes'),
                  '/world/hair/strands': ('temporal', 'LineStrips3D:strips'),
                  '/world/hair/guides': ('temporal', 'Points3D:positions'),
                  '/world/hair/refined': ('temporal', 'Points3D:positions'),
                  '/stats/particles/total': ('temporal', 'Scalars:scalars'),
                  '/stats/particles/refined': ('temporal', 'Scalars:scalars'),
                  '/stats/saturation/mean': ('temporal', 'Scalars:scalars'),
                  '/stats/drips': ('temporal', 'Scalars:scalars')}
    for stage in ('cohesion', 'saturation', 'dftl', 'neighbours', 'density', 'adaptive',
                  'total'):
        archetypes[f'/stats/step_ms/{stage}'] = ('temporal', 'Scalars:scalars')
    archetypes['/legend'] = ('static', 'TextDocument:text')
    for entity, (kind, field) in archetypes.items():
        assert entity in entities, entity
        assert field in entities[entity][kind][0].schema.names, entity
    # The simulator's own particle counts are not logged a second time beside them.
    assert not {'/stats/particles', '/stats/refined', '/stats/guides'} & set(entities)
    steps = column(entities['/world/hair/guides']['temporal'], 'step').to_numpy()
    # The first step is logged, then every rerun.decimation-th, up to the last before SIGINT.
    summary = [line for line in output.splitlines() if ' steps, ' in line][-1]
    last_step = int(summary.split(' steps, ')[0].split()[-1])
    assert steps.tolist() == list(range(1, last_step + 1, 2))
    assert steps.size >= 15
    for timeline in ('sim_time', 'ros_time'):
        assert np.all(np.diff(column(entities['/world/hair/guides']['temporal'], timeline)
                              .cast('int64').to_numpy()) > 0)


def test_the_node_logs_the_points_it_publishes(node_recording):
    path, _, _, clouds = node_recording
    entities = read_recording(path)
    guides = column(entities['/world/hair/guides']['temporal'], 'Points3D:positions')
    refined = column(entities['/world/hair/refined']['temporal'], 'Points3D:positions')
    total = scalars(entities['/stats/particles/total']['temporal'])
    n_guides, n_refined = list_lengths(guides), list_lengths(refined)
    assert np.all(n_guides == NODE_PARAMS['groom.strands'] * NODE_PARAMS[
        'groom.particles_per_strand'])
    assert np.array_equal(n_guides + n_refined, total)
    # Each logged frame is identified among the published clouds by its guide positions (the
    # same float32 numbers); guides + refined logged = the width of that cloud.
    matched = []
    offsets = np.cumsum(n_guides) - n_guides
    xyz = vectors(guides).astype(np.float32)
    for frame, (start, count) in enumerate(zip(offsets, n_guides)):
        published = clouds.get(np.ascontiguousarray(xyz[start:start + count]).tobytes())
        if published is not None:
            matched.append((frame, published))
    assert len(matched) >= 10, f'{len(matched)} of {len(offsets)} logged frames published'
    for frame, (width, refined_count) in matched:
        assert (n_guides[frame] + n_refined[frame], n_refined[frame]) == (width, refined_count)
    assert max(n_refined[f] for f, _ in matched) > 0     # the wet shake refines


def test_an_unwritable_rerun_path_does_not_stop_the_node(tmp_path):
    bad = str(tmp_path / 'no_such_dir' / 'x.rrd')
    code, output, clouds = run_node({**NODE_PARAMS, 'rerun.path': bad}, clouds_wanted=10)
    assert code == 0, output
    errors = [line for line in output.splitlines() if 'Rerun logging is off' in line]
    assert len(errors) == 1 and bad in errors[0]
    assert len(clouds) >= 10                              # publishing went on
    assert not (tmp_path / 'no_such_dir').exists()


# --- long runs --------------------------------------------------------------------------------
def rss_mb():
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith('VmRSS'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


@pytest.mark.slow
def test_file_mode_streams_to_disk_without_growing_memory(tmp_path):
    groom = wet_groom(1000, 32)
    base = groom.positions.copy()
    path = tmp_path / 'long.rrd'
    logger = RerunLogger('file', path=str(path), decimation=1, max_strands=300)
    rss, size = [], []
    for step in range(3000):
        groom.positions[:] = base + 1e-3 * np.sin(step / 20.0)
        logger.log_frame(*frame_args(step, groom))
        if step % 1000 == 999:
            # Faster than real time the writer lags behind (bounded by Rerun's bytes in
            # flight); flushing measures what stays in memory, not what is queued.
            logger.flush()
            rss.append(rss_mb())
            size.append(path.stat().st_size / 1e6)
    logger.close()
    assert size[-1] - size[0] > 500.0          # 2000 frames (~0.55 GB) went to disk ...
    assert rss[-1] - rss[0] < 40.0             # ... not into memory


# --- the demo recording of the visual check ---------------------------------------------------
def write_demo(path, seconds=3.0):
    """A wet groom swaying on a still head for ``seconds`` at 60 Hz (decimation 3)."""
    logger = RerunLogger('file', path=path, decimation=3, max_strands=300)
    logger.log_head_shape([HEAD_RADIUS, HEAD_RADIUS, HEAD_RADIUS])
    for step in range(int(seconds * 60)):
        if step % 3 == 0:
            groom = wet_groom(200, 32, phase=0.5 * np.sin(step / 30.0),
                              wetness=min(1.0, 0.4 + step / 120.0))
        logger.log_frame(*frame_args(step, groom))
    logger.close()


if __name__ == '__main__':
    write_demo(sys.argv[1] if len(sys.argv) > 1 else 'rerun_synthetic.rrd')
