"""The facade: build a simulator from parameters, set the head pose, ``step(dt)``, read out.

One step, in the paper's order (each pass lives in the module named after its concept)::

    saturation (water exchange across strands, transport along them) -> DFTL substeps
    (predict, cohesion: eqs. 1-2 as an implicit step on the predicted positions with the
    density of the last step's end, strand separation, follow-the-leader + head, velocities)
    -> fault guard -> neighbours (spatial hash) -> density (eq. 3) -> adaptive sampling
    (eq. 4) -> HairOutput

Data flows one way: inputs (head pose, wetness target, parameters) -> state -> output.
"""

import contextlib
import time

import numba
import numpy as np

from . import dftl
from .adaptive import AdaptiveSampler
from .cohesion import CohesionPass, VolumeCohesionPass
from .density import capped_rho, DensityPass
from .config import SimConfig, SIM_BY_NAME
from .groom import from_config as groom_from_config
from .head import Head
from .model import HairModel
from .render_strands import RenderStrands
from .exchange import exchange_time, WaterExchange
from .saturation import SaturationPass, WetnessRates
from .separation import BRIDGE_GAIN, StrandSeparation
from .state import HairState
from .volume import VolumePass

MASS_DRY = 1e-4   # kg per guide particle (a guide strand stands for a wisp of hair)
# interactions: how eqs. 1 and 3 between strands are evaluated.
DENSITY_PASSES = {'pairs': DensityPass, 'volume': VolumePass}
COHESION_PASSES = {'pairs': CohesionPass, 'volume': VolumeCohesionPass}
STAGES = ('cohesion', 'saturation', 'dftl', 'neighbours', 'density', 'adaptive')


def kernel_threads(requested):
    """Threads for the kernels: ``requested``, 0 or 'auto' meaning all, at most what numba has.

    'auto' is all for the simulator itself: its owner (the node, with a
    ``threads.ThreadTuner``) may set ``HairSimulator.threads`` to any count from 1 to this
    before each step. The simulator sets it from the ``threads`` parameter when it is built and
    when that parameter changes, never when another one does, so a count set between steps
    holds until the owner or the parameter changes it.
    """
    available = numba.config.NUMBA_NUM_THREADS
    if requested == 'auto' or requested <= 0:
        return available
    return min(int(requested), available)


def kernel_runtime():
    """What runs the parallel kernels, e.g. 'omp, 2 threads available'.

    The layer is known once a parallel kernel has run; a simulator uses ``threads`` of the
    available threads (``kernel_threads``).
    """
    try:
        layer = numba.threading_layer()
    except ValueError:      # no parallel kernel has run yet
        layer = 'no threading layer chosen yet'
    return f'{layer}, {numba.config.NUMBA_NUM_THREADS} threads available'


def _state_field(name, doc, settable=True):
    """A property of the simulator that is a number kept in its state."""
    return property(lambda sim: getattr(sim.state, name),
                    (lambda sim, value: setattr(sim.state, name, value)) if settable else None,
                    doc=doc)


class HairSimulator:
    """Wet hair on a moving head. Not thread-safe; one owner calls it."""

    def __init__(self, config=None, groom=None):
        """``config``: a ``SimConfig``, or a flat dict of parameter overrides for one."""
        self.config = config if isinstance(config, SimConfig) else SimConfig.from_flat(config)
        c = self.config
        self.groom = groom if groom is not None else groom_from_config(c)
        self.model = HairModel(self.groom.rest_local, self.groom.strand_offset,
                               self.groom.strand_count, c.groom.hair_radius, MASS_DRY)
        self.state = HairState(self.model)
        self.head = Head(c.head.radius, c.head.scale_x, c.head.scale_y,
                         pose=self.state.head_pose)
        n, s = self.state.n, self.state.n_strands
        self._stiffness_profile = np.empty(n)
        self._keep = np.empty(n)
        self._bend = np.empty(n)
        self._bad = np.zeros(s, dtype=np.bool_)
        self._finite = np.zeros(n, dtype=np.bool_)
        self._rho = np.zeros(n)
        self.stage_ms = dict.fromkeys(STAGES, 0.0)
        self.step_ms = 0.0
        self.state.wetness_target = c.wetness.initial
        self.water = SaturationPass(self.state)
        st = self.state
        st.saturation[:] = self.wetness_target * self.water.target_profile(
            st, c.wetness.tip_exponent)
        self.density_pass = self.cohesion = None   # made by _apply_params (interactions)
        self.separation = StrandSeparation(st)
        self.exchange = WaterExchange(st)
        self.sampler = AdaptiveSampler(n, s, c.adaptive.max_per_segment, c.adaptive.budget,
                                       was_refined=st.was_refined)
        self.output = None
        # Render strands: drawn around the guides from their state, never fed back (no physics).
        per_guide = c.render.strands_per_guide
        self.render = RenderStrands.for_state(
            st, per_guide, c.groom.seed, self.head.semi_axes + c.groom.hair_radius
            if self.groom.collide_with_head else None) if per_guide else None
        self.render_ms = 0.0
        self._render_due = False      # the state moved since the render strands were built
        self._apply_params()
        self.reset()

    # --- the state's clock and inputs, read and set through the simulator ----------------------
    steps = _state_field('steps', 'Steps taken.')
    sim_time = _state_field('sim_time', 'Simulated seconds.')
    strand_resets = _state_field('strand_resets', 'Strands put back to rest by the fault guard.')
    wetness_target = _state_field('wetness_target', 'The wetness the hair moves toward '
                                  '(``set_wetness``).', settable=False)

    def snapshot(self):
        """A copy of the simulation's state (``restore`` goes back to it)."""
        return self.state.copy()

    def restore(self, snapshot):
        """Go back to a ``snapshot`` of this simulation (or of one of the same groom)."""
        self.state.copy_from(snapshot)
        self._render_due = True

    # --- inputs -------------------------------------------------------------------------------
    def set_head_pose(self, position, quaternion):
        """Pose the head reaches at the end of the next step; raises ``PoseError`` if unusable."""
        self.head.set_target(position, quaternion)

    def set_head_path(self, positions, quaternions):
        """Poses the head passes at the end of each substep of the next step (one per substep).

        The next ``step`` then takes as many substeps as there are poses. Raises ``PoseError``
        for an unusable pose.
        """
        self.head.set_path(positions, quaternions)

    def carry_to(self, position, quaternion):
        """Move the head to a pose at once, the hair with it as one rigid body.

        For time that the simulation skips (a machine that cannot keep up): the hair keeps its
        shape in the head frame instead of being whipped by a head that jumps.
        """
        old_rot, old_position = self.head.matrix(), self.head.position.copy()
        self.head.set_target(position, quaternion)
        self.head.jump_to_target()
        with self._threads():
            dftl.carry_rigidly(self.state.x, self.state.v, self.head.matrix() @ old_rot.T,
                               old_position, self.head.position)
        self._render_due = True

    def set_wetness(self, value):
        """Wetness target in [0, 1]; raises ``ValueError`` otherwise."""
        value = float(value)
        if not (0.0 <= value <= 1.0):
            raise ValueError(f'wetness must be in [0, 1], got {value}')
        self.state.wetness_target = value

    @property
    def params(self):
        """The configuration as a flat ``{name: value}`` dict (a copy)."""
        return dict(self._flat)

    def update_params(self, changes):
        """Apply live parameter changes, a flat dict (validated; read-only ones are refused)."""
        for name in changes:
            if name in SIM_BY_NAME and SIM_BY_NAME[name].read_only:
                raise ValueError(f"parameter '{name}' is read-only")
        self.config = self.config.replace(changes)
        self._apply_params()
        self._render_due = True       # render.gather may have changed

    def _apply_params(self):
        c = self.config
        self._flat = c.flat()
        st = self.state
        self._stiffness_profile[:] = (c.dynamics.stiffness_tip
                                      + (c.dynamics.stiffness_root
                                         - c.dynamics.stiffness_tip)
                                      * (1.0 - st.arc) ** c.dynamics.stiffness_exponent)
        # Gravity drives the flow of water toward the tips; no gravity, no flow.
        rates = WetnessRates.from_config(c)
        self._rates = rates._replace(
            gravity_flow=rates.gravity_flow * c.dynamics.gravity / 9.81)
        self._collision_axes = self.head.semi_axes + c.groom.hair_radius
        if c.threads != getattr(self, '_threads_parameter', None):  # not on others' changes
            self.threads, self._threads_parameter = kernel_threads(c.threads), c.threads
        self._collide = bool(self.groom.collide_with_head)
        h = c.density.alpha * st.d0
        method = c.interactions
        if getattr(self.density_pass, 'method', None) != method:
            self.density_pass = DENSITY_PASSES[method](st, h)
        elif self.density_pass.h != h:
            self.density_pass.set_support(st, h)
        eq1 = dict(h=c.cohesion.h, kernel=c.cohesion.kernel, delta=c.cohesion.delta,
                   u_atten=c.cohesion.u_atten, s_mean=c.cohesion.s_mean)
        if getattr(self.cohesion, 'method', None) != method:
            self.cohesion = COHESION_PASSES[method](st, **eq1)
        else:
            self.cohesion.configure(st, **eq1)
        self.cohesion.set_packing(c.collision.packing and method == 'volume')

    # --- the step -----------------------------------------------------------------------------
    def reset(self):
        """All strands back to the rest pose at the head's current target pose, at rest."""
        with self._threads():
            self._reset()
        self._render_due = True

    def _reset(self):
        self.head.jump_to_target()
        st = self.state
        st.x[:] = self.head.to_world(st.rest_local)
        st.x_prev[:] = st.x
        st.p[:] = st.x
        st.v[:] = 0.0
        st.force[:] = 0.0
        st.correction[:] = 0.0
        self._density()
        self.sampler.reset()
        self._refine()

    def step(self, dt, substeps=None):
        """Advance by ``dt`` seconds in ``substeps`` DFTL substeps, moving the head.

        The head moves from its pose to the target pose, or along the path of
        ``set_head_path``, whose length is then the substep count. ``substeps`` defaults to
        the path's length, else to the ``substeps`` parameter.
        """
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f'dt must be positive and finite, got {dt}')
        if substeps is None:
            substeps = len(self.head.path) if self.head.path else self.config.substeps
        if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
            raise ValueError(f'substeps must be an integer >= 1, got {substeps!r}')
        if self.head.path is not None and len(self.head.path) != substeps:
            raise ValueError(f'the head path has {len(self.head.path)} poses for {substeps} '
                             'substeps')
        self._substeps = int(substeps)
        with self._threads():
            self._step(dt)
        self._render_due = True

    @contextlib.contextmanager
    def _threads(self):
        """The kernels run on ``self.threads`` threads; the caller's setting comes back after."""
        caller = numba.get_num_threads()
        numba.set_num_threads(self.threads)
        try:
            yield
        finally:
            numba.set_num_threads(caller)

    def _step(self, dt):
        t_start = time.perf_counter()
        st = self.state
        self._guard()   # state written from outside since the last step never reaches a pass
        st.x_prev[:] = st.x
        self._timed('saturation', self._saturation, dt)
        st.update_inverse_mass()   # the masses follow the saturation; fixed over the substeps
        self._timed('dftl', self._dynamics, dt)
        self.stage_ms['dftl'] -= self.stage_ms['cohesion']   # timed inside the substeps
        self._guard()
        # Density on the moved particles: refinement, the published fields and the next
        # step's cohesion all describe the positions they go out with.
        self._density()
        self._timed('adaptive', self._refine)
        self.step_ms = (time.perf_counter() - t_start) * 1e3
        self.steps += 1
        self.sim_time += dt

    def _density(self):
        """Eq. 3 on the current positions: the grid (neighbour stage), then the pass."""
        st, grid = self.state, self.density_pass.grid
        if isinstance(self.density_pass, VolumePass):
            grid.set_frame(self.head.matrix(), self.head.position)   # anchored to the head
        self._timed('neighbours', grid.build, st.x, st.n)
        self._timed('density', self.density_pass.run, st, grid)

    def _timed(self, stage, fn, *args):
        t0 = time.perf_counter()
        fn(*args)
        self.stage_ms[stage] = (time.perf_counter() - t0) * 1e3

    def _cohesion_density(self):
        """Eq. 1's rho for this step's substeps; False while cohesion has nothing to do.

        The density of the last step's end (the particles have not moved since), capped.
        """
        st = self.state
        cohesive = bool(self.config.cohesion.enabled and st.saturation.max() > 0.0)
        if cohesive or self.cohesion.push > 0.0:      # the packing pressure needs it dry too
            capped_rho(self.density_pass.rho_cohesion, st.mass, self.config.cohesion.rho_max,
                       self._rho)
        return cohesive

    def _saturation(self, dt):
        """Water between touching strands, then along strands, absorption, drying, drips."""
        st = self.state
        rate = self.config.wetness.diffusion_across
        exchange_dt = exchange_time(st, dt, rate)
        if exchange_dt > 0.0:
            self.exchange.run(st, exchange_dt, rate, self.water.water_capacity,
                              frame=(self.head.matrix(), self.head.position))
        self.water.run(st, self.wetness_target, dt, self._rates)

    def _dynamics(self, dt):
        """DFTL substeps (docs/method.md §1) with the head moving from its pose to the target."""
        c, st = self.config, self.state
        substeps = self._substeps
        h = dt / substeps
        cohesive = self._cohesion_density()
        packing = self.cohesion.push > 0.0           # the volume keeps strands apart instead
        separate = c.collision.strands and not packing
        self.stage_ms['cohesion'] = 0.0
        # Wet hair is stiffer and more damped (docs/method.md §4), smoothly with saturation.
        dftl.substep_factors(self._stiffness_profile, self.water.stiffness_scale,
                             self.water.damping_scale, c.dynamics.damping, h, self._keep,
                             self._bend)
        follow = dftl.internal_friction(c.dynamics.internal_friction, h)
        # The liquid bridges' drag: in eq. 1's pair loop (pairs), else over the contacts.
        bridges = (c.cohesion.drag * h * BRIDGE_GAIN
                   if cohesive and not (self.cohesion.drags or packing) else 0.0)
        for rot_prev, trans_prev, rot, trans in self.head.substep_poses(substeps):
            dftl.predict(st.x, st.v, st.p, st.force, st.mass, st.rest_local, self._bend,
                         self._keep, follow, st.strand_offset, st.strand_count, rot, trans, h,
                         c.dynamics.gravity)
            if cohesive or packing:
                t0 = time.perf_counter()
                self.cohesion.attract(st.p, st, self._rho, h, c.cohesion.drag,
                                      frame=(rot, trans), pull=cohesive)
                self.stage_ms['cohesion'] += (time.perf_counter() - t0) * 1e3
            if separate or bridges:
                self.separation.run(st.p, st, None if separate else 0, drag=bridges,
                                    pull=self.cohesion.delta_p, frame=(rot, trans))
            dftl.follow_the_leader(st.x, st.p, st.correction, st.contact, st.rest_length,
                                   st.strand_offset, st.strand_count, rot, trans,
                                   self._collision_axes, self._collide)
            dftl.update_velocities(st.x, st.v, st.p, st.correction, st.contact,
                                   st.strand_offset, st.strand_count, rot, trans, rot_prev,
                                   trans_prev, self._collision_axes, h,
                                   c.dynamics.s_damp, c.head.friction)

    def _guard(self):
        st = self.state
        dftl.reset_bad_strands(st.x, st.v, st.strand_offset, st.strand_count, st.rest_local,
                               self.head.matrix(), self.head.position,
                               self.config.dynamics.max_speed, self._bad)
        np.isfinite(st.saturation, out=self._finite)
        if not self._finite.all():
            self._reset_bad_water()
        bad = int(np.count_nonzero(self._bad))
        self.strand_resets += bad
        return bad

    def _reset_bad_water(self):
        """Strands with a non-finite saturation get the target profile back (rare path).

        Left alone, a NaN there would make the strand's mass NaN and reset it every step.
        """
        st, c = self.state, self.config
        bad_water = np.zeros_like(self._bad)
        bad_water[st.strand[~self._finite]] = True
        self._bad |= bad_water
        wet = bad_water[st.strand]
        profile = self.water.target_profile(st, c.wetness.tip_exponent)
        st.saturation[wet] = self.wetness_target * profile[wet]
        st.mass[wet] = st.mass_dry[wet] * (1.0 + c.wetness.mass_gain * st.saturation[wet])
        st.update_inverse_mass()

    def _refine(self):
        """Adaptive sampling (paper II.2): guides + Bezier particles where wet strands bend."""
        c, st = self.config, self.state
        self.output = self.sampler.run(
            st.x, st.v, st.saturation, st.density_other, st.strand_offset, st.strand_count,
            angle_deg=c.adaptive.angle_deg, hysteresis_deg=c.adaptive.hysteresis_deg,
            max_per_segment=c.adaptive.max_per_segment, enabled=c.adaptive.enabled,
            density=st.density)

    def _render(self):
        """Render strands from the guides and the head pose; timed apart from the step."""
        t0 = time.perf_counter()
        st = self.state
        self.render.build(st.x, st.saturation, st.strand_offset, st.strand_count,
                          self.head.matrix(), self.head.position, self._collision_axes,
                          self._collide, self.config.render.gather)
        self.render_ms = (time.perf_counter() - t0) * 1e3

    # --- outputs ------------------------------------------------------------------------------
    @property
    def positions(self):
        """Guide particle positions ``(N, 3)`` (a view; valid until the next step)."""
        return self.state.x

    def stats(self):
        """Numbers about the last step, for diagnostics and logging."""
        out = self.output
        refined = out.refined_count
        return {'step_ms': self.step_ms, 'stage_ms': dict(self.stage_ms),
                'particles': out.count, 'guides': self.state.n, 'refined': refined,
                'refined_refused': self.sampler.refused,
                'saturation_mean': float(self.state.saturation.mean()),
                'drips': self.drips, 'strand_resets': self.strand_resets,
                'volume_clipped': self.volume_clipped, 'render_ms': self.render_ms}

    @property
    def volume_clipped(self):
        """Grid builds so far whose hair spread past the grid's memory (``interactions: volume``).

        Hair beyond the clipped box got no terms between strands in that pass (``VolumeGrid``).
        """
        grids = (getattr(p, 'grid', None) for p in (self.density_pass, self.cohesion))
        return sum(getattr(grid, 'clipped_builds', 0) for grid in grids)

    @property
    def render_output(self):
        """The render strands of the current state (``RenderOutput``), or None when off.

        Built on the first read after the state moved (a step, ``reset``, ``carry_to``,
        ``restore``), timed in ``render_ms``: a step whose render strands nobody draws does
        not pay for them (their cost: docs/benchmark.md, Render strands).
        """
        if self.render is None:
            return None
        if self._render_due:
            with self._threads():
                self._render()
            self._render_due = False
        return self.render.output

    @property
    def drips(self):
        """Drops that fell off the tips so far."""
        return self.water.drips

    def root_anchors(self):
        """World positions of the roots' head-frame anchors under the current pose."""
        st = self.state
        return self.head.to_world(st.rest_local[st.strand_offset])
