"""Everything the tracker reads from the composed stage, read once per track.

Sparse inputs (keys, user points, enable flags, anchors) are merged across
layers (:mod:`fauna_usd.stage.sparse`); anchors are held from their anchor
frame until the next one.
"""

from __future__ import annotations

import copyreg
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from pxr import Sdf

from .anchors import held_anchors, read_anchor_frames
from .keys import read_key_poses, solved_pose
from .snakes import SnakeInput, read_snake_inputs

if TYPE_CHECKING:
    from ..kinematics import Model
    from ..prep import PrepSettings
    from ..solve import SolveOptions

# TrackInputs name their prims by Sdf.Path, which does not pickle; a two-way track sends its
# inputs to a second process (fauna_usd.backward_pass): a path travels as its text.
copyreg.pickle(Sdf.Path, lambda p: (Sdf.Path, (str(p),)))

__all__ = [
    "SolvedFrame",
    "TrackInputs",
    "TrackSnake",
    "read_anchor_frames",
    "read_key_poses",
    "read_solved_frame",
    "read_track_inputs",
]


@dataclass
class TrackSnake:
    """A snake as the tracker uses it: its inputs and its anchors.

    Attributes
    ----------
    input : SnakeInput
        Name, prim path, params, user points, freedoms, enable flags.
    anchors : dict of int to tuple
        ``{anchor frame: (segments (K,) int, local positions (K, 3))}``
        (:func:`fauna_usd.stage.anchors.read_anchor_frames`; world units,
        segment -1 the world segment).
    """

    input: SnakeInput
    anchors: dict[int, tuple] = field(default_factory=dict)

    def __getattr__(self, name):  # name, path, params, user, translate, ... from the input
        if name == "input" or name.startswith("__"):  # not set yet (unpickling): not the input's
            raise AttributeError(name)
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
    """The tracker's inputs: model, keys, snakes, preprocessing, solver options.

    Attributes
    ----------
    snakes : list of TrackSnake
    prep : fauna_usd.prep.PrepSettings
        The plate's preprocessing settings.
    plate_depth : float
        World Z of the plate (``fauna:depth``), world units.
    model : fauna_usd.kinematics.Model or None
        The shot's creature with its proportions applied (the segments'
        ``fauna:lengthScale`` / ``fauna:widthScale`` opinions, read by
        :func:`fauna_usd.stage.model_io.read_model`); None in a snakes-only
        track (and then no keys or solver options).
    rotation_keys : dict of int to tuple
        ``{segment index: (key frames (K,), quaternions (K, 4) x, y, z, w)}``.
    translation_keys : tuple or None
        ``(key frames (K,), root xformOp:translate (K, 3) world units)``, or None.
    solve_options : fauna_usd.solve.SolveOptions or None
    mattes : dict of int to Path
        ``{frame: matte file}`` of the frames with a matte (the plate's
        ``fauna:matte``, :mod:`fauna_usd.stage.mattes_io`); empty without mattes.
    plate_size : (int, int)
        Width and height of the plate, pixels (what a matte must measure).
    fps : float
        Time codes per second of the stage (the key prior's growth beyond the keys).
    """

    snakes: list[TrackSnake]
    prep: PrepSettings
    plate_depth: float
    model: Model | None = None
    rotation_keys: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    translation_keys: tuple[np.ndarray, np.ndarray] | None = None
    solve_options: SolveOptions | None = None
    mattes: dict = field(default_factory=dict)
    plate_size: tuple = (0, 0)
    fps: float = 24.0

    def matte(self, f: int) -> np.ndarray | None:
        """The matte of frame ``f``, float32 ``(H, W)`` 0..1, or None (PlateError naming a bad file)."""
        p = self.mattes.get(int(f))
        if p is None:
            return None
        from ..errors import PlateError
        from ..mattes.files import read_matte

        m = read_matte(p)
        if (m.shape[1], m.shape[0]) != tuple(self.plate_size):
            raise PlateError(
                f"{p}: the matte of frame {f} is {m.shape[1]}x{m.shape[0]}, expected "
                f"{self.plate_size[0]}x{self.plate_size[1]} (the plate's fauna:resolution)"
            )
        return m

    def prepare(self, rgb: np.ndarray, f: int):
        """:func:`fauna_usd.prep.prepare` of frame ``f`` with the plate's settings and its matte's edges."""
        from ..prep import add_matte_edges, prepare

        return add_matte_edges(prepare(rgb, self.prep), self.matte(f), self.prep)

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
    from .mattes_io import matte_paths
    from .snakes import prep_settings

    plate = shot.plate_prim
    inputs = TrackInputs(
        snakes=[TrackSnake(s) for s in read_snake_inputs(shot.stage)],
        prep=prep_settings(plate),
        plate_depth=float(plate.GetAttribute("fauna:depth").Get()),
        mattes=matte_paths(shot),
        plate_size=(shot.plane.width, shot.plane.height),
        fps=shot.fps,
    )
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
    """What solve.usda holds of one frame, for resuming.

    Attributes
    ----------
    points, points_before : dict of str to ndarray (K, 2) or None
        Each snake's tracked points at the frame and the frame before, pixels.
    pose : tuple (root translation (3,), rotations (N, 4)) or None
        The solved pose at the frame (root translation relative to its rest offset).
    """

    points: dict[str, np.ndarray | None]
    points_before: dict[str, np.ndarray | None]
    pose: tuple[np.ndarray, np.ndarray] | None


def read_solved_frame(shot, inputs: TrackInputs, frame: int) -> SolvedFrame:
    """Tracked points at ``frame`` and ``frame - 1`` and the solved pose at ``frame``."""
    layer = shot.layer("solve")
    pts, before = {}, {}
    for s in inputs.snakes:
        ap = s.path.AppendProperty("fauna:points")
        times = set(layer.ListTimeSamplesForPath(ap))
        pts[s.name] = (
            np.array(layer.QueryTimeSample(ap, float(frame)), float) if float(frame) in times else None
        )
        before[s.name] = (
            np.array(layer.QueryTimeSample(ap, float(frame - 1)), float)
            if float(frame - 1) in times
            else None
        )
    pose = None
    if inputs.model is not None:
        pose = solved_pose(shot.stage, layer, shot.segment_paths, inputs.model.hierarchy, frame)
    return SolvedFrame(points=pts, points_before=before, pose=pose)
