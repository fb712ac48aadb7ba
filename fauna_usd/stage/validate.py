"""Validation of shot stages: OpenUSD's validators plus fauna_usd's own rules.

Rules collect :class:`Finding` records instead of stopping at the first
problem, like ``pxr.UsdValidation``; ``fauna-usd validate`` prints them and
exits 1 when any has severity ``error``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, UsdValidation

from .sparse import sparse_samples


@dataclass(frozen=True)
class Finding:
    """One validation result: ``severity`` is "error" or "warning"."""

    severity: str
    rule: str
    site: str
    message: str

    def __str__(self) -> str:
        return f"{self.severity}: [{self.rule}] {self.site}: {self.message}"


def usd_findings(stage: Usd.Stage) -> list:
    """Findings of every validator registered with ``pxr.UsdValidation``."""
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    out = []
    for err in ctx.Validate(stage):
        if err.HasNoError():
            continue
        t = err.GetType()
        sev = "error" if t == UsdValidation.ValidationErrorType.Error else "warning"
        sites = []
        for s in err.GetSites():
            try:
                sites.append(str(s.GetPrim().GetPath()) if s.IsPrim() else str(s.GetProperty().GetPath()))
            except Exception:  # noqa: BLE001 - a site without prim/property
                sites.append("/")
        out.append(Finding(sev, f"usd:{err.GetName()}", ",".join(sites) or "/", err.GetMessage()))
    return out


def _metadata_rule(stage: Usd.Stage) -> list:
    out = []
    site = stage.GetRootLayer().identifier
    if UsdGeom.GetStageUpAxis(stage) != UsdGeom.Tokens.y or not stage.HasAuthoredMetadata("upAxis"):
        out.append(Finding("error", "metadata", site, "upAxis must be authored as \"Y\""))
    if not stage.HasAuthoredMetadata("metersPerUnit"):
        out.append(Finding("error", "metadata", site, "metersPerUnit is not authored"))
    for key in ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode"):
        if not stage.HasAuthoredMetadata(key):
            out.append(Finding("error", "metadata", site, f"{key} is not authored"))
    if stage.GetTimeCodesPerSecond() != stage.GetFramesPerSecond():
        out.append(Finding("error", "metadata", site,
                           f"timeCodesPerSecond {stage.GetTimeCodesPerSecond()} differs from "
                           f"framesPerSecond {stage.GetFramesPerSecond()}"))
    if not stage.GetDefaultPrim():
        out.append(Finding("error", "metadata", site, "defaultPrim is not set"))
    return out


def _plate_rule(stage: Usd.Stage) -> list:
    from .shot import PLATE_PRIM

    prim = stage.GetPrimAtPath(PLATE_PRIM)
    if not prim or prim.GetTypeName() != "FaunaImagePlane":
        return [Finding("error", "plate", PLATE_PRIM, "no FaunaImagePlane prim")]
    out = []
    w, h = prim.GetAttribute("fauna:resolution").Get()
    if w <= 0 or h <= 0:
        out.append(Finding("error", "plate", PLATE_PRIM, f"fauna:resolution is {w}x{h}"))
    upp = prim.GetAttribute("fauna:unitsPerPixel").Get()
    if not upp or upp <= 0:
        out.append(Finding("error", "plate", PLATE_PRIM, f"fauna:unitsPerPixel is {upp}"))
    fps = prim.GetAttribute("fauna:framesPerSecond").Get()
    if fps != stage.GetTimeCodesPerSecond():
        out.append(Finding("error", "plate", PLATE_PRIM,
                           f"fauna:framesPerSecond {fps} differs from the stage's "
                           f"timeCodesPerSecond {stage.GetTimeCodesPerSecond()}"))
    attr = prim.GetAttribute("fauna:frame")
    times = attr.GetTimeSamples()
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    want = list(range(start, end + 1))
    if [int(t) for t in times] != want:
        out.append(Finding("error", "plate", attr.GetPath().pathString,
                           f"time samples {times[:3]}... do not cover every frame {start}..{end}"))
    missing = [int(t) for t in times if not Path(attr.Get(t).resolvedPath or "").is_file()]
    if missing:
        out.append(Finding("error", "plate", attr.GetPath().pathString,
                           f"{len(missing)} frame files do not exist (first at frame {missing[0]}: "
                           f"{attr.Get(missing[0]).path})"))
    return out


def _model_rule(stage: Usd.Stage) -> list:
    from .model_io import segment_prims

    models = [p for p in stage.Traverse() if p.GetTypeName() == "FaunaModel"]
    if not models:
        return [Finding("error", "model", "/", "no FaunaModel prim")]
    out = []
    for m in models:
        segs = segment_prims(m)
        site = str(m.GetPath())
        if not segs:
            out.append(Finding("error", "model", site, "FaunaModel has no FaunaSegment"))
            continue
        roots = [s for s in segs if s.GetParent() == m]
        if len(roots) != 1:
            out.append(Finding("error", "model", site, f"expected one root segment, found {len(roots)}"))
        names = [s.GetName() for s in segs]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            out.append(Finding("error", "model", site, f"segment names are not unique: {dup}"))
        for s in segs:
            sp = str(s.GetPath())
            axis = np.array(s.GetAttribute("fauna:axis").Get(), float)
            if abs(np.linalg.norm(axis) - 1.0) > 1e-3:
                out.append(Finding("error", "model", sp, f"fauna:axis {tuple(axis)} is not a unit vector"))
            if (s.GetAttribute("fauna:length").Get() or 0.0) < 0:
                out.append(Finding("error", "model", sp, "fauna:length is negative"))
            order = UsdGeom.Xformable(s).GetXformOpOrderAttr().Get()
            if list(order or []) != ["xformOp:translate", "xformOp:orient"]:
                out.append(Finding("error", "model", sp,
                                   f"xformOpOrder is {list(order or [])}, expected "
                                   "[xformOp:translate, xformOp:orient]"))
            if s not in roots:
                t = s.GetAttribute("xformOp:translate")
                if t.GetNumTimeSamples() > 0:
                    out.append(Finding("error", "model", sp, "only the root segment may translate "
                                       "(xformOp:translate is time-sampled)"))
            for e in s.GetChildren():
                if e.GetTypeName() != "FaunaEllipsoid":
                    continue
                r = np.array(e.GetAttribute("fauna:radii").Get(), float)
                if np.any(r <= 0):
                    out.append(Finding("error", "model", str(e.GetPath()), f"fauna:radii {tuple(r)} not positive"))
                sc = e.GetAttribute("xformOp:scale").Get()
                if sc is None or np.max(np.abs(np.array(sc) - r)) > 1e-5:
                    out.append(Finding("error", "model", str(e.GetPath()),
                                       "xformOp:scale does not match fauna:radii (viewers would show "
                                       "another shape than the tracker uses)"))
    return out


def _snake_rule(stage: Usd.Stage) -> list:
    from .shot import PLATE_PRIM, SNAKES_PRIM

    scope = stage.GetPrimAtPath(SNAKES_PRIM)
    plate = stage.GetPrimAtPath(PLATE_PRIM)
    if not scope or not plate:
        return []
    w, h = plate.GetAttribute("fauna:resolution").Get()
    out = []
    for s in scope.GetChildren():
        if s.GetTypeName() != "FaunaSnake":
            continue
        site = str(s.GetPath())
        for t, pts in sparse_samples(s.GetAttribute("fauna:userPoints")).items():
            a = np.array(pts, float).reshape(-1, 2)
            if len(a) < 2:
                out.append(Finding("error", "snake", site, f"frame {t:g}: fewer than two points"))
            elif not np.all(np.isfinite(a)):
                out.append(Finding("error", "snake", site, f"frame {t:g}: non-finite points"))
            elif np.any((a < 0) | (a > [w, h])):
                out.append(Finding("error", "snake", site, f"frame {t:g}: points outside the "
                                   f"{w}x{h} image"))
        tracked = s.GetAttribute("fauna:points")
        for t in tracked.GetTimeSamples():
            if not np.all(np.isfinite(np.array(tracked.Get(t), float))):
                out.append(Finding("error", "snake", site, f"frame {t:g}: tracked points hold NaN"))
                break
    return out


RULES = (_metadata_rule, _plate_rule, _model_rule, _snake_rule)


def validate_stage(stage: Usd.Stage) -> list:
    """All findings for ``stage``: OpenUSD's validators, then fauna_usd's rules."""
    out = usd_findings(stage)
    for rule in RULES:
        out.extend(rule(stage))
    return out
