"""Join intervals of a shot tracked apart into its solve.usda (``fauna-usd batch --split``).

Each interval is tracked in a scratch copy of the shot whose solve.usda
starts empty (:func:`start_empty`); :func:`join_solved` then copies every
time sample of each interval's frames, as written, into the shot's
solve.usda and records the progress of one whole-shot track, so the layer
is what a whole track of the shot writes (when the intervals start at clean
split frames, :func:`fauna_usd.batch.plan.clean_split_frames`) and the
next ``fauna-usd track`` finds nothing to re-track.
"""

from __future__ import annotations

from pathlib import Path

from pxr import Sdf

from .shot import Shot
from .solve_io import SolveWriter

__all__ = ["join_solved", "start_empty"]


def _writer(shot: Shot) -> SolveWriter:
    return SolveWriter(shot, [p.GetName() for p in shot.snake_prims()])


def start_empty(shot: Shot) -> None:
    """Empty the (scratch) shot's solve.usda in memory, keeping its frame rate, so a track of
    an interval starts with nothing carried from an earlier run."""
    _writer(shot).clear()


def _attr_specs(layer: Sdf.Layer) -> list:
    out = []

    def visit(spec):
        out.extend(spec.attributes)
        for c in spec.nameChildren:
            visit(c)

    for root in layer.rootPrims:
        visit(root)
    return out


def join_solved(shot: Shot, parts: list, *, options: dict, inputs: dict) -> int:
    """Write the frames of ``parts`` into ``shot``'s solve.usda, replacing it, and save it once.

    Call under the shot's write lock (:func:`fauna_usd.stage.lock.shot_lock`).

    Parameters
    ----------
    shot : Shot
        The shot (its solve.usda is replaced).
    parts : list of (path, range)
        Each interval's scratch shot folder and its frames.
    options : dict
        ``TrackOptions.record()`` of the tracks (recorded as a whole track's).
    inputs : dict
        :func:`fauna_usd.incremental.input_record` of the whole shot.

    Returns
    -------
    int
        Frames joined.
    """
    writer = _writer(shot)
    writer.clear()
    writer.make_specs()
    target = writer.layer
    n = 0
    for folder, frames in parts:
        source = Sdf.Layer.OpenAsAnonymous(str(Path(folder) / "solve.usda"))
        specs = _attr_specs(source)
        for a in specs:  # attributes the writer does not make (none today), before the block
            if target.GetAttributeAtPath(a.path) is None:
                prim = target.GetPrimAtPath(a.path.GetPrimPath()) or Sdf.CreatePrimInLayer(
                    target, a.path.GetPrimPath()
                )
                Sdf.AttributeSpec(prim, a.name, a.typeName)
        lo, hi = frames.start, frames.stop - 1
        with Sdf.ChangeBlock():
            for a in specs:
                for t in source.ListTimeSamplesForPath(a.path):
                    if lo <= t <= hi:
                        target.SetTimeSample(a.path, t, source.QueryTimeSample(a.path, t))
        n += len(frames)
    first, last = shot.frames.start, shot.frames.stop - 1
    writer.checkpoint(first=first, last=last, done=last, options=options, inputs=inputs)
    return n
