"""Rules on the snakes and anchors (the tracker's inputs) and the tracked points (its output)."""

from __future__ import annotations

import numpy as np
from pxr import Usd

from ...errors import FaunaError
from ..sparse import sparse_samples
from ._findings import _capped, _error, _finite, _from_error
from ._model import _segment_names


def _snake_rule(stage: Usd.Stage) -> list:
    from ..shot import PLATE_PRIM, SNAKES_PRIM
    from ..snakes import SNAKE_TYPE, read_snake

    scope = stage.GetPrimAtPath(SNAKES_PRIM)
    plate = stage.GetPrimAtPath(PLATE_PRIM)
    if not scope:
        return []
    res = plate.GetAttribute("fauna:resolution").Get() if plate else None
    segments = _segment_names(stage)
    out = []
    for s in scope.GetChildren():
        if not s.IsDefined():
            continue
        site = str(s.GetPath())
        if s.GetTypeName() != SNAKE_TYPE:
            out.append(
                _error(
                    "snake-type",
                    site,
                    f"is a {s.GetTypeName() or 'typeless'} prim, "
                    f"expected a {SNAKE_TYPE} (the tracker would skip it)",
                )
            )
            continue
        settings = _snake_settings(s)
        out.extend(settings)
        user = s.GetAttribute("fauna:userPoints")
        bad_points = bool(settings)
        for t, pts in sparse_samples(user).items():
            a = _finite(pts)
            a = None if a is None or a.size % 2 else a.reshape(-1, 2)
            if a is None:
                problem = f"user points {pts!r} are not (x, y) pixel pairs"
            elif len(a) < 2:
                problem = "fewer than two user points"
            elif not np.all(np.isfinite(a)):
                problem = "user points hold NaN or infinite coordinates"
            elif res is not None and np.any((a < 0) | (a > [res[0], res[1]])):
                i = int(np.nonzero(np.any((a < 0) | (a > [res[0], res[1]]), axis=1))[0][0])
                problem = (
                    f"user point {i} at ({a[i, 0]:g}, {a[i, 1]:g}) is off the "
                    f"{res[0]}x{res[1]} plate (pixels, expected 0 <= x <= {res[0]}, "
                    f"0 <= y <= {res[1]})"
                )
            else:
                continue
            bad_points = True
            out.append(_error("snake", user.GetPath(), problem, t))
        if not bad_points:
            try:
                read_snake(s)  # what the tracker reads: counts, reference frames, flags
            except (FaunaError, TypeError, ValueError) as exc:
                out.append(_from_error("snake", site, exc))
        seg_attr = s.GetAttribute("fauna:segment")
        seg = seg_attr.Get() if seg_attr else None
        if seg and segments is not None and str(seg) != "world" and str(seg) not in segments:
            out.append(
                _error(
                    "snake",
                    seg_attr.GetPath(),
                    f"unknown segment {str(seg)!r}; expected empty (nearest), 'world' or "
                    f"a segment of the model",
                )
            )
    return _capped(out)


def _snake_settings(s: Usd.Prim) -> list:
    from ..snakes import snake_params

    try:
        snake_params(s)
    except (FaunaError, TypeError, ValueError, IndexError) as exc:
        return [_from_error("snake-settings", s.GetPath(), exc)]
    return []


def _anchors_rule(stage: Usd.Stage) -> list:
    from ..anchors import read_anchor_frames
    from ..shot import ANCHORS_PRIM, SNAKES_PRIM

    scope = stage.GetPrimAtPath(ANCHORS_PRIM)
    if not scope:
        return []
    segments = _segment_names(stage)
    snakes = stage.GetPrimAtPath(SNAKES_PRIM)
    # A snake of another type has its own finding (snake-type); its anchors are not unknown.
    snake_names = {p.GetName() for p in snakes.GetChildren() if p.IsDefined()} if snakes else set()
    out = []
    for a in scope.GetChildren():
        if not a.IsDefined():
            continue
        site = str(a.GetPath())
        if a.GetTypeName() != "FaunaAnchors":
            out.append(
                _error(
                    "snake-type", site, f"is a {a.GetTypeName() or 'typeless'} prim, expected a FaunaAnchors"
                )
            )
            continue
        if a.GetName() not in snake_names:
            out.append(
                _error(
                    "anchors",
                    site,
                    f"anchors of an unknown snake {a.GetName()!r}; "
                    f"snakes are {', '.join(sorted(snake_names)) or 'none'}",
                )
            )
            continue
        rel = a.GetRelationship("fauna:snake")
        for target in rel.GetTargets() if rel else []:
            if target != snakes.GetPath().AppendChild(a.GetName()):
                out.append(
                    _error(
                        "anchors",
                        rel.GetPath(),
                        f"targets {target}, expected {snakes.GetPath().AppendChild(a.GetName())}",
                    )
                )
        for t, p in sparse_samples(a.GetAttribute("fauna:positions")).items():
            v = _finite(p)
            if v is None or not np.all(np.isfinite(v)):
                out.append(
                    _error(
                        "anchors",
                        a.GetAttribute("fauna:positions").GetPath(),
                        "anchor positions are not finite (world units)",
                        t,
                    )
                )
        if segments is None:
            continue
        index = {n: i for i, n in enumerate(sorted(segments))}
        try:
            read_anchor_frames(stage, a.GetName(), index)
        except (FaunaError, TypeError, ValueError) as exc:
            out.append(_from_error("anchors", site, exc))
    return _capped(out)


def _tracked_rule(stage: Usd.Stage) -> list:
    from ..shot import SNAKES_PRIM

    scope = stage.GetPrimAtPath(SNAKES_PRIM)
    out = []
    for s in scope.GetChildren() if scope else []:
        if s.GetTypeName() != "FaunaSnake":
            continue
        tracked = s.GetAttribute("fauna:points")
        for t in tracked.GetTimeSamples():
            if not np.all(np.isfinite(np.array(tracked.Get(t), float))):
                out.append(_error("tracked", tracked.GetPath(), "tracked points hold NaN", t))
                break
    return out
