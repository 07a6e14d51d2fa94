"""What the simulator hands to publishers: guide and refined particles, and strand curves.

``points`` are all particles (guides + refined), ordered strand by strand, root to tip along the
curve, with ``refined`` telling which is which. ``curve_index`` lists, per strand, the indices
into ``points`` of the polyline to draw: every guide except those at a refined corner (where the
Bezier samples replace the corner), plus all refined particles.
"""

from dataclasses import dataclass

import numpy as np


@dataclass
class HairOutput:
    """Views into fixed-capacity buffers; valid until the next step."""

    positions: np.ndarray      # (K, 3) float64
    velocity: np.ndarray       # (K, 3) float64
    saturation: np.ndarray     # (K,) float64
    density: np.ndarray        # (K,) float64
    strand: np.ndarray         # (K,) uint32
    refined: np.ndarray        # (K,) uint8, 1 for a refined (Bezier) particle
    curve_index: np.ndarray    # (C,) int32 indices into the arrays above
    curve_offset: np.ndarray   # (S,) int32 start of strand s in curve_index
    curve_count: np.ndarray    # (S,) int32 vertices of strand s in curve_index

    @property
    def count(self):
        """Number of particles, guides and refined."""
        return self.positions.shape[0]

    @property
    def refined_count(self):
        """Number of refined particles."""
        return int(np.count_nonzero(self.refined))
