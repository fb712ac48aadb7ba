"""Everything the tracker reads from the composed stage, read once per track.

Sparse inputs (keys, user points, enable flags, anchors) are merged across
layers (:mod:`fauna_usd.stage.sparse`); anchors are held from their anchor
frame until the next one.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pxr import Usd

from ..errors import StageError
from .snakes import SnakeInput, read_snake_inputs
from .sparse import sparse_samples

#: Segment name of the world (camera) segment in fauna:segments.
WORLD_NAME = "world"


def _quat(q) -> np.ndarray:
    im = q.GetImaginary()
    return np.array([im[0], im[1], im[2], q.GetReal()], float)


def read_key_poses(stage: Usd.Stage, segment_paths: list) -> tuple[dict, tuple | None]:
    """Key poses in the format of :func:`fauna_usd.kinematics.interpolate_pose`.

    Returns
    -------
    rotation_keys : dict
        ``{segment index: (times (K,), quats (K, 4))}`` for segments with keys.
    translation_keys : tuple or None
        ``(times (K,), root xformOp:translate values (K, 3))`` of the root.
    """
    rot_keys = {}
    for i, p in enumerate(segment_paths):
        s = sparse_samples(stage.GetPrimAtPath(p).GetAttribute("fauna:keyRotation"))
        if s:
            rot_keys[i] = (np.array(list(s), float), np.array([_quat(q) for q in s.values()]))
    s = sparse_samples(stage.GetPrimAtPath(segment_paths[0]).GetAttribute("fauna:keyTranslation"))
    trans = (np.array(list(s), float), np.array([tuple(v) for v in s.values()], float)) if s else None
    return rot_keys, trans


def read_anchor_frames(stage: Usd.Stage, snake_name: str, segment_index: dict) -> dict:
    """``{anchor frame: (segment indices (K,), positions (K, 3))}`` of a snake (-1: world).

    Raises
    ------
    StageError
        When an anchor names an unknown segment or the arrays disagree in length.
    """
    from .shot import anchors_path

    anc = stage.GetPrimAtPath(anchors_path(snake_name))
    if not anc:
        return {}
    segs = sparse_samples(anc.GetAttribute("fauna:segments"))
    pos = sparse_samples(anc.GetAttribute("fauna:positions"))
    out = {}
    for t, names in segs.items():
        if t not in pos:
            raise StageError(f"{anc.GetPath()}: frame {t:g} has fauna:segments but no fauna:positions")
        p = np.array(pos[t], float).reshape(-1, 3)
        if len(p) != len(names):
            raise StageError(f"{anc.GetPath()}: frame {t:g} has {len(names)} segments but {len(p)} positions")
        idx = []
        for n in names:
            n = str(n)
            if n == WORLD_NAME:
                idx.append(-1)
            elif n in segment_index:
                idx.append(segment_index[n])
            else:
                raise StageError(f"{anc.GetPath()}.fauna:segments: unknown segment {n!r} at frame {t:g}")
        out[int(t)] = (np.array(idx, int), p)
    return out


@dataclass
class TrackSnake:
    """A snake as the tracker uses it: its inputs and its anchors."""

    input: SnakeInput
    anchors: dict = field(default_factory=dict)

    def __getattr__(self, name):  # name, path, params, user, translate, ... from the input
        return getattr(self.input, name)

    def enabled_at(self, f: int) -> bool:
        return self.input.enabled_at(f)

    def reference_frame(self, f: int) -> int:
        return self.input.reference_frame(f)

    def anchors_at(self, f: int):
        """The anchors held at ``f`` (latest anchor frame <= f), or None."""
        frames = [a for a in self.anchors if a <= f]
        return self.anchors[max(frames)] if frames else None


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
        paths = shot.segment_paths
        op = paths[0].AppendProperty("xformOp:orient")
        if float(frame) in set(layer.ListTimeSamplesForPath(op)):
            rots = np.array([_quat(layer.QueryTimeSample(p.AppendProperty("xformOp:orient"), float(frame)))
                             for p in paths])
            t = np.array(layer.QueryTimeSample(paths[0].AppendProperty("xformOp:translate"), float(frame)), float)
            pose = (t - inputs.model.hierarchy.rest_offsets[0], rots)
    return SolvedFrame(points=pts, points_before=before, pose=pose)
