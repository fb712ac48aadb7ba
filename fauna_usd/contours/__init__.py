"""Fauna snakes (fsnakes, paper section 3.2): forces, snapping and carrying
contours across frames. Pure numpy (+ OpenCV optical flow); image pixels,
x right, y down, origin at the top-left corner of the top-left pixel.

Entry points for the tracker: :func:`snap_frame` (one frame, all snakes),
:func:`initial_points` (where a snake starts in a frame) and
:func:`carry_with_model` (carried by its anchors' motion).
"""

from .carry import anchor_world, carry_with_model
from .params import Reference, SnakeParams, check_points, edge_lengths, polyline_normals, turning_angles
from .propagate import extrapolate, flow, initial_points, interpolate, move_point, move_rigid, rigid_fit
from .snap import pack, snap_frame, total_force

__all__ = [
    "Reference",
    "SnakeParams",
    "anchor_world",
    "carry_with_model",
    "check_points",
    "edge_lengths",
    "extrapolate",
    "flow",
    "initial_points",
    "interpolate",
    "move_point",
    "move_rigid",
    "pack",
    "polyline_normals",
    "rigid_fit",
    "snap_frame",
    "total_force",
    "turning_angles",
]
