"""Reproduce the paper's figure 4c/4d: two bent wet strands of 9 guides, before and after.

Two wavy strands hang from roots 12 cm apart and draw together toward the tips, as a wet pair
about to clump (fig. 4c). Every joint bends by 25-38 degrees (condition 1: >= 10), the
saturation is positive everywhere and rises toward the tips (condition 3), and the other-strand
density (eq. 3, alpha = 4) rises toward the tips (condition 2: lower than the next particle's);
the upper particles have no other-strand neighbour at all, which counts as the sparsest. The
adaptive sampler adds the Bezier particles of eq. 4 (fig. 4d); the paper reports 54 added
particles for its pair. With adaptive.angle_deg = 10 and max_per_segment = 3 each corner gets
ceil(angle / 10) - 1 Bezier samples, plus the segment midpoints where the curves join.
Writes ``docs/figure4.png``.

Run: ``.venv/bin/python docs/scripts/figure4.py``
"""

import os
import sys

import matplotlib
import numpy as np

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..'))
from wethair_ros.sim.adaptive import AdaptiveSampler, max_turn_angle  # noqa: E402

D0 = 0.02                # guide spacing (m): a 16 cm strand of 9 guides
ALPHA = 4.0              # density support alpha * d0 (eq. 3)
MASS = 1e-6              # particle mass (kg)
ANGLE_DEG = 10.0         # adaptive.angle_deg (the paper's 10 degrees)
HYSTERESIS_DEG = 2.0     # adaptive.hysteresis_deg
MAX_PER_SEGMENT = 3      # adaptive.max_per_segment
# Signed turn at joints 1..7 (degrees) of two wavy strands (no multiple of 10: k = ceil(a/10)-1).
TURNS_A = [29.0, -35.0, 38.0, -33.0, 36.0, -31.0, 25.0]
TURNS_B = [-32.0, 36.0, -37.0, 34.0, -38.0, 29.0, -26.0]


def strand(root, heading_deg, turns_deg):
    """9 guides in the x-z plane: start along ``heading_deg`` from -z, turn at each joint."""
    heading = np.radians(heading_deg + np.concatenate(([0.0], np.cumsum(turns_deg))))
    steps = D0 * np.stack([np.sin(heading), np.zeros_like(heading), -np.cos(heading)], axis=1)
    return np.vstack((root, root + np.cumsum(steps, axis=0)))


def density_other(x, owner):
    """Eq. 3 over particles of the other strand only (the own strand measures the sampling)."""
    h = ALPHA * D0
    r2 = np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=2)
    w = np.where(r2 <= h * h, 1.0 - r2 / (h * h), 0.0)
    w[owner[:, None] == owner[None, :]] = 0.0
    return w @ np.full(len(x), MASS)


def main():
    """Build the pair, refine it, print the counts and draw the figure."""
    a = strand(np.array([-0.06, 0.0, 0.0]), 0.0, TURNS_A)
    b = strand(np.array([0.06, 0.0, 0.0]), 0.0, TURNS_B)
    x = np.vstack((a, b))
    owner = np.repeat([0, 1], 9)
    offset, count = np.array([0, 9], np.int32), np.array([9, 9], np.int32)
    rho_other = density_other(x, owner)
    saturation = np.tile(np.linspace(0.3, 1.0, 9), 2)          # wetter toward the tips
    sampler = AdaptiveSampler(18, 2, MAX_PER_SEGMENT, budget=1000)
    out = sampler.run(x, np.zeros_like(x), saturation, rho_other, offset, count, ANGLE_DEG,
                      HYSTERESIS_DEG, MAX_PER_SEGMENT, True)

    interior = np.ones(18, bool)
    interior[[0, 8, 9, 17]] = False
    print(f'joint angles (deg): {np.round(sampler.angle[interior], 1).tolist()}')
    rising = (rho_other[:-1] < rho_other[1:])[interior[:-1]]
    alone = (rho_other[:-1] <= sampler.density_eps)[interior[:-1]]
    print(f'density_other (1e-6 kg): {np.round(rho_other * 1e6, 2).tolist()}')
    print(f'corners with density_other below the next: {rising.sum()}, '
          f'with no other-strand neighbour: {(alone & ~rising).sum()}, neither: '
          f'{(~alone & ~rising).sum()}')
    print(f'refined corners: {np.count_nonzero(sampler.accept_k)} of {interior.sum()}, '
          f'Bezier samples per corner: {sampler.accept_k[interior].tolist()}')
    print(f'guides: 18, added (refined) particles: {out.refined_count}, total {out.count}')
    guide_only = sampler.run(x, np.zeros_like(x), saturation, rho_other, offset, count,
                             ANGLE_DEG, HYSTERESIS_DEG, MAX_PER_SEGMENT, False)
    print(f'max turn angle: guides {max_turn_angle(guide_only):.1f} deg')
    out = sampler.run(x, np.zeros_like(x), saturation, rho_other, offset, count, ANGLE_DEG,
                      HYSTERESIS_DEG, MAX_PER_SEGMENT, True)
    print(f'max turn angle: refined {max_turn_angle(out):.1f} deg')
    draw(x, out, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'docs',
                              'figure4.png'))


def draw_guides(ax, x, alpha=1.0):
    """Input data as in the paper: yellow particles, brown lines."""
    for s in range(2):
        g = x[9 * s:9 * s + 9]
        ax.plot(g[:, 0], g[:, 2], '-', color='#8b5a2b', lw=2.5, alpha=alpha, zorder=1)
        ax.plot(g[:, 0], g[:, 2], 'o', ms=9, mfc='#ffd700', mec='#8b5a2b', alpha=alpha,
                zorder=2)


def draw(x, out, path):
    """Fig. 4c (input) and 4d (adaptive) side by side."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 5.6), sharex=True, sharey=True)
    draw_guides(axes[0], x)
    axes[0].set_title('(c) input: 2 strands x 9 guide particles')
    draw_guides(axes[1], x, alpha=0.6)
    for s in range(2):
        idx = out.curve_index[out.curve_offset[s]:out.curve_offset[s] + out.curve_count[s]]
        c = out.positions[idx]
        axes[1].plot(c[:, 0], c[:, 2], '-', color='red', lw=1.8, zorder=3)
    r = out.positions[out.refined == 1]
    axes[1].plot(r[:, 0], r[:, 2], 'o', ms=4.5, color='red', zorder=4)
    axes[1].set_title(f'(d) adaptive: +{out.refined_count} refined particles (red)')
    for ax in axes:
        ax.set_aspect('equal')
        ax.set_xlabel('x (m)')
        ax.grid(alpha=0.3)
    axes[0].set_ylabel('z (m)')
    fig.suptitle('Adaptive Bezier sampling of wet bent strands (paper fig. 4, eq. 4)')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f'wrote {os.path.normpath(path)}')


if __name__ == '__main__':
    main()
