"""Dynamic Follow-The-Leader on position-based dynamics (paper II, refs [6], [7]; method §1).

docs/method.md holds the reading of the paper these passes follow.

One substep is three passes, each parallel over strands:

1. ``predict``: roots follow the head; the others take part of their leader's velocity (the
   strand's internal friction, which damps bends and leaves the strand's swing almost
   untouched), lose some to air damping, integrate gravity and external forces (``p = x + dt
   v + dt^2 f / m``), then the bending spring pulls each particle toward its rest direction in
   the head frame (before FTL, so inextensibility still holds after it). The per-particle
   factors of a substep (``substep_factors``) change only with saturation: made once a step.
2. ``follow_the_leader``: root to tip, each particle is put back at its rest length from its
   leader; a particle that would end up inside the head is slid onto the head's surface while
   keeping that length. The corrections ``d_i`` are kept.
3. ``update_velocities``: ``v_i = (p_i - x_i)/dt - s_damp d_{i+1}/dt`` (DFTL, with ``d_{i+1}``
   of this substep and ``d = 0`` past the tip); head contacts get friction and no outward
   velocity from depenetration; then ``x = p``.

Each kernel has a NumPy reference below it (``*_reference``) vectorised across strands, which
assumes all strands have the same particle count (every groom here does).
"""

import math

import numpy as np
from numba import njit, prange

STIFFNESS_DT_REF = 1.0 / 60.0   # stiffness values are "fraction per 1/60 s"
COLLISION_ITERATIONS = 8
# A stiffness of 1 would turn a segment fully to its rest direction in one substep: rigid.
MAX_STIFFNESS = 0.999


@njit(cache=True, nogil=True, inline='always')
def _rotate(rot, v0, v1, v2):
    return (rot[0, 0] * v0 + rot[0, 1] * v1 + rot[0, 2] * v2,
            rot[1, 0] * v0 + rot[1, 1] * v1 + rot[1, 2] * v2,
            rot[2, 0] * v0 + rot[2, 1] * v1 + rot[2, 2] * v2)


@njit(cache=True, nogil=True, inline='always')
def _rotate_t(rot, v0, v1, v2):
    return (rot[0, 0] * v0 + rot[1, 0] * v1 + rot[2, 0] * v2,
            rot[0, 1] * v0 + rot[1, 1] * v1 + rot[2, 1] * v2,
            rot[0, 2] * v0 + rot[1, 2] * v1 + rot[2, 2] * v2)


@njit(cache=True, nogil=True)
def _slide_onto_surface(a0, a1, a2, l0, l1, l2, r, length):
    """Point at ``length`` from the leader ``a`` on the head surface, nearest to ``l``.

    Head frame. The ellipsoid is treated as the sphere through ``l``'s radial surface point
    (exact for a sphere; the caller iterates for an ellipsoid). The answer lies on the circle
    where the sphere of radius ``length`` around ``a`` cuts the head sphere.
    """
    rho = np.sqrt(l0 * l0 + l1 * l1 + l2 * l2) / r        # surface radius along l
    dist_a = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2) + 1e-300
    e0, e1, e2 = -a0 / dist_a, -a1 / dist_a, -a2 / dist_a  # from the leader to the centre
    along = (dist_a * dist_a + length * length - rho * rho) / (2.0 * dist_a)
    circle_r2 = length * length - along * along
    if circle_r2 <= 0.0:
        # No circle (the leader itself is inside): push radially out, then keep the length.
        s0, s1, s2 = l0 / r - a0, l1 / r - a1, l2 / r - a2
        k = length / (np.sqrt(s0 * s0 + s1 * s1 + s2 * s2) + 1e-300)
        return a0 + k * s0, a1 + k * s1, a2 + k * s2
    c0, c1, c2 = a0 + along * e0, a1 + along * e1, a2 + along * e2
    w0, w1, w2 = l0 - c0, l1 - c1, l2 - c2
    we = w0 * e0 + w1 * e1 + w2 * e2
    w0, w1, w2 = w0 - we * e0, w1 - we * e1, w2 - we * e2
    wn = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if wn < 1e-15:                      # l on the axis: any point of the circle will do
        w0, w1, w2 = (e1, -e0, 0.0) if abs(e2) < 0.9 else (0.0, e2, -e1)
        wn = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    k = np.sqrt(circle_r2) / wn
    return c0 + k * w0, c1 + k * w1, c2 + k * w2


@njit(cache=True, nogil=True, parallel=True)
def substep_factors(stiffness_profile, stiffness_scale, damping_scale, damping, dt, keep, bend):
    """Per-particle factors of a substep of ``dt``, into ``keep`` and ``bend``, in one pass.

    Wet hair is stiffer and more damped (docs/method.md §4): the stiffness is ``min(profile
    scale, MAX_STIFFNESS)`` (a fraction per 1/60 s), the damping ``damping damping_scale``
    (1/s). ``keep = exp(-damping dt)``: the velocity left after air damping. ``bend = 1 - (1 -
    stiffness)^(dt / STIFFNESS_DT_REF)``: the fraction of the way to the rest direction the
    bending spring moves a particle.
    """
    exponent = dt / STIFFNESS_DT_REF
    for i in prange(keep.size):
        keep[i] = math.exp(-damping * damping_scale[i] * dt)
        soft = 1.0 - min(stiffness_profile[i] * stiffness_scale[i], MAX_STIFFNESS)
        bend[i] = 1.0 - (soft if exponent == 1.0 else soft ** exponent)   # x^1 is x


def internal_friction(rate, dt):
    """Fraction of the velocity relative to its leader a particle loses in a substep."""
    return 1.0 - np.exp(-rate * dt)


@njit(cache=True, nogil=True, parallel=True)
def predict(x, v, p, force, mass, rest_local, bend, keep, follow, strand_offset, strand_count,
            rot, trans, dt, gravity):
    """Pass 1: predicted positions ``p`` (roots from the head pose, then the bending spring).

    ``bend`` and ``keep`` are the per-particle factors of ``substep_factors``; ``follow`` is
    ``internal_friction``: root to tip, a particle's velocity moves that fraction of the way to
    its (already updated) leader's.
    """
    for s in prange(strand_offset.shape[0]):
        o = strand_offset[s]
        r0, r1, r2 = _rotate(rot, rest_local[o, 0], rest_local[o, 1], rest_local[o, 2])
        p[o, 0] = r0 + trans[0]
        p[o, 1] = r1 + trans[1]
        p[o, 2] = r2 + trans[2]
        for i in range(o + 1, o + strand_count[s]):
            inv_m = 1.0 / mass[i]
            for k in range(3):
                v[i, k] = (v[i, k] + follow * (v[i - 1, k] - v[i, k])) * keep[i]
                p[i, k] = x[i, k] + dt * v[i, k] + dt * dt * force[i, k] * inv_m
            p[i, 2] -= dt * dt * gravity
            # Bending spring: pull toward the rest direction from the (already moved) leader.
            a = bend[i]
            e0, e1, e2 = _rotate(rot, rest_local[i, 0] - rest_local[i - 1, 0],
                                 rest_local[i, 1] - rest_local[i - 1, 1],
                                 rest_local[i, 2] - rest_local[i - 1, 2])
            p[i, 0] += a * (p[i - 1, 0] + e0 - p[i, 0])
            p[i, 1] += a * (p[i - 1, 1] + e1 - p[i, 1])
            p[i, 2] += a * (p[i - 1, 2] + e2 - p[i, 2])


@njit(cache=True, nogil=True, parallel=True)
def follow_the_leader(x, p, correction, contact, rest_length, strand_offset, strand_count,
                      rot, trans, semi_axes, collide):
    """Pass 2: FTL projection root to tip with head collision; returns nothing.

    ``semi_axes`` are the head ellipsoid's semi-axes plus the hair radius (the surface that
    particle centres must stay outside of), in the head frame. A particle outside the sphere
    of the longest semi-axis cannot be inside the ellipsoid: it skips the head's frame (most
    of a long groom hangs there, so most particles skip it; the result is the same to the bit).
    """
    reach2 = max(semi_axes[0], semi_axes[1], semi_axes[2]) ** 2
    for s in prange(strand_offset.shape[0]):
        o = strand_offset[s]
        correction[o, 0] = 0.0
        correction[o, 1] = 0.0
        correction[o, 2] = 0.0
        contact[o] = False
        for i in range(o + 1, o + strand_count[s]):
            b0, b1, b2 = p[i, 0], p[i, 1], p[i, 2]
            d0, d1, d2 = b0 - p[i - 1, 0], b1 - p[i - 1, 1], b2 - p[i - 1, 2]
            dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if dist < 1e-12:            # degenerate: keep the last direction
                d0, d1, d2 = x[i, 0] - x[i - 1, 0], x[i, 1] - x[i - 1, 1], x[i, 2] - x[i - 1, 2]
                dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) + 1e-300
            scale = rest_length[i] / dist
            q0 = p[i - 1, 0] + d0 * scale
            q1 = p[i - 1, 1] + d1 * scale
            q2 = p[i - 1, 2] + d2 * scale
            touched = False
            c0, c1, c2 = q0 - trans[0], q1 - trans[1], q2 - trans[2]
            if collide and not c0 * c0 + c1 * c1 + c2 * c2 >= reach2:    # NaN: tested
                a0, a1, a2 = _rotate_t(rot, p[i - 1, 0] - trans[0], p[i - 1, 1] - trans[1],
                                       p[i - 1, 2] - trans[2])
                l0, l1, l2 = _rotate_t(rot, c0, c1, c2)
                for _ in range(COLLISION_ITERATIONS):
                    r = np.sqrt((l0 / semi_axes[0]) ** 2 + (l1 / semi_axes[1]) ** 2
                                + (l2 / semi_axes[2]) ** 2)
                    if r >= 1.0 - 1e-9:
                        break
                    touched = True
                    l0, l1, l2 = _slide_onto_surface(a0, a1, a2, l0, l1, l2, r,
                                                     rest_length[i])
                if touched:
                    w0, w1, w2 = _rotate(rot, l0, l1, l2)
                    q0, q1, q2 = w0 + trans[0], w1 + trans[1], w2 + trans[2]
            p[i, 0], p[i, 1], p[i, 2] = q0, q1, q2
            correction[i, 0] = q0 - b0
            correction[i, 1] = q1 - b1
            correction[i, 2] = q2 - b2
            contact[i] = touched


@njit(cache=True, nogil=True, parallel=True)
def update_velocities(x, v, p, correction, contact, strand_offset, strand_count, rot, trans,
                      rot_prev, trans_prev, semi_axes, dt, s_damp, friction):
    """Pass 3: DFTL velocities, contact friction without depenetration kick, then ``x = p``."""
    inv_dt = 1.0 / dt
    for s in prange(strand_offset.shape[0]):
        o = strand_offset[s]
        end = o + strand_count[s]
        for i in range(o, end):
            for k in range(3):
                v[i, k] = (p[i, k] - x[i, k]) * inv_dt
                if i > o and i + 1 < end:
                    v[i, k] -= s_damp * correction[i + 1, k] * inv_dt
            if contact[i]:
                # Velocity of the head's surface at p_i, from the last two head poses.
                l0, l1, l2 = _rotate_t(rot, p[i, 0] - trans[0], p[i, 1] - trans[1],
                                       p[i, 2] - trans[2])
                w0, w1, w2 = _rotate(rot_prev, l0, l1, l2)
                h0 = (p[i, 0] - w0 - trans_prev[0]) * inv_dt
                h1 = (p[i, 1] - w1 - trans_prev[1]) * inv_dt
                h2 = (p[i, 2] - w2 - trans_prev[2]) * inv_dt
                # Outward normal of the ellipsoid at p_i.
                g0, g1, g2 = _rotate(rot, l0 / semi_axes[0] ** 2, l1 / semi_axes[1] ** 2,
                                     l2 / semi_axes[2] ** 2)
                gn = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2) + 1e-300
                n0, n1, n2 = g0 / gn, g1 / gn, g2 / gn
                u0, u1, u2 = v[i, 0] - h0, v[i, 1] - h1, v[i, 2] - h2
                un = u0 * n0 + u1 * n1 + u2 * n2
                keep_n = min(un, 0.0)          # no outward kick from depenetration
                t0, t1, t2 = u0 - un * n0, u1 - un * n1, u2 - un * n2
                f = 1.0 - friction
                v[i, 0] = h0 + keep_n * n0 + f * t0
                v[i, 1] = h1 + keep_n * n1 + f * t1
                v[i, 2] = h2 + keep_n * n2 + f * t2
            x[i, 0], x[i, 1], x[i, 2] = p[i, 0], p[i, 1], p[i, 2]


@njit(cache=True, nogil=True, parallel=True)
def reset_bad_strands(x, v, strand_offset, strand_count, rest_local, rot, trans, max_speed,
                      bad):
    """Fault guard: reset strands with a non-finite or absurdly fast particle.

    Such a strand goes back to its rest pose at the current head pose, at rest. ``bad[s]``
    tells which strands were reset.
    """
    for s in prange(strand_offset.shape[0]):
        o = strand_offset[s]
        end = o + strand_count[s]
        broken = False
        for i in range(o, end):
            speed2 = v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2
            ok = np.isfinite(x[i, 0]) and np.isfinite(x[i, 1]) and np.isfinite(x[i, 2])
            if not ok or not (speed2 <= max_speed * max_speed):
                broken = True
                break
        bad[s] = broken
        if broken:
            for i in range(o, end):
                r0, r1, r2 = _rotate(rot, rest_local[i, 0], rest_local[i, 1], rest_local[i, 2])
                x[i, 0], x[i, 1], x[i, 2] = r0 + trans[0], r1 + trans[1], r2 + trans[2]
                v[i, 0] = 0.0
                v[i, 1] = 0.0
                v[i, 2] = 0.0


@njit(cache=True, nogil=True, parallel=True)
def carry_rigidly(x, v, turn, old_position, new_position):
    """Move every particle with a head that jumps as one rigid body, in place.

    ``x <- turn (x - old_position) + new_position``, ``v <- turn v`` (``turn`` = new rotation
    times the old one's transpose). A kernel rather than NumPy, which needs three (n, 3)
    temporaries, because it runs on every step of a node that cannot keep up with real time.
    """
    for i in prange(x.shape[0]):
        r0, r1, r2 = _rotate(turn, x[i, 0] - old_position[0], x[i, 1] - old_position[1],
                             x[i, 2] - old_position[2])
        x[i, 0] = r0 + new_position[0]
        x[i, 1] = r1 + new_position[1]
        x[i, 2] = r2 + new_position[2]
        v[i, 0], v[i, 1], v[i, 2] = _rotate(turn, v[i, 0], v[i, 1], v[i, 2])


# --- NumPy references (vectorised over strands; all strands have m particles) ---------------

def predict_reference(x, v, force, mass, rest_local, stiffness, damping, m, rot, trans, dt,
                      gravity, internal_friction_rate=0.0):
    """Reference of ``predict`` (with its factors from ``stiffness`` and ``damping``).

    Returns ``(p, v)`` without touching the inputs.
    """
    x = x.reshape(-1, m, 3)
    v = v.reshape(-1, m, 3).copy()
    rl = rest_local.reshape(-1, m, 3)
    f = force.reshape(-1, m, 3)
    mass = mass.reshape(-1, m)
    stiff = stiffness.reshape(-1, m)
    damp = damping.reshape(-1, m)
    follow = 1.0 - np.exp(-internal_friction_rate * dt)
    keep = np.exp(-damp * dt)
    for i in range(1, m):
        v[:, i] = (v[:, i] + follow * (v[:, i - 1] - v[:, i])) * keep[:, i, None]
    p = np.empty_like(x)
    p[:, 0] = rl[:, 0] @ rot.T + trans
    p[:, 1:] = x[:, 1:] + dt * v[:, 1:] + dt * dt * f[:, 1:] / mass[:, 1:, None]
    p[:, 1:, 2] -= dt * dt * gravity
    a = 1.0 - (1.0 - stiff) ** (dt / STIFFNESS_DT_REF)
    rest_dir = (rl[:, 1:] - rl[:, :-1]) @ rot.T
    for i in range(1, m):
        p[:, i] += a[:, i, None] * (p[:, i - 1] + rest_dir[:, i - 1] - p[:, i])
    return p.reshape(-1, 3), v.reshape(-1, 3)


def _slide_onto_surface_reference(a, local, r, length):
    """Reference of ``_slide_onto_surface`` for arrays of points (head frame)."""
    rho = np.linalg.norm(local, axis=1) / r
    dist_a = np.linalg.norm(a, axis=1) + 1e-300
    e = -a / dist_a[:, None]
    along = (dist_a ** 2 + length ** 2 - rho ** 2) / (2.0 * dist_a)
    circle_r2 = length ** 2 - along ** 2
    out = np.empty_like(local)
    none = circle_r2 <= 0.0
    s = local[none] / r[none, None] - a[none]
    out[none] = a[none] + s * (length[none] / (np.linalg.norm(s, axis=1) + 1e-300))[:, None]
    ok = ~none
    c = a[ok] + along[ok, None] * e[ok]
    w = local[ok] - c
    w -= np.sum(w * e[ok], axis=1, keepdims=True) * e[ok]
    wn = np.linalg.norm(w, axis=1)
    tiny = wn < 1e-15
    if tiny.any():
        et = e[ok][tiny]
        alt = np.where((np.abs(et[:, 2]) < 0.9)[:, None],
                       np.column_stack([et[:, 1], -et[:, 0], np.zeros(len(et))]),
                       np.column_stack([np.zeros(len(et)), et[:, 2], -et[:, 1]]))
        w[tiny] = alt
        wn[tiny] = np.linalg.norm(alt, axis=1)
    out[ok] = c + w * (np.sqrt(circle_r2[ok]) / wn)[:, None]
    return out


def follow_the_leader_reference(x, p, rest_length, m, rot, trans, semi_axes, collide):
    """Reference of ``follow_the_leader``; returns ``(p, correction, contact)``."""
    x = x.reshape(-1, m, 3)
    p = p.reshape(-1, m, 3).copy()
    rest = rest_length.reshape(-1, m)
    corr = np.zeros_like(p)
    contact = np.zeros(p.shape[:2], dtype=bool)
    for i in range(1, m):
        before = p[:, i].copy()
        d = p[:, i] - p[:, i - 1]
        dist = np.linalg.norm(d, axis=1)
        degenerate = dist < 1e-12
        if degenerate.any():
            d[degenerate] = x[degenerate, i] - x[degenerate, i - 1]
            dist[degenerate] = np.linalg.norm(d[degenerate], axis=1) + 1e-300
        q = p[:, i - 1] + d * (rest[:, i] / dist)[:, None]
        if collide:
            leader = (p[:, i - 1] - trans) @ rot
            local = (q - trans) @ rot
            for _ in range(COLLISION_ITERATIONS):
                r = np.linalg.norm(local / semi_axes, axis=1)
                inside = r < 1.0 - 1e-9
                if not inside.any():
                    break
                contact[inside, i] = True
                local[inside] = _slide_onto_surface_reference(
                    leader[inside], local[inside], r[inside], rest[inside, i])
            q = local @ rot.T + trans
        p[:, i] = q
        corr[:, i] = q - before
    return p.reshape(-1, 3), corr.reshape(-1, 3), contact.reshape(-1)


def update_velocities_reference(x, p, correction, contact, m, rot, trans, rot_prev, trans_prev,
                                semi_axes, dt, s_damp, friction):
    """Reference of ``update_velocities``; returns ``(x_new, v)``."""
    v = (p - x) / dt
    corr = correction.reshape(-1, m, 3)
    vv = v.reshape(-1, m, 3)
    vv[:, 1:-1] -= s_damp * corr[:, 2:] / dt
    c = contact.copy()
    if c.any():
        pc = p[c]
        local = (pc - trans) @ rot
        h = (pc - (local @ rot_prev.T + trans_prev)) / dt
        g = (local / semi_axes ** 2) @ rot.T
        n = g / (np.linalg.norm(g, axis=1, keepdims=True) + 1e-300)
        u = v[c] - h
        un = np.sum(u * n, axis=1, keepdims=True)
        t = u - un * n
        v[c] = h + np.minimum(un, 0.0) * n + (1.0 - friction) * t
    return p.copy(), v
