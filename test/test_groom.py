"""Grooms: the paper's two strands, the scalp cap, and .hair files through the simulator."""

import numpy as np
import pytest

from wethair_ros.sim import groom as grooms
from wethair_ros.sim.hairfile import HairFileError, write_hair
from wethair_ros.sim.simulator import HairSimulator


def test_two_strand_scene_is_the_papers():
    g = grooms.two_strands()
    assert g.n_strands == 2 and list(g.strand_count) == [9, 9]
    a, b = g.rest_local[:9], g.rest_local[9:]
    np.testing.assert_allclose(np.linalg.norm(a - b, axis=1), 0.006)   # parallel, 6 mm apart
    assert np.all(np.diff(a[:, 2]) < 0)                                 # hanging down


@pytest.mark.parametrize('scale', [(1.0, 1.0), (0.85, 1.15)])
def test_scalp_roots_on_the_cap_and_strands_outside_the_head(scale):
    g = grooms.scalp_cap(300, 16, 0.25, 0.1, *scale, cap_angle_deg=110.0, hair_radius=0.001)
    axes = 0.1 * np.array([scale[0], scale[1], 1.0]) + 0.001
    r = np.linalg.norm(g.rest_local / axes, axis=1)
    np.testing.assert_allclose(r[g.strand_offset], 1.0, atol=1e-12)
    assert r.min() >= 1.0 - 1e-9
    roots = g.rest_local[g.strand_offset]
    polar = np.degrees(np.arccos(roots[:, 2] / np.linalg.norm(roots, axis=1)))
    assert polar.max() <= 110.0 + 1e-6 and polar.min() < 10.0
    seg = np.linalg.norm(np.diff(g.rest_local.reshape(300, 16, 3), axis=1), axis=2)
    lengths = seg.sum(axis=1)
    assert np.all(np.abs(lengths - 0.25) <= 0.05 * 0.25 + 1e-9)       # +-5 % seeded jitter


def test_curly_groom_is_curly():
    straight = grooms.scalp_cap(50, 32, 0.25, 0.1, seed=1)
    curly = grooms.scalp_cap(50, 32, 0.25, 0.1, curl_radius=0.01, curl_turns=4.0, seed=1)

    def turning(g):
        d = np.diff(g.rest_local.reshape(50, 32, 3), axis=1)
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        return np.degrees(np.arccos(np.clip(np.sum(d[:, 1:] * d[:, :-1], axis=2), -1, 1))).sum()
    assert turning(curly) > 2.0 * turning(straight)


def test_hair_file_groom_round_trips_through_the_simulator(tmp_path):
    scalp = HairSimulator({'groom.strands': 40, 'groom.particles_per_strand': 12})
    st = scalp.state
    strands = [st.rest_local[st.strand_slice(s)] / 0.01 for s in range(st.n_strands)]  # cm
    path = tmp_path / 'scalp.hair'
    write_hair(path, strands, info='test groom')
    from_file = HairSimulator({'groom.kind': 'file', 'groom.file': str(path),
                               'groom.particles_per_strand': 12})
    assert from_file.state.n_strands == 40
    np.testing.assert_allclose(from_file.state.rest_local, st.rest_local, atol=1e-6)


def test_truncated_hair_file_is_a_clear_error(tmp_path):
    path = tmp_path / 'cut.hair'
    write_hair(path, [np.column_stack([np.zeros(5), np.zeros(5), -np.arange(5.0)])])
    path.write_bytes(path.read_bytes()[:-7])
    with pytest.raises(HairFileError, match='cut.hair'):
        HairSimulator({'groom.kind': 'file', 'groom.file': str(path)})
