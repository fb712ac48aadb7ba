"""Undoable edits: the sparse opinions an edit touches, captured before and after it.

An edit of the editor page (``fauna-usd edit``) writes sparse inputs through
the same functions the CLI verbs use (:func:`~fauna_usd.stage.keys.write_key`,
:func:`~fauna_usd.stage.snakes.add_snake` ...). To undo it, the opinions it
touches are captured in the layer before the edit and again after it:

- a *prim* opinion is the whole prim spec at a path in one layer (a snake:
  its user points of every frame, its flags, its curve fields), or its absence;
- a *sample* opinion is one time sample of one attribute in one layer (a key
  rotation at one frame), or its absence;
- a *default* opinion is the default value of one attribute in one layer (a
  segment's uniform ``fauna:lengthScale``), or its absence.

Restoring the "before" capture undoes the edit, restoring the "after" one redoes
it; opinions the edit did not touch (other frames' keys, other snakes, a CLI
command's edits made in between) are left alone. Captures never name solve.usda:
the editor never writes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pxr import Sdf

from ..errors import StageError


@dataclass
class Opinions:
    """Captured opinions of one layer.

    Attributes
    ----------
    prims : dict
        ``{prim path (str): anonymous layer holding a copy of the spec at the same path, or None}``.
    samples : dict
        ``{(attribute path (str), time code): value, or None for no sample}``.
    types : dict
        ``{attribute path (str): Sdf value type}`` of the sampled attributes that had a spec.
    defaults : dict
        ``{attribute path (str): (value type, variability, default value) or None for no default}``.
    """

    prims: dict = field(default_factory=dict)
    samples: dict = field(default_factory=dict)
    types: dict = field(default_factory=dict)
    defaults: dict = field(default_factory=dict)


def capture(layer: Sdf.Layer, prims=(), samples=(), defaults=()) -> Opinions:
    """Copy the opinions of ``layer`` at ``prims`` (paths), ``samples`` ((attribute path, time))
    and ``defaults`` (attribute paths whose default value is captured).

    The copies are independent of ``layer``: later edits of it do not change them.
    """
    out = Opinions()
    for p in prims:
        path = Sdf.Path(str(p))
        if layer.GetPrimAtPath(path) is None:
            out.prims[str(path)] = None
            continue
        copy = Sdf.Layer.CreateAnonymous(".usda")
        if path.GetParentPath() != Sdf.Path.absoluteRootPath:
            Sdf.CreatePrimInLayer(copy, path.GetParentPath())
        Sdf.CopySpec(layer, path, copy, path)
        out.prims[str(path)] = copy
    for attr_path, t in samples:
        path = Sdf.Path(str(attr_path))
        t = float(t)
        spec = layer.GetAttributeAtPath(path)
        has = spec is not None and t in set(layer.ListTimeSamplesForPath(path))
        out.samples[(str(path), t)] = layer.QueryTimeSample(path, t) if has else None
        if spec is not None:
            out.types[str(path)] = spec.typeName
    for attr_path in defaults:
        path = Sdf.Path(str(attr_path))
        spec = layer.GetAttributeAtPath(path)
        has = spec is not None and spec.HasDefaultValue()
        out.defaults[str(path)] = (spec.typeName, spec.variability, spec.default) if has else None
    return out


def restore(layer: Sdf.Layer, opinions: Opinions) -> None:
    """Make ``layer``'s opinions at the captured places what they were when captured."""
    for p, copy in opinions.prims.items():
        path = Sdf.Path(p)
        spec = layer.GetPrimAtPath(path)
        if spec is not None:
            parent = layer.GetPrimAtPath(path.GetParentPath()) or layer.pseudoRoot
            del parent.nameChildren[path.name]
        if copy is not None:
            if layer.GetPrimAtPath(path.GetParentPath()) is None:
                Sdf.CreatePrimInLayer(layer, path.GetParentPath())
            Sdf.CopySpec(copy, path, layer, path)
    for (p, t), value in opinions.samples.items():
        path = Sdf.Path(p)
        if value is None:
            if layer.GetAttributeAtPath(path) is not None:
                layer.EraseTimeSample(path, t)
            continue
        if layer.GetAttributeAtPath(path) is None:  # removed meanwhile: author it again
            prim = layer.GetPrimAtPath(path.GetPrimPath()) or Sdf.CreatePrimInLayer(layer, path.GetPrimPath())
            type_name = opinions.types.get(p)
            if type_name is None:
                raise StageError(
                    f"{layer.identifier}: {path} vanished; cannot restore its sample at frame {t:g}"
                )
            Sdf.AttributeSpec(prim, path.name, type_name, Sdf.VariabilityVarying)
        layer.SetTimeSample(path, t, value)
    for p, value in opinions.defaults.items():
        path = Sdf.Path(p)
        spec = layer.GetAttributeAtPath(path)
        if value is None:
            if spec is not None:
                spec.ClearDefaultValue()
                if not layer.ListTimeSamplesForPath(path):  # nothing left on it: no spec either
                    layer.GetPrimAtPath(path.GetPrimPath()).RemoveProperty(spec)
            continue
        type_name, variability, default = value
        if spec is None:
            prim = layer.GetPrimAtPath(path.GetPrimPath()) or Sdf.CreatePrimInLayer(layer, path.GetPrimPath())
            spec = Sdf.AttributeSpec(prim, path.name, type_name, variability)
        spec.default = default
