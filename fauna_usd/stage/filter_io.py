"""Filtered motion curves beside the raw solve (fauna:filtered:* in solve.usda)."""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf

from ..filters import filter_rotations, filter_translations
from .model_io import read_poses
from .shot import Shot, save_layer_atomically


def solved_frames(shot: Shot) -> list:
    """Frames that have a solved pose (time samples of the root's xformOp:orient in solve.usda)."""
    layer = shot.layer("solve")
    path = shot.segment_paths[0].AppendProperty("xformOp:orient")
    return [int(t) for t in layer.ListTimeSamplesForPath(path)]


def write_filtered(shot: Shot, weights: np.ndarray, description: str) -> int:
    """Filter the solved curves with ``weights`` and author them beside the raw ones.

    Returns the number of frames filtered.
    """
    from ..errors import StageError

    frames = solved_frames(shot)
    if not frames:
        raise StageError(f"{shot.layer('solve').realPath}: no solved frames; run fauna-usd track first")
    paths = shot.segment_paths
    trans, rots = read_poses(shot.stage, paths, frames)
    ft = filter_translations(trans, weights)
    fr = filter_rotations(rots, weights)
    layer = shot.layer("solve")
    specs = []
    for i, p in enumerate(paths):
        spec = layer.GetPrimAtPath(p) or Sdf.CreatePrimInLayer(layer, p)
        if "fauna:filtered:orient" not in spec.attributes:
            Sdf.AttributeSpec(spec, "fauna:filtered:orient", Sdf.ValueTypeNames.Quatf)
        if i == 0 and "fauna:filtered:translate" not in spec.attributes:
            Sdf.AttributeSpec(spec, "fauna:filtered:translate", Sdf.ValueTypeNames.Double3)
        specs.append(spec)
    mp = shot.model_prim.GetPath()
    mspec = layer.GetPrimAtPath(mp) or Sdf.CreatePrimInLayer(layer, mp)
    if "fauna:filter" not in mspec.attributes:
        Sdf.AttributeSpec(
            mspec, "fauna:filter", Sdf.ValueTypeNames.String, variability=Sdf.VariabilityUniform
        )
    with Sdf.ChangeBlock():
        for i, p in enumerate(paths):
            ap = p.AppendProperty("fauna:filtered:orient")
            for old in layer.ListTimeSamplesForPath(ap):
                layer.EraseTimeSample(ap, old)
            for k, f in enumerate(frames):
                q = fr[k, i]
                layer.SetTimeSample(
                    ap, float(f), Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2]))
                )
        tp = paths[0].AppendProperty("fauna:filtered:translate")
        for k, f in enumerate(frames):
            layer.SetTimeSample(tp, float(f), Gf.Vec3d(*map(float, ft[k])))
        layer.GetAttributeAtPath(mp.AppendProperty("fauna:filter")).default = description
    save_layer_atomically(layer)
    return len(frames)
