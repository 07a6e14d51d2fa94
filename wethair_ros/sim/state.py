"""What moves and what carries over between steps, as structure-of-arrays of fixed capacity.

Every array is allocated once, when a groom is loaded; a simulation step only writes into them.
The static data (topology, rest shape, dry masses, radii) is the ``HairModel``; the state reads
it through for the kernels' convenience (``state.strand_offset`` is ``state.model.strand_offset``).
Copying, snapshotting or comparing a simulation is a copy of its state (``copy_from``).
"""

import numpy as np

# The model's fields, read through the state.
MODEL_FIELDS = ('n', 'n_strands', 'strand_offset', 'strand_count', 'strand', 'rest_local',
                'rest_length', 'arc', 'd0', 'is_root', 'mass_dry', 'radius')
# Rows of ``head_pose``: the pose now (end of the last step) and the one the next step reaches,
# each position (3) then unit quaternion (x, y, z, w).
HEAD_NOW, HEAD_TARGET = range(2)
# Entries of ``water_totals``: kg since the start (see ``SaturationPass``).
ABSORBED, DRIPPED, EVAPORATED, CLAMPED = range(4)


class HairState:
    """Guide particles of all strands, the head pose and the running totals of a simulation.

    Paper II: a porous particle has mass, density, saturation, position, force and velocity.
    """

    def __init__(self, model):
        self.model = model
        n = model.n
        # Dynamic state (world frame).
        self.x = np.zeros((n, 3))          # positions
        self.x_prev = np.zeros((n, 3))     # positions at the start of the last step
        self.v = np.zeros((n, 3))          # velocities
        self.p = np.zeros((n, 3))          # predicted positions (DFTL scratch)
        self.correction = np.zeros((n, 3))  # FTL corrections d_i of the last substep
        self.force = np.zeros((n, 3))      # external force (N) in predict; 0 unless set (eq. 1
        #                                    moves positions, see cohesion.attract)
        self.contact = np.zeros(n, dtype=np.bool_)  # touched the head in the last substep
        self.head_pose = np.zeros((2, 7))  # HEAD_NOW, HEAD_TARGET: position, quaternion
        self.head_pose[:, 6] = 1.0

        # Porous particle fields.
        self.mass = model.mass_dry.copy()
        self.inv_mass = np.zeros(n)        # 1 / mass, 0 at the roots (they never move)
        self.saturation = np.zeros(n)
        self.density = np.zeros(n)         # eq. 3 over all neighbours
        self.density_other = np.zeros(n)   # eq. 3 over particles of other strands only
        # Carried over from one step to the next by the passes that write them.
        self.rho_cohesion = np.zeros(n)    # eq. 1's density (the density pass, last step's end)
        self.drip_pending = np.zeros(model.n_strands)   # kg dripped per tip, not yet a drop
        self.was_refined = np.zeros(n, dtype=np.bool_)  # refinement hysteresis (adaptive)
        self.water_totals = np.zeros(4)    # ABSORBED .. CLAMPED, kg
        self.drips = np.zeros(1, dtype=np.int64)        # whole drops fallen so far
        # The simulation's clock and inputs.
        self.steps = 0
        self.sim_time = 0.0
        self.strand_resets = 0             # strands put back to rest by the fault guard
        self.exchange_owed = 0.0           # s of water exchange gathered (exchange_time)
        self.wetness_target = 0.0
        self.update_inverse_mass()

    def copy_from(self, other):
        """Take every array and number of ``other`` (a state of the same groom): a snapshot."""
        if other.model.n != self.model.n or other.model.n_strands != self.model.n_strands:
            raise ValueError('states of different grooms')
        for name, value in vars(other).items():
            if isinstance(value, np.ndarray):
                getattr(self, name)[...] = value
            elif isinstance(value, (int, float)):
                setattr(self, name, value)

    def copy(self):
        """A new state of the same model with this one's values."""
        twin = HairState(self.model)
        twin.copy_from(self)
        return twin

    def update_inverse_mass(self):
        """``inv_mass`` from ``mass``: call after the masses change (the saturation pass)."""
        np.divide(1.0, self.mass, out=self.inv_mass)
        self.inv_mass[self.model.strand_offset] = 0.0

    def strand_slice(self, s):
        """Index range of strand ``s``."""
        return self.model.strand_slice(s)


def _model_field(name):
    return property(lambda state: getattr(state.model, name),
                    doc=f"The model's ``{name}`` (static).")


for _name in MODEL_FIELDS:
    setattr(HairState, _name, _model_field(_name))
