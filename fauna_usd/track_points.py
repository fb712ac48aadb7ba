"""How a track carries each snake's points to the next frame and how sure it is of them.

:class:`PointsMixin` holds the steps of :class:`fauna_usd.track_state.TrackState`
that carry points over (the dense flow of "dense" snakes, carrying with the
model, lost points following the found ones) and score them (per-point
confidence and loss). It uses the state's attributes (``inputs``, ``plane``,
``direction``, ``tracked``, ``lost``, ``prev_frame``, ``prev_grey``,
``flow_settings``, ``window``) and is not used on its own. Pure numpy: no ``pxr``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .contours.carry import carry_with_model
from .results import as_stored

if TYPE_CHECKING:
    from .stage.track_inputs import TrackSnake

__all__ = ["PointsMixin"]


class PointsMixin:
    """Carrying and scoring a frame's points (a base of :class:`fauna_usd.track_state.TrackState`)."""

    def _dense_flow(self, f: int, grey):
        """The dense flow (:class:`fauna_usd.contours.dense.DenseFlow`) from the
        previous frame to ``f`` over regions padded around the previous points
        of the "dense" snakes (:meth:`fauna_usd.window.FrameWindow.dense_flow`),
        or None when no such snake has them."""

        if self.prev_frame != f - self.direction or self.prev_grey is None:
            return None
        prev = [
            self.tracked[s.name].get(f - self.direction, s.user.get(f - self.direction))
            for s in self.inputs.snakes
            if s.params.propagation == "dense"
        ]
        prev = [p for p in prev if p is not None]
        return self.window.dense_flow(self.prev_grey, grey, prev, self.flow_settings) if prev else None

    def _carry(self, snake: TrackSnake, f: int, prev_frames, pred_frames, flow_points, flow=None, dense=None):
        """Points of ``snake`` at ``f`` carried with the model
        (:func:`fauna_usd.contours.carry.carry_with_model`; ``flow``: the dense
        flow's :class:`~fauna_usd.contours.dense.FlowCarry`, fused by its
        consistency; ``dense``: the flow itself, whose image structure says how
        far the flow's motion along the snake counts), or None when the snake
        does not propagate by "model" or "dense", has user points at ``f``, or
        lacks anchors or a previous solve
        (flow or the other propagation is used alone then)."""
        if (
            pred_frames is None
            or prev_frames is None
            or snake.params.propagation not in ("model", "dense")
            or f in snake.user
        ):
            return None
        prev = self.tracked[snake.name].get(f - self.direction)
        a = snake.anchors_at(f, later=self.direction < 0)
        if prev is None or a is None or len(a[0]) != len(prev):
            return None
        lost = self.lost.get(snake.name)
        return carry_with_model(
            prev,
            a,
            prev_frames,
            pred_frames,
            self.plane,
            plate_depth=self.inputs.plate_depth,
            flow_points=flow_points,
            flow_error=None if flow is None else flow.error,
            lost=lost if lost is not None and len(lost) == len(prev) else None,
            along_weight=snake.params.flow_along,
            along_share=(
                dense.along_share(prev)
                if dense is not None and flow is not None and snake.params.flow_along > 0
                else None
            ),
        )

    def _follow_found(self, snake: TrackSnake, f: int, pts, flow):
        """Without a model, the points lost at the previous frame take the motion of
        the snake's found ones (:func:`fauna_usd.contours.confidence.follow_found`)."""
        from .contours.confidence import follow_found

        prev = self.tracked[snake.name].get(f - self.direction)
        lost = self.lost.get(snake.name)
        if prev is None or lost is None or len(lost) != len(pts) or len(prev) != len(pts):
            return pts
        return follow_found(prev, pts, lost, None if flow is None else flow.confidence)

    def _confidence(self, active, sources, points, flows, prepared):
        """Per snake, each point's confidence (0..1) and whether it is lost
        (:mod:`fauna_usd.contours.confidence`): the dense flow's consistency,
        the edge strength under the snapped point and (hook) the side match of
        :meth:`side_confidence`; user points are sure."""
        from .contours.confidence import edge_confidence, lost_points, point_confidence

        conf, lost = {}, {}
        for s, src in zip(active, sources):
            p = points[s.name]
            if src == "user":
                conf[s.name], lost[s.name] = np.ones(len(p)), np.zeros(len(p), bool)
                continue
            fc = flows.get(s.name)
            c = point_confidence(
                None if fc is None or len(fc.confidence) != len(p) else fc.confidence,
                edge_confidence(prepared.energy, p),
                self.side_confidence(s, p, prepared),
            )
            conf[s.name] = as_stored(c)
            lost[s.name] = lost_points(c, s.params.lost_threshold)
        return conf, lost

    def side_confidence(self, snake: TrackSnake, points, prepared):
        """Hook for the side-appearance match (0..1 per point) of the snapping
        (issue 14 item 2); None (no term) until it lands."""
        return None
