"""Stage metadata the verbs read: world unit in metres."""
from __future__ import annotations

from pxr import Usd, UsdGeom


def meters_per_unit(stage: Usd.Stage) -> float:
    """Metres per world unit of ``stage`` (``metersPerUnit``; USD's fallback 0.01 when unauthored)."""
    return UsdGeom.GetStageMetersPerUnit(stage)
