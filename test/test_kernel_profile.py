"""The kernel profiler counts the kernels a step calls, and leaves them as it found them."""

from numba.core.registry import CPUDispatcher

from wethair_ros.sim import dftl
from wethair_ros.tools import kernel_profile


def test_profile_counts_the_passes_of_each_step_and_restores_the_kernels():
    steps = 4
    seconds, totals = kernel_profile.profile('two_strands', steps, warm_steps=2)
    # One DFTL substep a step in the benchmark's scenes: one follow-the-leader pass, one
    # velocity update, two fault guards (before and after the substeps).
    assert totals['dftl.follow_the_leader'][0] == steps
    assert totals['dftl.update_velocities'][0] == steps
    assert totals['dftl.reset_bad_strands'][0] == 2 * steps
    in_kernels = sum(s for _, s in totals.values())
    assert 0.0 < in_kernels <= seconds
    assert isinstance(dftl.follow_the_leader, CPUDispatcher)      # unwrapped again
    rows = kernel_profile.table(seconds, totals, steps)
    assert any(row.startswith('| P dftl.follow_the_leader | 1.0 |') for row in rows)
    assert rows[-2].startswith(f'| {kernel_profile.OUTSIDE} |')
    assert rows[-1].startswith('| step |')
