"""Time DFTL + head collision alone at 1,000 x 32 (dry, no strand separation), head moving.

The number asked for by the simulator core: ``dftl`` stage of ``HairSimulator.stage_ms`` with
``collision.strands`` false, 2 substeps, after 60 warm-up steps, median over 300 steps.
Run: ``.venv/bin/python docs/experiments/time_dftl.py [THREADS]`` (default: all)
"""

import pathlib
import sys

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO), str(REPO / 'test')]
from conftest import vigorous_pose  # noqa: E402
from wethair_ros.sim.simulator import HairSimulator  # noqa: E402


def main():
    """Warm up, time, print."""
    sim = HairSimulator({'groom.strands': 1000, 'groom.particles_per_strand': 32,
                         'collision.strands': False, 'adaptive.enabled': False,
                         'threads': int(sys.argv[1]) if len(sys.argv) > 1 else 0})
    for k in range(60):
        sim.set_head_pose(*vigorous_pose((k + 1) / 60))
        sim.step(1 / 60)
    ms = []
    for k in range(60, 360):
        sim.set_head_pose(*vigorous_pose((k + 1) / 60))
        sim.step(1 / 60)
        ms.append(sim.stage_ms['dftl'])
    print(f'DFTL + head collision, 1000 x 32, 2 substeps: median {np.median(ms):.2f} ms, '
          f'p10-p90 {np.percentile(ms, 10):.2f}-{np.percentile(ms, 90):.2f} ms over 300 steps')


if __name__ == '__main__':
    main()
