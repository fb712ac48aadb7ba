"""Fauna snakes (fsnakes, paper section 3.2): forces, snapping and carrying
contours across frames. Pure numpy (+ OpenCV optical flow); image pixels,
x right, y down, origin at the top-left corner of the top-left pixel.

Entry points for the tracker: :func:`snap_frame` (one frame, all snakes)
and :func:`initial_points` (where a snake starts in a frame).
"""
from .params import (Reference, SnakeParams, check_points, edge_lengths, polyline_normals,
                     turning_angles)
from .propagate import (extrapolate, flow, initial_points, interpolate, move_point, move_rigid,
                        rigid_fit)
from .snap import pack, snap_frame, total_force

__all__ = ["Reference", "SnakeParams", "check_points", "edge_lengths", "polyline_normals",
           "turning_angles",
           "extrapolate", "flow", "initial_points", "interpolate", "move_point", "move_rigid",
           "rigid_fit", "pack", "snap_frame", "total_force"]
