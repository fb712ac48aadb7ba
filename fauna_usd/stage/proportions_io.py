"""Segment proportions on the stage: ``fauna:lengthScale`` / ``fauna:widthScale`` opinions.

Both are ``uniform float`` attributes of FaunaSegment, fallback 1
(:mod:`fauna_usd.proportions` says what they stretch). They are setup
opinions, authored sparsely (only the segments the user scaled) as ``over``
specs on ``/Shot/Creature/...`` in setup.usda or corrections.usda, never in
the model asset (model.usda): the stronger layer wins as for any uniform
value. :func:`fauna_usd.stage.model_io.read_model` applies them, so every
reader of a shot's model (the tracker, anchor, key, preview, export, eval)
sees the scaled creature.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd

from ..errors import InputError
from .values import read_float

LENGTH_SCALE = "fauna:lengthScale"
WIDTH_SCALE = "fauna:widthScale"


def read_scales(segment_prims: list) -> tuple[np.ndarray, np.ndarray]:
    """Composed ``(length (N,), width (N,))`` scales of the segment prims (1 where unauthored)."""
    out = np.ones((2, len(segment_prims)))
    for i, prim in enumerate(segment_prims):
        for k, name in enumerate((LENGTH_SCALE, WIDTH_SCALE)):
            attr = prim.GetAttribute(name)
            if attr and attr.Get() is not None:
                out[k, i] = read_float(attr)  # StageError naming prim.attribute when not a number
    return out[0], out[1]


def authored_in(stage: Usd.Stage, segment_paths: list) -> dict:
    """``{segment index: [layer file names]}`` of the segments with authored scales."""
    out = {}
    for i, p in enumerate(segment_paths):
        prim = stage.GetPrimAtPath(p)
        names = set()
        for n in (LENGTH_SCALE, WIDTH_SCALE):
            attr = prim.GetAttribute(n)
            if attr and attr.HasAuthoredValue():
                names |= {s.layer.GetDisplayName() for s in attr.GetPropertyStack()}
        if names:
            out[i] = sorted(names)
    return out


def write_scales(layer: Sdf.Layer, segment_paths: list, scales: dict) -> int:
    """Author ``{segment index: (length, width)}`` as uniform opinions in ``layer``.

    A value of None leaves that attribute as it is. Returns the number of
    attribute values written. ``layer`` is setup.usda or corrections.usda.
    """
    n = len(segment_paths)
    todo = []
    for i, (length, width) in scales.items():
        if not 0 <= int(i) < n:
            raise InputError(f"segment index {i} is not in 0..{n - 1}")
        for name, v in ((LENGTH_SCALE, length), (WIDTH_SCALE, width)):
            if v is not None:
                todo.append((segment_paths[int(i)], name, float(v)))
    for path, name, _ in todo:  # specs first, values in one change block
        spec = layer.GetPrimAtPath(path) or Sdf.CreatePrimInLayer(layer, path)
        if name not in spec.attributes:
            Sdf.AttributeSpec(spec, name, Sdf.ValueTypeNames.Float, Sdf.VariabilityUniform)
    with Sdf.ChangeBlock():
        for path, name, v in todo:
            layer.GetAttributeAtPath(path.AppendProperty(name)).default = v
    return len(todo)


#: Spacing of the matte outline's points for the fit, pixels.
MATTE_OUTLINE_SPACING = 4.0


def matte_outline(shot, frame: int):
    """Pixels ``(P, 2)`` on the outline of the shot's matte at ``frame``, or None.

    None when the frame has no matte (:mod:`fauna_usd.stage.mattes_io`).
    Otherwise points every :data:`MATTE_OUTLINE_SPACING` px along the outer
    contours (``cv2.findContours``) of the matte's subject regions (matte
    above 0.5), leaving out points within 2 px of the plate's border (where
    the subject leaves the frame the border is no outline); :func:`fit_inputs`
    gives them segment :data:`fauna_usd.proportions_fit.ANY`, so the fit pulls
    the model's outline onto them beside the snakes' points.
    """
    import cv2

    from .mattes_io import read_shot_matte

    m = read_shot_matte(shot, frame)
    if m is None:
        return None
    cs, _ = cv2.findContours((m > 0.5).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out = []
    h, w = m.shape
    for c in cs:
        c = c.reshape(-1, 2).astype(float) + 0.5
        if len(c) < 3:
            continue
        c = np.vstack([c, c[:1]])
        s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
        t = np.arange(0.0, s[-1], MATTE_OUTLINE_SPACING)
        out.append(np.stack([np.interp(t, s, c[:, 0]), np.interp(t, s, c[:, 1])], axis=1))
    if not out:
        return None
    p = np.concatenate(out)
    keep = (p[:, 0] > 2) & (p[:, 0] < w - 2) & (p[:, 1] > 2) & (p[:, 1] < h - 2)
    return p[keep] if keep.any() else None


def fit_inputs(shot, frames) -> tuple[list, list, list, list]:
    """What :func:`fauna_usd.proportions_fit.fit_proportions` needs from ``shot`` at key ``frames``.

    Per frame: the key pose (interpolated keys there; the frame must hold a
    key), the world X, Y of every snake's user points at the frame, and each
    point's segment: the snake's ``fauna:segment`` when it names one, else
    its anchors when the frame is an anchor frame, else the segment whose
    projected axis is nearest (at the current proportions). World-anchored
    points are left out; the matte's outline (:func:`matte_outline`) is added
    with segment ANY.

    Returns
    -------
    poses, points_xy, segments, counts : list
        ``counts`` is ``{snake name: points}`` per frame.
    """
    from ..anchoring import WORLD, make_anchors
    from ..kinematics import forward_kinematics
    from ..proportions_fit import ANY
    from .anchors import WORLD_NAME, read_anchor_frames
    from .keys import key_pose, read_key_poses
    from .snakes import snake_prims, user_points

    h = shot.model.hierarchy
    idx = {name: i for i, name in enumerate(h.names)}
    rk, tk = read_key_poses(shot.stage, shot.segment_paths)
    keyed = {int(t) for kt, _ in rk.values() for t in kt} | (
        {int(t) for t in tk[0]} if tk is not None else set()
    )
    poses, pts, segs, counts = [], [], [], []
    for f in frames:
        f = shot.check_frame(f)
        if f not in keyed:
            raise InputError(
                f"frame {f} holds no key pose; key the pose there first "
                f"(fauna-usd key SHOT --frame {f}); key frames: "
                f"{', '.join(map(str, sorted(keyed))) or 'none'}"
            )
        t, r = key_pose(h, rk, tk, f)
        wr, wp = forward_kinematics(h, r, t)
        fp, fs, fc = [], [], {}
        for prim in snake_prims(shot.stage):
            up = user_points(prim).get(f)
            if up is None or not len(up):
                continue
            xy = shot.plane.pixels_to_world(up)[:, :2]
            seg_attr = prim.GetAttribute("fauna:segment")
            name = str(seg_attr.Get() or "") if seg_attr else ""
            if name and name != WORLD_NAME:
                if name not in idx:
                    raise InputError(f"{prim.GetPath()}.fauna:segment: unknown segment {name!r}")
                s = np.full(len(xy), idx[name])
            elif name == WORLD_NAME:
                continue
            else:
                anc = read_anchor_frames(shot.stage, prim.GetName(), idx).get(f)
                if anc is not None and len(anc[0]) == len(xy):
                    s = np.asarray(anc[0], int)
                else:
                    s = make_anchors(h, wr, wp, xy)[0]
            keep = s != WORLD
            fp.append(xy[keep])
            fs.append(s[keep])
            fc[prim.GetName()] = int(keep.sum())
        matte = matte_outline(shot, f)
        if matte is not None:
            fp.append(shot.plane.pixels_to_world(np.asarray(matte, float))[:, :2])
            fs.append(np.full(len(matte), ANY))
            fc["matte"] = len(matte)
        poses.append((t, r))
        pts.append(np.concatenate(fp) if fp else np.zeros((0, 2)))
        segs.append(np.concatenate(fs) if fs else np.zeros(0, int))
        counts.append(fc)
    return poses, pts, segs, counts


def matte_interior(shot, frame: int, spacing: float = 2 * MATTE_OUTLINE_SPACING):
    """World X, Y ``(Q, 2)`` of the points of a ``spacing``-pixel grid inside the matte at ``frame``.

    None when the frame has no matte or the matte (above 0.5) holds no grid
    point. :func:`fauna_usd.proportions_fit.fit_proportions` (its
    ``interior``) wants the model to cover them: at a frame where limbs lie
    against the body the outline shows no edge between them, and what the
    matte holds inside is still body.
    """
    from .mattes_io import read_shot_matte

    m = read_shot_matte(shot, frame)
    if m is None:
        return None
    h, w = m.shape
    gx, gy = np.meshgrid(np.arange(spacing / 2, w, spacing), np.arange(spacing / 2, h, spacing))
    inside = m[gy.astype(int), gx.astype(int)] > 0.5
    if not inside.any():
        return None
    return shot.plane.pixels_to_world(np.stack([gx[inside], gy[inside]], axis=1))[:, :2]
