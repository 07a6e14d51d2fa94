"""Log the hair simulation to Rerun: head, strands coloured by wetness, particles, statistics.

ROS-free. One ``RerunLogger`` owns one private ``rr.RecordingStream`` (never the global one) and
one sink, chosen by ``mode``:

* ``file``    write ``path`` (``rerun path`` opens it, laid out by the default blueprint),
* ``spawn``   start a local viewer (or use one already listening on ``port``) and stream to it,
* ``connect`` stream to a viewer already running at ``url``,
* ``serve``   run a gRPC server on ``bind:port`` that viewers connect to
  (``rerun rerun+http://HOST:PORT/proxy``),
* ``none``    nothing: Rerun is not even imported, every call returns at once.

A sink that cannot be opened (path not writable, no viewer listening, port busy) is reported
once through ``log_error`` and the logger turns into the ``none`` logger, so the simulation
keeps running. Any later failure inside Rerun does the same.

Entities (REP-103: metres, right-handed, Z up, declared by ``ViewCoordinates`` on ``world``)::

    legend                    TextDocument, what the colours mean (static)
    world                     ViewCoordinates RIGHT_HAND_Z_UP (static)
    world/head                Transform3D from the head pose, TransformAxes3D (static)
    world/head/shape          Ellipsoids3D, the collision ellipsoid (static)
    world/hair/strands        LineStrips3D, the strand curves coloured by saturation
    world/hair/guides         Points3D, guide particles (yellow)
    world/hair/refined        Points3D, refined Bezier particles (red)
    world/hair/render_strands LineStrips3D, the render strands of the drawn guides (thin,
                              coloured by saturation like the strands)
    stats/step_ms/<stage>     Scalars, wall time of each simulation stage
    stats/particles/total     Scalars, guides + refined particles
    stats/particles/refined   Scalars, refined particles
    stats/saturation/mean     Scalars, mean guide saturation
    stats/drips               Scalars, as given by the caller
    stats/<other>             Scalars, any other number in the ``stats`` dict (not the
                              particle counts, which come from the output)

Timelines: ``step`` (sequence), ``sim_time`` (duration, s), ``ros_time`` (timestamp, ns).

Rerun draws one colour per line strip, not per vertex. To colour along a strand, each strand is
cut into runs of vertices whose saturation falls in the same of ``COLOUR_LEVELS`` bands; each
run is one strip in its band's colour, and neighbouring runs share their boundary vertex so the
curve stays unbroken. With smooth wetness this costs a few extra vertices per strand.
"""

import atexit
import contextlib
import datetime
import logging
import math
import os
import shutil
import socket
import sys
from urllib.parse import urlparse

import numpy as np

MODES = ('file', 'spawn', 'connect', 'serve', 'none')
DEFAULT_URL = 'rerun+http://127.0.0.1:9876/proxy'
DEFAULT_PORT = 9876
APPLICATION_ID = 'wethair_ros'

GUIDE_COLOUR = (255, 220, 0)      # yellow, as the paper's figures draw guide particles
REFINED_COLOUR = (230, 30, 30)    # red, as the paper's figures draw refined particles
HEAD_COLOUR = (105, 105, 112)     # mannequin grey: pale, blue, yellow and red all stand out
GUIDE_RADIUS_SCALE = 1.15         # guide beads just thicker than the strand line ...
REFINED_RADIUS_SCALE = 1.9        # ... refined ones more, so the few red ones show
RENDER_RADIUS_SCALE = 0.25        # render strands: fine hairs, a quarter of a guide's line
COLOUR_LEVELS = 16                # saturation bands along a strand
SERVER_MEMORY_LIMIT = '512MiB'    # serve mode: oldest data dropped beyond this
# File mode batches into few, large chunks: nobody waits for the data, and the file sink keeps
# a small index entry per chunk in memory (for the footer) until close, so fewer chunks keep
# memory flat over long recordings. Live modes keep Rerun's low-latency defaults.
FILE_BATCH_TICK_S = 2.0
FILE_BATCH_BYTES = 16 * 2**20
# What the colours mean, shown beside the 3D view (Markdown).
LEGEND = """**Wet hair** (metres, Z up)

* strands: **pale** = dry → **blue** = soaked (saturation along each strand)
* **yellow** beads: guide particles
* **red** beads: refined (Bezier) particles where wet strands bend
* thin strands: render strands drawn around the guides (gathered into clumps when wet)
* grey: the head's collision shape
"""
# Keys of a ``stats`` dict (``HairSimulator.stats()``) that are logged under their own entity or
# are already counted from the output (particles = guides + refined): not again as stats/<key>.
LOGGED_STATS = frozenset(('stage_ms', 'step_ms', 'drips', 'saturation_mean', 'particles',
                          'refined', 'guides'))
# Distinct, colour-blind friendly series colours (Okabe-Ito), assigned in order of appearance.
SERIES_COLOURS = ((0, 114, 178), (230, 159, 0), (0, 158, 115), (204, 121, 167),
                  (86, 180, 233), (213, 94, 0), (240, 228, 66), (200, 200, 200))

# Dry -> wet colour map: dry hair pale (not yellow, which marks guides), damp sky blue, soaked
# deep blue; darker as it gets wetter, as wet hair does.
WETNESS_STOPS = np.array([0.0, 0.35, 0.7, 1.0])
WETNESS_RGB = np.array([[232, 230, 222],
                        [140, 195, 235],
                        [50, 130, 235],
                        [35, 70, 225]], dtype=np.float64)


def wetness_colours(saturation):
    """RGB uint8 (n, 3) for saturations in [0, 1] (clipped), interpolating ``WETNESS_RGB``."""
    s = np.clip(np.asarray(saturation, dtype=np.float64), 0.0, 1.0)
    rgb = np.stack([np.interp(s, WETNESS_STOPS, WETNESS_RGB[:, c]) for c in range(3)], axis=-1)
    return np.rint(rgb).astype(np.uint8)


BAND_COLOURS = wetness_colours((np.arange(COLOUR_LEVELS) + 0.5) / COLOUR_LEVELS)


def pick_strands(n_strands, max_strands):
    """Indices of at most ``max_strands`` strands spread evenly over ``0 .. n_strands-1``."""
    if max_strands >= n_strands:
        return np.arange(n_strands)
    if max_strands <= 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.linspace(0, n_strands - 1, max_strands).round().astype(np.int64))


def curve_vertices(output, strands):
    """Indices into ``output`` of the curve vertices of ``strands``, and each strand's count."""
    counts = output.curve_count[strands].astype(np.int64)
    starts = output.curve_offset[strands].astype(np.int64)
    total = int(counts.sum())
    first = np.cumsum(counts) - counts          # where each strand begins in the result
    within = np.arange(total) - np.repeat(first, counts)
    return output.curve_index[np.repeat(starts, counts) + within], counts


def colour_runs(saturation, counts, levels=COLOUR_LEVELS):
    """Cut strands into runs of equal saturation band.

    ``saturation`` holds the curve vertices of consecutive strands (``counts`` vertices each).
    Returns ``(order, strip_offsets, band)``: the vertex list to draw (``order`` indexes into
    ``saturation``; a vertex where the band changes appears twice, ending one run and starting
    the next), strip start offsets into ``order`` (plus the end), and the band of each strip.
    Strands of fewer than 2 vertices draw nothing.
    """
    counts = np.asarray(counts, dtype=np.int64)
    n = int(counts.sum())
    saturation = np.clip(np.nan_to_num(saturation, nan=0.0), 0.0, 1.0)
    band = np.minimum((saturation * levels).astype(np.int64), levels - 1)
    strand_start = np.zeros(n, dtype=bool)
    strand_end = np.zeros(n, dtype=bool)
    ends = np.cumsum(counts)
    strand_start[(ends - counts)[counts > 0]] = True
    strand_end[ends[counts > 0] - 1] = True
    change = np.zeros(n, dtype=bool)
    change[1:] = band[1:] != band[:-1]
    # A band change at a strand's first vertex is a strand start; at its last vertex there is
    # no segment left to colour, so the previous run simply ends there.
    split = change & ~strand_start & ~strand_end
    keep = np.repeat(counts >= 2, counts)
    strand_start &= keep
    split &= keep
    reps = keep.astype(np.int64) + split
    order = np.repeat(np.arange(n), reps)
    first_copy = np.cumsum(reps) - reps
    starts = np.sort(np.concatenate([first_copy[strand_start], first_copy[split] + 1]))
    strip_offsets = np.append(starts, order.size)
    return order, strip_offsets, band[order[starts]]


def _rerun():
    import rerun
    return rerun


def _port_open(host, port, timeout=1.0):
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def _port_free(host, port):
    with socket.socket(socket.AF_INET6 if ':' in host else socket.AF_INET) as s:
        # As a server binds: a port merely in TIME_WAIT is free, one being listened on is not.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _rerun_executable():
    """The ``rerun`` viewer: on PATH, else beside this Python (a venv not on PATH)."""
    found = shutil.which('rerun')
    if found:
        return found
    beside = os.path.join(os.path.dirname(sys.executable), 'rerun')
    return beside if os.access(beside, os.X_OK) else None


class RerunLogger:
    """Log frames of the hair simulation to one Rerun sink; a no-op when off or failed."""

    def __init__(self, mode='file', path='wethair.rrd', url=DEFAULT_URL, bind='127.0.0.1',
                 port=DEFAULT_PORT, decimation=3, max_strands=300, hair_radius=0.001,
                 head_radius=0.1, head_center=(0.0, 0.0, 0.0), log_error=None,
                 application_id=APPLICATION_ID, bounds=None, aside=False,
                 max_render_strands=1000):
        if mode not in MODES:
            raise ValueError(f"rerun mode must be one of {', '.join(MODES)}, got {mode!r}")
        if int(decimation) < 1:
            raise ValueError(f'rerun decimation must be >= 1, got {decimation}')
        self.mode = mode
        self.decimation = int(decimation)
        self.max_strands = int(max_strands)
        self.max_render_strands = int(max_render_strands)
        self.hair_radius = float(hair_radius)
        if log_error is None:
            log_error = logging.getLogger('wethair_ros.rerun').error
        self._log_error = log_error
        self._rec = None
        self._calls = 0
        self._series = set()
        self._picked = None
        self.frames_logged = 0
        self.target = None    # what the sink writes to / listens on, for the caller's log
        # File mode with ``aside``: written to ``<path>.part`` until ``commit`` (or ``close``)
        # renames it to ``path``, so a start that fails leaves a recording there untouched.
        self._aside = None
        self._write_aside = bool(aside)
        if mode == 'none':
            return
        self._rr = _rerun()
        blueprint = default_blueprint(head_radius, head_center, bounds)
        batcher = None
        if mode == 'file':
            batcher = self._rr.ChunkBatcherConfig(
                flush_tick=datetime.timedelta(seconds=FILE_BATCH_TICK_S),
                flush_num_bytes=FILE_BATCH_BYTES)
        self._rec = self._rr.RecordingStream(application_id=application_id,
                                             batcher_config=batcher)
        try:
            error = self._open_sink(path, url, bind, port, blueprint)
        except Exception as exc:   # Rerun raises RuntimeError, ValueError, OSError ...
            error = f'{type(exc).__name__}: {exc}'
        if error is not None:
            self._fail(f"rerun mode '{mode}': {error}; Rerun logging is off")
            return
        self._rec.log('legend', self._rr.TextDocument(
            LEGEND, media_type=self._rr.MediaType.MARKDOWN), static=True)
        self._rec.log('world', self._rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        # Axes poke out of the head so its orientation (nod, shake) reads at a glance.
        self._rec.log('world/head', self._rr.TransformAxes3D(1.3 * head_radius), static=True)
        atexit.register(self.close)

    # --- sinks --------------------------------------------------------------------------------
    def _open_sink(self, path, url, bind, port, blueprint):
        """Attach the sink of ``self.mode``; return None, or why it could not be opened."""
        rec = self._rec
        if self.mode == 'file':
            path = os.fspath(path)
            writing = path + '.part' if self._write_aside else path
            try:   # fail here, in plain words, rather than half-way inside Rerun
                open(writing, 'wb').close()
            except OSError as exc:
                return f'cannot write {writing!r}: {exc.strerror or exc}'
            rec.save(writing, default_blueprint=blueprint)
            if writing != path:
                self._aside = (writing, path)
            self.target = os.path.abspath(path)
        elif self.mode == 'connect':
            parsed = urlparse(url)
            if parsed.hostname is None or parsed.port is None:
                return f'cannot read host and port from url {url!r}'
            if not _port_open(parsed.hostname, parsed.port):
                return f'no Rerun viewer listening at {url}'
            rec.connect_grpc(url, default_blueprint=blueprint)
            self.target = url
        elif self.mode == 'spawn':
            if not _port_open('127.0.0.1', port):
                executable = _rerun_executable()
                if executable is None:
                    return "the 'rerun' viewer executable is not on PATH"
                self._rr.spawn(port=port, connect=False, executable_path=executable,
                               recording=rec)
                if not _port_open('127.0.0.1', port):
                    return f'the spawned Rerun viewer did not listen on port {port}'
            self.target = f'rerun+http://127.0.0.1:{port}/proxy'
            rec.connect_grpc(self.target, default_blueprint=blueprint)
        elif self.mode == 'serve':
            if not _port_free(bind, port):
                return f'cannot listen on {bind}:{port} (address in use or not available)'
            rec.set_sinks(self._rr.GrpcServerSink(bind_ip=bind, port=port,
                                                  server_memory_limit=SERVER_MEMORY_LIMIT),
                          default_blueprint=blueprint)
            rec.flush(timeout_sec=2.0)   # raises if the server thread could not start
            host = '127.0.0.1' if bind in ('0.0.0.0', '::', '') else bind
            host = f'[{host}]' if ':' in host else host
            self.target = f'rerun+http://{host}:{port}/proxy'
        return None

    def _fail(self, message, close_sink=False):
        """Report once and become a no-op.

        ``close_sink`` closes an opened sink (a file keeps what was written); a sink that never
        opened is dropped without waiting on it.
        """
        rec, self._rec = self._rec, None
        self._log_error(message)
        if close_sink and rec is not None:
            try:
                rec.disconnect()
            except Exception:
                pass   # already reported the failure that brought us here

    @property
    def active(self):
        """True while frames are being recorded."""
        return self._rec is not None

    @property
    def wants_render(self):
        """True if the next ``log_frame`` logs a frame with render strands in it."""
        return (self._rec is not None and self.max_render_strands > 0
                and self._calls % self.decimation == 0)

    # --- logging ------------------------------------------------------------------------------
    def log_head_shape(self, semi_axes):
        """The head's collision ellipsoid (semi-axes in the head frame, m), static."""
        if self._rec is None:
            return
        rr = self._rr
        try:
            self._rec.log('world/head/shape', rr.Ellipsoids3D(
                half_sizes=[np.asarray(semi_axes, dtype=np.float64).reshape(3)],
                colors=[HEAD_COLOUR], fill_mode=rr.components.FillMode.Solid), static=True)
        except Exception as exc:
            self._fail(f'rerun: logging the head failed ({exc}); Rerun logging is off', True)

    def log_frame(self, step, sim_time, ros_time_ns, head_position, head_quaternion, output,
                  stats=None, render=None):
        """Log one simulation step if it is a ``decimation``-th call; return whether it was.

        ``head_quaternion`` is (x, y, z, w). ``ros_time_ns`` may be None (no ROS clock).
        ``stats`` may hold ``stage_ms`` (dict stage -> ms), ``step_ms``, ``drips``,
        ``saturation_mean`` (else computed from the guides) and any other numbers.
        ``render`` is the simulator's ``RenderOutput`` (or None): the render strands of the
        drawn guides are logged with them.
        """
        return self.frame_due() and self.write_frame(
            step, sim_time, ros_time_ns, head_position, head_quaternion, output, stats, render)

    def frame_due(self):
        """Count a step; True if it is a ``decimation``-th one (``write_frame`` it then)."""
        if self._rec is None:
            return False
        self._calls += 1
        return (self._calls - 1) % self.decimation == 0

    def write_frame(self, step, sim_time, ros_time_ns, head_position, head_quaternion, output,
                    stats=None, render=None):
        """Log a frame now, whatever the decimation (``log_frame``'s arguments); True if done.

        May run on a thread of its own (``recording_thread.RecordingThread``), one at a time.
        """
        if self._rec is None:
            return False
        try:
            self._log_frame(step, sim_time, ros_time_ns, head_position, head_quaternion,
                            output, stats or {}, render)
        except Exception as exc:
            self._fail(f'rerun: logging a frame failed ({type(exc).__name__}: {exc}); '
                       'Rerun logging is off', True)
            return False
        self.frames_logged += 1
        return True

    def _log_frame(self, step, sim_time, ros_time_ns, head_position, head_quaternion, output,
                   stats, render=None):
        rr, rec = self._rr, self._rec
        rec.set_time('step', sequence=int(step))
        rec.set_time('sim_time', duration=float(sim_time))
        if ros_time_ns is not None:
            rec.set_time('ros_time', timestamp=np.datetime64(int(ros_time_ns), 'ns'))
        else:   # time is per thread and sticky: do not stamp this frame with an old ROS time
            rec.disable_timeline('ros_time')
        rec.log('world/head', rr.Transform3D(
            translation=np.asarray(head_position, dtype=np.float64).reshape(3),
            quaternion=rr.Quaternion(xyzw=np.asarray(head_quaternion, dtype=np.float64))))
        self._log_hair(output)
        if render is not None:
            self._log_render(render, output.curve_count.shape[0])
        self._log_stats(output, stats)

    def picked_strands(self, n_strands):
        """The strands drawn for a groom of ``n_strands`` (cached: the same every frame)."""
        if self._picked is None or self._picked[0] != n_strands:
            self._picked = (n_strands, pick_strands(n_strands, self.max_strands))
        return self._picked[1]

    def _log_strands(self, entity, strands, picked, radius):
        """Curves ``picked`` of ``strands`` (a HairOutput or RenderOutput), by saturation."""
        vertices, counts = curve_vertices(strands, picked)
        order, offsets, band = colour_runs(strands.saturation[vertices], counts)
        points = np.ascontiguousarray(strands.positions[vertices[order]], dtype=np.float32)
        self._rec.log(entity, self._rr.LineStrips3D(
            _strip_array(self._rr, points, offsets), radii=radius, colors=BAND_COLOURS[band]))

    def _log_render(self, render, n_guides):
        """Render strands of the drawn guides, at most ``max_render_strands`` (evenly picked)."""
        picked = self.picked_strands(n_guides)
        if picked.size == n_guides:
            strands = np.arange(render.guide.shape[0])
        else:
            is_picked = np.zeros(n_guides, dtype=bool)
            is_picked[picked] = True
            strands = np.flatnonzero(is_picked[render.guide])
        strands = strands[pick_strands(strands.size, self.max_render_strands)]
        self._log_strands('world/hair/render_strands', render, strands,
                          RENDER_RADIUS_SCALE * self.hair_radius)

    def _log_hair(self, output):
        rr, rec = self._rr, self._rec
        n_strands = output.curve_count.shape[0]
        picked = self.picked_strands(n_strands)
        positions = output.positions
        self._log_strands('world/hair/strands', output, picked, self.hair_radius)
        if picked.size == n_strands:
            drawn = np.ones(output.count, dtype=bool)
        else:
            is_picked = np.zeros(n_strands, dtype=bool)
            is_picked[picked] = True
            drawn = is_picked[output.strand]
        refined = output.refined.astype(bool)
        rec.log('world/hair/guides', rr.Points3D(
            np.asarray(positions[drawn & ~refined], dtype=np.float32),   # half of float64
            radii=GUIDE_RADIUS_SCALE * self.hair_radius,
            colors=GUIDE_COLOUR))
        rec.log('world/hair/refined', rr.Points3D(
            np.asarray(positions[drawn & refined], dtype=np.float32),
            radii=REFINED_RADIUS_SCALE * self.hair_radius,
            colors=REFINED_COLOUR))

    def _log_stats(self, output, stats):
        guides = output.refined == 0
        saturation_mean = stats.get('saturation_mean')
        if saturation_mean is None:
            saturation_mean = float(output.saturation[guides].mean()) if guides.any() else 0.0
        self._scalar('stats/particles/total', output.count, 'particles (guides + refined)')
        self._scalar('stats/particles/refined', output.refined_count, 'refined particles')
        self._scalar('stats/saturation/mean', saturation_mean, 'mean saturation')
        for stage, ms in (stats.get('stage_ms') or {}).items():
            self._scalar(f'stats/step_ms/{stage}', ms, f'{stage} (ms)')
        if stats.get('step_ms') is not None:
            self._scalar('stats/step_ms/total', stats['step_ms'], 'step total (ms)')
        if stats.get('drips') is not None:
            self._scalar('stats/drips', stats['drips'], 'drips')
        for key, value in stats.items():
            if key in LOGGED_STATS:
                continue
            if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
                self._scalar(f'stats/{key}', value, key.replace('_', ' '))

    def _scalar(self, entity, value, name):
        rr, rec = self._rr, self._rec
        if entity not in self._series:   # legend name and colour once, static
            colour = SERIES_COLOURS[len(self._series) % len(SERIES_COLOURS)]
            rec.log(entity, rr.SeriesLines(names=name, colors=colour, widths=1.5), static=True)
            self._series.add(entity)
        value = float(value)
        if math.isfinite(value):
            rec.log(entity, rr.Scalars(value))

    def flush(self, timeout_sec=5.0):
        """Wait until everything logged so far has reached the sink (the file, the viewer).

        Returns False if it did not within ``timeout_sec`` (a slow disk or viewer: logging goes
        on) or if the logger is off; any other error turns logging off, as in ``log_frame``.
        """
        if self._rec is None:
            return False
        try:
            self._rec.flush(timeout_sec=timeout_sec)
        except Exception as exc:
            if 'time' in str(exc).lower():     # Rerun's "timed out" / "timeout"
                return False
            self._fail(f'rerun: flushing failed ({exc}); Rerun logging is off', True)
            return False
        return True

    # --- shutdown -----------------------------------------------------------------------------
    def commit(self):
        """A file written aside takes its place at ``path`` now (it stays open); else a no-op."""
        aside, self._aside = self._aside, None
        if aside is None:
            return
        try:
            os.replace(*aside)
        except OSError as exc:
            self._fail(f'rerun: cannot move {aside[0]!r} to {aside[1]!r}: '
                       f'{exc.strerror or exc}; Rerun logging is off', True)

    def close(self, timeout_sec=5.0, discard=False):
        """Flush and close the sink (the file gets its footer). Safe twice and from a signal.

        A file still written aside is moved to its place, or removed with ``discard``.
        """
        rec, self._rec = self._rec, None
        if discard and self._aside is not None:
            aside, self._aside = self._aside, None
            if rec is not None:
                with contextlib.suppress(Exception):
                    rec.disconnect()
            with contextlib.suppress(OSError):
                os.remove(aside[0])
            return
        self.commit()
        if rec is None:
            return
        try:
            rec.flush(timeout_sec=timeout_sec)
        except Exception as exc:
            self._log_error(f'rerun: flushing the recording failed: {exc}')
        try:
            rec.disconnect()
        except Exception as exc:
            self._log_error(f'rerun: closing the recording failed: {exc}')

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _strip_array(rr, points, offsets):
    """Line strips as one Arrow list array (no per-strip Python objects)."""
    import pyarrow as pa
    strip_type = rr.components.LineStrip3DBatch._ARROW_DATATYPE
    flat = pa.array(points.reshape(-1), type=pa.float32())
    values = pa.FixedSizeListArray.from_arrays(flat, type=strip_type.value_type)
    return pa.ListArray.from_arrays(pa.array(offsets, type=pa.int32()), values, type=strip_type)


def camera(head_radius=0.1, head_center=(0.0, 0.0, 0.0), bounds=None):
    """``(eye, target)`` of the 3D view.

    On the box ``bounds`` (min, max corners: the groom and the head), or without it around the
    head and the hair hanging below it.
    """
    if bounds is None:
        # Hair hangs ~2.5 head radii below the crown: aim a little below the head centre and
        # stand off far enough (front-left, slightly above) to see crown and tips.
        center = np.asarray(head_center, dtype=np.float64).reshape(3)
        return (center + head_radius * np.array([3.0, -3.8, 0.9]),
                center + head_radius * np.array([0.0, 0.0, -1.0]))
    lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
    target = 0.5 * (lo + hi)
    half_diagonal = 0.5 * np.linalg.norm(hi - lo)
    # The same direction (front-left, slightly above), far enough to see the whole box.
    direction = np.array([3.0, -3.8, 0.9]) / np.linalg.norm([3.0, -3.8, 0.9])
    return target + 2.2 * max(half_diagonal, 1e-3) * direction, target


def default_blueprint(head_radius=0.1, head_center=(0.0, 0.0, 0.0), bounds=None):
    """The 3D view (camera on ``bounds``, or on the head) beside the statistics plots."""
    import rerun.blueprint as rrb
    eye, target = camera(head_radius, head_center, bounds)
    view3d = rrb.Spatial3DView(
        origin='/world', name='hair: strands pale (dry) to blue (wet), guides yellow, refined red',
        background=rrb.Background(kind=rrb.BackgroundKind.SolidColor, color=[38, 40, 46]),
        eye_controls=rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=eye,
                                       look_target=target, eye_up=[0.0, 0.0, 1.0]),
        line_grid=rrb.LineGrid3D(visible=True, spacing=0.1))
    plots = rrb.Vertical(   # the legend, then wetness: it is what the simulation is about
        rrb.TextDocumentView(origin='/legend', name='legend'),
        rrb.TimeSeriesView(origin='/stats/saturation', name='mean saturation'),
        rrb.TimeSeriesView(origin='/stats/drips', name='drips'),
        rrb.TimeSeriesView(origin='/stats/particles', name='particles'),
        rrb.TimeSeriesView(origin='/stats/step_ms', name='step time per stage (ms)'),
        row_shares=[1.3, 1, 1, 1, 1.3],
    )
    return rrb.Blueprint(
        rrb.Horizontal(plots, view3d, column_shares=[2, 3]),
        rrb.BlueprintPanel(state='collapsed'),
        rrb.SelectionPanel(state='collapsed'),
        # Follow the newest frame: live viewers show "now", a file opens on its last frame.
        rrb.TimePanel(state='collapsed', timeline='sim_time', play_state='following'),
    )
