"""Reading a shot's solve, its key poses and a truth.usda for :mod:`fauna_usd.evaluate`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

from ..errors import InputError, StageError
from ..evaluate import pose_errors, summarize, world_frames
from ..kinematics import interpolate_pose
from .filter_io import solved_frames
from .keys import read_key_poses
from .model_io import find_model_prim, read_model, read_poses
from .shot import Shot
from .usd_errors import usd_errors


def evaluate_shot(shot_path, truth_path) -> dict:
    """Errors of the tracked poses and of key interpolation against ``truth_path``.

    Returns a dict with ``joints``, ``metersPerUnit``, ``track`` (None when
    nothing is solved yet), ``filtered`` (the curves ``fauna-usd filter``
    wrote beside the raw solve, None when there are none; the model's
    ``fauna:filter`` says which filter in ``filter``; None and ``filter``
    "stale" when a later track re-solved frames the filter has not seen) and ``keys`` (None
    without key poses), each a :func:`fauna_usd.evaluate.summarize` record
    over the solved frames.
    """
    shot = Shot.open(shot_path)
    if not Path(truth_path).is_file():
        raise InputError(f"--truth {truth_path}: no such file")
    if Path(truth_path).resolve() in {
        Path(lay.realPath).resolve() for lay in shot.stage.GetUsedLayers() if lay.realPath
    }:
        raise InputError(
            f"--truth {truth_path} is a layer of the shot itself; give the "
            "truth.usda written by fauna-usd synth"
        )
    with usd_errors(f"--truth {truth_path}: USD cannot open it"):
        truth = Usd.Stage.Open(str(truth_path))
    if truth is None:
        raise InputError(f"{truth_path}: cannot open the truth stage")
    tmodel, tpaths = read_model(find_model_prim(truth))
    model, paths = shot.model, shot.segment_paths
    names = [n for n in model.hierarchy.names if n in tmodel.hierarchy.names]
    if not names:
        raise StageError(f"{truth_path}: its model shares no segment name with the shot's")
    si = np.array([model.hierarchy.index(n) for n in names])
    ti = np.array([tmodel.hierarchy.index(n) for n in names])
    mpu = float(UsdGeom.GetStageMetersPerUnit(shot.stage))
    if abs(mpu - UsdGeom.GetStageMetersPerUnit(truth)) > 1e-9:
        raise StageError(
            f"{truth_path}: metersPerUnit {UsdGeom.GetStageMetersPerUnit(truth)} "
            f"differs from the shot's {mpu}"
        )
    tstart, tend = int(truth.GetStartTimeCode()), int(truth.GetEndTimeCode())

    def against_truth(frames, root_x, rots):
        tr, tq = read_poses(truth, tpaths, frames)
        twr, twp = world_frames(tmodel, tr, tq)
        ewr, ewp = world_frames(model, root_x, rots)
        e = pose_errors(ewr[:, si], ewp[:, si], twr[:, ti], twp[:, ti], shot.plane, meters_per_unit=mpu)
        return summarize(e, frames, names)

    report = {
        "joints": names,
        "metersPerUnit": mpu,
        "track": None,
        "filtered": None,
        "filter": None,
        "keys": None,
    }
    solved = [f for f in solved_frames(shot) if tstart <= f <= tend]
    if solved:
        root_x, rots = read_poses(shot.stage, paths, solved)
        report["track"] = against_truth(solved, root_x, rots)
        filt = shot.model_prim.GetAttribute("fauna:filter")
        if filt and filt.HasAuthoredValue():
            have = shot.stage.GetPrimAtPath(paths[0]).GetAttribute("fauna:filtered:orient")
            have = {int(t) for t in have.GetTimeSamples()} if have else set()
            if set(solved) <= have:
                root_x, rots = read_poses(shot.stage, paths, solved, filtered=True)
                report["filtered"] = against_truth(solved, root_x, rots)
                report["filter"] = str(filt.Get())
            else:  # a later track re-solved frames the filter has not seen
                report["filter"] = "stale"
    rk, tk = read_key_poses(shot.stage, paths)
    if rk or tk:
        frames = solved or [f for f in shot.frames if tstart <= f <= tend]
        tkeys = None if tk is None else (tk[0], tk[1] - model.hierarchy.rest_offsets[0])
        trans, rots = interpolate_pose(model.hierarchy, rk, tkeys, frames)
        report["keys"] = against_truth(frames, trans + model.hierarchy.rest_offsets[0], rots)
    return report
