"""Brute-force O(N^2) references of the pair passes: the oracles the tests compare against.

Each is the paper's equation written out over all pairs in NumPy, with nothing shared with the
production kernels but eq. 2's and eq. 3's kernel functions. For a few thousand particles.
"""

import numpy as np

from wethair_ros.sim.cohesion import cohesion_kernel, DELTA, U_ATTEN
from wethair_ros.sim.density import kernel_w
from wethair_ros.sim.exchange import CONTACT


def neighbours_reference(x, radius):
    """Brute force O(N^2): all pairs ``i < j`` with ``|x_i - x_j| <= radius``, sorted (M, 2)."""
    x = np.asarray(x, dtype=np.float64)
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=2)
    i, j = np.nonzero(np.triu(d2 <= radius * radius, k=1))
    return np.column_stack([i, j]).astype(np.int64)


def density_reference(x, mass, strand, h):
    """Brute force O(N^2) eq. 3: ``(density, density_other)`` (for tests, N <= a few 1000)."""
    x = np.asarray(x, dtype=np.float64)
    r2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=2)
    w = kernel_w(r2, h) * mass[None, :]
    other = strand[:, None] != strand[None, :]
    return w.sum(axis=1), (w * other).sum(axis=1)


def cohesion_reference(x, rho, saturation, strand, radius, h, reading='shifted', delta=DELTA,
                       u_atten=U_ATTEN, s_mean='pair'):
    """Eq. 1 by brute force O(N^2) in NumPy: the (N, 3) total cohesion force per particle."""
    d = x[:, None, :] - x[None, :, :]
    r = np.sqrt((d ** 2).sum(axis=2))
    c = cohesion_kernel(r, radius[:, None] + radius[None, :], h, reading)
    if s_mean == 'pair':
        s = 0.5 * (saturation[:, None] + saturation[None, :])
    else:
        s = np.full_like(r, saturation.mean())
    pull = (strand[:, None] != strand[None, :]) & (c > 0.0)
    with np.errstate(divide='ignore', invalid='ignore'):
        f = np.where(pull, -delta * u_atten * s * (rho[:, None] * rho[None, :]) * c / r, 0.0)
    return (f[:, :, None] * d).sum(axis=1)


def separate_strands_reference(p, strand, radius, inv_mass, iterations):
    """``StrandSeparation.run`` by brute force in NumPy; returns the new positions."""
    p = np.array(p, dtype=np.float64)
    n = len(p)
    big_r = radius[:, None] + radius[None, :]
    w_sum = inv_mass[:, None] + inv_mass[None, :]
    index = np.arange(n)
    for _ in range(iterations):
        d = p[:, None, :] - p[None, :, :]
        r = np.sqrt((d ** 2).sum(axis=2))
        near = (strand[:, None] != strand[None, :]) & (r < big_r) & (w_sum > 0.0)
        coincident = near & ~(r > 1e-9 * big_r)
        axis = np.where(index[:, None] < index[None, :], 1.0, -1.0)
        d = np.where(coincident[:, :, None], 0.0, d)
        d[:, :, 0] = np.where(coincident, axis, d[:, :, 0])
        with np.errstate(divide='ignore', invalid='ignore'):
            share = np.where(near, inv_mass[:, None] / w_sum, 0.0)
            length = np.where(coincident, big_r, (big_r - r) / r)
            scale = np.where(near, share * length, 0.0)
        count = near.sum(axis=1)
        step = (scale[:, :, None] * d).sum(axis=1) / np.maximum(count, 1)[:, None]
        p += step
    return p


def exchange_across_strands_reference(x, saturation, water_capacity, strand, radius, rate, dt,
                                      contact=CONTACT):
    """``WaterExchange.run`` by brute force in NumPy; returns the new saturations."""
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=2)
    reach = contact * (radius[:, None] + radius[None, :])
    touch = (strand[:, None] != strand[None, :]) & (d2 < reach * reach)
    counts = touch.sum(axis=1)
    k_rate = 1.0 - np.exp(-rate * dt)
    k_pair = np.minimum(k_rate, 1.0 / np.maximum(np.maximum(counts[:, None], counts[None, :]),
                                                 1))
    cap_sum = water_capacity[:, None] + water_capacity[None, :]
    with np.errstate(divide='ignore', invalid='ignore'):
        c = np.where(cap_sum > 0.0,
                     water_capacity[:, None] * water_capacity[None, :] / cap_sum, 0.0)
    q = np.where(touch, k_pair * c * (saturation[None, :] - saturation[:, None]), 0.0)
    water_in = q.sum(axis=1)
    with np.errstate(divide='ignore', invalid='ignore'):
        s = np.where(water_capacity > 0.0, saturation + water_in / water_capacity, saturation)
    return np.clip(s, 0.0, 1.0)


def own_strand_share_reference(base, weights, inside, strand_offset, strand_count, values,
                               window):
    """``cohesion._own_strand_share`` by plain loops: per particle, ``sum_j K_ij q_j`` and its
    slopes over its strand's particles within ``window`` indices, both inside the grid.

    ``K_ij`` per axis is the sum over the cells both stencils cover of ``w(x_i) w(x_j)``; the
    slope takes ``w(x_i)``'s derivative ``(f - 1/2, -2 f, f + 1/2)``, ``f = w_2 - w_0``.
    """
    own = np.zeros((base.shape[0], 7))
    for first, count in zip(strand_offset, strand_count):
        for i in range(first, first + count):
            if not inside[i]:
                continue
            f = weights[i, :, 2] - weights[i, :, 0]
            slopes = np.stack([f - 0.5, -2.0 * f, f + 0.5], axis=1)
            for j in range(max(first, i - window), min(first + count, i + window + 1)):
                if not inside[j]:
                    continue
                k, s = np.zeros(3), np.zeros(3)
                for a in range(3):
                    for t in range(3):
                        u = base[i, a] + t - base[j, a]
                        if 0 <= u <= 2:
                            k[a] += weights[i, a, t] * weights[j, a, u]
                            s[a] += slopes[a, t] * weights[j, a, u]
                grad = np.array([s[0] * k[1] * k[2], k[0] * s[1] * k[2], k[0] * k[1] * s[2]])
                own[i, 0] += k.prod() * values[j, 0]
                own[i, 1:4] += grad * values[j, 0]
                own[i, 4:7] += grad * values[j, 1]
    return own


def splat_reference(base, weights, inside, values, dims):
    """``volume.splat`` by plain loops: each inside particle's row of ``values`` times its
    27 weights ``w_a w_b w_c``, added cell by cell; the field flat, cells x slowest, the
    channels of a cell together."""
    channels = values.shape[1]
    field = np.zeros((dims[0], dims[1], dims[2], channels))
    for i in np.nonzero(inside)[0]:
        bx, by, bz = base[i]
        stencil = np.einsum('a,b,c->abc', weights[i, 0], weights[i, 1], weights[i, 2])
        field[bx:bx + 3, by:by + 3, bz:bz + 3] += stencil[..., None] * values[i]
    return field.ravel()
