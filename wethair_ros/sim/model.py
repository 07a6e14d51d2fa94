"""The hair model: what a simulation of one groom never changes.

The groom's topology and rest shape in the head frame, and what follows from them once: rest
lengths, arc length, roots, dry masses and radii. Strand ``s`` owns particles
``strand_offset[s] .. strand_offset[s] + strand_count[s] - 1``, root first. Simulations of one
groom can share a model; everything that moves or carries over from one step to the next is
in ``HairState``.
"""

import numpy as np


class HairModel:
    """Static per-particle and per-strand data of the guide strands (read-only by convention)."""

    def __init__(self, rest_local, strand_offset, strand_count, hair_radius, mass_dry):
        rest_local = np.ascontiguousarray(rest_local, dtype=np.float64)
        n = rest_local.shape[0]
        self.n = n
        self.n_strands = len(strand_count)
        self.strand_offset = np.ascontiguousarray(strand_offset, dtype=np.int32)
        self.strand_count = np.ascontiguousarray(strand_count, dtype=np.int32)
        self.strand = np.repeat(np.arange(self.n_strands, dtype=np.int32), self.strand_count)

        # Rest shape in the head frame, and the quantities derived from it.
        self.rest_local = rest_local
        self.rest_length = np.zeros(n)
        self.arc = np.zeros(n)           # normalised arc length: 0 at the root, 1 at the tip
        for o, c in zip(self.strand_offset, self.strand_count):
            seg = np.linalg.norm(np.diff(rest_local[o:o + c], axis=0), axis=1)
            self.rest_length[o + 1:o + c] = seg
            cum = np.concatenate(([0.0], np.cumsum(seg)))
            self.arc[o:o + c] = cum / max(cum[-1], 1e-12)
        self.d0 = float(self.rest_length[self.rest_length > 0].mean())
        self.is_root = np.zeros(n, dtype=np.bool_)
        self.is_root[self.strand_offset] = True

        # Porous particles: dry mass and radius (paper II).
        self.mass_dry = np.full(n, float(mass_dry))
        self.radius = np.full(n, float(hair_radius))

    def strand_slice(self, s):
        """Index range of strand ``s``."""
        o = self.strand_offset[s]
        return slice(o, o + self.strand_count[s])
