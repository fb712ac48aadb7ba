"""FaunaSnake prims <-> numpy: parameters, user points, tracked points.

Thin USD layer of the contours room (paper section 3.2). Snake data are in
image pixels (x right, y down, origin at the top-left corner of the top-left
pixel); the BasisCurves ``points`` are world positions on the plate (world
Y up, Z toward the viewer), slightly in front of it, for usdview.

Layers (DESIGN.md): snakes and their user points are authored by the user in
setup.usda or corrections.usda, sparse (one time sample per user frame,
merged across layers by :func:`fauna_usd.stage.sparse.sparse_samples`);
tracked points, visibility and the curves' points go to solve.usda only,
written in bulk through Sdf inside one ``Sdf.ChangeBlock``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from ..contours.params import SnakeParams, check_points
from ..errors import InputError, StageError
from ..prep import PrepSettings
from . import values as V
from .sparse import held_value, sparse_samples

SNAKES_PATH = Sdf.Path("/Shot/Snakes")
SNAKE_TYPE = "FaunaSnake"
#: Width of the drawn curves, in plate pixels.
CURVE_WIDTH_PIXELS = 1.5
#: How far in front of the plate the drawn curves float, in plate pixels.
FRONT_PIXELS = 2.0

_PREP = {
    "color": "fauna:prep:color",
    "median": "fauna:prep:median",
    "blur_sigma": "fauna:prep:blurSigma",
    "levels": "fauna:prep:levels",
    "gamma": "fauna:prep:gamma",
    "edges": "fauna:prep:edges",
    "canny_thresholds": "fauna:prep:cannyThresholds",
}
_PARAMS = {
    "intensity": "fauna:weight:intensity",
    "hue": "fauna:weight:hue",
    "gravity": "fauna:weight:gravity",
    "gravity_direction": "fauna:gravityDirection",
    "length": "fauna:weight:length",
    "length_mode": "fauna:lengthMode",
    "angle": "fauna:weight:angle",
    "snap_iterations": "fauna:snapIterations",
    "rigid": "fauna:rigid",
    "propagation": "fauna:propagation",
    "side": "fauna:weight:side",
    "side_width": "fauna:sideWidth",
    "side_sigma": "fauna:sideSigma",
    "inside_side": "fauna:insideSide",
    "lost_threshold": "fauna:lostThreshold",
}


def _get(prim: Usd.Prim, name: str):
    attr = prim.GetAttribute(name)
    if not attr:
        raise StageError(
            f"{prim.GetPath()}: no attribute {name}; is the fauna_usd schema "
            "registered (import fauna_usd.stage before opening the stage)?"
        )
    return attr.Get()


#: What each setting must be: "number", "integer", "pair" (two numbers), "flag" or "name".
_KINDS = {
    "color": "name",
    "median": "integer",
    "blur_sigma": "number",
    "levels": "pair",
    "gamma": "number",
    "edges": "name",
    "canny_thresholds": "pair",
    "intensity": "number",
    "hue": "number",
    "gravity": "number",
    "gravity_direction": "pair",
    "length": "number",
    "length_mode": "name",
    "angle": "number",
    "snap_iterations": "integer",
    "rigid": "flag",
    "propagation": "name",
    "side": "number",
    "side_width": "number",
    "side_sigma": "number",
    "inside_side": "name",
    "lost_threshold": "number",
}


def _typed(prim: Usd.Prim, key: str, name: str):
    """The value of setting ``name`` as its kind, or StageError naming prim.attribute."""
    v = _get(prim, name)
    kind = _KINDS[key]
    where = f"{prim.GetPath()}.{name}"
    if kind == "pair":
        return tuple(float(x) for x in V.as_floats(prim.GetAttribute(name), v, (2,)))
    if kind == "name":
        if not isinstance(v, str):
            raise StageError(f"{where}: expected a name, found {v!r}")
        return str(v)
    if kind == "flag":
        if not isinstance(v, (bool, int)) or isinstance(v, float):
            raise StageError(f"{where}: expected true or false, found {v!r}")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise StageError(
            f"{where}: expected {'an integer' if kind == 'integer' else 'a number'}, found {v!r}"
        )
    return v


def prep_settings(plate_prim: Usd.Prim) -> PrepSettings:
    """The :class:`~fauna_usd.prep.PrepSettings` of a FaunaImagePlane prim."""
    values = {key: _typed(plate_prim, key, name) for key, name in _PREP.items()}
    try:
        return PrepSettings(**values)
    except InputError as exc:
        raise InputError(f"{plate_prim.GetPath()}: {exc}") from None


def snake_params(prim: Usd.Prim) -> SnakeParams:
    """The :class:`~fauna_usd.contours.SnakeParams` of a FaunaSnake prim."""
    values = {key: _typed(prim, key, name) for key, name in _PARAMS.items()}
    try:
        return SnakeParams(**values)
    except InputError as exc:
        raise InputError(f"{prim.GetPath()}: {exc}") from None


def _frame_of(prim, t) -> int:
    f = int(round(t))
    if abs(f - t) > 1e-6:
        raise StageError(f"{prim.GetPath()}: sample at time code {t}, expected whole frames")
    return f


def user_points(prim: Usd.Prim) -> dict[int, np.ndarray]:
    """``{frame: (K, 2) pixels}`` of the user-placed points, merged across layers."""
    out = {}
    for t, v in sparse_samples(prim.GetAttribute("fauna:userPoints")).items():
        out[_frame_of(prim, t)] = np.asarray(v, dtype=float).reshape(-1, 2)
    return out


def tracked_points(prim: Usd.Prim) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """``{frame: ((K, 2) pixels, (K,) visible)}`` written by the tracker."""
    pts = prim.GetAttribute("fauna:points")
    vis = prim.GetAttribute("fauna:visible")
    out = {}
    if not pts:
        return out
    for t in pts.GetTimeSamples():
        p = np.asarray(pts.Get(t), dtype=float).reshape(-1, 2)
        v = np.asarray(vis.Get(t), dtype=bool) if vis else np.ones(len(p), bool)
        if v.shape != (len(p),):
            v = np.ones(len(p), bool)
        out[_frame_of(prim, t)] = (p, v)
    return out


def reference_frames(prim: Usd.Prim) -> list[int]:
    """``fauna:referenceFrames`` as sorted ints (may be empty)."""
    v = prim.GetAttribute("fauna:referenceFrames").Get()
    return sorted(int(f) for f in (v or []))


def enabled_samples(prim: Usd.Prim) -> dict:
    """Sparse ``fauna:enabled`` samples merged across layers (held)."""
    return sparse_samples(prim.GetAttribute("fauna:enabled"))


def enabled_default(prim: Usd.Prim) -> bool:
    """``fauna:enabled`` outside its time samples: its default value (true)."""
    v = prim.GetAttribute("fauna:enabled").Get(Usd.TimeCode.Default())
    return True if v is None else bool(v)


def is_enabled(samples: dict, frame: int, default: bool) -> bool:
    """Whether a snake acts at ``frame`` given its merged enable samples."""
    return bool(held_value(samples, frame, default))


@dataclass
class SnakeInput:
    """Everything the tracker reads of one FaunaSnake, read once per track.

    Attributes
    ----------
    name : str
    path : Sdf.Path
    params : SnakeParams
    user : dict int -> ndarray (K, 2)
        User points per frame, pixels, merged across layers.
    count : int
        Points per frame (K >= 2).
    reference_frames : list of int
        ``fauna:referenceFrames`` entries that have user points, sorted;
        never empty (the first user frame when none is usable).
    translate, in_plane, out_of_plane : bool
        What the snake's points may do to the model (section 3.5).
    segment : str
        ``fauna:segment`` ("" nearest, "world", or a segment name).
    """

    name: str
    path: Sdf.Path
    params: SnakeParams
    user: dict
    count: int
    reference_frames: list
    translate: bool = True
    in_plane: bool = True
    out_of_plane: bool = False
    segment: str = ""
    enabled_samples: dict = field(default_factory=dict)
    enabled_default: bool = True

    def enabled_at(self, frame: int) -> bool:
        """``fauna:enabled`` at ``frame`` (sparse, held, merged across layers)."""
        return is_enabled(self.enabled_samples, frame, self.enabled_default)

    def reference_frame(self, frame: int, *, later: bool = False) -> int:
        """The reference frame for ``frame``: the latest at or before it, else the first.

        Always a frame with user points (entries of fauna:referenceFrames
        without user points are ignored), so the shape is the user's. With
        ``later`` (a backward pass), the earliest at or after it, else the last.
        """
        if later:
            after = [r for r in self.reference_frames if r >= frame]
            return after[0] if after else self.reference_frames[-1]
        before = [r for r in self.reference_frames if r <= frame]
        return before[-1] if before else self.reference_frames[0]


def read_snake(prim: Usd.Prim) -> SnakeInput:
    """Read one FaunaSnake prim for the tracker.

    Raises
    ------
    fauna_usd.errors.StageError
        No user points at all, or user frames whose point counts differ from
        each other or from curveVertexCounts.
    """
    user = user_points(prim)
    if not user:
        raise StageError(
            f"{prim.GetPath()}.fauna:userPoints: the snake has no user points; "
            "add them with fauna-usd snake add"
        )
    counts = {len(p) for p in user.values()}
    k = point_count(prim)
    if len(counts) != 1 or (k is not None and counts != {k}) or min(counts) < 2:
        raise StageError(
            f"{prim.GetPath()}.fauna:userPoints: point counts {sorted(counts)} per "
            f"frame, expected one count >= 2 (curveVertexCounts {k})"
        )
    refs = [r for r in reference_frames(prim) if r in user] or [min(user)]
    return SnakeInput(
        name=prim.GetName(),
        path=prim.GetPath(),
        params=snake_params(prim),
        user=user,
        count=counts.pop(),
        reference_frames=refs,
        translate=bool(_get(prim, "fauna:translate")),
        in_plane=bool(_get(prim, "fauna:inPlane")),
        out_of_plane=bool(_get(prim, "fauna:outOfPlane")),
        segment=str(_get(prim, "fauna:segment") or ""),
        enabled_samples=enabled_samples(prim),
        enabled_default=enabled_default(prim),
    )


def read_snake_inputs(stage: Usd.Stage) -> list[SnakeInput]:
    """:func:`read_snake` of every FaunaSnake under /Shot/Snakes, by name."""
    return [read_snake(p) for p in snake_prims(stage)]


def snake_prims(stage: Usd.Stage) -> list[Usd.Prim]:
    """Defined FaunaSnake prims under /Shot/Snakes, in name order."""
    parent = stage.GetPrimAtPath(SNAKES_PATH)
    if not parent:
        return []
    return sorted(
        (p for p in parent.GetChildren() if p.IsDefined() and p.GetTypeName() == SNAKE_TYPE),
        key=lambda p: p.GetName(),
    )


def find_snake(stage: Usd.Stage, name: str) -> Usd.Prim:
    """The FaunaSnake named ``name``; InputError listing the known names if none."""
    prims = snake_prims(stage)
    for p in prims:
        if p.GetName() == name:
            return p
    known = ", ".join(p.GetName() for p in prims) or "none"
    raise InputError(f"no snake named {name!r} under {SNAKES_PATH} (snakes: {known})")


def point_count(prim: Usd.Prim) -> int | None:
    """The snake's number of points, from its curveVertexCounts (None if unset)."""
    counts = prim.GetAttribute("curveVertexCounts").Get()
    return int(counts[0]) if counts else None


def _ensure_prim(layer: Sdf.Layer, path: Sdf.Path, specifier, type_name: str = "") -> Sdf.PrimSpec:
    spec = layer.GetPrimAtPath(path)
    if spec is None:
        spec = Sdf.CreatePrimInLayer(layer, path)
        spec.specifier = specifier
        if type_name:
            spec.typeName = type_name
    return spec


def _set_attr(
    spec: Sdf.PrimSpec, name: str, type_name, value=None, *, variability=Sdf.VariabilityVarying
) -> Sdf.AttributeSpec:
    attr = spec.attributes[name] if name in spec.attributes else None
    if attr is None:
        attr = Sdf.AttributeSpec(spec, name, type_name, variability)
    if value is not None:
        attr.default = value
    return attr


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


_PARAM_TYPES = {
    "side": Sdf.ValueTypeNames.Float,
    "side_width": Sdf.ValueTypeNames.Float,
    "side_sigma": Sdf.ValueTypeNames.Float,
    "inside_side": Sdf.ValueTypeNames.Token,
}


def set_snake_params(layer: Sdf.Layer, name: str, **values) -> None:
    """Author side parameters of snake ``name`` in ``layer`` (its spec must exist there).

    Keys: ``side`` (``fauna:weight:side``), ``side_width``, ``side_sigma``,
    ``inside_side`` (:class:`~fauna_usd.contours.SnakeParams` names), all uniform.
    """
    spec = layer.GetPrimAtPath(SNAKES_PATH.AppendChild(name))
    if spec is None:
        raise InputError(f"snake {name} has no spec in {layer.identifier}")
    bad = sorted(set(values) - set(_PARAM_TYPES))
    if bad:
        raise InputError(f"set_snake_params: unknown {bad}, expected some of {sorted(_PARAM_TYPES)}")
    SnakeParams(**values)  # validate
    with Sdf.ChangeBlock():
        for key, v in values.items():
            _set_attr(
                spec,
                _PARAMS[key],
                _PARAM_TYPES[key],
                str(v) if key == "inside_side" else float(v),
                variability=Sdf.VariabilityUniform,
            )


def current_points(prim: Usd.Prim, frame: int) -> np.ndarray | None:
    """The points of a snake at ``frame``: user points there, else tracked, else None."""
    user = user_points(prim)
    if frame in user:
        return user[frame]
    tracked = tracked_points(prim)
    if frame in tracked:
        return tracked[frame][0]
    return None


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


def resolved_points(prim: Usd.Prim) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Every frame with points: user points win, tracked ones elsewhere.

    Returns ``{frame: ((K, 2) pixels, (K,) visible)}``; user frames count as
    visible unless the tracker recorded a visibility there.
    """
    out = dict(tracked_points(prim))
    for f, p in user_points(prim).items():
        vis = out[f][1] if f in out and len(out[f][1]) == len(p) else np.ones(len(p), bool)
        out[f] = (p, vis)
    return dict(sorted(out.items()))


def tracked_confidence(prim: Usd.Prim) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """``{frame: ((K,) confidence 0..1, (K,) lost)}`` written by the tracker
    (``fauna:confidence``, ``fauna:lost``; frames with a confidence only)."""
    conf = prim.GetAttribute("fauna:confidence")
    lost = prim.GetAttribute("fauna:lost")
    out = {}
    if not conf:
        return out
    for t in conf.GetTimeSamples():
        c = np.asarray(conf.Get(t), dtype=float)
        v = np.asarray(lost.Get(t), dtype=bool) if lost and lost.GetTimeSamples() else None
        if v is None or v.shape != c.shape:
            v = np.zeros(len(c), bool)
        out[_frame_of(prim, t)] = (c, v)
    return out


def points_json(stage: Usd.Stage, name: str | None = None) -> dict:
    """``{name: {"<frame>": {"points": [[x, y], ...], "visible": [bool, ...],
    "confidence": [float, ...], "lost": [bool, ...]}}}``.

    Pixels, x right, y down, origin at the top-left corner of the top-left
    pixel; every frame that has points (see :func:`resolved_points`).
    ``confidence`` (0..1) and ``lost`` are the tracker's
    (:func:`tracked_confidence`); user frames have confidence 1 and no lost
    point, and frames tracked without them leave them out.
    """
    prims = [find_snake(stage, name)] if name is not None else snake_prims(stage)
    out = {}
    for prim in prims:
        conf = tracked_confidence(prim)
        user = user_points(prim)
        frames = {}
        for f, (p, vis) in resolved_points(prim).items():
            rec = {"points": [[float(x), float(y)] for x, y in p], "visible": [bool(v) for v in vis]}
            if f in user:
                rec["confidence"] = [1.0] * len(p)
                rec["lost"] = [False] * len(p)
            elif f in conf and len(conf[f][0]) == len(p):
                rec["confidence"] = [round(float(c), 4) for c in conf[f][0]]
                rec["lost"] = [bool(v) for v in conf[f][1]]
            frames[str(f)] = rec
        out[prim.GetName()] = frames
    return out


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
    from ..prep import prepare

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
    prepared = prepare(shot.read_frame(frame), prep_settings(shot.plate_prim))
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
