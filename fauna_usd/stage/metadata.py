"""Stage metadata: what every stage fauna_usd writes says about itself, and what the verbs read."""

from __future__ import annotations

from pxr import Usd, UsdGeom


def meters_per_unit(stage: Usd.Stage) -> float:
    """Metres per world unit of ``stage`` (``metersPerUnit``; USD's fallback 0.01 when unauthored)."""
    return UsdGeom.GetStageMetersPerUnit(stage)


def author_stage_metadata(
    stage: Usd.Stage,
    *,
    meters_per_unit: float = 1.0,
    fps: float | None = None,
    start: float | None = None,
    end: float | None = None,
) -> None:
    """Author the metadata every fauna_usd stage carries.

    ``upAxis = "Y"`` and ``metersPerUnit`` always; with ``fps``, ``timeCodesPerSecond`` and
    ``framesPerSecond`` (frames per second, both equal); with ``start`` and ``end``, the
    start and end time codes (frames). ``defaultPrim`` is the caller's.
    """
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    if fps is not None:
        stage.SetTimeCodesPerSecond(fps)
        stage.SetFramesPerSecond(fps)
    if start is not None:
        stage.SetStartTimeCode(start)
    if end is not None:
        stage.SetEndTimeCode(end)
