"""Does resting hair stay at rest? Particle speeds on a still head, by substep length and s_damp.

A scalp of ``--strands`` x ``--particles`` hangs on the still head for ``--seconds`` (from its
rest pose: it sags, swings and should settle); printed is the 99th percentile of the particle
speeds over the last step, ``|x(t) - x(t - dt)| / dt`` in m/s, for every substep length (2
substeps a step) and ``dynamics.s_damp``. Values near 0 mean the hair settled; metres per
second on a still head mean DFTL shakes it (README, Limitations: short substeps).
Run: ``.venv/bin/python docs/experiments/substep_stability.py [--particles 64]`` (a minute or
two).
"""

import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
from wethair_ros.sim.simulator import HairSimulator  # noqa: E402

SUBSTEP_MS = (16.7, 8.3, 4.2, 2.1, 1.04, 0.52)
S_DAMP = (0.9, 0.5, 0.0)
SUBSTEPS = 2


def resting_speed_p99(strands, particles, substep_ms, s_damp, seconds):
    """99th percentile particle speed (m/s) after ``seconds`` on the still head."""
    rate = 1e3 / substep_ms / SUBSTEPS
    sim = HairSimulator({'groom.strands': strands, 'groom.particles_per_strand': particles,
                         'substeps': SUBSTEPS, 'dynamics.s_damp': s_damp})
    before = sim.state.x.copy()
    for _ in range(max(1, int(rate * seconds))):
        before[:] = sim.state.x
        sim.step(1.0 / rate)
    speed = np.linalg.norm(sim.state.x - before, axis=1) * rate
    return float(np.percentile(speed, 99))


def main():
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--strands', type=int, default=60)
    parser.add_argument('--particles', type=int, default=12)
    parser.add_argument('--seconds', type=float, default=4.0)
    args = parser.parse_args()
    print(f'{args.strands} x {args.particles}, still head, {args.seconds:g} s; 99th percentile '
          'particle speed (m/s)')
    print('| substep | ' + ' | '.join(f'{ms:g} ms' for ms in SUBSTEP_MS) + ' |')
    print('|---|' + '---|' * len(SUBSTEP_MS))
    for s_damp in S_DAMP:
        row = [resting_speed_p99(args.strands, args.particles, ms, s_damp, args.seconds)
               for ms in SUBSTEP_MS]
        print(f'| `s_damp` {s_damp:g} | ' + ' | '.join(f'{v:.3f}' for v in row) + ' |',
              flush=True)


if __name__ == '__main__':
    main()
