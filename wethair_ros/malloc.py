"""glibc's allocator, told to keep the node's memory flat (no-ops where it is not glibc).

The node's threads (numba's, DDS's, the Rerun SDK's, its own) each get an allocator arena of
their own by default, and the Rerun SDK's threads allocate and free megabytes a second: the
arenas grew the resident memory of the node as shipped steadily (docs/design.md). Fewer
arenas, and handing free pages back now and then, keep it flat.
"""

import ctypes
import ctypes.util

M_ARENA_MAX = -8            # mallopt's parameter number (glibc malloc.h)
ARENAS = 2


def _libc():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6')
        return libc if hasattr(libc, 'mallopt') and hasattr(libc, 'malloc_trim') else None
    except OSError:
        return None


_LIBC = _libc()


def limit_arenas(arenas=ARENAS):
    """At most ``arenas`` allocator arenas for the threads started from now on; True if set.

    Call it before the threads start (the node's ``main``, before the kernels and rclpy).
    """
    return bool(_LIBC is not None and _LIBC.mallopt(M_ARENA_MAX, int(arenas)))


def trim():
    """Hand the allocator's free pages back to the system; True if any were (cheap, ms)."""
    return bool(_LIBC is not None and _LIBC.malloc_trim(0))
