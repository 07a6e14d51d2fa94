"""Eq. 3 from the volume against the pair pass on the 1,000 x 32 wet shaking scalp.

``python docs/experiments/measure_volume.py [--factors 0.5,0.6,0.75] [--threads 1]``: shakes
the scalp with ``test/conftest.py``'s ``vigorous_pose`` for 60 steps of 1/60 s, then on that state
prints, per cell factor, the median and p95 relative difference of ``density`` and
``density_other`` (where the exact value is above 1 % of its median), the share of the
refinement test ``rho_i < rho_{i+1}`` decided alike, and the time of both passes.
"""

import argparse
import os
import sys
import time

import numba
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..', '..', 'test'))
from conftest import vigorous_pose  # noqa: E402

from wethair_ros.sim.simulator import HairSimulator  # noqa: E402
from wethair_ros.sim.volume import compare, relative_error, VolumePass  # noqa: E402


def shaken_scalp(strands=1000, particles=32, steps=60, dt=1.0 / 60):
    """The simulator after ``steps`` of the vigorous shake."""
    sim = HairSimulator({'groom.strands': strands, 'groom.particles_per_strand': particles,
                         'wetness.initial': 1.0})
    for k in range(steps):
        sim.set_head_pose(*vigorous_pose((k + 1) * dt))
        sim.step(dt)
    return sim


def best_ms(fn, repeats=15):
    """Fastest of ``repeats`` calls, ms."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times)


def main():
    """Shake, then compare and time the passes."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--factors', default='0.5,0.6,0.75')
    ap.add_argument('--threads', type=int, default=1)
    args = ap.parse_args()
    sim = shaken_scalp()
    st = sim.state
    numba.set_num_threads(args.threads)
    exact = sim.density_pass

    def pairs():
        exact.grid.build(st.x, st.n)
        exact.run(st, exact.grid)

    t_pairs = best_ms(pairs)
    ref = st.density.copy(), st.density_other.copy()
    rot, pos = sim.head.matrix(), sim.head.position
    print(f'{st.n} particles, h = {exact.h * 1e3:.1f} mm, {args.threads} thread(s); '
          f'pairs {t_pairs:.2f} ms')
    for factor in map(float, args.factors.split(',')):
        vol = VolumePass(st, exact.h, cell_factor=factor)
        vol.grid.set_frame(rot, pos)

        def volume():
            vol.grid.build(st.x, st.n)
            vol.run(st, vol.grid)

        t_vol = best_ms(volume)
        stats = compare(ref[0], ref[1], st.density, st.density_other, st.strand_offset,
                        st.strand_count)
        estimate = st.density_other.copy()
        keep = ref[1] > 0.01 * np.median(ref[1][ref[1] > 0])
        bias = np.median(estimate[keep] / ref[1][keep]) - 1.0
        parts = (best_ms(lambda: vol.grid.build(st.x, st.n)),
                 best_ms(lambda: vol.grid.splat(st.mass)))
        print(f'  other: median signed {bias:+.3f}; build {parts[0]:.2f} ms, splat '
              f'{parts[1]:.2f} ms')
        print(f'cell {factor} h: ' + ', '.join(f'{k} {v:.3f}' for k, v in stats.items())
              + f'; volume {t_vol:.2f} ms ({t_vol / t_pairs:.2f}x)')
        shifted = VolumePass(st, exact.h, cell_factor=factor)
        shifted.grid.set_frame(rot, pos + 0.5 * shifted.grid.cell_size)
        shifted.run(st)
        moved = compare(ref[0], ref[1], st.density, st.density_other, st.strand_offset,
                        st.strand_count)
        change = relative_error(st.density_other, estimate)
        print(f'  grid shifted by half a cell: other median {moved["other_median"]:.3f}, '
              f'p95 {moved["other_p95"]:.3f}; the estimate moved {np.median(change):.3f} '
              f'median, {np.percentile(change, 95):.3f} p95')


if __name__ == '__main__':
    main()
