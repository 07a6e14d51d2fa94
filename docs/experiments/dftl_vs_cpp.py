"""The DFTL substep on one thread against a plain C++ one, side by side on the same strands.

Run: ``.venv/bin/python docs/experiments/dftl_vs_cpp.py [STRANDS PARTICLES]`` (needs g++).

The C++ substep is the textbook Dynamic Follow-The-Leader (Mueller et al. 2012), float64, one
thread, compiled here with ``-O3 -march=native``: predict ``p = x + dt v + dt^2 g``, project
each particle to its rest length from its leader, ``v = (p - x) / dt - s_damp d_{i+1} / dt``.
The simulator's substep (``dftl.predict``, ``dftl.follow_the_leader``,
``dftl.update_velocities``, on one numba thread) does more per particle: roots from the head
pose, the wet damping and the bending spring toward the rest shape, the head's ellipsoid test
in its frame, contact friction. Both run on the same 1,000 x 32 strands (soaked, after a
second of shaking), in alternating blocks in one process; ns per particle per substep.
"""

import ctypes
import pathlib
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[2]
sys.path[:0] = [str(REPO)]
from wethair_ros.sim import dftl  # noqa: E402
from wethair_ros.sim.simulator import HairSimulator  # noqa: E402
from wethair_ros.tools import bench  # noqa: E402

CPP = r'''
#include <cmath>
extern "C" void ftl_substep(double* x, double* v, double* p, double* corr,
                            const double* rest_length, const double* roots, long strands,
                            long m, double dt, double gravity, double s_damp) {
    const double inv_dt = 1.0 / dt;
    for (long s = 0; s < strands; ++s) {
        double* xs = x + 3 * s * m; double* vs = v + 3 * s * m;
        double* ps = p + 3 * s * m; double* cs = corr + 3 * s * m;
        const double* rl = rest_length + s * m;
        for (int k = 0; k < 3; ++k) { ps[k] = roots[3 * s + k]; cs[k] = 0.0; }
        for (long i = 1; i < m; ++i)
            for (int k = 0; k < 3; ++k)
                ps[3 * i + k] = xs[3 * i + k] + dt * vs[3 * i + k]
                                - (k == 2 ? dt * dt * gravity : 0.0);
        for (long i = 1; i < m; ++i) {
            double d[3], before[3], len2 = 0.0;
            for (int k = 0; k < 3; ++k) {
                before[k] = ps[3 * i + k];
                d[k] = before[k] - ps[3 * (i - 1) + k];
                len2 += d[k] * d[k];
            }
            const double scale = rl[i] / std::sqrt(len2);
            for (int k = 0; k < 3; ++k) {
                ps[3 * i + k] = ps[3 * (i - 1) + k] + d[k] * scale;
                cs[3 * i + k] = ps[3 * i + k] - before[k];
            }
        }
        for (long i = 0; i < m; ++i)
            for (int k = 0; k < 3; ++k) {
                double vel = (ps[3 * i + k] - xs[3 * i + k]) * inv_dt;
                if (i > 0 && i + 1 < m) vel -= s_damp * cs[3 * (i + 1) + k] * inv_dt;
                vs[3 * i + k] = vel;
                xs[3 * i + k] = ps[3 * i + k];
            }
    }
}
'''


def build_cpp(tmp):
    """Compile the C++ substep into a shared library; its function through ctypes."""
    src, lib = pathlib.Path(tmp) / 'ftl.cpp', pathlib.Path(tmp) / 'libftl.so'
    src.write_text(CPP)
    subprocess.run(['g++', '-O3', '-march=native', '-shared', '-fPIC', str(src), '-o', str(lib)],
                   check=True)
    fn = ctypes.CDLL(str(lib)).ftl_substep
    dbl = ctypes.POINTER(ctypes.c_double)
    fn.argtypes = [dbl] * 6 + [ctypes.c_long] * 2 + [ctypes.c_double] * 3
    return fn


def ptr(a):
    """A float64 array's data pointer for ctypes."""
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def main():
    """Set up one scene, time both substeps alternately, print ns per particle."""
    strands, m = (int(sys.argv[1]), int(sys.argv[2])) if len(sys.argv) > 2 else (1000, 32)
    sim = HairSimulator(bench.scalp(strands, m))
    motion = bench.make_motion('shake')
    bench.advance(sim, motion, 60)
    numba.set_num_threads(1)
    st, head = sim.state, sim.head
    n, dt = st.n, 1.0 / 60.0
    c = sim.config
    rot, trans = head.matrix().copy(), head.position.copy()
    semi = sim._collision_axes
    keep, bend = np.empty(n), np.empty(n)
    dftl.substep_factors(sim._stiffness_profile, sim.water.stiffness_scale,
                         sim.water.damping_scale, c.dynamics.damping, dt, keep, bend)
    force = np.zeros((n, 3))
    corr, contact = np.zeros((n, 3)), np.zeros(n, dtype=np.bool_)
    gravity, s_damp, friction = c.dynamics.gravity, c.dynamics.s_damp, c.head.friction
    x0, v0 = st.x.copy(), st.v.copy()
    roots = np.ascontiguousarray(x0[st.strand_offset])

    def ours(x, v, p):
        dftl.predict(x, v, p, force, st.mass, st.rest_local, bend, keep, 0.0, st.strand_offset,
                     st.strand_count, rot, trans, dt, gravity)
        dftl.follow_the_leader(x, p, corr, contact, st.rest_length, st.strand_offset,
                               st.strand_count, rot, trans, semi, True)
        dftl.update_velocities(x, v, p, corr, contact, st.strand_offset, st.strand_count, rot,
                               trans, rot, trans, semi, dt, s_damp, friction)

    def ours_ftl(x, v, p):
        dftl.follow_the_leader(x, p, corr, contact, st.rest_length, st.strand_offset,
                               st.strand_count, rot, trans, semi, False)

    with tempfile.TemporaryDirectory() as tmp:
        cpp = build_cpp(tmp)

        def theirs(x, v, p):
            cpp(ptr(x), ptr(v), ptr(p), ptr(corr), ptr(st.rest_length), ptr(roots), strands,
                m, dt, gravity, s_damp)

        variants = {'C++ DFTL substep': theirs, 'simulator substep (3 kernels)': ours,
                    'simulator follow_the_leader alone, no head': ours_ftl}
        times = {k: [] for k in variants}
        for _ in range(12):
            for name, fn in variants.items():
                x, v, p = x0.copy(), v0.copy(), x0.copy()
                fn(x, v, p)                         # first touch, compile
                t0 = time.perf_counter()
                for _ in range(50):
                    fn(x, v, p)
                times[name].append((time.perf_counter() - t0) / 50 / n * 1e9)
    base = np.median(times['C++ DFTL substep'])
    print(f'{strands} x {m}, one thread ({bench.cpu_model() or "CPU unknown"}), '
          'ns per particle per substep, median of 12 blocks of 50:')
    for name, t in times.items():
        print(f'  {name:45s} {np.median(t):6.1f}  ({np.median(t) / base:.2f}x the C++)')


if __name__ == '__main__':
    main()
