"""Anchors on the stage (paper section 3.4): the FaunaAnchors prim of a snake.

``/Shot/Anchors/<snake name>`` (type FaunaAnchors, a Points prim beside the
snakes, since Gprims may not nest; its ``fauna:snake`` relationship targets
the snake) holds one time sample per anchor frame of ``fauna:segments`` (token[], the segment each contour
point is anchored to, ``"world"`` for the world segment
:data:`fauna_usd.anchoring.WORLD`) and ``fauna:positions`` (float3[], the
anchors in their segment's frame, world units; world anchors: the world
position ``(X, Y, 0)``). Anchors are sparse inputs, merged across layers and
held from their anchor frame until the next one.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, Vt

from ..anchoring import WORLD
from ..errors import InputError, StageError
from .shot import SNAKES_PRIM, anchors_path
from .sparse import sparse_samples

#: Segment name of the world (camera) segment in fauna:segments.
WORLD_NAME = "world"


def read_anchor_frames(stage: Usd.Stage, snake_name: str, segment_index: dict) -> dict:
    """``{anchor frame: (segment indices (P,), positions (P, 3))}`` merged across layers.

    Parameters
    ----------
    stage : Usd.Stage
    snake_name : str
        The snake's prim name (its anchors are at ``/Shot/Anchors/<name>``).
    segment_index : dict
        ``{segment name: index}``; ``"world"`` maps to :data:`~fauna_usd.anchoring.WORLD`.

    Raises
    ------
    StageError
        An anchor frame names an unknown segment, or lacks positions, or the
        two arrays differ in length.
    """
    anc = stage.GetPrimAtPath(anchors_path(snake_name))
    if not anc:
        return {}
    segs = sparse_samples(anc.GetAttribute("fauna:segments"))
    pos = sparse_samples(anc.GetAttribute("fauna:positions"))
    out = {}
    for t, names in segs.items():
        if t not in pos:
            raise StageError(f"{anc.GetPath()}: frame {t:g} has fauna:segments but no fauna:positions")
        p = np.array(pos[t], float).reshape(-1, 3)
        if len(p) != len(names):
            raise StageError(f"{anc.GetPath()}: frame {t:g} has {len(names)} segments but {len(p)} positions")
        idx = np.empty(len(names), int)
        for k, n in enumerate(names):
            n = str(n)
            if n == WORLD_NAME:
                idx[k] = WORLD
            elif n in segment_index:
                idx[k] = segment_index[n]
            else:
                raise StageError(
                    f"{anc.GetPath()}.fauna:segments: unknown segment {n!r} at "
                    f"frame {t:g}; segments are {', '.join(segment_index)}"
                )
        out[int(t)] = (idx, p)
    return out


def held_anchors(anchor_frames: dict, frame: int):
    """The anchors in force at ``frame`` (latest anchor frame <= ``frame``).

    Returns ``(anchor frame, segments, positions)`` or None before the first.
    """
    frames = [a for a in anchor_frames if a <= frame]
    if not frames:
        return None
    a = max(frames)
    return (a,) + tuple(anchor_frames[a])


def write_anchors(
    layer: Sdf.Layer, snake_name: str, frame: int, segments: np.ndarray, positions: np.ndarray, segment_names
) -> Sdf.Path:
    """Author the anchors of one anchor frame in ``layer`` (Sdf, one change block).

    Parameters
    ----------
    layer : Sdf.Layer
        setup.usda or corrections.usda.
    snake_name : str
        The snake's prim name (under /Shot/Snakes).
    frame : int
        The anchor frame.
    segments : ndarray of int, shape (P,)
        Segment index per point (:data:`~fauna_usd.anchoring.WORLD` allowed).
    positions : ndarray, shape (P, 3)
        Anchors in their segment frames, world units.
    segment_names : sequence of str
        Names of the hierarchy's segments, by index.

    Returns
    -------
    Sdf.Path
        The FaunaAnchors prim path.
    """
    segments = np.asarray(segments, int).reshape(-1)
    positions = np.asarray(positions, float)
    if positions.shape != (len(segments), 3) or not np.all(np.isfinite(positions)):
        raise InputError(
            f"anchor positions must be finite, shape ({len(segments)}, 3), got {positions.shape}"
        )
    n = len(segment_names)
    if np.any((segments < WORLD) | (segments >= n)):
        raise InputError(f"anchor segment indices must be in -1..{n - 1}")
    names = [WORLD_NAME if s == WORLD else segment_names[s] for s in segments]
    path = anchors_path(snake_name)
    spec = layer.GetPrimAtPath(path)
    if spec is None:
        spec = Sdf.CreatePrimInLayer(layer, path)
        spec.specifier = Sdf.SpecifierDef
        spec.typeName = "FaunaAnchors"
        parent = layer.GetPrimAtPath(path.GetParentPath())
        if parent.specifier != Sdf.SpecifierDef:  # /Shot/Anchors: a plain Scope
            parent.specifier = Sdf.SpecifierDef
            parent.typeName = "Scope"
    if "fauna:snake" not in spec.relationships:
        rel = Sdf.RelationshipSpec(spec, "fauna:snake", custom=False)
        rel.targetPathList.explicitItems = [Sdf.Path(SNAKES_PRIM).AppendChild(snake_name)]
    for name, tn in (
        ("fauna:segments", Sdf.ValueTypeNames.TokenArray),
        ("fauna:positions", Sdf.ValueTypeNames.Float3Array),
    ):
        if name not in spec.attributes:
            Sdf.AttributeSpec(spec, name, tn, Sdf.VariabilityVarying)
    values = Vt.Vec3fArray.FromNumpy(positions.astype(np.float32))
    with Sdf.ChangeBlock():
        layer.SetTimeSample(path.AppendProperty("fauna:segments"), float(frame), Vt.TokenArray(names))
        layer.SetTimeSample(path.AppendProperty("fauna:positions"), float(frame), values)
    return path
