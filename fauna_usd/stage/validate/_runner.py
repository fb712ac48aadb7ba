"""The rule lists and their runner: OpenUSD's validators, the gate of ``track``, ``validate``."""

from __future__ import annotations

from pxr import Usd, UsdValidation

from ...errors import StageError
from ._findings import Finding
from ._model import _model_rule
from ._plate import _frames_rule, _matte_rule, _metadata_rule, _plate_rule, _prep_rule
from ._snakes import _anchors_rule, _snake_rule, _tracked_rule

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
    "matte": "the optional fauna:matte of the plate: time samples at integer frames of the plate, "
    "each an existing, readable matte file of fauna:resolution in size",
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


#: The rules on the tracker's inputs: the gate of ``track``.
TRACK_RULES = (
    _metadata_rule,
    _plate_rule,
    _prep_rule,
    _frames_rule,
    _matte_rule,
    _model_rule,
    _snake_rule,
    _anchors_rule,
)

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
