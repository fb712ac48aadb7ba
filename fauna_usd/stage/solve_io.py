"""The tracker's output layer, solve.usda: per-frame results in bulk through Sdf.

Everything the tracker writes goes through :class:`SolveWriter`: segment
xformOps (the solved pose), the world segment's motion, per-snake tracked
points, visibility and residuals, the BasisCurves and anchor Points that
show them in usdview, and the per-frame mean residual. Progress is recorded
in the layer's customLayerData (``fauna:lastFrame`` ...) so an interrupted
run can be resumed from the last checkpoint.

Checkpoints cost what they add (docs/DESIGN.md, "Checkpoints"): the first
checkpoint of a run saves solve.usda whole and opens a write-ahead journal
(a run id in the progress record); each later one appends the frames since
the previous one as a chunk file in ``.solve.journal/`` beside solve.usda
(:class:`fauna_usd.results.FrameResult` records in an ``.npz``, written
atomically); the checkpoint that finishes the frame range saves solve.usda
whole again and removes the chunks. :func:`recover_journal` replays the
chunks into the in-memory layer, so a resumed (or any later) track sees
exactly the layer an uninterrupted save of every checkpoint would have left.
Every file is replaced by a rename, never written in place.
"""

from __future__ import annotations

import uuid

import numpy as np
from pxr import Gf, Sdf, Vt

from ..errors import StageError
from ..results import FrameResult, SnakeResult, WorldMotion
from .model_io import quatf
from .shot import Shot, anchors_path, save_layer_atomically
from .snakes import FRONT_PIXELS
from .solve_journal import (
    CHUNK_VERSION,
    JOURNAL_DIR,
    PROGRESS_KEY,
    clear_journal,
    decode_frames,
    encode_frames,
    journal_dir,
    journal_progress,
    recover_journal,
    write_chunk,
)

__all__ = [
    "CHUNK_VERSION",
    "JOURNAL_DIR",
    "PROGRESS_KEY",
    "SolveWriter",
    "clear_journal",
    "decode_frames",
    "encode_frames",
    "journal_dir",
    "journal_progress",
    "read_lost",
    "read_progress",
    "recover_journal",
]

T = Sdf.ValueTypeNames


class SolveWriter:
    """Writes one track's results into the shot's solve.usda.

    Parameters
    ----------
    shot : Shot
    snake_names : list of str
        Snakes whose points are written (prims /Shot/Snakes/<name>).
    snakes_only : bool
        Write no pose (``track --snakes-only``).
    """

    def __init__(self, shot: Shot, snake_names: list, *, snakes_only: bool = False):
        self.shot = shot
        self.layer = shot.layer("solve")
        self.snakes_only = snakes_only
        self.snake_paths = {n: Sdf.Path(f"/Shot/Snakes/{n}") for n in snake_names}
        self.segment_paths = [] if snakes_only else list(shot.segment_paths)
        self.model_path = None if snakes_only else shot.model_prim.GetPath()
        self._specs_made = False
        #: The run id of the journal this writer appends to (None: the next checkpoint
        #: saves solve.usda whole and opens a new one).
        self.journal_id = None
        #: Frames written since the last checkpoint, for the next journal chunk.
        self._pending: dict = {}
        self._record_pending = True
        depth = float(shot.plate_prim.GetAttribute("fauna:depth").Get())
        #: World Z of the drawn curves: FRONT_PIXELS in front of the plate.
        self.curve_z = depth + FRONT_PIXELS * shot.plane.units_per_pixel

    # -- specs -------------------------------------------------------------
    def _attr(self, prim_path: Sdf.Path, name: str, type_name) -> Sdf.Path:
        spec = self.layer.GetPrimAtPath(prim_path) or Sdf.CreatePrimInLayer(self.layer, prim_path)
        if name not in spec.attributes:
            Sdf.AttributeSpec(spec, name, type_name)
        return prim_path.AppendProperty(name)

    def _specs(self) -> list:
        """``(prim path, attribute name, type)`` of every attribute the writer uses."""
        out = []
        for i, p in enumerate(self.segment_paths):
            out.append((p, "xformOp:orient", T.Quatf))
            if i == 0:
                out.append((p, "xformOp:translate", T.Double3))
        if self.model_path is not None:
            out += [
                (self.model_path, "fauna:world:translation", T.Float3),
                (self.model_path, "fauna:world:rotation", T.Float),
                (self.model_path, "fauna:meanResidual", T.Float),
            ]
        for p in self.snake_paths.values():
            for name, t in (
                ("fauna:points", T.Float2Array),
                ("fauna:visible", T.BoolArray),
                ("fauna:residual", T.FloatArray),
                ("fauna:confidence", T.FloatArray),
                ("fauna:lost", T.BoolArray),
                ("points", T.Point3fArray),
                ("extent", T.Float3Array),
            ):
                out.append((p, name, t))
        if not self.snakes_only:
            for n in self.snake_paths:
                out.append((anchors_path(n), "points", T.Point3fArray))
        return out

    def make_specs(self) -> None:
        """Create every attribute spec the writer uses (outside any change block)."""
        if self._specs_made:
            return
        for prim_path, name, type_name in self._specs():
            self._attr(prim_path, name, type_name)
        self._specs_made = True

    def drop_others(self) -> None:
        """Remove the attributes this writer does not write (e.g. ``fauna filter``'s curves),
        as a full track's :meth:`clear` does: they were derived from the solve it replaces."""
        own = {p.AppendProperty(name) for p, name, _ in self._specs()}
        for path in self._all_attr_paths():
            if path not in own:
                prim = self.layer.GetPrimAtPath(path.GetPrimPath())
                prim.RemoveProperty(prim.attributes[path.name])

        def prune(spec) -> bool:  # True when the spec is left empty and removed
            for c in list(spec.nameChildren):
                if prune(c):
                    del spec.nameChildren[c.name]
            return not spec.attributes and not spec.nameChildren and not spec.relationships

        for root in list(self.layer.rootPrims):
            if prune(root):
                del self.layer.rootPrims[root.name]

    # -- clearing ----------------------------------------------------------
    def _all_attr_paths(self) -> list:
        out = []

        def visit(spec):
            for a in spec.attributes:
                out.append(a.path)
            for c in spec.nameChildren:
                visit(c)

        for root in self.layer.rootPrims:
            visit(root)
        return out

    def clear(self, frames: range | None = None) -> None:
        """Remove the tracker's samples: all (``frames`` None) or those in ``frames``."""
        if frames is None:
            # Keep the layer's own frame rate: without it USD rescales its time codes.
            rates = {
                k: getattr(self.layer, k)
                for k in ("timeCodesPerSecond", "framesPerSecond")
                if getattr(self.layer, "Has" + k[0].upper() + k[1:])()
            }
            self.layer.Clear()
            for k, v in rates.items():
                setattr(self.layer, k, v)
            self.layer.documentation = (
                "Written only by fauna-usd track and filter: solved poses, "
                "tracked points, visibility and residuals."
            )
            self._specs_made = False
            return
        lo, hi = frames.start, frames.stop - 1
        with Sdf.ChangeBlock():
            for ap in self._all_attr_paths():
                for t in self.layer.ListTimeSamplesForPath(ap):
                    if lo <= t <= hi:
                        self.layer.EraseTimeSample(ap, t)

    # -- per frame -----------------------------------------------------------
    def write_frame(self, frame: int, result: FrameResult) -> None:
        """Author one frame's results (:class:`fauna_usd.results.FrameResult`).

        The pose (when ``result.rotations`` is set) to the segments'
        ``xformOp:orient`` and the root's ``xformOp:translate``; the world
        motion to the model's ``fauna:world:translation`` (world units) and
        ``fauna:world:rotation`` (degrees); each snake's points, visibility
        and residuals to ``fauna:points``, ``fauna:visible``,
        ``fauna:residual`` (pixels), ``fauna:confidence`` (0..1) and
        ``fauna:lost`` and its curve ``points`` (world units,
        :attr:`curve_z`); anchors to the anchor Points (world units).
        """
        self.make_specs()
        if self._record_pending:
            self._pending[int(frame)] = result
        plane = self.shot.plane
        t = float(frame)
        lay = self.layer
        with Sdf.ChangeBlock():
            if result.rotations is not None:
                for i, p in enumerate(self.segment_paths):
                    lay.SetTimeSample(p.AppendProperty("xformOp:orient"), t, quatf(result.rotations[i]))
                lay.SetTimeSample(
                    self.segment_paths[0].AppendProperty("xformOp:translate"),
                    t,
                    Gf.Vec3d(*map(float, result.root_translate)),
                )
            if result.world is not None and self.model_path is not None:
                tr, ang = result.world.translation, result.world.rotation
                lay.SetTimeSample(
                    self.model_path.AppendProperty("fauna:world:translation"),
                    t,
                    Gf.Vec3f(float(tr[0]), float(tr[1]), 0.0),
                )
                lay.SetTimeSample(
                    self.model_path.AppendProperty("fauna:world:rotation"), t, float(np.degrees(ang))
                )
            if result.mean_residual is not None and self.model_path is not None:
                lay.SetTimeSample(
                    self.model_path.AppendProperty("fauna:meanResidual"), t, float(result.mean_residual)
                )
            for name, sr in result.snakes.items():
                sp = self.snake_paths[name]
                pts = np.asarray(sr.points, np.float32).reshape(-1, 2)
                vis, res = sr.visible, sr.residual
                if not np.all(np.isfinite(pts)):
                    raise StageError(f"{sp}: tracked points at frame {frame} are not finite; nothing written")
                lay.SetTimeSample(sp.AppendProperty("fauna:points"), t, Vt.Vec2fArray.FromNumpy(pts))
                world_pts = plane.pixels_to_world(pts.astype(float), z=self.curve_z).astype(np.float32)
                lay.SetTimeSample(sp.AppendProperty("points"), t, Vt.Vec3fArray.FromNumpy(world_pts))
                lay.SetTimeSample(
                    sp.AppendProperty("extent"),
                    t,
                    Vt.Vec3fArray.FromNumpy(np.stack([world_pts.min(axis=0), world_pts.max(axis=0)])),
                )
                if vis is not None:
                    lay.SetTimeSample(
                        sp.AppendProperty("fauna:visible"), t, Vt.BoolArray([bool(v) for v in vis])
                    )
                if res is not None:
                    lay.SetTimeSample(
                        sp.AppendProperty("fauna:residual"),
                        t,
                        Vt.FloatArray.FromNumpy(np.asarray(res, np.float32)),
                    )
                if sr.confidence is not None:
                    lay.SetTimeSample(
                        sp.AppendProperty("fauna:confidence"),
                        t,
                        Vt.FloatArray.FromNumpy(np.asarray(sr.confidence, np.float32)),
                    )
                if sr.lost is not None:
                    lay.SetTimeSample(
                        sp.AppendProperty("fauna:lost"), t, Vt.BoolArray([bool(v) for v in sr.lost])
                    )
            for name, aw in result.anchors_world.items():
                ap = anchors_path(name).AppendProperty("points")
                lay.SetTimeSample(ap, t, Vt.Vec3fArray.FromNumpy(np.asarray(aw, np.float32)))

    def read_frame(self, frame: int) -> FrameResult | None:
        """What :meth:`write_frame` authored at ``frame``, or None when it has no solved pose.

        ``world`` and ``mean_residual`` are None when not written; ``snakes``
        holds the snakes with points at ``frame``; ``anchors_world`` is empty.
        """
        lay, t = self.layer, float(frame)

        def sample(path):  # None where the frame has no sample (no listing: linear in frames)
            return lay.QueryTimeSample(path, t)

        if not self.segment_paths:
            return None
        orients = [sample(p.AppendProperty("xformOp:orient")) for p in self.segment_paths]
        if any(q is None for q in orients):
            return None
        from .model_io import quat_array

        out = FrameResult(
            rotations=np.array([quat_array(q) for q in orients]),
            root_translate=np.array(sample(self.segment_paths[0].AppendProperty("xformOp:translate")), float),
        )
        wt = sample(self.model_path.AppendProperty("fauna:world:translation"))
        if wt is not None:
            ang = sample(self.model_path.AppendProperty("fauna:world:rotation"))
            out.world = WorldMotion(np.array(wt, float)[:2], float(np.radians(ang)))
        out.mean_residual = sample(self.model_path.AppendProperty("fauna:meanResidual"))
        for name, sp in self.snake_paths.items():
            pts = sample(sp.AppendProperty("fauna:points"))
            if pts is None:
                continue
            vis = sample(sp.AppendProperty("fauna:visible"))
            res = sample(sp.AppendProperty("fauna:residual"))
            conf = sample(sp.AppendProperty("fauna:confidence"))
            lost = sample(sp.AppendProperty("fauna:lost"))
            out.snakes[name] = SnakeResult(
                np.array(pts, float).reshape(-1, 2),
                None if vis is None else np.array(vis, bool),
                None if res is None else np.array(res, float),
                None if conf is None else np.array(conf, float),
                None if lost is None else np.array(lost, bool),
            )
        return out

    def read_root_depths(self, frames) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The solved poses among ``frames``: ``(frames (T,), rotations (T, N, 4), root translate (T, 3))``.

        Frames with no solved pose are left out.
        """
        from .model_io import quat_array

        lay = self.layer
        got, rots, roots = [], [], []
        tr_path = self.segment_paths[0].AppendProperty("xformOp:translate") if self.segment_paths else None
        for f in frames:
            t = float(f)
            qs = [lay.QueryTimeSample(p.AppendProperty("xformOp:orient"), t) for p in self.segment_paths]
            tr = None if tr_path is None else lay.QueryTimeSample(tr_path, t)
            if tr is None or any(q is None for q in qs):
                continue
            got.append(int(f))
            rots.append([quat_array(q) for q in qs])
            roots.append(np.array(tr, float))
        n = len(self.segment_paths)
        return (
            np.array(got, int),
            np.array(rots, float).reshape(len(got), n, 4),
            np.array(roots, float).reshape(len(got), 3),
        )

    def write_root_translate(self, frame: int, value) -> None:
        """Author the root's ``xformOp:translate`` alone at ``frame`` (a pass over a solved track)."""
        self.make_specs()
        path = self.segment_paths[0].AppendProperty("xformOp:translate")
        self.layer.SetTimeSample(path, float(frame), Gf.Vec3d(*map(float, value)))
        pending = self._pending.get(int(frame))
        if pending is not None:
            pending.root_translate = np.array(value, float)

    # -- progress ------------------------------------------------------------
    def continue_journal(self) -> None:
        """Append later checkpoints to the journal of the recorded run (``track --resume``)."""
        rec = self.layer.customLayerData.get(PROGRESS_KEY) or {}
        self.journal_id = rec.get("journal") or None

    def checkpoint(
        self,
        *,
        first: int,
        last: int,
        done: int,
        options: dict,
        inputs: dict | None = None,
        complete: bool | None = None,
    ) -> None:
        """Record progress (frames ``first..done`` of ``first..last`` finished) and save.

        ``complete`` (default: ``done >= last``) says whether the whole track
        is finished; a two-way track is not until its backward pass is blended in.
        ``inputs``: the digests of the track's inputs
        (:func:`fauna_usd.incremental.input_record`), kept as the record's ``inputs``.

        The save is a journal chunk of the frames written since the last
        checkpoint when this writer has a journal open and ``done < last``;
        otherwise (the first checkpoint of a run, the end of the range)
        solve.usda is saved whole and the journal's chunks are removed.
        """
        complete = bool(done >= last) if complete is None else bool(complete)
        rec = {
            "first": int(first),
            "last": int(last),
            "lastFrame": int(done),
            "complete": complete,
            "options": options,
        }
        if inputs is not None:
            rec["inputs"] = inputs
        if self.journal_id is not None and done < last:
            self._write_chunk(rec)
        else:
            if done < last:
                self.journal_id = uuid.uuid4().hex[:16]
                rec["journal"] = self.journal_id
            else:
                self.journal_id = None
            self._set_record(rec)
            save_layer_atomically(self.layer)
            clear_journal(self.shot)
        self._pending = {}

    def _set_record(self, rec: dict) -> None:
        data = dict(self.layer.customLayerData)
        data[PROGRESS_KEY] = rec
        self.layer.customLayerData = data

    def _write_chunk(self, rec: dict) -> None:
        """The frames since the last checkpoint as one journal chunk (atomically)."""
        write_chunk(self.shot, self.journal_id, self._pending, rec)
        # The in-memory record follows, as a whole save would have written it.
        rec["journal"] = self.journal_id
        self._set_record(rec)


def read_lost(shot: Shot, snake_names, frame: int) -> dict:
    """``{name: (K,) bool}``: the points the tracker marked lost at ``frame``
    (``fauna:lost`` in solve.usda; snakes without a sample there are left out)."""
    layer, out = shot.layer("solve"), {}
    for n in snake_names:
        v = layer.QueryTimeSample(Sdf.Path(f"/Shot/Snakes/{n}").AppendProperty("fauna:lost"), float(frame))
        if v is not None:
            out[n] = np.array(v, bool)
    return out


def read_progress(shot: Shot) -> dict | None:
    """The progress record of the last track, or None.

    Of the in-memory layer: after :func:`recover_journal`, the journal's
    checkpoints included (:func:`journal_progress` reads them on disk).
    """
    rec = shot.layer("solve").customLayerData.get(PROGRESS_KEY)
    return dict(rec) if rec else None
