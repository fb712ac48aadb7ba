"""Validation of shot stages: OpenUSD's validators plus fauna_usd's own rules.

Rules collect :class:`Finding` records instead of stopping at the first
problem, like ``pxr.UsdValidation``; ``fauna-usd validate`` prints them and
exits 1 when any has severity ``error``.

``validate`` is the gate of ``track``: :func:`check_for_track` runs the same
rules on the tracker's inputs (everything but OpenUSD's validators and the
checks of the tracker's own output), and :func:`require_ready_for_track`
turns its errors into one line. Each finding names the prim or attribute
(``site``) and, for time-sampled values, the frame. Rule names (the finding
classes) are listed in :data:`RULE_DOCS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdValidation

from ..errors import FaunaError, StageError
from .sparse import sparse_samples

#: Largest deviation of a quaternion's norm from 1 (float32 storage rounds far less).
UNIT_TOLERANCE = 1e-3
#: At most this many findings of one rule per prim attribute; then one summary finding.
MAX_PER_SITE = 5

#: Upper bounds the gate adds to :class:`fauna_usd.prep.PrepSettings` (which checks the
#: lower ones), by ``fauna:prep:*`` attribute: beyond them a typo would make every frame's
#: preparation crawl (a median aperture of 10001 px) or wash the image out.
PREP_MAX = {
    "fauna:prep:median": 255,
    "fauna:prep:blurSigma": 100.0,
    "fauna:prep:gamma": 100.0,
    "fauna:prep:cannyThresholds": 1000.0,
}

#: The finding classes (rule names) of fauna_usd and what each checks.
RULE_DOCS = {
    "metadata": "upAxis Y, metersPerUnit, timeCodesPerSecond = framesPerSecond, start/end "
    "time codes and defaultPrim authored",
    "plate": "/Shot/Plate is a FaunaImagePlane: resolution > 0, unitsPerPixel finite > 0, "
    "framesPerSecond = the stage's, depth finite, one fauna:frame sample per frame",
    "prep": "fauna:prep:* settings of the plate in range (fauna_usd.prep.PrepSettings, and "
    "the upper bounds PREP_MAX)",
    "frames": "every frame file exists, is not empty, opens, is fauna:resolution in size and is "
    "not truncated (PNG ends with IEND, JPEG with EOI, other formats decode)",
    "model": "one FaunaModel with one root FaunaSegment, unique names, unit finite axes, finite "
    "rest offsets, finite lengths >= 0, [translate, orient] ops, only the root translates",
    "rotation": "finite unit quaternions: segment xformOp:orient, ellipsoid fauna:orientation, "
    "every fauna:keyRotation sample (a zero quaternion is no rotation)",
    "key": "fauna:keyTranslation samples finite",
    "radii": "ellipsoid fauna:radii finite and > 0, xformOp:scale equal to them",
    "limits": "enabled joint limits finite and ordered (fauna:limits:min <= fauna:limits:max)",
    "snake-type": "every prim defined under /Shot/Snakes is a FaunaSnake (the tracker skips "
    "others) and under /Shot/Anchors a FaunaAnchors",
    "snake-settings": "fauna:weight:* 0..MAX_WEIGHT, fauna:snapIterations 0..MAX_SNAP_ITERATIONS, "
    "gravity direction, lengthMode, propagation (fauna_usd.contours.params.RANGES)",
    "snake": "user points: finite, two or more, one count per snake, on the plate; fauna:segment "
    "empty, 'world' or a segment of the model",
    "anchors": "anchors of a known snake, naming known segments, finite positions, as many as the segments",
    "tracked": "tracked points in solve.usda finite (output of track; not part of the gate)",
}


@dataclass(frozen=True)
class Finding:
    """One validation result: ``severity`` is "error" or "warning".

    ``site`` is the prim or attribute path (or a layer for stage metadata);
    ``frame`` the time code of a time-sampled value, None otherwise.
    """

    severity: str
    rule: str
    site: str
    message: str
    frame: int | None = None

    def describe(self) -> str:
        """``[rule] site frame F: message``, without the severity."""
        at = "" if self.frame is None else f" frame {self.frame:g}"
        return f"[{self.rule}] {self.site}{at}: {self.message}"

    def __str__(self) -> str:
        return f"{self.severity}: {self.describe()}"


def _error(rule: str, site, message: str, frame=None) -> Finding:
    return Finding("error", rule, str(site), message, None if frame is None else int(frame))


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
        out.append(Finding("error", "metadata", site, 'upAxis must be authored as "Y"'))
    if not stage.HasAuthoredMetadata("metersPerUnit"):
        out.append(Finding("error", "metadata", site, "metersPerUnit is not authored"))
    for key in ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode"):
        if not stage.HasAuthoredMetadata(key):
            out.append(Finding("error", "metadata", site, f"{key} is not authored"))
    if stage.GetTimeCodesPerSecond() != stage.GetFramesPerSecond():
        out.append(
            Finding(
                "error",
                "metadata",
                site,
                f"timeCodesPerSecond {stage.GetTimeCodesPerSecond()} differs from "
                f"framesPerSecond {stage.GetFramesPerSecond()}",
            )
        )
    if not stage.GetDefaultPrim():
        out.append(Finding("error", "metadata", site, "defaultPrim is not set"))
    return out


def _finite(v) -> np.ndarray | None:
    """``v`` as a float array, or None when it is missing or not numeric."""
    if v is None:
        return None
    try:
        return np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return None


def _fmt(a) -> str:
    """``(0.1, 0, nan)``: an array as a short tuple of plain numbers."""
    a = np.ravel(a)
    if a.size == 1:
        return f"{float(a[0]):.6g}"
    return "(" + ", ".join(f"{float(x):.6g}" for x in a) + ")"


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


def _from_error(rule: str, prim_path, exc: Exception) -> Finding:
    """A finding from an error a reader raised: its attribute and frame taken from the message."""
    import re

    site, msg = str(prim_path), str(exc)
    if msg.startswith(site):
        msg = msg[len(site) :].lstrip(".: ")
    m = re.match(r"(fauna(?::\w+)+):\s+", msg)
    if m:
        site, msg = f"{site}.{m.group(1)}", msg[m.end() :]
    f = re.search(r"\bframe (-?\d+)\b", msg)
    return _error(rule, site, msg or str(exc), int(f.group(1)) if f else None)


def _capped(findings: list) -> list:
    """At most :data:`MAX_PER_SITE` findings per (rule, site), then one that counts the rest."""
    out, seen = [], {}
    for f in findings:
        k = (f.rule, f.site)
        seen[k] = seen.get(k, 0) + 1
        if seen[k] <= MAX_PER_SITE:
            out.append(f)
    for (rule, site), n in seen.items():
        if n > MAX_PER_SITE:
            out.append(_error(rule, site, f"{n - MAX_PER_SITE} more findings like those above"))
    return out


def _plate_rule(stage: Usd.Stage) -> list:
    from .shot import PLATE_PRIM

    prim = stage.GetPrimAtPath(PLATE_PRIM)
    if not prim or prim.GetTypeName() != "FaunaImagePlane":
        what = f"a {prim.GetTypeName() or 'typeless'} prim" if prim else "no prim"
        return [_error("plate", PLATE_PRIM, f"{what}, expected a FaunaImagePlane")]
    out = []
    res = prim.GetAttribute("fauna:resolution").Get()
    if res is None or res[0] <= 0 or res[1] <= 0:
        out.append(
            _error(
                "plate",
                f"{PLATE_PRIM}.fauna:resolution",
                f"is {None if res is None else tuple(res)}, expected width, height > 0",
            )
        )
    upp = _finite(prim.GetAttribute("fauna:unitsPerPixel").Get())
    if upp is None or not np.isfinite(upp) or upp <= 0:
        out.append(
            _error(
                "plate",
                f"{PLATE_PRIM}.fauna:unitsPerPixel",
                f"is {prim.GetAttribute('fauna:unitsPerPixel').Get()}, expected a finite number > 0",
            )
        )
    depth = _finite(prim.GetAttribute("fauna:depth").Get())
    if depth is None or not np.isfinite(depth):
        out.append(_error("plate", f"{PLATE_PRIM}.fauna:depth", "is not a finite number"))
    fps = prim.GetAttribute("fauna:framesPerSecond").Get()
    if fps != stage.GetTimeCodesPerSecond():
        out.append(
            _error(
                "plate",
                f"{PLATE_PRIM}.fauna:framesPerSecond",
                f"{fps} differs from the stage's timeCodesPerSecond {stage.GetTimeCodesPerSecond()}",
            )
        )
    attr = prim.GetAttribute("fauna:frame")
    times = attr.GetTimeSamples()
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    if [int(t) for t in times] != list(range(start, end + 1)) or any(t != int(t) for t in times):
        out.append(
            _error(
                "plate",
                attr.GetPath(),
                f"time samples {list(times[:3])}... do not cover every frame {start}..{end}, one sample each",
            )
        )
    wrong = [t for t in times if attr.Get(t) is not None and not isinstance(attr.Get(t), Sdf.AssetPath)]
    if wrong:
        return out + [
            Finding(
                "error",
                "frames",
                f"{prim.GetPath()}.fauna:frame",
                f"expected an asset path, found {attr.Get(wrong[0])!r}",
                int(wrong[0]),
            )
        ]
    missing = [
        t for t in times if attr.Get(t) is not None and not Path(attr.Get(t).resolvedPath or "").is_file()
    ]
    if missing:
        out.append(
            _error(
                "frames",
                attr.GetPath(),
                f"{len(missing)} frame files do not exist (first at frame "
                f"{int(missing[0])}: {attr.Get(missing[0]).path})",
                missing[0],
            )
        )
    return out


def _prep_rule(stage: Usd.Stage) -> list:
    from .shot import PLATE_PRIM
    from .snakes import prep_settings

    prim = stage.GetPrimAtPath(PLATE_PRIM)
    if not prim or prim.GetTypeName() != "FaunaImagePlane":
        return []
    try:
        prep_settings(prim)
    except (FaunaError, TypeError, ValueError) as exc:
        return [_from_error("prep", PLATE_PRIM, exc)]
    out = []
    for name, hi in PREP_MAX.items():
        v = _finite(prim.GetAttribute(name).Get())
        if v is not None and np.any(v > hi):
            out.append(_error("prep", f"{PLATE_PRIM}.{name}", f"got {_fmt(v)}, expected at most {hi:g}"))
    return out


def frame_problem(path: Path, width: int, height: int) -> str | None:
    """What is wrong with the frame file ``path`` for a ``width`` x ``height`` plate, or None.

    Cheap for PNG and JPEG (the header and the file's last bytes); other
    formats are decoded in full.
    """
    import OpenImageIO as oiio

    from ..images import read_image

    if not path.is_file():
        return f"{path}: the frame file does not exist"
    size = path.stat().st_size
    if size == 0:
        return f"{path}: the frame file is empty (0 bytes)"
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        return f"{path}: not a readable image ({' '.join(oiio.geterror().split()) or 'unknown format'})"
    spec = inp.spec()
    inp.close()
    if (spec.width, spec.height) != (width, height):
        return (
            f"{path}: the frame is {spec.width}x{spec.height}, expected {width}x{height} "
            "(the plate's fauna:resolution)"
        )
    suffix = path.suffix.lower()
    if suffix in (".png", ".jpg", ".jpeg"):
        with open(path, "rb") as fh:
            fh.seek(max(0, size - 32))
            tail = fh.read()
        if suffix == ".png" and not tail.endswith(b"IEND\xaeB`\x82"):
            return f"{path}: truncated ({size} bytes, no PNG IEND chunk at the end)"
        if suffix != ".png" and b"\xff\xd9" not in tail:
            return f"{path}: truncated ({size} bytes, no JPEG end-of-image marker)"
        return None
    try:
        read_image(path)
    except FaunaError as exc:
        return str(exc)
    return None


def _frames_rule(stage: Usd.Stage) -> list:
    from .shot import PLATE_PRIM

    prim = stage.GetPrimAtPath(PLATE_PRIM)
    if not prim or prim.GetTypeName() != "FaunaImagePlane":
        return []
    res = prim.GetAttribute("fauna:resolution").Get()
    if res is None:
        return []
    attr = prim.GetAttribute("fauna:frame")
    out = []
    for t in attr.GetTimeSamples():
        asset = attr.Get(t)
        if asset is None or not asset.path:
            out.append(_error("frames", attr.GetPath(), "no frame file", t))
            continue
        if not asset.resolvedPath or not Path(asset.resolvedPath).is_file():
            continue  # reported once by the plate rule, with their count
        problem = frame_problem(Path(asset.resolvedPath), int(res[0]), int(res[1]))
        if problem:
            out.append(_error("frames", attr.GetPath(), problem, t))
    return _capped(out)


def _model_rule(stage: Usd.Stage) -> list:
    from .model_io import segment_prims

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
    from .model_io import segment_prims

    models = [p for p in stage.Traverse() if p.GetTypeName() == "FaunaModel"]
    if len(models) != 1:
        return None
    return {s.GetName() for s in segment_prims(models[0])}


def _snake_rule(stage: Usd.Stage) -> list:
    from .shot import PLATE_PRIM, SNAKES_PRIM
    from .snakes import SNAKE_TYPE, read_snake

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
    from .snakes import snake_params

    try:
        snake_params(s)
    except (FaunaError, TypeError, ValueError, IndexError) as exc:
        return [_from_error("snake-settings", s.GetPath(), exc)]
    return []


def _anchors_rule(stage: Usd.Stage) -> list:
    from .anchors import read_anchor_frames
    from .shot import ANCHORS_PRIM, SNAKES_PRIM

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
    from .shot import SNAKES_PRIM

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


#: The rules on the tracker's inputs: the gate of ``track``.
TRACK_RULES = (_metadata_rule, _plate_rule, _prep_rule, _frames_rule, _model_rule, _snake_rule, _anchors_rule)
#: Every fauna_usd rule ``validate`` runs (the inputs, then the tracker's output).
RULES = TRACK_RULES + (_tracked_rule,)


def _run_rule(rule, stage: Usd.Stage) -> list:
    """The findings of one rule; a value of the wrong type that stops a rule is a finding too.

    Hostile layers can hold a string where a rule expects an array or an asset path: rather
    than a traceback, the rule's check ends with one error finding that says what was found.
    """
    try:
        return list(rule(stage))
    except (StageError, TypeError, ValueError, AttributeError, IndexError) as exc:
        name = rule.__name__.strip("_").removesuffix("_rule").replace("_", "-")
        return [
            Finding(
                "error",
                name,
                stage.GetRootLayer().identifier,
                f"a value of an unexpected type stopped this check ({exc}); "
                f"look at the values this rule reads in the shot's layers",
            )
        ]


def check_for_track(stage: Usd.Stage) -> list:
    """Findings of the rules ``track`` relies on (:data:`TRACK_RULES`), without OpenUSD's validators."""
    out = []
    for rule in TRACK_RULES:
        out.extend(_run_rule(rule, stage))
    return out


def require_ready_for_track(stage: Usd.Stage, shot_name: str = "") -> None:
    """Raise :class:`~fauna_usd.errors.StageError` (one line) when :func:`check_for_track` finds errors.

    Call at the start of a track, before anything is written; warnings do not stop it.
    """
    errors = [f for f in check_for_track(stage) if f.severity == "error"]
    if errors:
        name = shot_name or stage.GetRootLayer().realPath
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise StageError(
            f"{name}: the shot is not ready to track: {errors[0].describe()}{more}; "
            f"`fauna-usd validate {name}` lists every finding"
        )


def validate_stage(stage: Usd.Stage) -> list:
    """All findings for ``stage``: OpenUSD's validators, then fauna_usd's rules."""
    out = usd_findings(stage)
    for rule in RULES:
        out.extend(_run_rule(rule, stage))
    return out
