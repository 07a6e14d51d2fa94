"""Reproduce the paper's figure 3: two strands, dry and wet, as shipped in config/two_strands.yaml.

Two strands of 9 particles hang 6 mm apart. Dry, they keep their gap. Wet, with saturation
rising toward the tips (fig. 1b), cohesion (eq. 1) pulls them together, tips first, down to the
contact distance R = r_a + r_b, and the minimum distance keeps them there. Writes
``docs/figure3.png``: the strands at a few instants, and the gap along the strand over time.

Run: ``.venv/bin/python docs/scripts/figure3.py``
"""

import pathlib
import sys

import matplotlib
import numpy as np
import yaml

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from wethair_ros import parameters  # noqa: E402
from wethair_ros.sim.simulator import HairSimulator  # noqa: E402

DT = 1.0 / 60.0
SNAPSHOTS = (0, 3, 6, 30, 600)       # steps: 0, 0.05, 0.1, 0.5, 10 s


def scene(wetness):
    """The shipped two-strand scene at ``wetness``."""
    shipped = yaml.safe_load((REPO / 'config' / 'two_strands.yaml').read_text())
    values = parameters.simulator_values(shipped['/**']['ros__parameters'])
    return HairSimulator({**values, 'wetness.initial': wetness})


def run(wetness, steps=600):
    """Positions at the snapshot steps and the per-particle gap at every step."""
    sim = scene(wetness)
    m = sim.state.strand_count[0]
    shots, gaps = {}, []
    for k in range(steps + 1):
        if k in SNAPSHOTS:
            shots[k] = sim.state.x.copy()
        gaps.append(np.linalg.norm(sim.state.x[:m] - sim.state.x[m:], axis=1))
        sim.step(DT)
    return shots, np.array(gaps), 2.0 * sim.params['groom.hair_radius']


def main():
    """Simulate dry and wet, print the final gaps, draw."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.6),
                             gridspec_kw={'width_ratios': [1, 1, 1.6]})
    for ax, (name, wetness) in zip(axes[:2], (('dry', 0.0), ('wet', 1.0))):
        shots, gaps, big_r = run(wetness)
        m = gaps.shape[1]
        for k, x in shots.items():
            shade = 0.25 + 0.75 * k / SNAPSHOTS[-1]
            for s in range(2):
                p = x[s * m:(s + 1) * m]
                ax.plot(p[:, 0] * 1e3, p[:, 2] * 1e3, 'o-', ms=3, lw=1,
                        color=plt.cm.Blues(shade) if name == 'wet' else plt.cm.Greys(shade),
                        label=f'{k * DT:.2g} s' if s == 0 else None)
        ax.set_title(f'{name}: the pair at 0, 0.05, 0.1, 0.5, 10 s')
        ax.set_xlabel('x (mm)')
        ax.set_ylabel('z (mm)')
        ax.set_xlim(-8, 8)
        ax.legend(fontsize=8)
        print(f'{name}: final gap root..tip (mm) {np.round(gaps[-1] * 1e3, 2).tolist()}')
        if name == 'wet':
            t = np.arange(len(gaps)) * DT
            for i in range(1, m):
                axes[2].plot(t, gaps[:, i] * 1e3, color=plt.cm.viridis(i / (m - 1)),
                             label=f'particle {i}' + (' (tip)' if i == m - 1 else ''))
            axes[2].axhline(big_r * 1e3, color='red', ls='--', lw=1, label='R = r_a + r_b')
    axes[2].set_title('wet: gap between the strands, particle by particle')
    axes[2].set_xlabel('time (s)')
    axes[2].set_xscale('symlog', linthresh=0.1)
    axes[2].set_xlim(0.0, 10.0)
    axes[2].set_ylabel('gap (mm)')
    axes[2].legend(fontsize=7, ncol=2)
    fig.suptitle('Two strands, dry and wet (paper fig. 3): tips meet first, and stay at R')
    fig.tight_layout()
    path = REPO / 'docs' / 'figure3.png'
    fig.savefig(path, dpi=110)
    print(f'wrote {path}')


if __name__ == '__main__':
    main()
