"""Hair from USD: the curves of every ``UsdGeomBasisCurves`` prim of a stage.

USD describes hair and fur as ``BasisCurves`` (Blender and Houdini export hair that way; Isaac
Sim keeps its scenes in USD). :func:`read_usd_curves` reads every such prim of a ``.usd``,
``.usda``, ``.usdc`` or ``.usdz`` file, in its world placement (the prims' transforms applied
at the default time), one strand per curve, its first vertex the root. Cubic curves are read
as the polyline of their vertices (the guides the simulator resamples anyway). The stage's
``metersPerUnit`` and ``upAxis`` are returned for the placement.

Needs ``usd-core`` (``pip install 'wethair_ros[usd]'``), imported only when a USD groom is
read. :func:`write_usd_curves` writes such a file (for tests and tools). ROS-free.
"""

import os

import numpy as np


class UsdFileError(ValueError):
    """A USD groom that cannot be read; the message names the file and the problem."""


def _pxr(path):
    try:
        from pxr import Gf, Usd, UsdGeom, Vt
    except ImportError:
        raise UsdFileError(f"USD file '{path}': reading USD needs the usd-core package "
                           "(pip install 'usd-core>=26.11,<27')") from None
    return Gf, Usd, UsdGeom, Vt


def read_usd_curves(path):
    """``(strands, metres per unit, up axis)`` of the BasisCurves in the stage at ``path``.

    ``strands`` is a list of (n_i, 3) float64 arrays in stage units, root first; the up axis
    is ``'+y'`` or ``'+z'``. Raises ``UsdFileError`` for a file that cannot be opened, has no
    curves, or has curves that disagree with their vertex counts or are not finite.
    """
    path = os.fspath(path)
    _, Usd, UsdGeom, _ = _pxr(path)
    if not os.path.isfile(path):
        raise UsdFileError(f"USD file '{path}': cannot read: no such file")
    try:
        stage = Usd.Stage.Open(path)
    except Exception as e:          # pxr.Tf.ErrorException and friends
        raise UsdFileError(f"USD file '{path}': cannot open: {_first_line(e)}") from None
    if stage is None:
        raise UsdFileError(f"USD file '{path}': cannot open")
    xforms = UsdGeom.XformCache(Usd.TimeCode.Default())
    strands = []
    prims = 0
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.BasisCurves):
            continue
        prims += 1
        strands.extend(_prim_strands(path, prim, UsdGeom.BasisCurves(prim), xforms))
    if not strands:
        what = ('no BasisCurves prim' if prims == 0
                else f'{prims} BasisCurves prim(s) without points')
        raise UsdFileError(f"USD file '{path}': {what}: no hair to read")
    up = '+y' if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y else '+z'
    return strands, float(UsdGeom.GetStageMetersPerUnit(stage)), up


def _prim_strands(path, prim, curves, xforms):
    name = str(prim.GetPath())
    points = curves.GetPointsAttr().Get()
    counts = curves.GetCurveVertexCountsAttr().Get()
    if points is None or counts is None or len(points) == 0:
        return []
    points = np.array(points, dtype=np.float64).reshape(-1, 3)
    counts = np.array(counts, dtype=np.int64)
    if counts.sum() != len(points):
        raise UsdFileError(f"USD file '{path}': {name}: curveVertexCounts add up to "
                           f"{int(counts.sum())} vertices, points has {len(points)}")
    if (counts < 2).any():
        first = int(np.flatnonzero(counts < 2)[0])
        raise UsdFileError(f"USD file '{path}': {name}: curve {first} has {int(counts[first])} "
                           "vertex(es), at least 2 are needed")
    if not np.isfinite(points).all():
        raise UsdFileError(f"USD file '{path}': {name}: non-finite points (NaN/inf)")
    matrix = np.array(xforms.GetLocalToWorldTransform(prim), dtype=np.float64)
    points = points @ matrix[:3, :3] + matrix[3, :3]     # USD: row vectors, p' = p M
    return np.split(points, np.cumsum(counts)[:-1])


def _first_line(error):
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def write_usd_curves(path, strands, meters_per_unit=1.0, up_axis='Z', prim='/groom/hair',
                     translate=None, width=None):
    """Write ``strands`` ((n_i, 3) arrays, root first, stage units) as one linear BasisCurves.

    ``up_axis`` 'Y' or 'Z' and ``meters_per_unit`` become the stage metadata; ``translate``
    (x, y, z) puts a translate op on the curves' parent prim.
    """
    path = os.fspath(path)
    Gf, Usd, UsdGeom, Vt = _pxr(path)
    stage = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis.upper() == 'Y'
                           else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    parent = UsdGeom.Xform.Define(stage, prim.rsplit('/', 1)[0])
    if translate is not None:
        parent.AddTranslateOp().Set(Gf.Vec3d(*[float(v) for v in translate]))
    curves = UsdGeom.BasisCurves.Define(stage, prim)
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([len(s) for s in strands]))
    flat = np.concatenate([np.asarray(s, dtype=np.float64) for s in strands]).astype(np.float32)
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(flat))
    if width is not None:
        curves.CreateWidthsAttr(Vt.FloatArray([float(width)]))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    stage.SetDefaultPrim(stage.GetPrimAtPath(prim.rsplit('/', 1)[0]))
    stage.GetRootLayer().Save()
