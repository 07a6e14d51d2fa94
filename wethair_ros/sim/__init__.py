"""The ROS-free wet hair simulator core.

One module per idea of the paper: ``dftl`` (strand dynamics), ``neighbours`` (spatial hash),
``density`` (eq. 3, or ``volume`` for its grid estimate), ``cohesion`` (eqs. 1-2),
``separation`` (the minimum distance between strands), ``exchange`` (water across touching
strands), ``saturation`` (water along strands, absorption, drips, drying), ``adaptive``
(Bezier refinement, eq. 4). ``simulator.HairSimulator`` runs them in order.

Every kernel is compiled ``nogil``: a step runs on a thread of its own in the node, and its
executor thread (poses at 100 Hz, diagnostics) takes the GIL while a kernel runs instead of
waiting for the kernel to return, or making the step wait for it after.
"""

import os

# numba's parallel kernels run on GNU OpenMP (or on Intel TBB, which numba prefers when the
# optional `tbb` package is installed: docs/design.md). OpenMP's idle threads spin by default:
# with anything else on the cores (the node's DDS and executor threads, the rest of a robot) a
# parallel region then waits for a spinner the OS has descheduled, and on shared cores a step
# takes several times as long (docs/design.md). Read when the OpenMP runtime starts (the first
# parallel kernel), so it must be set before; a value set by the user wins.
os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')
