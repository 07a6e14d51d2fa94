"""Where a step's time goes, kernel by kernel: ``python -m wethair_ros.tools.kernel_profile``.

Every numba kernel of ``wethair_ros.sim`` is wrapped in a timer while the profile runs; the
table gives each kernel's calls and milliseconds per step (``P``: a parallel kernel), and
what the step spends outside them (Python, NumPy). A scene of the benchmark
(``bench.SCENES``), soaked and moving as there. The costs are those of a plain process: on
cores shared with other work (the node's executor, a pose stream) each parallel kernel also
waits for its slower thread (docs/design.md).
"""

import argparse
import contextlib
import sys
import time

from numba.core.registry import CPUDispatcher

from . import bench
from ..sim.simulator import HairSimulator, kernel_runtime

OUTSIDE = 'outside the kernels'


def kernel_name(dispatcher):
    """``module.function`` of a kernel, e.g. ``dftl.follow_the_leader``."""
    func = dispatcher.py_func
    return f"{func.__module__.rsplit('.', 1)[-1]}.{func.__name__}"


def _timer(dispatcher, totals):
    name = kernel_name(dispatcher)

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        result = dispatcher(*args, **kwargs)
        entry = totals.setdefault(name, [0, 0.0])
        entry[0] += 1
        entry[1] += time.perf_counter() - t0
        return result
    return timed


def _sim_kernels():
    """``(module, attribute, kernel)``: each numba kernel of ``wethair_ros.sim``'s modules."""
    for name, module in list(sys.modules.items()):
        if name.startswith('wethair_ros.sim.') and module is not None:
            for attr, value in list(vars(module).items()):
                if isinstance(value, CPUDispatcher):
                    yield module, attr, value


@contextlib.contextmanager
def timed_kernels(totals):
    """Within: every kernel call of ``wethair_ros.sim`` adds to ``totals[name]`` = [calls, s].

    A kernel is looked up as a module attribute at each call, so each module's name for it
    is wrapped (one kernel imported into several modules adds to one entry); the kernels
    come back unwrapped on leaving.
    """
    wrapped = list(_sim_kernels())
    for module, attr, kernel in wrapped:
        setattr(module, attr, _timer(kernel, totals))
    try:
        yield
    finally:
        for module, attr, kernel in wrapped:
            setattr(module, attr, kernel)


def parallel_kernels():
    """Names of the kernels compiled ``parallel=True``."""
    return {kernel_name(kernel) for _, _, kernel in _sim_kernels()
            if kernel.targetoptions.get('parallel')}


def profile(scene, steps, warm_steps=30):
    """Step ``scene`` ``warm_steps`` untimed, then ``steps`` timed: (seconds, totals).

    ``seconds``: the simulator's own step times summed (``bench.timed_steps``, what the
    benchmark's step column reports), so the head's motion between steps is not in it.
    """
    params, motion_kind = bench.SCENES[scene]
    sim = HairSimulator(params)
    motion = bench.make_motion(motion_kind)
    bench.advance(sim, motion, warm_steps)   # loads the kernels, sets the hair moving
    totals = {}
    with timed_kernels(totals):
        step_ms, _ = bench.timed_steps(sim, motion, steps)
    return sum(step_ms) * 1e-3, totals


def table(seconds, totals, steps):
    """Markdown rows, costliest first, then what is outside the kernels and the whole step."""
    parallel = parallel_kernels()
    in_kernels = sum(s for _, s in totals.values())
    rows = ['| kernel | calls a step | ms a step | share of the step |', '|---|---|---|---|']
    for name, (calls, s) in sorted(totals.items(), key=lambda kv: -kv[1][1]):
        mark = 'P ' if name in parallel else ''
        rows.append(f'| {mark}{name} | {calls / steps:.1f} | {s * 1e3 / steps:.3f} | '
                    f'{100.0 * s / seconds:.1f} % |')
    outside = seconds - in_kernels
    rows.append(f'| {OUTSIDE} | | {outside * 1e3 / steps:.3f} | '
                f'{100.0 * outside / seconds:.1f} % |')
    rows.append(f'| step | | {seconds * 1e3 / steps:.3f} | 100 % |')
    return rows


def main(argv=None):
    """Print the table for one scene."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--scene', default='scalp_1000x32_packing', choices=sorted(bench.SCENES))
    ap.add_argument('--steps', type=int, default=200)
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error('--steps must be at least 1')
    seconds, totals = profile(args.scene, args.steps)
    cpu = bench.cpu_model() or 'CPU unknown'
    print(f'{args.scene}, {args.steps} steps of 1/60 s ({cpu}, numba {kernel_runtime()}); '
          'P: parallel\n')
    print('\n'.join(table(seconds, totals, args.steps)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
