"""Automatic snake placement on segment silhouette edges (paper sections 3.2, 3.4).

A user places an fsnake along a visible edge of a body part and anchors it to
that part. This module does the same from a posed model: for each selected
segment it lays one snake along one long side of the segment's projected
silhouette, keeping only points that lie on a *visible* edge in the
segment-ID image of the anatomy (the segment's own pixels border the
background or another segment there), and designates the segment as the
anchor segment of every point.

Geometry (world X right, Y up, Z toward the viewer; pixels x right, y down):

* The segment's longitudinal axis, from its joint ``O`` to ``O + R axis L``,
  projects to the image line ``P0 -> P1``; ``d`` is its unit direction and
  ``n = (-d_y, d_x)`` its normal in pixels. ``side = +1`` walks along ``+n``,
  ``-1`` along ``-n``.
* Point ``i`` sits at fraction ``t_i`` of the axis (``span`` of the length,
  away from the joints where neighbouring ellipsoids overlap), on the
  boundary of the union of the segment's own ellipsoids, found by walking
  from the axis point along ``side * n`` in ``step`` pixel increments until
  the walk leaves every own ellipsoid (an exact inside test of the
  projected ellipsoid, independent of any render).
* A point is on a visible edge when the segment-ID image shows the segment
  itself just inside the boundary and anything else (background ``-1`` or
  another segment) just outside (``probe`` pixels either side).

The same :class:`SnakePlan` (segment, side, fractions) gives the same
physical places at other poses (:func:`place_points`), so point ``i`` of a
snake means the same spot on the body in every user frame.

Planning is pure numpy. :func:`place_snakes` authors plans in a shot and
:func:`auto_snakes` is ``fauna-usd snake-auto``; they reach the stage layer
(:mod:`fauna_usd.stage`) and the visibility (:mod:`fauna_usd.occlusion`)
through imports inside them, so importing this module loads neither.
"""

from __future__ import annotations

from ._edges import (
    DEFAULT_BAND,
    DEFAULT_EDGE_MIN,
    DEFAULT_MAX_JUMP,
    DEFAULT_SIDE_WEIGHT,
    EdgeSearch,
    _on_image_edges,
    find_image_edge,
)
from ._plan import (
    DEFAULT_MIN_LENGTH_FRACTION,
    DEFAULT_MIN_POINTS,
    DEFAULT_SPACING,
    DEFAULT_SPAN,
    SnakePlan,
    _axis_ends,
    _axis_pixels,
    _inside_own,
    default_segments,
    designated_anchors,
    edge_points,
    model_height,
    place_points,
    plan_snakes,
    visible_on_edge,
)
from ._shot import auto_snakes, keyed_pose, place_snakes

__all__ = [
    "DEFAULT_BAND",
    "DEFAULT_EDGE_MIN",
    "DEFAULT_MAX_JUMP",
    "DEFAULT_MIN_LENGTH_FRACTION",
    "DEFAULT_MIN_POINTS",
    "DEFAULT_SIDE_WEIGHT",
    "DEFAULT_SPACING",
    "DEFAULT_SPAN",
    "EdgeSearch",
    "SnakePlan",
    "_axis_ends",
    "_axis_pixels",
    "_inside_own",
    "_on_image_edges",
    "auto_snakes",
    "default_segments",
    "designated_anchors",
    "edge_points",
    "find_image_edge",
    "keyed_pose",
    "model_height",
    "place_points",
    "place_snakes",
    "plan_snakes",
    "visible_on_edge",
]
