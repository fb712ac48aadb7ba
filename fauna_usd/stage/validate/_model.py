"""Rules on the model: segments, rotations (quaternions), keys, radii and joint limits."""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom

from ..sparse import sparse_samples
from ._findings import _error, _finite, _fmt

#: Largest deviation of a quaternion's norm from 1 (float32 storage rounds far less).
UNIT_TOLERANCE = 1e-3


def _quat(q) -> np.ndarray | None:
    try:
        im = q.GetImaginary()
        return np.array([im[0], im[1], im[2], q.GetReal()], float)
    except AttributeError:
        return None


def _quat_problem(q) -> str | None:
    a = _quat(q)
    if a is None:
        return f"{q!r} is not a quaternion"
    if not np.all(np.isfinite(a)):
        return f"quaternion {_fmt(a)} (x, y, z, w) is not finite"
    n = float(np.linalg.norm(a))
    if abs(n - 1.0) > UNIT_TOLERANCE:
        return f"quaternion {_fmt(a)} (x, y, z, w) has norm {n:.6g}, expected 1 (within {UNIT_TOLERANCE:g})"
    return None


def _model_rule(stage: Usd.Stage) -> list:
    from ..model_io import segment_prims

    models = [p for p in stage.Traverse() if p.GetTypeName() == "FaunaModel"]
    if not models:
        return [_error("model", "/", "no FaunaModel prim")]
    out = []
    if len(models) > 1:
        out.append(
            _error(
                "model",
                "/",
                f"{len(models)} FaunaModel prims, expected one: "
                + ", ".join(str(m.GetPath()) for m in models),
            )
        )
    for m in models:
        segs = segment_prims(m)
        site = str(m.GetPath())
        if not segs:
            out.append(_error("model", site, "FaunaModel has no FaunaSegment"))
            continue
        roots = [s for s in segs if s.GetParent() == m]
        if len(roots) != 1:
            out.append(_error("model", site, f"expected one root segment, found {len(roots)}"))
        names = [s.GetName() for s in segs]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            out.append(_error("model", site, f"segment names are not unique: {dup}"))
        for s in segs:
            out.extend(_segment_findings(s, is_root=s in roots))
    return out


def _segment_findings(s: Usd.Prim, *, is_root: bool) -> list:
    sp = str(s.GetPath())
    out = []
    axis = _finite(s.GetAttribute("fauna:axis").Get())
    if (
        axis is None
        or axis.shape != (3,)
        or not np.all(np.isfinite(axis))
        or abs(np.linalg.norm(axis) - 1.0) > 1e-3
    ):
        out.append(
            _error(
                "model",
                f"{sp}.fauna:axis",
                f"{None if axis is None else _fmt(axis)} is not a finite unit vector",
            )
        )
    off = _finite(s.GetAttribute("fauna:restOffset").Get())
    if off is None or not np.all(np.isfinite(off)):
        out.append(_error("model", f"{sp}.fauna:restOffset", f"{off} is not finite"))
    length = _finite(s.GetAttribute("fauna:length").Get())
    if length is None or not np.isfinite(length) or length < 0:
        out.append(
            _error(
                "model",
                f"{sp}.fauna:length",
                f"is {s.GetAttribute('fauna:length').Get()}, expected a finite length >= 0 (world units)",
            )
        )
    x = UsdGeom.Xformable(s)
    order = x.GetXformOpOrderAttr().Get()
    if list(order or []) != ["xformOp:translate", "xformOp:orient"]:
        out.append(
            _error(
                "model",
                f"{sp}.xformOpOrder",
                f"is {list(order or [])}, expected [xformOp:translate, xformOp:orient]",
            )
        )
    if not is_root and s.GetAttribute("xformOp:translate").GetNumTimeSamples() > 0:
        out.append(
            _error(
                "model", f"{sp}.xformOp:translate", "only the root segment may translate (it is time-sampled)"
            )
        )
    orient = s.GetAttribute("xformOp:orient")
    if orient:
        problem = (
            _quat_problem(orient.Get(Usd.TimeCode.Default()))
            if orient.Get(Usd.TimeCode.Default()) is not None
            else None
        )
        if problem:
            out.append(_error("rotation", orient.GetPath(), f"rest value: {problem}"))
    keys = sparse_samples(s.GetAttribute("fauna:keyRotation"))
    for t, q in keys.items():
        problem = _quat_problem(q)
        if problem:
            out.append(_error("rotation", s.GetAttribute("fauna:keyRotation").GetPath(), f"key {problem}", t))
    for t, v in sparse_samples(s.GetAttribute("fauna:keyTranslation")).items():
        a = _finite(v)
        if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
            out.append(
                _error(
                    "key",
                    s.GetAttribute("fauna:keyTranslation").GetPath(),
                    f"key translation {v} is not three finite numbers",
                    t,
                )
            )
    if bool(s.GetAttribute("fauna:limits:enabled").Get()):
        lo = _finite(s.GetAttribute("fauna:limits:min").Get())
        hi = _finite(s.GetAttribute("fauna:limits:max").Get())
        if lo is None or hi is None or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            out.append(
                _error(
                    "limits",
                    f"{sp}.fauna:limits:min",
                    f"joint limits {_fmt(lo) if lo is not None else None} .. "
                    f"{_fmt(hi) if hi is not None else None} are not finite (degrees)",
                )
            )
        elif np.any(lo > hi):
            axes = ", ".join("XYZ"[k] for k in np.nonzero(lo > hi)[0])
            out.append(
                _error(
                    "limits",
                    f"{sp}.fauna:limits:min",
                    f"fauna:limits:min {_fmt(lo)} exceeds fauna:limits:max {_fmt(hi)} "
                    f"about {axes} (degrees; expected min <= max)",
                )
            )
    for e in s.GetChildren():
        if e.GetTypeName() == "FaunaEllipsoid":
            out.extend(_ellipsoid_findings(e))
    return out


def _ellipsoid_findings(e: Usd.Prim) -> list:
    ep = str(e.GetPath())
    out = []
    r = _finite(e.GetAttribute("fauna:radii").Get())
    if r is None or r.shape != (3,) or not np.all(np.isfinite(r)) or np.any(r <= 0):
        out.append(
            _error(
                "radii",
                f"{ep}.fauna:radii",
                f"{None if r is None else _fmt(r)} are not finite radii > 0 (world units)",
            )
        )
    else:
        sc = e.GetAttribute("xformOp:scale").Get()
        if sc is None or np.max(np.abs(np.array(sc) - r)) > 1e-5:
            out.append(
                _error(
                    "radii",
                    f"{ep}.xformOp:scale",
                    "does not match fauna:radii (viewers would show another shape than the tracker uses)",
                )
            )
    q = e.GetAttribute("fauna:orientation").Get()
    problem = _quat_problem(q) if q is not None else None
    if problem:
        out.append(_error("rotation", f"{ep}.fauna:orientation", problem))
    return out


def _segment_names(stage: Usd.Stage) -> set | None:
    from ..model_io import segment_prims

    models = [p for p in stage.Traverse() if p.GetTypeName() == "FaunaModel"]
    if len(models) != 1:
        return None
    return {s.GetName() for s in segment_prims(models[0])}
