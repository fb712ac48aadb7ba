"""Segment proportions on the stage: ``fauna:lengthScale`` / ``fauna:widthScale`` opinions.

Both are ``uniform float`` attributes of FaunaSegment, fallback 1
(:mod:`fauna_usd.proportions` says what they stretch). They are setup
opinions, authored sparsely (only the segments the user scaled) as ``over``
specs on ``/Shot/Creature/...`` in setup.usda or corrections.usda, never in
the model asset (model.usda): the stronger layer wins as for any uniform
value. :func:`fauna_usd.stage.model_io.read_model` applies them, so every
reader of a shot's model (the tracker, anchor, key, preview, export, eval)
sees the scaled creature.
"""
from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd

from ..errors import InputError

LENGTH_SCALE = "fauna:lengthScale"
WIDTH_SCALE = "fauna:widthScale"


def read_scales(segment_prims: list) -> tuple[np.ndarray, np.ndarray]:
    """Composed ``(length (N,), width (N,))`` scales of the segment prims (1 where unauthored)."""
    out = np.ones((2, len(segment_prims)))
    for i, prim in enumerate(segment_prims):
        for k, name in enumerate((LENGTH_SCALE, WIDTH_SCALE)):
            attr = prim.GetAttribute(name)
            v = attr.Get() if attr else None
            if v is not None:
                out[k, i] = float(v)
    return out[0], out[1]


def authored_in(stage: Usd.Stage, segment_paths: list) -> dict:
    """``{segment index: [layer file names]}`` of the segments with authored scales."""
    out = {}
    for i, p in enumerate(segment_paths):
        prim = stage.GetPrimAtPath(p)
        names = set()
        for n in (LENGTH_SCALE, WIDTH_SCALE):
            attr = prim.GetAttribute(n)
            if attr and attr.HasAuthoredValue():
                names |= {s.layer.GetDisplayName() for s in attr.GetPropertyStack()}
        if names:
            out[i] = sorted(names)
    return out


def write_scales(layer: Sdf.Layer, segment_paths: list, scales: dict) -> int:
    """Author ``{segment index: (length, width)}`` as uniform opinions in ``layer``.

    A value of None leaves that attribute as it is. Returns the number of
    attribute values written. ``layer`` is setup.usda or corrections.usda.
    """
    n = len(segment_paths)
    todo = []
    for i, (length, width) in scales.items():
        if not 0 <= int(i) < n:
            raise InputError(f"segment index {i} is not in 0..{n - 1}")
        for name, v in ((LENGTH_SCALE, length), (WIDTH_SCALE, width)):
            if v is not None:
                todo.append((segment_paths[int(i)], name, float(v)))
    for path, name, _ in todo:   # specs first, values in one change block
        spec = layer.GetPrimAtPath(path) or Sdf.CreatePrimInLayer(layer, path)
        if name not in spec.attributes:
            Sdf.AttributeSpec(spec, name, Sdf.ValueTypeNames.Float, Sdf.VariabilityUniform)
    with Sdf.ChangeBlock():
        for path, name, v in todo:
            layer.GetAttributeAtPath(path.AppendProperty(name)).default = v
    return len(todo)
