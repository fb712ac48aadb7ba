"""Editing FaunaSnakes in a layer: add, set points, remove, snap, segment, point count."""

from __future__ import annotations

import dataclasses

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from ..contours.params import check_points
from ..errors import InputError
from .snake_base import (
    CURVE_WIDTH_PIXELS,
    SNAKE_TYPE,
    SNAKES_PATH,
    _ensure_prim,
    _set_attr,
    find_snake,
    point_count,
    snake_prims,
)
from .snake_params import snake_params
from .snake_points import current_points, user_points


def _valid_name(name: str) -> str:
    if not name or not Sdf.Path.IsValidIdentifier(name):
        raise InputError(
            f"snake name {name!r} is not a valid USD prim name (letters, digits, "
            "underscores; not starting with a digit)"
        )
    return name


def _check_frame(frames, frame: int) -> int:
    if int(frame) != frame or frame not in frames:
        raise InputError(
            f"frame {frame} is outside the plate's range {frames[0]}..{frames[-1]}"
            if len(frames)
            else f"frame {frame}: the plate has no frames"
        )
    return int(frame)


def add_snake(
    stage: Usd.Stage,
    layer: Sdf.Layer,
    name: str,
    frame: int,
    points,
    *,
    plate_size: tuple[int, int],
    frames,
    units_per_pixel: float,
    rigid: bool | None = None,
    segment: str | None = None,
) -> Sdf.Path:
    """Create snake ``name`` (or add a user frame to it) in ``layer``.

    A new snake is defined at /Shot/Snakes/<name> as a FaunaSnake whose
    BasisCurves fields are authored (type linear, curveVertexCounts [K],
    constant widths); its points at ``frame`` become one ``fauna:userPoints``
    sample. For an existing snake only the sample (and the given flags) are
    authored, as an ``over`` in ``layer`` if it is defined elsewhere.

    Parameters
    ----------
    points : array (K, 2)
        Pixels, every one on the plate, K >= 2 (and K equal to the snake's
        point count if it exists).
    plate_size : (width, height)
        Plate pixels, to check the points.
    frames : sequence of int
        The plate's frames, to check ``frame``.

    Raises
    ------
    fauna_usd.errors.InputError
        Bad name, frame, points, or a point count differing from the snake's.
    """
    _valid_name(name)
    frame = _check_frame(frames, frame)
    p = check_points(points, what=f"snake {name} points", shape=plate_size)
    path = SNAKES_PATH.AppendChild(name)
    existing = stage.GetPrimAtPath(path)
    exists = bool(existing) and existing.IsDefined()
    if exists:
        if existing.GetTypeName() != SNAKE_TYPE:
            raise InputError(f"{path} exists and is a {existing.GetTypeName()}, not a {SNAKE_TYPE}")
        k = point_count(existing)
        if k is not None and k != len(p):
            raise InputError(f"snake {name} has {k} points, got {len(p)} at frame {frame}")
    with Sdf.ChangeBlock():
        _ensure_prim(layer, Sdf.Path("/Shot"), Sdf.SpecifierOver)
        scope = stage.GetPrimAtPath(SNAKES_PATH)
        _ensure_prim(
            layer,
            SNAKES_PATH,
            Sdf.SpecifierOver if scope and scope.IsDefined() else Sdf.SpecifierDef,
            "" if scope and scope.IsDefined() else "Scope",
        )
        spec = _ensure_prim(
            layer, path, Sdf.SpecifierOver if exists else Sdf.SpecifierDef, "" if exists else SNAKE_TYPE
        )
        if not exists:
            _set_attr(spec, "type", Sdf.ValueTypeNames.Token, "linear", variability=Sdf.VariabilityUniform)
            _set_attr(spec, "curveVertexCounts", Sdf.ValueTypeNames.IntArray, Vt.IntArray([len(p)]))
            w = _set_attr(
                spec,
                "widths",
                Sdf.ValueTypeNames.FloatArray,
                Vt.FloatArray([CURVE_WIDTH_PIXELS * units_per_pixel]),
            )
            w.SetInfo("interpolation", UsdGeom.Tokens.constant)
        if rigid is not None:
            _set_attr(
                spec, "fauna:rigid", Sdf.ValueTypeNames.Bool, bool(rigid), variability=Sdf.VariabilityUniform
            )
        if segment is not None:
            _set_attr(
                spec,
                "fauna:segment",
                Sdf.ValueTypeNames.Token,
                str(segment),
                variability=Sdf.VariabilityUniform,
            )
        attr = _set_attr(spec, "fauna:userPoints", Sdf.ValueTypeNames.Float2Array)
        layer.SetTimeSample(attr.path, float(frame), Vt.Vec2fArray.FromNumpy(p.astype(np.float32)))
    return path


def set_user_points(
    stage: Usd.Stage,
    layer: Sdf.Layer,
    name: str,
    frame: int,
    points,
    *,
    plate_size,
    frames,
    units_per_pixel: float,
) -> None:
    """Author user points of an existing snake at ``frame`` in ``layer``."""
    prim = find_snake(stage, name)
    add_snake(
        stage,
        layer,
        prim.GetName(),
        frame,
        points,
        plate_size=plate_size,
        frames=frames,
        units_per_pixel=units_per_pixel,
    )


def remove_snake(stage: Usd.Stage, layers, name: str) -> list[str]:
    """Remove snake ``name``'s specs from ``layers``; returns the layers it was in."""
    prim = find_snake(stage, name)
    path = prim.GetPath()
    touched = []
    for layer in layers:
        spec = layer.GetPrimAtPath(path)
        if spec is None:
            continue
        parent = layer.GetPrimAtPath(path.GetParentPath())
        with Sdf.ChangeBlock():
            del parent.nameChildren[name]
        touched.append(layer.identifier)
    return touched


def clear_for_new_count(stage: Usd.Stage, layer: Sdf.Layer, name: str, count: int) -> None:
    """Before snake ``name`` is placed again with ``count`` points: if it exists with
    another point count, remove its snake and anchors specs from ``layer`` (it is
    replaced there). InputError if another layer still defines the old count."""
    path = SNAKES_PATH.AppendChild(name)
    prim = stage.GetPrimAtPath(path)
    if not prim or not prim.IsDefined() or point_count(prim) in (None, count):
        return
    anchors = Sdf.Path("/Shot/Anchors").AppendChild(name)
    with Sdf.ChangeBlock():
        for p in (path, anchors):
            spec = layer.GetPrimAtPath(p)
            if spec is not None:
                parent = layer.GetPrimAtPath(p.GetParentPath())
                del parent.nameChildren[name]
    prim = stage.GetPrimAtPath(path)
    if prim and prim.IsDefined() and point_count(prim) not in (None, count):
        raise InputError(
            f"snake {name} has {point_count(prim)} points outside "
            f"{layer.identifier}; placing it with {count} needs it removed "
            "first (fauna-usd snake remove)"
        )


def snap_snakes(shot, layer: Sdf.Layer, frame: int, names=None, *, side_weight: float = 1.0) -> list:
    """Snap the points of snakes at ``frame`` onto the image edges; author them as user points.

    What ``fauna-usd snake snap`` and the editor page both do: each snake's
    points at ``frame`` (user, else tracked) go through
    :func:`fauna_usd.contours.snap.snap_to_edges` with the snake's own
    parameters on the prepared plate, and come back as one ``fauna:userPoints``
    sample in ``layer`` (not saved here).

    Parameters
    ----------
    shot : fauna_usd.stage.shot.Shot
    layer : Sdf.Layer
        setup.usda or corrections.usda.
    frame : int
    names : sequence of str, optional
        Snakes to snap; None: every snake that has points at ``frame``.
    side_weight : float, keyword-only
        Weight 0..1 of the side term in this snap (default 1: prefer edges whose two sides
        look like the snake's sides where it was placed; 0: the paper's plain snap).

    Returns
    -------
    list of (Sdf.Path, old (K, 2), new (K, 2))
        Pixels, x right, y down.

    Raises
    ------
    fauna_usd.errors.InputError
        Unknown snake, a named snake without points at ``frame``, or (``names``
        None) no snake with points there.
    """
    from ..contours.snap import snap_to_edges
    from .mattes_io import prepare_shot_frame

    shot.check_frame(frame)
    if names is None:
        todo = [(p, current_points(p, frame)) for p in snake_prims(shot.stage)]
        todo = [(p, pts) for p, pts in todo if pts is not None]
        if not todo:
            raise InputError(
                f"no snake has points at frame {frame}; add them with `fauna-usd snake add` first"
            )
    else:
        todo = []
        for name in names:
            prim = find_snake(shot.stage, name)
            pts = current_points(prim, frame)
            if pts is None:
                raise InputError(f"snake {name} has no points at frame {frame}; add them first")
            todo.append((prim, pts))
    prepared = prepare_shot_frame(shot, frame)  # with the frame's matte edges
    plane = shot.plane
    plate = dict(
        plate_size=(plane.width, plane.height),
        frames=list(shot.frames),
        units_per_pixel=plane.units_per_pixel,
    )
    out = []
    for prim, pts in todo:
        params = dataclasses.replace(snake_params(prim), side=side_weight)
        new = snap_to_edges(pts, prepared, params)
        set_user_points(shot.stage, layer, prim.GetName(), frame, new, **plate)
        out.append((prim.GetPath(), pts, new))
    return out


def set_snake_segment(stage: Usd.Stage, layer: Sdf.Layer, name: str, segment: str, segment_names) -> Sdf.Path:
    """Author ``fauna:segment`` of snake ``name`` in ``layer``: "" (nearest), "world" or a segment.

    Raises InputError listing the valid choices for anything else.
    """
    prim = find_snake(stage, name)
    segment = str(segment)
    if segment not in ("", "world") and segment not in segment_names:
        raise InputError(
            f'segment {segment!r} for snake {name}: expected "" (nearest), '
            f'"world" or one of {", ".join(segment_names)}'
        )
    with Sdf.ChangeBlock():
        spec = _ensure_prim(layer, prim.GetPath(), Sdf.SpecifierOver)
        _set_attr(
            spec, "fauna:segment", Sdf.ValueTypeNames.Token, segment, variability=Sdf.VariabilityUniform
        )
    return prim.GetPath()


def set_point_count(
    stage: Usd.Stage, layer: Sdf.Layer, name: str, frame: int, points, *, plate_size, frames
) -> Sdf.Path:
    """Give snake ``name`` a new number of points: ``points`` at ``frame``, its only user frame.

    A snake's point count is the same in every user frame (and in its anchors),
    so points can be added or deleted only while the snake has user points in
    one frame, defined in ``layer`` (a snake being drawn). ``curveVertexCounts``
    and the frame's ``fauna:userPoints`` sample are rewritten.

    Raises
    ------
    fauna_usd.errors.InputError
        The snake has user points in other frames or layers, or bad points.
    """
    prim = find_snake(stage, name)
    user = user_points(prim)
    frame = _check_frame(frames, frame)
    if set(user) - {frame}:
        raise InputError(
            f"snake {name} has user points at frames {sorted(user)}: its point "
            "count is fixed; move points instead, or remove the snake and draw it again"
        )
    path = prim.GetPath()
    spec = layer.GetPrimAtPath(path)
    if (
        spec is None
        or spec.specifier != Sdf.SpecifierDef
        or len(prim.GetAttribute("fauna:userPoints").GetPropertyStack(Usd.TimeCode.Default())) > 1
    ):
        raise InputError(
            f"snake {name} is not defined in {_layer_file(layer)} alone: its point "
            "count can change only in the layer it was drawn in"
        )
    p = check_points(points, what=f"snake {name} points", shape=plate_size)
    with Sdf.ChangeBlock():
        spec.attributes["curveVertexCounts"].default = Vt.IntArray([len(p)])
        layer.SetTimeSample(
            path.AppendProperty("fauna:userPoints"),
            float(frame),
            Vt.Vec2fArray.FromNumpy(p.astype(np.float32)),
        )
    return path


def _layer_file(layer: Sdf.Layer) -> str:
    """The file name of ``layer`` (``setup.usda``)."""
    return layer.realPath.rsplit("/", 1)[-1] if layer.realPath else layer.identifier
