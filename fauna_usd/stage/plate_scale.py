"""The plate's scale (``fauna:unitsPerPixel``) changed in place, keeping what the user authored.

Ingest fixes how many world units one plate pixel covers; re-ingesting to
change it rebuilt setup.usda and lost the keys. :func:`set_units_per_pixel`
changes it on the open shot instead. With ``k = new / old``:

* the plate (``/Shot/Plate``: ``fauna:unitsPerPixel``, ``fauna:depth``, the
  quad's ``points`` and ``extent``) and the orthographic camera
  (``/Shot/Camera``: apertures, clipping range, distance) are authored
  anew, as opinions in the chosen layer (setup.usda or corrections.usda);
* the root's ``fauna:keyTranslation`` samples and the world anchors (anchors
  to the world segment, world ``(X, Y, 0)``) are multiplied by ``k`` in place,
  in every layer that holds them, so the creature and those anchors keep
  their place on the plate (pixels); rotation keys, user points (pixels),
  snake settings and segment anchors are kept as they are; the snakes'
  display curves (BasisCurves ``points``, world units) are scaled alike;
* solve.usda is not touched: its poses belong to the old scale (track again).

The creature keeps its size in world units, so it appears ``1 / k`` times
as large on the plate.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, UsdGeom, Vt

from ..errors import InputError
from .anchors import WORLD_NAME
from .keys import KEY_TRANSLATION
from .shot import ANCHORS_PRIM, CAMERA_PRIM, SNAKES_PRIM


def _scale_value(v, k: float):
    if isinstance(v, Gf.Vec3f):
        return Gf.Vec3f(*(float(x) * k for x in v))
    if isinstance(v, Gf.Vec3d):
        return Gf.Vec3d(*(float(x) * k for x in v))
    if isinstance(v, Vt.Vec3fArray):
        return Vt.Vec3fArray.FromNumpy((np.asarray(v, np.float64) * k).astype(np.float32))
    return v


def _scale_samples(layer: Sdf.Layer, path: Sdf.Path, k: float, mask=None) -> int:
    """Multiply the default and every time sample of attribute ``path`` in ``layer`` by ``k``.

    ``mask(time) -> bool array`` limits an array value to some elements.
    """
    spec = layer.GetAttributeAtPath(path)
    if spec is None:
        return 0
    n = 0
    for t in layer.ListTimeSamplesForPath(path):
        v = layer.QueryTimeSample(path, t)
        if mask is not None:
            arr = np.asarray(v, np.float64).reshape(-1, 3)
            m = mask(t)
            if m.shape != (len(arr),) or not m.any():
                continue
            arr[m] *= k
            v2 = Vt.Vec3fArray.FromNumpy(arr.astype(np.float32))
        else:
            v2 = _scale_value(v, k)
        layer.SetTimeSample(path, t, v2)
        n += 1
    if spec.HasDefaultValue() and mask is None:
        spec.default = _scale_value(spec.default, k)
        n += 1
    return n


def set_units_per_pixel(shot, layer_name: str, units_per_pixel: float) -> dict:
    """Change the plate's world units per pixel (see the module notes).

    Parameters
    ----------
    shot : fauna_usd.stage.shot.Shot
    layer_name : str
        ``"setup"`` or ``"corrections"``: receives the plate and camera opinions.
    units_per_pixel : float
        The new scale, world units per pixel (> 0).

    Returns
    -------
    dict
        ``old``, ``new``, ``factor`` and ``keys`` (translation key samples scaled),
        ``anchors`` (world anchor frames scaled). The caller saves the layers
        ``setup`` and ``corrections``.
    """
    u = float(units_per_pixel)
    if not (np.isfinite(u) and u > 0):
        raise InputError(f"--units-per-pixel must be a positive number, got {units_per_pixel}")
    old = float(shot.plane.units_per_pixel)
    k = u / old
    plate = shot.plate_prim
    depth = float(plate.GetAttribute("fauna:depth").Get())
    mesh = UsdGeom.Mesh(plate)
    pts = np.asarray(mesh.GetPointsAttr().Get(), float)
    cam = UsdGeom.Camera(shot.stage.GetPrimAtPath(CAMERA_PRIM))
    hap, vap = cam.GetHorizontalApertureAttr().Get(), cam.GetVerticalApertureAttr().Get()
    clip = cam.GetClippingRangeAttr().Get()
    cam_xf = UsdGeom.Xformable(cam.GetPrim())
    ops = [op for op in cam_xf.GetOrderedXformOps() if op.GetOpType() == UsdGeom.XformOp.TypeTranslate]
    with shot.editing(layer_name):
        plate.GetAttribute("fauna:unitsPerPixel").Set(u)
        plate.GetAttribute("fauna:depth").Set(depth * k)
        new_pts = pts * k
        mesh.GetPointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*p) for p in new_pts]))
        mesh.GetExtentAttr().Set(
            Vt.Vec3fArray([Gf.Vec3f(*new_pts.min(axis=0)), Gf.Vec3f(*new_pts.max(axis=0))])
        )
        cam.GetHorizontalApertureAttr().Set(float(hap) * k)
        cam.GetVerticalApertureAttr().Set(float(vap) * k)
        cam.GetClippingRangeAttr().Set(Gf.Vec2f(float(clip[0]) * k, float(clip[1]) * k))
        for op in ops:
            op.Set(Gf.Vec3d(*(np.asarray(op.Get(), float) * k)))
    root_key = shot.segment_paths[0].AppendProperty(KEY_TRANSLATION)
    done = {"old": old, "new": u, "factor": k, "keys": 0, "anchors": 0}
    for name in ("setup", "corrections"):
        layer = shot.layer(name)
        with Sdf.ChangeBlock():
            done["keys"] += _scale_samples(layer, root_key, k)
            for scope in (SNAKES_PRIM, ANCHORS_PRIM):
                spec = layer.GetPrimAtPath(scope)
                for child in spec.nameChildren if spec else []:
                    _scale_samples(layer, child.path.AppendProperty("points"), k)
            spec = layer.GetPrimAtPath(ANCHORS_PRIM)
            for child in spec.nameChildren if spec else []:
                segs_path = child.path.AppendProperty("fauna:segments")
                pos_path = child.path.AppendProperty("fauna:positions")
                if layer.GetAttributeAtPath(pos_path) is None:
                    continue
                seg_times = set(layer.ListTimeSamplesForPath(segs_path))
                world_times = [
                    t for t in seg_times if WORLD_NAME in list(layer.QueryTimeSample(segs_path, t))
                ]
                if not world_times:
                    continue

                def mask(t, segs_path=segs_path, seg_times=seg_times, layer=layer):
                    if t not in seg_times:
                        return np.zeros(0, bool)
                    return np.array([str(s) == WORLD_NAME for s in layer.QueryTimeSample(segs_path, t)])

                done["anchors"] += _scale_samples(layer, pos_path, k, mask=mask)
    shot._plane = None
    return done
