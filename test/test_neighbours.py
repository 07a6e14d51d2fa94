"""The spatial hash finds exactly the neighbours brute force finds, with bounded memory."""

import numpy as np
import pytest

from references import neighbours_reference
from wethair_ros.sim.neighbours import (DISJOINT_TABLE, MAX_DISJOINT_RUN, ContactList, SpatialHash,
                                        cell_runs, hash_cell, next_power_of_two)


def clouds(seed=0):
    """Uniform, clustered and mixed clouds, each with stray particles far away."""
    rng = np.random.default_rng(seed)
    uniform = rng.uniform(-0.05, 0.05, (1200, 3))
    clustered = np.concatenate([c + rng.normal(0.0, 0.002, (150, 3))
                                for c in rng.uniform(-0.04, 0.04, (8, 3))])
    mixed = np.concatenate([uniform[:600], clustered[:600]])
    out = []
    for x in (uniform, clustered, mixed):
        x = x.copy()
        x[0] = (1e6, 0.0, 0.0)                 # a stray particle 1e6 m away
        x[1] = (-1e6, 3e5, 1e6)
        x[2] = np.array([1e6, 0.0, 0.0]) + 1e-3  # and a neighbour of it
        out.append(x)
    return out


@pytest.mark.parametrize('slabs', [1, 4])
@pytest.mark.parametrize('per_point', [False, True])
def test_same_pairs_as_brute_force(slabs, per_point):
    for x in clouds():
        grid = SpatialHash(len(x), 0.01, slabs=slabs)
        grid.build(x)
        np.testing.assert_array_equal(grid.query_pairs(0.01, per_point),
                                      neighbours_reference(x, 0.01))
        exact = neighbours_reference(x, 0.004)
        np.testing.assert_array_equal(grid.query_pairs(0.004, per_point), exact)
        np.testing.assert_array_equal(grid.neighbour_counts(0.004, per_point),
                                      np.bincount(exact.ravel(), minlength=len(x)))


class _Strands:
    """The fields ``ContactList.build`` reads: particles of strands of ``per`` particles."""

    def __init__(self, n, per, radius):
        self.n = n
        self.strand = (np.arange(n) // per).astype(np.int32)
        self.radius = np.full(n, radius)


@pytest.mark.parametrize('n', [7, 200, 1200])   # tiny and small tables give whole shells
def test_contact_list_holds_each_close_pair_of_two_strands_once(n):
    """The half shells of the list find every pair of different strands within the reach
    exactly once, as brute force does, in tables of every size."""
    for x in clouds(1):
        x = x[:n]
        hair = _Strands(n, 5, 0.002)
        contacts = ContactList(n, 0.01, 0.004)
        assert (contacts.grid.table_size >= DISJOINT_TABLE) == (n > 1000)
        count = contacts.build(x, hair, 1.0, 0.006)        # R + skin = 0.004 + 0.006
        per = contacts.first.size // contacts.found.size
        listed = [tuple(sorted(contacts.grid.entries[[contacts.first[t], contacts.second[t]]]))
                  for c, found in enumerate(contacts.found)
                  for t in range(c * per, c * per + found)]
        expected = [tuple(pair) for pair in neighbours_reference(x, 0.01)
                    if hair.strand[pair[0]] != hair.strand[pair[1]]]
        assert count == len(listed) == len(set(listed))
        assert sorted(listed) == sorted(expected) and (n < 100 or len(expected) >= n // 4)


def test_far_outlier_pair_is_found():
    x = clouds()[0]
    grid = SpatialHash(len(x), 0.01)
    grid.build(x)
    pairs = grid.query_pairs(0.01)
    assert [0, 2] in pairs.tolist()            # the two strays 1.7 mm apart, 1e6 m out


@pytest.mark.parametrize('slabs', [1, 4])
def test_tiny_tables_collide_but_stay_exact(slabs):
    """With a table of 8 or 16 buckets nearly every query has cells sharing buckets; no pair
    may be lost or found twice."""
    rng = np.random.default_rng(3)
    for n in (4, 7):
        for _ in range(40):
            x = rng.uniform(-0.03, 0.03, (n, 3))
            grid = SpatialHash(n, 0.01, slabs=slabs)
            assert grid.table_size <= 16
            grid.build(x)
            np.testing.assert_array_equal(grid.query_pairs(0.01),
                                          neighbours_reference(x, 0.01))


def test_each_bucket_of_a_query_visited_once():
    """Runs of one query are disjoint and cover exactly the distinct buckets of the 27 cells,
    also when several of the 27 cells hash to the same bucket."""
    rng = np.random.default_rng(5)
    x = rng.uniform(-0.03, 0.03, (8, 3))
    grid = SpatialHash(8, 0.01)                # 16 buckets for 27 cells
    grid.build(x)
    lo = np.zeros(18, dtype=np.int64)
    hi = np.zeros(18, dtype=np.int64)
    shared = 0
    for cx, cy, cz in rng.integers(-6, 6, (300, 3)):
        m = cell_runs(cx, cy, cz, 1, grid.cell_start, grid.mask, lo, hi)
        visited = np.concatenate([np.arange(lo[t], hi[t]) for t in range(m)] + [[]])
        assert len(visited) == len(np.unique(visited))            # nothing twice
        buckets = {hash_cell(cx + a, cy + b, cz + c, grid.mask)
                   for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)}
        shared += 27 - len(buckets)
        expected = np.concatenate([np.arange(grid.cell_start[b], grid.cell_start[b + 1])
                                   for b in buckets])
        np.testing.assert_array_equal(np.sort(visited), np.sort(expected))
    assert shared > 0                          # the case was exercised


def test_memory_bounded_however_far_particles_spread():
    n = 1000
    grid = SpatialHash(n, 0.01)
    assert grid.table_size == next_power_of_two(2 * n) == 2048
    sizes = [a.nbytes for a in (grid.cell_start, grid.entries, grid.sx)]
    x = np.random.default_rng(1).uniform(-1e6, 1e6, (n, 3))   # spread over 2000 km
    grid.build(x)
    assert [a.nbytes for a in (grid.cell_start, grid.entries, grid.sx)] == sizes
    assert grid.cell_start[-1] == n


def test_sorted_order_is_a_permutation_grouped_by_bucket():
    x = clouds()[2]
    grid = SpatialHash(len(x) + 10, 0.01, slabs=4)
    grid.build(x)
    n = len(x)
    assert sorted(grid.entries[:n]) == list(range(n))
    buckets = grid.bucket[grid.entries[:n]]
    assert np.all(np.diff(buckets) >= 0)
    np.testing.assert_array_equal(grid.sx[:n], x[grid.entries[:n], 0])
    # a bucket lists its particles in increasing index (strand) order
    for b in np.unique(buckets):
        ids = grid.entries[grid.cell_start[b]:grid.cell_start[b + 1]]
        assert np.all(np.diff(ids) > 0)


def test_non_finite_particles_do_not_disturb_the_others():
    x = clouds()[1]
    bad = x.copy()
    bad[3] = np.nan
    bad[4] = (np.inf, 0.0, -np.inf)
    grid = SpatialHash(len(x), 0.01)
    grid.build(bad)
    pairs = grid.query_pairs(0.01)
    finite = neighbours_reference(x, 0.01)
    finite = finite[~np.isin(finite, [3, 4]).any(axis=1)]
    np.testing.assert_array_equal(pairs, finite)


def test_capacity_is_enforced():
    grid = SpatialHash(10, 0.01)
    with pytest.raises(ValueError):
        grid.build(np.zeros((11, 3)))
    with pytest.raises(ValueError):
        grid.query_pairs(0.02)


def overlapping_columns(table, centre, run):
    """Whether two of the 3 x 3 columns around ``centre`` share a bucket in runs of ``run``."""
    mask = table - 1
    cx, cy, cz = centre
    starts = [int(hash_cell(cx + dx, cy + dy, cz, mask)) for dx in range(-1, 2)
              for dy in range(-1, 2)]
    taken = set()
    for b in starts:
        buckets = {(b + k) & mask for k in range(run)}
        if taken & buckets:
            return True
        taken |= buckets
    return False


def test_query_columns_never_share_a_bucket_in_large_tables():
    """Why queries skip merging their runs from DISJOINT_TABLE buckets on (neighbours docs)."""
    rng = np.random.default_rng(5)
    centres = [tuple(int(v) for v in c) for c in rng.integers(-10 ** 6, 10 ** 6, (200, 3))]
    for bits in range(int(DISJOINT_TABLE).bit_length() - 1, 25):
        assert not any(overlapping_columns(1 << bits, c, MAX_DISJOINT_RUN) for c in centres)
    # Just below, some columns of some query do share buckets: the merge is needed there.
    assert any(overlapping_columns(DISJOINT_TABLE // 2, c, MAX_DISJOINT_RUN) for c in centres)
