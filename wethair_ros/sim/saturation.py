"""Water that moves: absorption, transport along strands, dripping at the tips, drying.

The paper gives each porous hair particle a saturation ``S`` in [0, 1] and raises it toward the
tips of wet hair (fig. 1b); docs/method.md §4 adds what the literature does with it. Per particle
``i`` (all rates in 1/s, every step of length ``dt``):

* Target (fig. 1b): the wetness command ``w`` sets ``T_i = w * arc_i ** tip_exponent``, roots
  drier, tips wetter (``tip_exponent = 0``: uniform; ``0 ** 0 = 1``).
* Absorption and drying, solved exactly: ``dS/dt = a (T - S)`` while ``S < T`` (absorption only
  raises ``S``; the water comes from outside and is counted as absorbed) and ``- e S`` always
  (evaporation). The solution is exponential, so it does not depend on ``dt``; when drying
  carries ``S`` below ``T`` inside a step, the crossing time is solved for too.
* Transport along the strand, per segment ``(i, i+1)``, conservative (what leaves ``i`` enters
  ``i+1``), as a water flux in kg/s:

  - diffusion ``q = k_d * c * d0^2 / L * (S_i - S_{i+1})``, i.e. a fibre diffusivity
    ``k_d d0^2``, so that on evenly spaced particles ``dS_i/dt = k_d (S_{i-1} - 2 S_i +
    S_{i+1})``;
  - gravity ``q = k_g * c * d0 * slope * S_up * (1 - S_down)``: water runs downhill along the
    segment (toward the tip when the tip is lower, toward the root when the strand points up),
    ``slope = (z_up - z_down) / |x_{i+1} - x_i|`` from the current positions, gravity along
    -z. The factor ``1 - S_down`` is the room left below, so transport never overfills.

  Integrated with explicit SSP-RK2 (Heun) substeps no longer than ``CFL / (k_d max_i G^d_i +
  k_g max_i G^g_i)``, where ``G_i`` is the sum of particle ``i``'s segment conductances divided
  by its capacity. Under that bound each Euler stage is a convex combination of ``S`` and of
  ``1 - S``, so ``S`` stays in [0, 1] for any ``dt`` and any rate without clipping water away;
  Heun averages two such stages, so it keeps the bound and is second order.
* One substep ``h`` (Strang splitting, second order): local ``h/2``, transport ``h``, local
  ``h/2``, then the tip drips. At 60 Hz with the default rates one substep is enough.
* Dripping: a tip above ``wetness.capacity`` (a saturation) loses the excess, counted as
  dripped. The dripped water of each tip is gathered into drops of ``drop_mass`` kg (default
  0.05 g, a real drop); ``drips`` counts whole drops, so the count does not depend on ``dt``.
* Water stored in particle ``i`` is ``S_i * C_i`` kg, with ``C_i = c * (L_i + L_{i+1}) / 2``
  (its share of the strand: half of each neighbouring rest segment, roots and tips included) and
  ``c = water_per_metre`` kg/m (default: the dry mass of one mean segment per ``d0`` of strand,
  so that a soaked strand holds about its dry mass in water, matching ``mass_gain = 1``).
* Mass, stiffness and damping follow ``S`` (docs/method.md §4): ``mass = mass_dry (1 + mass_gain
  S)``, ``stiffness_scale = 1 + stiffness_gain S``, ``damping_scale = 1 + damping_gain S``.
  ``S`` itself changes continuously in time, so these never jump.

Water balance: ``absorbed - dripped - evaporated = change of stored water`` (kg), exactly up to
round-off. Stored water is always recomputed from ``state.saturation``, so an external
conservative exchange between calls (the water exchange across touching strands,
``exchange.WaterExchange``, which the simulator runs before this pass) keeps the balance.
Round-off that puts ``S`` a hair outside [0, 1] (from here or from outside) is clamped with
its water counted (above 1: dripped, below 0: absorbed).
"""

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from .config import SimConfig
from .state import ABSORBED, CLAMPED, DRIPPED, EVAPORATED

CFL = 0.5             # fraction of the positivity limit one transport substep may use
DROP_MASS = 5e-5      # kg, one drop of water (0.05 mL)
MIN_SEGMENT = 0.1     # diffusion conductance uses segment lengths of at least this * d0


class WetnessRates(NamedTuple):
    """The ``wetness.*`` parameters the pass needs (field = parameter name without prefix)."""

    tip_exponent: float
    absorption_rate: float   # 1/s
    drying_rate: float       # 1/s
    diffusion_along: float   # 1/s
    gravity_flow: float      # 1/s per unit of downward slope
    capacity: float          # saturation above which a tip drips
    mass_gain: float
    stiffness_gain: float
    damping_gain: float

    @classmethod
    def from_config(cls, config=None):
        """Rates from a ``SimConfig``'s ``wetness`` (default: the defaults)."""
        wetness = (config or SimConfig()).wetness
        return cls(*(float(getattr(wetness, name)) for name in cls._fields))


# --- exact local solution: absorption toward the target and evaporation -----------------------
@njit(cache=True, nogil=True)
def _absorb_and_dry(s0, target, absorb, dry, h, decay, relax):
    """Exact ``S(h)`` of ``dS/dt = absorb (T - S) [S < T] - dry S``; returns (S, evaporated).

    ``decay = exp(-dry h)`` and ``relax = 1 - exp(-(absorb + dry) h)`` are passed in, computed
    once per step for all particles.
    """
    s = s0
    rest = h
    evaporated = 0.0
    if s0 >= target:
        # Absorption is off until drying brings S down to the target (crossing time t_c).
        if target > 0.0 and s0 * decay < target:
            rest = h - math.log(s0 / target) / dry
            relax = -math.expm1(-(absorb + dry) * rest)
            evaporated = s0 - target
            s = target
        else:
            s = s0 * decay
            return s, s0 - s
    rate = absorb + dry
    if rate > 0.0:
        inv_rate = 1.0 / rate
        s_eq = absorb * target * inv_rate
        integral = s_eq * rest + (s - s_eq) * relax * inv_rate   # of S over the rest of the step
        evaporated += dry * integral
        s = s + (s_eq - s) * relax
    return s, evaporated


def _absorb_and_dry_reference(s0, target, absorb, dry, h):
    """Vectorised ``_absorb_and_dry`` for the NumPy reference."""
    with np.errstate(divide='ignore', invalid='ignore'):
        above = s0 >= target
        decayed = s0 * np.exp(-dry * h)
        crosses = above & (dry > 0.0) & (target > 0.0) & (decayed < target)
        t_cross = np.where(crosses, np.log(np.where(crosses, s0 / target, 1.0)) / max(dry, 1e-300),
                           0.0)
        rest = np.where(crosses, h - t_cross, h)
        s = np.where(crosses, target, s0)
        evaporated = np.where(crosses, s0 - target, 0.0)
        rate = absorb + dry
        if rate > 0.0:
            s_eq = absorb * target / rate
            one_minus_e = -np.expm1(-rate * rest)
            integral = s_eq * rest + (s - s_eq) * one_minus_e / rate
            s_absorb = s + (s_eq - s) * one_minus_e
            evap_absorb = evaporated + dry * integral
        else:
            s_absorb, evap_absorb = s, evaporated
    only_dry = above & ~crosses
    s_new = np.where(only_dry, decayed, s_absorb)
    evaporated = np.where(only_dry, s0 - decayed, evap_absorb)
    return s_new, evaporated


@njit(cache=True, nogil=True)
def _absorb_and_dry_strand(sat, water_capacity, target, first, end, absorb, dry, h):
    """Exact local step on particles first..end-1; returns (absorbed, evaporated) in kg."""
    absorbed = 0.0
    evaporated = 0.0
    decay = math.exp(-dry * h)
    relax = -math.expm1(-(absorb + dry) * h)
    for i in range(first, end):
        s_new, evap = _absorb_and_dry(sat[i], target[i], absorb, dry, h, decay, relax)
        evaporated += evap * water_capacity[i]
        absorbed += (s_new - sat[i] + evap) * water_capacity[i]
        sat[i] = s_new
    return absorbed, evaporated


# --- transport along a strand -----------------------------------------------------------------
@njit(cache=True, nogil=True)
def _downward_slope(x, i):
    """Drop of segment (i, i+1) per unit length: > 0 when i+1 is lower (gravity along -z)."""
    dx = x[i + 1, 0] - x[i, 0]
    dy = x[i + 1, 1] - x[i, 1]
    dz = x[i, 2] - x[i + 1, 2]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dz / length if length > 0.0 else 0.0


@njit(cache=True, nogil=True)
def _segment_flux(sat, slope, cond_diff, cond_grav, i, diffusion, gravity_flow):
    """Water flux (kg/s) from particle ``i`` to ``i+1``: diffusion plus downhill flow."""
    j = i + 1
    q = diffusion * cond_diff[i] * (sat[i] - sat[j])
    if slope[i] > 0.0:
        q += gravity_flow * cond_grav[i] * slope[i] * sat[i] * (1.0 - sat[j])
    else:
        q += gravity_flow * cond_grav[i] * slope[i] * sat[j] * (1.0 - sat[i])
    return q


@njit(cache=True, nogil=True)
def _transport_euler(sat, inv_capacity, cond_diff, cond_grav, slope, flux, first, tip, h,
                     diffusion, gravity_flow):
    """One explicit step of the segment fluxes of a strand (conservative: -q at i, +q at i+1).

    ``inv_capacity = 1 / C`` (1/kg): products instead of divisions, four a particle a step.
    """
    for i in range(first, tip):
        flux[i] = h * _segment_flux(sat, slope, cond_diff, cond_grav, i, diffusion, gravity_flow)
    for i in range(first, tip):
        sat[i] -= flux[i] * inv_capacity[i]
        sat[i + 1] += flux[i] * inv_capacity[i + 1]


@njit(cache=True, nogil=True)
def _clamp_strand(sat, water_capacity, first, end):
    """Round-off guard: S into [0, 1]; returns the water (dripped above 1, absorbed below 0)."""
    dripped = 0.0
    absorbed = 0.0
    for i in range(first, end):
        if sat[i] > 1.0:
            dripped += (sat[i] - 1.0) * water_capacity[i]
            sat[i] = 1.0
        elif sat[i] < 0.0:
            absorbed -= sat[i] * water_capacity[i]
            sat[i] = 0.0
    return dripped, absorbed


@njit(cache=True, nogil=True, parallel=True)
def _saturation_kernel(sat, water_capacity, inv_capacity, cond_diff, cond_grav, x, profile,
                       strand_offset, strand_count, mass_dry, mass, stiffness_scale,
                       damping_scale, target, slope, flux, sat_start, drip_pending,
                       strand_water, strand_drops, target_wetness, h, n_sub, absorb, dry,
                       diffusion, gravity_flow, capacity, mass_gain, stiffness_gain,
                       damping_gain, drop_mass):
    for s in prange(strand_offset.shape[0]):
        first = strand_offset[s]
        end = first + strand_count[s]
        tip = end - 1
        evaporated = 0.0
        for i in range(first, end):
            target[i] = target_wetness * profile[i]          # fig. 1b: arc ** tip_exponent
        for i in range(first, tip):
            slope[i] = _downward_slope(x, i) if gravity_flow > 0.0 else 0.0
        dripped, absorbed = _clamp_strand(sat, water_capacity, first, end)
        clamped = dripped + absorbed
        for _ in range(n_sub):
            gained, lost = _absorb_and_dry_strand(sat, water_capacity, target, first, end,
                                                  absorb, dry, 0.5 * h)
            absorbed += gained
            evaporated += lost
            for i in range(first, end):
                sat_start[i] = sat[i]
            _transport_euler(sat, inv_capacity, cond_diff, cond_grav, slope, flux, first,
                             tip, h, diffusion, gravity_flow)
            _transport_euler(sat, inv_capacity, cond_diff, cond_grav, slope, flux, first,
                             tip, h, diffusion, gravity_flow)
            for i in range(first, end):
                sat[i] = 0.5 * (sat_start[i] + sat[i])      # SSP-RK2 (Heun)
            spilled, filled = _clamp_strand(sat, water_capacity, first, end)
            dripped += spilled
            absorbed += filled
            clamped += spilled + filled
            gained, lost = _absorb_and_dry_strand(sat, water_capacity, target, first, end,
                                                  absorb, dry, 0.5 * h)
            absorbed += gained
            evaporated += lost
            if sat[tip] > capacity:
                excess = (sat[tip] - capacity) * water_capacity[tip]
                dripped += excess
                drip_pending[s] += excess
                sat[tip] = capacity
        drops = math.floor(drip_pending[s] / drop_mass)
        drip_pending[s] -= drops * drop_mass
        strand_drops[s] = np.int64(drops)
        strand_water[s, ABSORBED] = absorbed
        strand_water[s, DRIPPED] = dripped
        strand_water[s, EVAPORATED] = evaporated
        strand_water[s, CLAMPED] = clamped
        for i in range(first, end):
            mass[i] = mass_dry[i] * (1.0 + mass_gain * sat[i])
            stiffness_scale[i] = 1.0 + stiffness_gain * sat[i]
            damping_scale[i] = 1.0 + damping_gain * sat[i]


class SaturationPass:
    """Moves the water of ``state.saturation``; keeps the water balance in kg.

    ``absorbed``, ``dripped``, ``evaporated`` (kg) and ``drips`` (whole drops of
    ``drop_mass`` kg) are running totals since the start, so that ``absorbed - dripped -
    evaporated == stored_water(state) - initial stored water`` at any time. ``clamped`` (kg,
    included in those) is what the round-off guard moved; it stays at round-off level. They
    are kept in the state (``water_totals``, ``drips``), with the drips in flight.
    """

    def __init__(self, state, water_per_metre=None, drop_mass=DROP_MASS):
        n = state.n
        d0 = state.d0
        if water_per_metre is None:
            water_per_metre = float(np.mean(state.mass_dry)) / d0
        self.water_per_metre = float(water_per_metre)       # kg of water per metre at S = 1
        self.drop_mass = float(drop_mass)

        # Segment (i, i+1) is stored at index i; tips have none.
        segment = np.zeros(n)
        has_next = np.ones(n, dtype=np.bool_)
        has_next[state.strand_offset + state.strand_count - 1] = False
        segment[:-1][has_next[:-1]] = state.rest_length[1:][has_next[:-1]]
        share = 0.5 * (state.rest_length + segment)
        self.water_capacity = self.water_per_metre * share              # C_i, kg at S = 1
        self.inv_capacity = np.divide(1.0, self.water_capacity,
                                      out=np.zeros(n), where=self.water_capacity > 0.0)
        self.cond_diff = np.where(has_next, self.water_per_metre * d0 * d0
                                  / np.maximum(segment, MIN_SEGMENT * d0), 0.0)
        self.cond_grav = np.where(has_next, self.water_per_metre * d0, 0.0)
        self._edges = np.flatnonzero(has_next)
        self._tips = state.strand_offset + state.strand_count - 1
        self.max_ratio_diff = self._max_ratio(self.cond_diff)
        self.max_ratio_grav = self._max_ratio(self.cond_grav)

        self.stiffness_scale = np.ones(n)   # derived from S each run (not carried over)
        self.damping_scale = np.ones(n)
        self._totals = state.water_totals           # ABSORBED .. CLAMPED (kg)
        self._drips = state.drips
        self.substeps = 1                           # transport substeps of the last run
        s = state.n_strands
        self._flux = np.zeros(n)
        self._target = np.zeros(n)
        self._profile = np.zeros(n)                 # arc ** tip_exponent, of the exponent below
        self._profile_exponent = None
        self._slope = np.zeros(n)
        self._sat_start = np.zeros(n)
        self._drip_pending = state.drip_pending      # kg dripped per tip, not yet a whole drop
        self._strand_water = np.zeros((s, 4))       # kg absorbed, dripped, evaporated, clamped
        self._step_water = np.zeros(4)
        self._strand_drops = np.zeros(s, dtype=np.int64)

    absorbed = property(lambda self: float(self._totals[ABSORBED]), doc='kg absorbed so far.')
    dripped = property(lambda self: float(self._totals[DRIPPED]), doc='kg dripped so far.')
    evaporated = property(lambda self: float(self._totals[EVAPORATED]),
                          doc='kg evaporated so far.')
    clamped = property(lambda self: float(self._totals[CLAMPED]),
                       doc='kg moved by the round-off guard (part of absorbed and dripped).')
    drips = property(lambda self: int(self._drips[0]), doc='Whole drops fallen so far.')

    def _max_ratio(self, conductance):
        """max_i (sum of the conductances of i's segments) / C_i: the transport speed bound."""
        total = conductance.copy()
        total[1:] += conductance[:-1]               # segment (i-1, i); zero across strands
        with np.errstate(divide='ignore', invalid='ignore'):
            ratio = np.where(self.water_capacity > 0.0, total / self.water_capacity, 0.0)
        return float(ratio.max()) if ratio.size else 0.0

    def target_profile(self, state, tip_exponent):
        """``arc ** tip_exponent`` (fig. 1b, the target per unit wetness), cached per exponent.

        Cached because a power per particle on every step was a large share of this pass.
        """
        if self._profile_exponent != tip_exponent:
            np.power(state.arc, tip_exponent, out=self._profile)
            self._profile_exponent = tip_exponent
        return self._profile

    def stored_water(self, state):
        """Water held by all particles now (kg)."""
        return float(np.dot(state.saturation, self.water_capacity))

    def transport_substeps(self, dt, rates):
        """Substeps keeping each explicit transport step within the positivity bound."""
        speed = (rates.diffusion_along * self.max_ratio_diff
                 + rates.gravity_flow * self.max_ratio_grav)
        return max(1, int(math.ceil(dt * speed / CFL)))

    def run(self, state, target_wetness, dt, rates):
        """Advance the water by ``dt`` s toward ``target_wetness`` in [0, 1] (``WetnessRates``).

        Writes ``state.saturation``, ``state.mass``, ``stiffness_scale`` and ``damping_scale``.
        """
        n_sub = self.transport_substeps(dt, rates)
        self.substeps = n_sub
        _saturation_kernel(
            state.saturation, self.water_capacity, self.inv_capacity, self.cond_diff,
            self.cond_grav, state.x, self.target_profile(state, rates.tip_exponent),
            state.strand_offset,
            state.strand_count, state.mass_dry, state.mass,
            self.stiffness_scale, self.damping_scale, self._target, self._slope, self._flux,
            self._sat_start, self._drip_pending, self._strand_water, self._strand_drops,
            float(target_wetness), dt / n_sub, n_sub, rates.absorption_rate,
            rates.drying_rate, rates.diffusion_along, rates.gravity_flow, rates.capacity,
            rates.mass_gain, rates.stiffness_gain, rates.damping_gain, self.drop_mass)
        self._totals += np.sum(self._strand_water, axis=0, out=self._step_water)
        self._drips += self._strand_drops.sum()

    def run_reference(self, state, target_wetness, dt, rates):
        """Plain NumPy version of ``run`` (same results to round-off; allocates)."""
        sat, cap, tips = state.saturation, self.water_capacity, self._tips
        n_sub = self.transport_substeps(dt, rates)
        self.substeps = n_sub
        h = dt / n_sub
        target = target_wetness * state.arc ** rates.tip_exponent
        edges = self._edges
        step = state.x[edges + 1] - state.x[edges]
        length = np.linalg.norm(step, axis=1)
        with np.errstate(divide='ignore', invalid='ignore'):
            slope = np.where(length > 0.0, -step[:, 2] / length, 0.0)
        if rates.gravity_flow <= 0.0:
            slope[:] = 0.0

        def local(half):
            s_new, evap = _absorb_and_dry_reference(sat, target, rates.absorption_rate,
                                                    rates.drying_rate, half)
            self._totals[EVAPORATED] += np.dot(evap, cap)
            self._totals[ABSORBED] += np.dot(s_new - sat + evap, cap)
            sat[:] = s_new

        def euler():
            up, down = sat[edges], sat[edges + 1]
            flow = np.where(slope > 0.0, up * (1.0 - down), down * (1.0 - up))
            flux = h * (rates.diffusion_along * self.cond_diff[edges] * (up - down)
                        + rates.gravity_flow * self.cond_grav[edges] * slope * flow)
            sat[edges] -= flux / cap[edges]
            sat[edges + 1] += flux / cap[edges + 1]

        self._clamp_reference(sat)
        for _ in range(n_sub):
            local(0.5 * h)
            start = sat.copy()
            euler()
            euler()
            sat[:] = 0.5 * (start + sat)
            self._clamp_reference(sat)
            local(0.5 * h)
            excess = np.maximum(sat[tips] - rates.capacity, 0.0) * cap[tips]
            self._totals[DRIPPED] += excess.sum()
            self._drip_pending += excess
            sat[tips] = np.minimum(sat[tips], rates.capacity)
        drops = np.floor(self._drip_pending / self.drop_mass)
        self._drip_pending -= drops * self.drop_mass
        self._drips += int(drops.sum())
        state.mass[:] = state.mass_dry * (1.0 + rates.mass_gain * sat)
        self.stiffness_scale[:] = 1.0 + rates.stiffness_gain * sat
        self.damping_scale[:] = 1.0 + rates.damping_gain * sat

    def _clamp_reference(self, sat):
        cap = self.water_capacity
        spilled = float(np.dot(np.maximum(sat - 1.0, 0.0), cap))
        filled = float(np.dot(np.maximum(-sat, 0.0), cap))
        self._totals[DRIPPED] += spilled
        self._totals[ABSORBED] += filled
        self._totals[CLAMPED] += spilled + filled
        np.clip(sat, 0.0, 1.0, out=sat)
