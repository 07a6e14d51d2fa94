"""Particle state as structure-of-arrays with a fixed capacity.

Every array is allocated once, when a groom is loaded; a simulation step only writes into them.
Strand ``s`` owns particles ``strand_offset[s] .. strand_offset[s] + strand_count[s] - 1``,
root first.
"""

import numpy as np


class HairState:
    """Guide particles of all strands.

    Paper II: a porous particle has mass, density, saturation, position, force and velocity.
    """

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

        # Dynamic state (world frame).
        self.x = np.zeros((n, 3))          # positions
        self.x_prev = np.zeros((n, 3))     # positions at the start of the last step
        self.v = np.zeros((n, 3))          # velocities
        self.p = np.zeros((n, 3))          # predicted positions (DFTL scratch)
        self.correction = np.zeros((n, 3))  # FTL corrections d_i of the last substep
        self.force = np.zeros((n, 3))      # external force (N) in predict; 0 unless set (eq. 1
        #                                    moves positions, see cohesion.attract)
        self.contact = np.zeros(n, dtype=np.bool_)  # touched the head in the last substep

        # Porous particle fields.
        self.mass_dry = np.full(n, float(mass_dry))
        self.mass = self.mass_dry.copy()
        self.inv_mass = np.zeros(n)        # 1 / mass, 0 at the roots (they never move)
        self.radius = np.full(n, float(hair_radius))
        self.saturation = np.zeros(n)
        self.density = np.zeros(n)         # eq. 3 over all neighbours
        self.density_other = np.zeros(n)   # eq. 3 over particles of other strands only
        # Carried over from one step to the next by the passes that write them.
        self.rho_cohesion = np.zeros(n)    # eq. 1's density (the density pass, last step's end)
        self.drip_pending = np.zeros(self.n_strands)   # kg dripped per tip, not yet a drop
        self.was_refined = np.zeros(n, dtype=np.bool_)  # refinement hysteresis (adaptive)
        self.update_inverse_mass()

    def copy_from(self, other):
        """Take every array of ``other`` (a state of the same groom): a snapshot, a clone."""
        for name, value in vars(other).items():
            if isinstance(value, np.ndarray):
                getattr(self, name)[...] = value

    def update_inverse_mass(self):
        """``inv_mass`` from ``mass``: call after the masses change (the saturation pass)."""
        np.divide(1.0, self.mass, out=self.inv_mass)
        self.inv_mass[self.strand_offset] = 0.0

    def strand_slice(self, s):
        """Index range of strand ``s``."""
        o = self.strand_offset[s]
        return slice(o, o + self.strand_count[s])
