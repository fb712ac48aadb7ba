"""Everything the tracker reads from the composed stage, read once per track.

Sparse inputs (keys, user points, enable flags, anchors) are merged across
layers (:mod:`fauna_usd.stage.sparse`); anchors are held from their anchor
frame until the next one.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .anchors import held_anchors, read_anchor_frames
from .keys import read_key_poses, solved_pose
from .snakes import SnakeInput, read_snake_inputs

__all__ = ["TrackSnake", "TrackInputs", "read_track_inputs", "SolvedFrame", "read_solved_frame",
           "read_key_poses", "read_anchor_frames"]


@dataclass
class TrackSnake:
    """A snake as the tracker uses it: its inputs and its anchors."""

    input: SnakeInput
    anchors: dict = field(default_factory=dict)

    def __getattr__(self, name):  # name, path, params, user, translate, ... from the input
        return getattr(self.input, name)

    def enabled_at(self, f: int) -> bool:
        return self.input.enabled_at(f)

    def reference_frame(self, f: int, *, later: bool = False) -> int:
        return self.input.reference_frame(f, later=later)

    def anchors_at(self, f: int, *, later: bool = False):
        """``(segments, positions)`` held at ``f`` (latest anchor frame <= f), or None.

        With ``later`` (a backward pass, which carries points from later
        frames), those of the earliest anchor frame >= f when there is one.
        """
        if later:
            after = [a for a in self.anchors if a >= f]
            if after:
                return tuple(self.anchors[min(after)])
        held = held_anchors(self.anchors, f)
        return None if held is None else held[1:]


@dataclass
class TrackInputs:
    """The tracker's inputs: model, keys, snakes, preprocessing, solver options."""

    snakes: list
    prep: object
    plate_depth: float
    model: object = None
    rotation_keys: dict = field(default_factory=dict)
    translation_keys: tuple | None = None
    solve_options: object = None

    @property
    def anchored_any(self) -> bool:
        return any(s.anchors for s in self.snakes)

    def snake(self, name: str) -> TrackSnake:
        for s in self.snakes:
            if s.name == name:
                return s
        raise KeyError(name)


def read_track_inputs(shot, *, model: bool = True) -> TrackInputs:
    """Read the tracker's inputs from ``shot`` (a :class:`fauna_usd.stage.shot.Shot`)."""
    from .snakes import prep_settings

    plate = shot.plate_prim
    inputs = TrackInputs(snakes=[TrackSnake(s) for s in read_snake_inputs(shot.stage)],
                         prep=prep_settings(plate),
                         plate_depth=float(plate.GetAttribute("fauna:depth").Get()))
    if model:
        inputs.model = shot.model
        seg_index = {n: i for i, n in enumerate(inputs.model.hierarchy.names)}
        inputs.rotation_keys, inputs.translation_keys = read_key_poses(shot.stage, shot.segment_paths)
        from ..solve import SolveOptions

        inputs.solve_options = SolveOptions()
        for s in inputs.snakes:
            s.anchors = read_anchor_frames(shot.stage, s.name, seg_index)
    return inputs


@dataclass
class SolvedFrame:
    """What solve.usda holds of one frame, for resuming."""

    points: dict
    points_before: dict
    pose: tuple | None


def read_solved_frame(shot, inputs: TrackInputs, frame: int) -> SolvedFrame:
    """Tracked points at ``frame`` and ``frame - 1`` and the solved pose at ``frame``."""
    layer = shot.layer("solve")
    pts, before = {}, {}
    for s in inputs.snakes:
        ap = s.path.AppendProperty("fauna:points")
        times = set(layer.ListTimeSamplesForPath(ap))
        pts[s.name] = (np.array(layer.QueryTimeSample(ap, float(frame)), float)
                       if float(frame) in times else None)
        before[s.name] = (np.array(layer.QueryTimeSample(ap, float(frame - 1)), float)
                          if float(frame - 1) in times else None)
    pose = None
    if inputs.model is not None:
        pose = solved_pose(shot.stage, layer, shot.segment_paths, inputs.model.hierarchy, frame)
    return SolvedFrame(points=pts, points_before=before, pose=pose)
