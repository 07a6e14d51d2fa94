"""Groom files that look like published ones, written with the project's own writers.

``straight_groom``: like a 10,000-strand straight groom (z up, roots on a sphere of radius
20 units centred 38.6 units above the origin, units of about 5 mm), fewer strands.
``fringe_groom``: like a 100-strand scanned fringe (millimetres, +X up, roots on a head of
radius 93 mm whose centre is far from the origin, strands of 1 cm to 12 cm).
"""

import numpy as np

from wethair_ros.sim.hairfile import write_hair


def cap_strands(n, radius, centre, up, lengths, cap_deg, seed, points=(2, 40)):
    """Strands rooted on a cap of a sphere (file units) around ``up``, combed down and out.

    Each strand has a random point count and a length drawn from ``lengths`` (+-10 %); every
    point is kept outside the sphere, so the groom sits on its head as a real one does.
    """
    rng = np.random.default_rng(seed)
    centre, up = np.asarray(centre, dtype=float), np.asarray(up, dtype=float)
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(up, helper)
    u /= np.linalg.norm(u)
    v = np.cross(up, u)
    strands = []
    for _ in range(n):
        theta = np.radians(cap_deg) * np.sqrt(rng.uniform())
        phi = rng.uniform(0.0, 2.0 * np.pi)
        normal = np.cos(theta) * up + np.sin(theta) * (np.cos(phi) * u + np.sin(phi) * v)
        length = rng.choice(lengths) * rng.uniform(0.9, 1.1)
        t = np.linspace(0.0, 1.0, int(rng.integers(*points)))[:, None]
        down = 0.8 * normal - up
        down /= np.linalg.norm(down)
        pts = radius * normal + length * t * (0.4 * normal + 0.6 * down)
        pts *= np.maximum(1.0, radius / np.linalg.norm(pts, axis=1, keepdims=True))
        pts[0] = radius * normal
        strands.append(centre + pts)
    return strands


def straight_strands(n=400):
    """The straight groom's strands, in its own units."""
    return cap_strands(n, 20.0, (0.0, 0.0, 38.6), (0.0, 0.0, 1.0), (40.0, 55.0), 75.0, seed=1)


def fringe_strands(n=100):
    """The fringe's strands in millimetres, +X up, on a head centred far off the origin."""
    return cap_strands(n, 93.0, (1650.0, 20.0, -30.0), (1.0, 0.0, 0.0), (10.0, 60.0, 120.0),
                       45.0, seed=2)


def straight_groom(path, n=400):
    """Write the straight groom as a .hair file; return the path."""
    write_hair(path, straight_strands(n), info='straight groom, z up, ~5 mm units')
    return path


def fringe_groom(path, n=100):
    """Write the fringe as a .hair file; return the path."""
    write_hair(path, fringe_strands(n), info='scanned fringe, mm, +X up')
    return path
