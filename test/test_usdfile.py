"""USD grooms (UsdGeomBasisCurves): read with usd-core, placed on the head like .hair files."""

import numpy as np
import pytest

from groom_files import fringe_strands, straight_strands
from wethair_ros.sim import groom as grooms
from wethair_ros.sim.config import SimConfig
from wethair_ros.sim.placement import surface_distance
from wethair_ros.sim.simulator import HairSimulator
from wethair_ros.sim.usdfile import read_usd_curves, UsdFileError, write_usd_curves


def usd_groom(path, **overrides):
    return grooms.from_config(SimConfig.from_flat({'groom.kind': 'usd', 'groom.file': str(path),
                                                   **overrides}))


def test_curves_round_trip_with_units_up_axis_and_transform(tmp_path):
    strands = fringe_strands(20)
    path = tmp_path / 'fringe.usda'
    write_usd_curves(path, strands, meters_per_unit=0.001, up_axis='Y', translate=(1, 2, 3))
    back, metres, up = read_usd_curves(path)
    assert (metres, up) == (0.001, '+y')
    assert len(back) == len(strands)
    for a, b in zip(strands, back):
        # float32 points, then the parent's translate op.
        np.testing.assert_allclose(b, a.astype(np.float32) + [1.0, 2.0, 3.0], rtol=1e-6)


@pytest.mark.parametrize('ext', ['usda', 'usdc', 'usd'])
def test_a_usd_groom_lands_on_the_head(tmp_path, ext):
    """Millimetres, Y up (USD's default), centred far away: the fit puts roots on the head,
    and a .usd* name is read as USD under groom.kind 'file' too."""
    path = tmp_path / f'straight.{ext}'
    write_usd_curves(path, [s[:, [1, 2, 0]] for s in straight_strands(150)],  # z up -> y up
                     meters_per_unit=0.005, up_axis='Y', translate=(400.0, 0.0, 0.0))
    groom = grooms.from_config(SimConfig.from_flat({'groom.kind': 'file',
                                                    'groom.file': str(path)}))
    axes = np.full(3, 0.101)
    roots = groom.rest_local[groom.strand_offset]
    assert np.abs(surface_distance(roots, axes)).max() <= 3 * 0.001
    assert np.linalg.norm(groom.rest_local / axes, axis=1).min() >= 1.0 - 1e-9
    assert roots[:, 2].mean() > 0.05             # Y up honoured: roots on top
    assert groom.placement.up_axis == '+y'


def test_fit_none_honours_meters_per_unit_and_up_axis(tmp_path):
    strand = np.array([[0.0, 100.0, 10.0], [0.0, 50.0, 10.0], [0.0, 0.0, 10.0]])   # cm, Y up
    path = tmp_path / 'cm.usda'
    write_usd_curves(path, [strand], meters_per_unit=0.01, up_axis='Y')
    groom = usd_groom(path, **{'groom.file_fit': 'none', 'groom.segment_length': 0.0,
                               'groom.particles_per_strand': 3, 'head.radius': 0.01,
                               'groom.file_scale': 123.0, 'groom.file_up_axis': '-z'})
    # Y up: file (x, y, z) -> head (z, x, y); metres per unit 0.01, not groom.file_scale.
    np.testing.assert_allclose(groom.rest_local, strand[:, [2, 0, 1]] * 0.01, atol=1e-7)


def test_the_simulator_runs_a_usd_groom(tmp_path):
    path = tmp_path / 'f.usdc'
    write_usd_curves(path, fringe_strands(), meters_per_unit=0.001, up_axis='Z')
    sim = HairSimulator({'groom.kind': 'usd', 'groom.file': str(path),
                         'groom.file_up_axis': '+x'})
    # USD's upAxis is Z here: groom.file_up_axis (for .hair) does not turn a USD groom.
    assert sim.groom.placement.up_axis == '+z'
    sim.step(1 / 30)
    assert np.isfinite(sim.state.x).all() and sim.strand_resets == 0


def test_bad_usd_files_are_clear_errors(tmp_path):
    broken = tmp_path / 'broken.usda'
    broken.write_text('#usda 1.0\n(\n not usd at all\n')
    with pytest.raises(UsdFileError, match="broken.usda': cannot open"):
        read_usd_curves(broken)
    with pytest.raises(UsdFileError, match='missing.usda.*no such file'):
        read_usd_curves(tmp_path / 'missing.usda')
    empty = tmp_path / 'empty.usda'
    empty.write_text('#usda 1.0\ndef Xform "groom"\n{\n}\n')
    with pytest.raises(UsdFileError, match='no BasisCurves prim'):
        read_usd_curves(empty)
    counts = tmp_path / 'counts.usda'
    counts.write_text('#usda 1.0\ndef BasisCurves "hair"\n{\n    int[] curveVertexCounts = [3]\n'
                      '    point3f[] points = [(0, 0, 0), (0, 0, 1)]\n}\n')
    with pytest.raises(UsdFileError, match='add up to 3 vertices, points has 2'):
        read_usd_curves(counts)
