#!/usr/bin/env python3
"""Plot the readings of the paper's cohesion kernel C(r) (eq. 2) to docs/kernels.png.

Two panels: this project's scale (R = 2 mm, h = 16 mm) and the paper's own numbers (R = 0.03,
h = 1). Values are C(r) * h^3, which makes both panels dimensionless.

Usage: python docs/scripts/plot_kernels.py [output.png]
"""

import os
import sys

import matplotlib
import numpy as np

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..'))
from wethair_ros.sim.cohesion import Q0, cohesion_kernel  # noqa: E402

READINGS = (
    ('shifted', 'shifted (default): Akinci moved so its zero sits at R', 'C0', '-'),
    ('remapped', 'remapped: Akinci with [R, h] mapped onto [q0, h]', 'C2', '-'),
    ('shifted_peak', 'q = r - R + h/2: Akinci peak at R (jumps)', 'C1', '--'),
    ('remapped_peak', 'q = h/2 + (r - R) h/2 / (h - R) (jumps)', 'C4', '--'),
    ('literal', 'literal (as printed)', 'C3', '-'),
    ('akinci', 'Akinci 2013, full, with 1/pi', '0.45', ':'),
)


def panel(ax, big_r, h, title, unit, scale):
    """Draw every reading for ``R = big_r`` and ``h`` on ``ax``; x in ``unit`` (``scale``)."""
    r = np.linspace(0.0, 1.1 * h, 4000)
    curves = {name: cohesion_kernel(r, big_r, h, name) * h ** 3 for name, *_ in READINGS}
    top = max(c.max() for c in curves.values())
    for name, label, colour, style in READINGS:
        c = curves[name]
        boost = 1.0
        if name == 'literal' and c.max() < 0.05 * top:
            boost = 10 ** np.ceil(np.log10(0.3 * top / c.max()))
            label += f' x{boost:g}'
        ax.plot(r * scale, c * boost, color=colour, linestyle=style, label=label, lw=1.6)
    ax.axhline(0.0, color='k', lw=0.6)
    for x, text in ((big_r, 'R'), (0.5 * h, 'h/2'), (h, 'h'),
                    (big_r + (1 - Q0) * h, 'R + (1 - q0) h')):
        if x <= 1.1 * h:
            ax.axvline(x * scale, color='0.7', lw=0.6)
            ax.text(x * scale, 0.53, text, rotation=90, va='top', ha='right', fontsize=8,
                    color='0.35')
    ax.legend(loc='lower right', fontsize=7.5)
    ax.set_title(title)
    ax.set_xlabel(f'distance r ({unit})')
    ax.set_ylabel('C(r) h^3')
    ax.set_ylim(-0.2, 0.55)
    ax.set_xlim(0.0, 1.1 * h * scale)


def main(out):
    """Write the two-panel figure to ``out``."""
    fig, axes = plt.subplots(1, 2, figsize=(14, 5.2))
    panel(axes[0], 0.002, 0.016, 'This project: R = 2 mm, h = 16 mm', 'mm', 1e3)
    panel(axes[1], 0.03, 1.0, "The paper's numbers: R = 0.03, h = 1", 'paper units', 1.0)
    fig.suptitle('Readings of the cohesion kernel C(r), eq. 2 (q0 = %.4f h: zero of Akinci)'
                 % Q0)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f'wrote {out}')


if __name__ == '__main__':
    here = os.path.dirname(os.path.abspath(__file__))
    main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, '..', 'kernels.png'))
