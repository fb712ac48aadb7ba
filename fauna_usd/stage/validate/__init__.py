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

The package's modules: ``_findings`` (the :class:`Finding` record and its helpers),
``_plate`` (stage metadata, the plate, its prep settings and frame files), ``_model``
(segments, rotations, keys, radii, joint limits), ``_snakes`` (snakes, anchors, tracked
points) and ``_runner`` (the rule lists, OpenUSD's validators, the gate of ``track``).
"""

from ._findings import MAX_PER_SITE, Finding
from ._model import UNIT_TOLERANCE
from ._plate import PREP_MAX, frame_problem
from ._runner import (
    RULE_DOCS,
    RULES,
    TRACK_RULES,
    check_for_track,
    require_ready_for_track,
    usd_findings,
    validate_stage,
)

__all__ = [
    "MAX_PER_SITE",
    "PREP_MAX",
    "RULES",
    "RULE_DOCS",
    "TRACK_RULES",
    "UNIT_TOLERANCE",
    "Finding",
    "check_for_track",
    "frame_problem",
    "require_ready_for_track",
    "usd_findings",
    "validate_stage",
]
