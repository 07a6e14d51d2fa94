"""Reproduce the paper's figure 5: where adaptive sampling puts its particles on a wet scalp.

A scalp groom is wetted (saturation rising toward the tips, fig. 1b) while the head shakes and
nods; cohesion clumps the lower hair. Over the last second of the run, every refined particle
is counted by the half of its strand it lies in (upper: normalised arc length below 0.5, near
the roots; lower: the rest). The paper's claim: refinement gathers in the upper, sparser part,
where strands bend away from each other, and the clumped lower part gets few, because there the
density condition (density at i lower than at i + 1) fails.

Writes ``docs/figure5.png`` (side view, guides grey, refined particles red) and prints the
fractions. Run: ``.venv/bin/python docs/scripts/figure5.py [--strands N] [--particles M]``;
``--groom bundle`` hangs the strands free from a disc of roots under the head instead (the
scene where the paper's claim could hold: no strand lies on the head).
"""

import argparse
import os
import sys

import matplotlib
import numpy as np

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..'))
from wethair_ros.motion import nod, shake  # noqa: E402
from wethair_ros.sim.simulator import HairSimulator  # noqa: E402
from wethair_ros.sim.transforms import quat_multiply  # noqa: E402

DT = 1.0 / 60.0
DOCS = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'docs')


def refined_arc(sim):
    """Normalised arc length of the guide segment each refined output particle lies on."""
    out, st = sim.output, sim.state
    guides = out.refined == 0
    # Output points run strand by strand, root to tip: the guides seen so far (minus one) give
    # the segment a refined particle sits on.
    seen = np.cumsum(guides) - 1
    first_guide = np.searchsorted(seen, np.arange(st.n))   # output index of guide g
    segment_guide = seen - seen[first_guide[st.strand_offset[out.strand]]]
    index = st.strand_offset[out.strand] + segment_guide
    return st.arc[index[~guides]]


def run(strands, particles, seconds, wetness=1.0, extra=None, groom='scalp'):
    """Wet hair under motion; refined counts per half over the last second, and the sim."""
    sim = HairSimulator({'groom.kind': groom, 'groom.strands': strands,
                         'groom.particles_per_strand': particles, 'wetness.initial': wetness,
                         'render.strands_per_guide': 0, **(extra or {})})
    head_shake, head_nod = shake(25.0, 0.8), nod(10.0, 0.5)
    steps = int(seconds / DT)
    upper = lower = 0
    for k in range(steps):
        t = (k + 1) * DT
        (p, q1), (_, q2) = head_shake(t), head_nod(t)
        sim.set_head_pose(p, quat_multiply(q1, q2))
        sim.step(DT)
        if k >= steps - 60:
            arc = refined_arc(sim)
            upper += int(np.count_nonzero(arc < 0.5))
            lower += int(np.count_nonzero(arc >= 0.5))
    return upper, lower, sim


def draw(sim, upper, lower, path):
    """Side view of the last frame: guide curves grey, refined particles red."""
    out = sim.output
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    for s in range(sim.state.n_strands):
        idx = out.curve_index[out.curve_offset[s]:out.curve_offset[s] + out.curve_count[s]]
        c = out.positions[idx]
        ax.plot(c[:, 0], c[:, 2], '-', color='#8b5a2b', lw=0.4, alpha=0.35)
    r = out.positions[out.refined == 1]
    ax.plot(r[:, 0], r[:, 2], '.', ms=3, color='red')
    ax.add_patch(plt.Circle(sim.head.position[[0, 2]], sim.params['head.radius'],
                            color='#d9c2a7', zorder=0))
    total = max(upper + lower, 1)
    ax.set_title(f"wet {sim.params['groom.kind']}, {sim.state.n_strands} x "
                 f'{sim.state.strand_count[0]}: refined particles '
                 f'{100 * upper / total:.0f} % upper half, '
                 f'{100 * lower / total:.0f} % lower half', fontsize=9)
    ax.set_aspect('equal')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('z (m)')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f'wrote {os.path.normpath(path)}')


def main():
    """Run, print the fractions, draw."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--strands', type=int, default=1000)
    parser.add_argument('--particles', type=int, default=32)
    parser.add_argument('--seconds', type=float, default=6.0)
    parser.add_argument('--wetness', type=float, default=1.0)
    parser.add_argument('--groom', choices=('scalp', 'bundle'), default='scalp',
                        help='scalp: the default cap; bundle: strands hanging free from a disc')
    parser.add_argument('--set', nargs='*', default=[], metavar='NAME=VALUE',
                        help='more simulator parameters (numbers)')
    parser.add_argument('--out', default=os.path.join(DOCS, 'figure5.png'))
    a = parser.parse_args()
    extra = {k: float(v) for k, v in (item.split('=', 1) for item in a.set)}
    upper, lower, sim = run(a.strands, a.particles, a.seconds, a.wetness, extra, a.groom)
    total = max(upper + lower, 1)
    print(f'refined particles over the last second: {upper + lower} '
          f'(upper half {upper / total:.1%}, lower half {lower / total:.1%})')
    st = sim.state
    tips, roots = st.x[st.strand_offset + st.strand_count - 1], st.x[st.strand_offset]
    length = st.rest_length.sum() / st.n_strands
    print(f'tips {np.median(roots[:, 2] - tips[:, 2]):.3f} m below their roots (median) on '
          f'strands {length:.3f} m long')
    draw(sim, upper, lower, a.out)


if __name__ == '__main__':
    main()
