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

This module is the public entry; the code lives in :mod:`.snake_base` (where
snakes are, finding them), :mod:`.snake_params` (settings), :mod:`.snake_points`
(user and tracked points, json), :mod:`.snake_input` (what the tracker reads)
and :mod:`.snake_edit` (add, remove, snap, segment, point count).
"""

from __future__ import annotations

from .snake_base import (
    CURVE_WIDTH_PIXELS,
    FRONT_PIXELS,
    SNAKE_TYPE,
    SNAKES_PATH,
    find_snake,
    point_count,
    snake_prims,
)
from .snake_edit import (
    add_snake,
    clear_for_new_count,
    remove_snake,
    set_point_count,
    set_snake_segment,
    set_user_points,
    snap_snakes,
)
from .snake_input import (
    SnakeInput,
    enabled_default,
    enabled_samples,
    is_enabled,
    read_snake,
    read_snake_inputs,
    reference_frames,
)
from .snake_params import (
    prep_settings,
    set_snake_params,
    snake_params,
)
from .snake_points import (
    current_points,
    points_json,
    resolved_points,
    tracked_confidence,
    tracked_points,
    user_points,
)

__all__ = [
    "CURVE_WIDTH_PIXELS",
    "FRONT_PIXELS",
    "SNAKES_PATH",
    "SNAKE_TYPE",
    "SnakeInput",
    "add_snake",
    "clear_for_new_count",
    "current_points",
    "enabled_default",
    "enabled_samples",
    "find_snake",
    "is_enabled",
    "point_count",
    "points_json",
    "prep_settings",
    "read_snake",
    "read_snake_inputs",
    "reference_frames",
    "remove_snake",
    "resolved_points",
    "set_point_count",
    "set_snake_params",
    "set_snake_segment",
    "set_user_points",
    "snake_params",
    "snake_prims",
    "snap_snakes",
    "tracked_confidence",
    "tracked_points",
    "user_points",
]
