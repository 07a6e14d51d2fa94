"""Screenshots of the Rerun viewer on real simulator recordings: dry hair and wet hair.

Each run simulates a scalp groom (no ROS) while the head shakes and nods, then holds the head
still so the hair settles: dry strands fall apart, wet ones clump and bend at the clumps, where
adaptive sampling adds its red Bezier particles. ``RerunLogger`` writes the recording with the
node's default blueprint and a screenshot tool renders its last frame::

    docs/<prefix>_dry.png       wetness 0
    docs/<prefix>_wet.png       wetness 1, adaptive sampling on
    docs/<prefix>_dry_wet.png   the two side by side

(the README shows ``--prefix render``). The tool is any program called as ``TOOL RECORDING.rrd
OUT.png WIDTHxHEIGHT`` that renders the Rerun viewer headless: ``--screenshot-tool``, else the
environment variable ``RERUN_SCREENSHOT``, else ``rerun-screenshot`` on ``PATH``.

Run: ``.venv/bin/python docs/scripts/screenshots.py [--strands N] [--seconds 3] [--keep DIR]``
(the node's default scene unless told otherwise; a minute or two on two cores; the
recordings go to a temporary directory unless ``--keep`` names one). ``--measure-size``
instead measures the size per minute of a node recording (1000 x 32, rerun.decimation 3,
rerun.max_strands 300: 20 frames/s).
"""

import argparse
import copy
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..')
sys.path.insert(0, REPO)
from wethair_ros import parameters  # noqa: E402
from wethair_ros.rerun_log import RerunLogger  # noqa: E402
from wethair_ros.motion import AXIS_Y, AXIS_Z  # noqa: E402
from wethair_ros.sim.simulator import HairSimulator  # noqa: E402
from wethair_ros.sim.transforms import quat_from_axis_angle, quat_multiply  # noqa: E402

SCREENSHOT = os.environ.get('RERUN_SCREENSHOT', 'rerun-screenshot')
RATE_HZ = 60.0
T0_NS = 1_700_000_000_000_000_000     # a fixed "ROS time" origin: the same file every run


def head_motion(seconds, still_fraction=0.45):
    """Shake and nod (as ``motion.shake`` and ``motion.nod``) fading out to a still head.

    The swing amplitude falls linearly to zero at ``(1 - still_fraction) * seconds``; the head
    then rests at the identity pose while the hair settles.
    """
    moving = (1.0 - still_fraction) * seconds

    def pose(t):
        fade = max(0.0, 1.0 - t / moving)
        yaw = np.radians(35.0) * fade * np.sin(2.0 * np.pi * 1.5 * t)
        pitch = np.radians(15.0) * fade * np.sin(2.0 * np.pi * 1.0 * t)
        return np.zeros(3), quat_multiply(quat_from_axis_angle(AXIS_Z, yaw),
                                          quat_from_axis_angle(AXIS_Y, pitch))
    return pose


def simulate(wetness, strands, particles, seconds, decimation=3, overrides=None):
    """Run one scene; return the frames a logger at ``decimation`` keeps (copies)."""
    params = {'groom.kind': 'scalp', 'groom.strands': strands,
              'groom.particles_per_strand': particles, 'wetness.initial': wetness,
              'adaptive.enabled': True, **(overrides or {})}
    sim = HairSimulator(params)
    sim.set_wetness(wetness)
    motion = head_motion(seconds)
    dt = 1.0 / RATE_HZ
    frames = []
    t_start = time.monotonic()
    for step in range(int(round(seconds * RATE_HZ))):
        sim.set_head_pose(*motion((step + 1) * dt))
        sim.step(dt)
        if step % decimation == 0:
            frames.append(copy.deepcopy(
                (sim.steps, sim.sim_time, T0_NS + int(round(sim.sim_time * 1e9)),
                 sim.head.position, sim.head.quaternion, sim.output, sim.stats(),
                 sim.render_output)))
    stats = sim.stats()
    print(f'wetness {wetness}: {sim.state.n_strands} x {particles}, {sim.steps} steps in '
          f'{time.monotonic() - t_start:.0f} s, {stats["refined"]} refined particles, mean '
          f'saturation {stats["saturation_mean"]:.2f}', flush=True)
    scene = {'head_radius': sim.params['head.radius'], 'semi_axes': sim.head.semi_axes.copy(),
             'hair_radius': sim.params['groom.hair_radius']}
    return scene, frames


def record(path, scene, frames, max_strands, max_render_strands=None):
    """Log the frames through ``RerunLogger`` (file mode, the node's blueprint)."""
    if max_render_strands is None:
        max_render_strands = parameters.defaults()['rerun.max_render_strands']
    logger = RerunLogger('file', path=path, decimation=1, max_strands=max_strands,
                         hair_radius=scene['hair_radius'], head_radius=scene['head_radius'],
                         max_render_strands=max_render_strands)
    logger.log_head_shape(scene['semi_axes'])
    for frame in frames:
        logger.log_frame(*frame)
    logger.close()


def screenshot_env():
    """The environment of the screenshot tool: this Python's ``bin`` first on ``PATH``.

    ``RUST_LOG=error`` (unless set): the viewer shows each of its warnings as a toast over the
    3D view, and a headless one warns of its container and software rasterizer, which is this
    machine, not the hair.
    """
    return {**os.environ, 'RUST_LOG': os.environ.get('RUST_LOG', 'error'),
            'PATH': os.path.dirname(sys.executable) + os.pathsep + os.environ.get('PATH', '')}


def screenshot(rrd, png, size, tool=SCREENSHOT):
    """Render the recording's last frame as the viewer shows it."""
    for attempt in range(2):    # on a loaded machine the viewer may time out once
        done = subprocess.run([tool, rrd, png, size], env=screenshot_env(),
                              stdout=subprocess.DEVNULL)
        if done.returncode == 0:
            return
    raise RuntimeError(f'rerun-screenshot failed on {rrd}')


def side_by_side(left, right, out, labels=('dry (wetness 0)', 'wet (wetness 1)')):
    """The 3D views of two screenshots (the right 60 % of the window) next to each other."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    images = [plt.imread(p) for p in (left, right)]
    views = [image[int(0.04 * image.shape[0]):int(0.97 * image.shape[0]),
                   int(0.40 * image.shape[1]):] for image in images]
    height, width = views[0].shape[:2]
    fig, axes = plt.subplots(1, 2, figsize=(16, 16 / 2 * height / width + 0.6), dpi=120)
    for ax, view, label in zip(axes, views, labels):
        ax.imshow(view)
        ax.set_title(label, fontsize=16)
        ax.axis('off')
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def measure_size(workdir, seconds=60.0, log_hz=20.0, states=12, max_strands=300,
                 overrides=None):
    """Bytes per minute of a default node recording (1000 x 32, rerun.decimation 3 at 60 Hz).

    A wet 1000 x 32 groom shakes for a while; ``states`` of its frames are then logged, in
    turn, at ``log_hz`` in real time (the file sink batches by wall time) for ``seconds``.
    """
    scene, frames = simulate(1.0, 1000, 32, states * 3 / RATE_HZ + 0.5, overrides=overrides)
    frames = frames[-states:]
    path = os.path.join(workdir, 'size.rrd')
    logger = RerunLogger('file', path=path, decimation=1, max_strands=max_strands,
                         hair_radius=scene['hair_radius'], head_radius=scene['head_radius'])
    logger.log_head_shape(scene['semi_axes'])
    n = int(seconds * log_hz)
    t_start = time.monotonic()
    log_s = 0.0
    for k in range(n):
        step, sim_time, ros_ns, position, quaternion, output, stats, render = frames[k % states]
        t_log = time.monotonic()
        logger.log_frame(3 * k + 1, k / log_hz, T0_NS + int(k / log_hz * 1e9), position,
                         quaternion, output, stats, render)
        log_s += time.monotonic() - t_log
        time.sleep(max(0.0, t_start + (k + 1) / log_hz - time.monotonic()))
    logger.close()
    size = os.path.getsize(path)
    refined = np.mean([f[5].refined_count for f in frames])
    print(f'{n} frames ({seconds:g} s at {log_hz:g} Hz, {max_strands} strands of 1000, '
          f'{refined:.0f} refined particles on average): {size / 1e6:.1f} MB, '
          f'{size / 1e6 * 60.0 / seconds:.1f} MB per minute; log_frame {1e3 * log_s / n:.1f} ms '
          'per logged frame', flush=True)
    return size


def parse_override(item):
    """``'name=value'`` -> (name, value) with the value typed as the parameter's default."""
    name, _, text = item.partition('=')
    spec = parameters.BY_NAME.get(name)
    if spec is None or not text:
        raise SystemExit(f'--set {item!r}: not NAME=VALUE with a known parameter name')
    kind = type(spec.default)
    if kind is bool:
        return name, text.lower() in ('1', 'true', 'yes', 'on')
    return name, kind(text)


def main():
    """Simulate, record and render both scenes, then combine the screenshots."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    defaults = parameters.defaults()
    parser.add_argument('--strands', type=int, default=defaults['groom.strands'],
                        help='guide strands (default: the node default)')
    parser.add_argument('--particles', type=int,
                        default=defaults['groom.particles_per_strand'])
    parser.add_argument('--seconds', type=float, default=3.0)
    parser.add_argument('--max-strands', type=int, default=defaults['rerun.max_strands'],
                        help='rerun.max_strands of the recordings (default: the node default)')
    parser.add_argument('--size', default='1600x900', help='viewer window, WIDTHxHEIGHT')
    parser.add_argument('--keep', help='keep the recordings (and simulated frames) here')
    parser.add_argument('--reuse', action='store_true',
                        help='log the frames simulated by an earlier run in --keep again')
    parser.add_argument('--out', default=os.path.join(REPO, 'docs'))
    parser.add_argument('--screenshot-tool', default=SCREENSHOT,
                        help='program run as TOOL RRD PNG WIDTHxHEIGHT (default: '
                        '$RERUN_SCREENSHOT, else rerun-screenshot on PATH)')
    parser.add_argument('--prefix', default='rerun',
                        help='file names: PREFIX_dry.png, PREFIX_wet.png, PREFIX_dry_wet.png')
    parser.add_argument('--measure-size', action='store_true',
                        help='only measure the MB per minute of a default node recording')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a simulator parameter (repeatable), e.g. '
                        'cohesion.delta=0.06')
    args = parser.parse_args()
    overrides = dict(parse_override(item) for item in args.set)
    if args.measure_size:
        workdir = tempfile.mkdtemp(prefix='wethair_size_')
        measure_size(workdir, overrides=overrides)
        shutil.rmtree(workdir)
        return
    if args.reuse and not args.keep:
        parser.error('--reuse needs --keep')
    if shutil.which(args.screenshot_tool, path=screenshot_env()['PATH']) is None:
        parser.error(f'screenshot tool {args.screenshot_tool!r} not found: give '
                     '--screenshot-tool or set RERUN_SCREENSHOT')
    workdir = args.keep or tempfile.mkdtemp(prefix='wethair_screenshots_')
    os.makedirs(workdir, exist_ok=True)
    pngs = []
    for name, wetness in (('dry', 0.0), ('wet', 1.0)):
        cache = os.path.join(workdir, f'frames_{name}.pickle')
        if args.reuse:
            with open(cache, 'rb') as f:
                scene, frames = pickle.load(f)
        else:
            scene, frames = simulate(wetness, args.strands, args.particles, args.seconds,
                                     overrides=overrides)
            if args.keep:
                with open(cache, 'wb') as f:
                    pickle.dump((scene, frames), f)
        rrd = os.path.join(workdir, f'{args.prefix}_{name}.rrd')
        record(rrd, scene, frames, args.max_strands)
        png = os.path.join(args.out, f'{args.prefix}_{name}.png')
        screenshot(rrd, png, args.size, args.screenshot_tool)
        pngs.append(png)
        print(png, flush=True)
    both = os.path.join(args.out, f'{args.prefix}_dry_wet.png')
    side_by_side(*pngs, both)
    print(both)
    if not args.keep:
        shutil.rmtree(workdir)


if __name__ == '__main__':
    main()
