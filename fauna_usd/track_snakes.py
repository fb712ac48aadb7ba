"""Tracking fsnakes through a shot with no model (paper section 3.2 alone).

A roto tool on its own: every snake is carried from frame to frame by its
``fauna:propagation`` and snapped to the prepared image, with no anchoring
and no solving. The tracked points go to solve.usda. The lead's ``track``
verb calls :func:`track_snakes` for ``--snakes-only``.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .contours import Reference, initial_points, snap_frame
from .errors import InputError
from .prep import FrameCache, prepare
from .stage import snakes as S


def _frame_list(shot, frames) -> list[int]:
    plate = list(shot.frames)
    if frames is None:
        return plate
    out = [int(f) for f in frames]
    bad = [f for f in out if f not in plate]
    if bad:
        raise InputError(f"frames {bad[:5]} are outside the plate's range {plate[0]}..{plate[-1]}")
    if out != sorted(set(out)):
        raise InputError("frames must be increasing and distinct")
    return out


class _Snake:
    """A snake being tracked: its inputs, tracked points and reference shapes."""

    def __init__(self, prim):
        self.input = S.read_snake(prim)
        self.name = self.input.name
        self.params = self.input.params
        self.user = self.input.user
        self.references: dict[int, Reference] = {}
        self.tracked = {f: p for f, (p, _) in S.tracked_points(prim).items()
                        if len(p) == self.input.count}


def track_snakes(shot, frames=None, progress: Callable | None = None, *,
                 visibility: Callable | None = None, samples_per_edge: int = 0) -> dict:
    """Track every snake of ``shot`` through ``frames`` and write solve.usda.

    Parameters
    ----------
    shot : fauna_usd.stage.shot.Shot
        The open shot (uses ``stage``, ``frames``, ``read_frame``,
        ``plate_prim``, ``plane``, ``layer("solve")``, ``save("solve")``).
    frames : iterable of int, optional
        Increasing frames inside the plate's range (default: all).
    progress : callable, optional
        ``progress(frame, index, count)`` after each frame.
    visibility : callable, keyword-only, optional
        ``visibility(frame, names, points_list) -> list of (K,) bool`` masks:
        False marks occluded points, which get no external force (3.6).
        Default: every point visible (no model).
    samples_per_edge : int, keyword-only
        Intensity samples inside each edge (see
        :func:`fauna_usd.contours.forces.intensity_force`); 0 by default.

    Returns
    -------
    dict
        ``{name: {frame: ((K, 2) pixels, (K,) visible)}}`` as written.

    Notes
    -----
    Per frame, each enabled snake starts from :func:`initial_points` (user
    points win and are kept as placed, not snapped); all others are snapped
    together by :func:`snap_frame`. Frames before a snake's first user frame
    and frames where ``fauna:enabled`` is false get no points. Points
    tracked earlier (in solve.usda, before the range) seed the propagation.
    A snake's reference shape (lengths, angles, hues) is taken from the user
    points of :meth:`fauna_usd.stage.snakes.SnakeInput.reference_frame`.
    """
    frame_list = _frame_list(shot, frames)
    settings = S.prep_settings(shot.plate_prim)
    cache = FrameCache(lambda f: prepare(shot.read_frame(f), settings), capacity=4)
    plate_frames = list(shot.frames)
    snakes = [_Snake(p) for p in S.snake_prims(shot.stage)]
    first = frame_list[0] if frame_list else None
    for sn in snakes:  # only earlier frames seed this run
        sn.tracked = {f: p for f, p in sn.tracked.items() if first is not None and f < first}
    results = {sn.name: {} for sn in snakes}
    for i, f in enumerate(frame_list):
        prepared = cache(f)
        wants_flow = any(sn.params.propagation == "flow" for sn in snakes)
        prev = cache(f - 1).grey if wants_flow and (f - 1) in plate_frames else None
        todo, starts = [], []
        for sn in snakes:
            if not sn.input.enabled_at(f):
                continue
            p, source = initial_points(f, sn.params.propagation, tracked=sn.tracked,
                                       user=sn.user, rigid=sn.params.rigid,
                                       prev_grey=prev, cur_grey=prepared.grey)
            if p is None:
                continue
            if source == "user":
                sn.tracked[f] = p
                results[sn.name][f] = (p, np.ones(len(p), bool))
                continue
            todo.append(sn)
            starts.append(np.clip(p, 0, [prepared.shape[1], prepared.shape[0]]))
        if todo:
            masks = (visibility(f, [sn.name for sn in todo], starts) if visibility
                     else [np.ones(len(p), bool) for p in starts])
            refs = [_reference(sn, f, cache) for sn in todo]
            snapped = snap_frame(starts, prepared, [sn.params for sn in todo], refs, masks,
                                 samples_per_edge=samples_per_edge)
            for sn, p, m in zip(todo, snapped, masks):
                sn.tracked[f] = p
                results[sn.name][f] = (p, np.asarray(m, bool))
        if progress is not None:
            progress(f, i, len(frame_list))
    if snakes:
        S.write_tracked(shot.layer("solve"), results, plane=shot.plane,
                        depth=float(shot.plate_prim.GetAttribute("fauna:depth").Get()),
                        frames=frame_list)
        shot.save("solve")
    return results


def _reference(sn: _Snake, frame: int, cache) -> Reference:
    r = sn.input.reference_frame(frame)
    if r not in sn.references:
        sn.references[r] = Reference.from_points(sn.user[r], cache(r), frame=r)
    return sn.references[r]
