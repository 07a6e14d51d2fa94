"""Eq. 1 from the volume against the exact pair sum on the 1,000 x 32 wet shaking scalp.

``python docs/experiments/measure_volume_cohesion.py [--factors 0.35,0.45,0.6] [--threads 1]``:
shakes the scalp (as ``measure_volume.py``), then on that state prints, per cell factor (cell
= factor x eq. 1's support), how the volume's force on every wet particle compares with the
pair sum's: the direction cosine (median, p10) and the magnitude ratio (median, p10-p90) where
the exact force is above 1 % of its median, the net force over the sum of magnitudes, and the
time of both evaluations.
"""

import argparse
import os
import sys

import numba
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from measure_volume import best_ms, shaken_scalp  # noqa: E402

from wethair_ros.sim.cohesion import VolumeCohesionPass  # noqa: E402
from wethair_ros.sim.density import capped_rho  # noqa: E402


def compare_forces(exact, estimate):
    """Direction cosines and magnitude ratios where the exact force is not negligible."""
    mag = np.linalg.norm(exact, axis=1)
    keep = mag > 0.01 * np.median(mag[mag > 0])
    est = np.linalg.norm(estimate[keep], axis=1)
    cos = np.sum(exact[keep] * estimate[keep], axis=1) / np.maximum(mag[keep] * est, 1e-300)
    ratio = est / mag[keep]
    return cos, ratio


def main():
    """Shake, then compare and time both evaluations of eq. 1."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--factors', default='0.35,0.45,0.6')
    ap.add_argument('--threads', type=int, default=1)
    ap.add_argument('--strands', type=int, default=1000)
    args = ap.parse_args()
    sim = shaken_scalp(strands=args.strands)
    st, p = sim.state, sim.params
    numba.set_num_threads(args.threads)
    rho = np.zeros(st.n)
    capped_rho(st.rho_cohesion, st.mass, p['cohesion.rho_max'], rho)
    pairs = sim.cohesion
    exact = pairs.forces(st, rho)
    t_pairs = best_ms(lambda: pairs.forces(st, rho))
    frame = (sim.head.matrix(), sim.head.position)
    print(f'{st.n} particles, support {pairs.support * 1e3:.1f} mm, {args.threads} thread(s); '
          f'pairs {t_pairs:.2f} ms')
    for factor in map(float, args.factors.split(',')):
        vol = VolumeCohesionPass(st, p['cohesion.h'], p['cohesion.kernel'], p['cohesion.delta'],
                                 p['cohesion.u_atten'], p['cohesion.s_mean'], cell_factor=factor)
        estimate = vol.forces(st, rho, frame=frame)
        t_vol = best_ms(lambda: vol.forces(st, rho, frame=frame))
        cos, ratio = compare_forces(exact, estimate)
        net = np.linalg.norm(estimate.sum(axis=0)) / np.linalg.norm(estimate, axis=1).sum()
        print(f'cell {factor:.2f} x support = {vol.grid.cell_size * 1e3:.1f} mm: cosine median '
              f'{np.median(cos):.3f} p10 {np.percentile(cos, 10):.3f}; magnitude ratio median '
              f'{np.median(ratio):.3f} p10-p90 {np.percentile(ratio, 10):.2f}-'
              f'{np.percentile(ratio, 90):.2f}; net / sum {net:.4f}; {t_vol:.2f} ms '
              f'({t_vol / t_pairs:.2f}x)')


if __name__ == '__main__':
    main()
