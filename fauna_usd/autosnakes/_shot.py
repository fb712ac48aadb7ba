"""Placing and authoring automatic snakes on a shot (:func:`place_snakes`,
:func:`keyed_pose`, :func:`auto_snakes`); the stage layer and the visibility
are imported inside the functions (see :mod:`fauna_usd.autosnakes`)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..kinematics import forward_kinematics, interpolate_pose
from ._edges import DEFAULT_BAND, DEFAULT_SIDE_WEIGHT, EdgeSearch, _on_image_edges
from ._plan import DEFAULT_MIN_POINTS, designated_anchors, place_points, plan_snakes


def place_snakes(
    shot,
    layer_name: str,
    poses: dict,
    *,
    anchor_frames,
    segments=None,
    max_snakes=None,
    settings=None,
    edges: EdgeSearch | None = None,
    body=None,
    to_plate=None,
) -> list:
    """Plan snakes at the first anchor frame and author them in the shot's layer ``layer_name``.

    Parameters
    ----------
    shot : fauna_usd.stage.shot.Shot
    layer_name : str
        "setup" or "corrections" (the caller saves it).
    poses : dict
        ``{frame: (world_rot (N, 3, 3), world_pos (N, 3))}``, segment frames in
        world (world units) of the shot's model, of every frame that gets user points.
    anchor_frames : list of int
        Frames (among ``poses``) where the snakes are anchored; the first plans them.
    settings : dict, optional
        Per segment name fsnake switches ``{"translate": bool, "in_plane": bool,
        "out_of_plane": bool}``; default: the snake on the most proximal
        segment (fewest joints from the root) translates, all rotate in the
        image plane, none out of it.
    edges : EdgeSearch, optional
        Move the points of the first anchor frame from the model's outline
        onto the image's edge of the subject and snap them
        (:func:`find_image_edge`); points that find none are left out, and
        the snakes get ``fauna:insideSide`` (the model's side) and
        ``fauna:weight:side``. Default: on the model's outline (synthetic
        shots, whose images are the model's).

    Returns
    -------
    list of str
        Names of the snakes written (one per segment, named after it).
    """
    from ..occlusion import make_visibility
    from ..stage.snakes import clear_for_new_count, set_snake_params
    from ..stage.synth_io import set_anchors, write_snake_frame

    settings = settings or {}
    model, plane = shot.model, shot.plane
    bmodel, bposes = body if body is not None else (model, poses)
    h = model.hierarchy
    f0 = anchor_frames[0]
    wr0, wp0 = bposes[f0]
    vis = make_visibility(bmodel, plane)
    try:
        seg_img = vis.segment_image(wr0, wp0)
        plans = plan_snakes(bmodel, wr0, wp0, plane, seg_img, segments=segments, max_snakes=max_snakes)
    finally:
        vis.close()
    if edges is not None:
        plans = _on_image_edges(edges, model, wr0, wp0, plane, plans, DEFAULT_MIN_POINTS)
    depth = h.depths()
    proximal = min((p.segment for p, _ in plans), key=lambda s: depth[s], default=None)
    layer = shot.layer(layer_name)
    written = []
    with shot.editing(layer_name):
        for plan, pts0 in plans:
            sname = h.names[plan.segment]
            opts = {"translate": plan.segment == proximal, "in_plane": True, "out_of_plane": False}
            opts.update(settings.get(sname, {}))
            clear_for_new_count(shot.stage, layer, sname, len(pts0))
            for f, (wr, wp) in sorted(poses.items()):
                bwr, bwp = bposes[f]
                pts = pts0 if f == f0 else place_points(bmodel, bwr, bwp, plane, plan)
                if not np.all(np.isfinite(pts)):
                    continue  # foreshortened here: a user would place no points
                if to_plate is not None:
                    pts = to_plate(pts, bwr, bwp, plan.segment)
                pts = np.clip(pts, 0.0, [plane.width, plane.height])
                write_snake_frame(shot, layer, sname, f, pts, segment=sname, switches=opts)
                if edges is not None:
                    set_snake_params(
                        layer, sname, side=edges.side_weight, inside_side="left" if plan.side > 0 else "right"
                    )
                if f in anchor_frames:
                    anc = designated_anchors(model, wr, wp, plane, pts, plan.segment)
                    set_anchors(layer, sname, f, np.full(len(pts), h.index(sname)), anc, h.names)
            written.append(sname)
    return written


def keyed_pose(shot, frame: int):
    """World frames ``(world_rot, world_pos)`` of the shot's key poses interpolated at ``frame``."""
    from ..stage.keys import read_key_poses

    model = shot.model
    rk, tk = read_key_poses(shot.stage, shot.segment_paths)
    if not rk and tk is None:
        raise InputError(
            f"{shot.root_path}: the shot has no key poses; key a pose at frame {frame} first (fauna-usd key)"
        )
    rest = model.hierarchy.rest_offsets[0]
    tkeys = None if tk is None else (tk[0], tk[1] - rest)
    trans, rots = interpolate_pose(model.hierarchy, rk, tkeys, [frame])
    wr, wp = forward_kinematics(model.hierarchy, rots[0], trans[0])
    return wr, wp


def auto_snakes(
    shot_path,
    frame: int,
    *,
    segments=None,
    max_snakes: int | None = None,
    layer: str = "setup",
    band: float | None = DEFAULT_BAND,
    side_weight: float = DEFAULT_SIDE_WEIGHT,
) -> list:
    """``fauna-usd snake-auto``: snakes on the visible edges of the keyed pose at ``frame``.

    User points and anchors (designated segment = the snake's segment) are
    written at ``frame`` into ``layer`` ("setup" or "corrections"); a snake
    named after its segment is replaced there. With ``band`` (pixels; None:
    stay on the model's outline) each point is moved to the subject's image
    edge found within ``band`` px along its normal and snapped with the side
    term of weight ``side_weight`` (:class:`EdgeSearch`); points that find no
    edge are left out. Returns the snake names.
    """
    from ..stage.mattes_io import prepare_shot_frame
    from ..stage.shot import Shot

    if layer not in ("setup", "corrections"):
        raise InputError(f"--layer must be setup or corrections, got {layer!r}")
    if band is not None and not (np.isfinite(band) and band > 0):
        raise InputError(f"--band: got {band!r}, expected a positive width in pixels")
    if not (np.isfinite(side_weight) and 0.0 <= side_weight <= 1.0):
        raise InputError(f"--side-weight: got {side_weight!r}, expected 0 <= weight <= 1")
    shot = Shot.open(shot_path)
    f = shot.check_frame(frame)
    wr, wp = keyed_pose(shot, f)
    edges = None
    if band is not None:
        prepared = prepare_shot_frame(shot, f)  # with the frame's matte edges
        edges = EdgeSearch(prepared, band=float(band), side_weight=float(side_weight))
    names = place_snakes(
        shot, layer, {f: (wr, wp)}, anchor_frames=[f], segments=segments, max_snakes=max_snakes, edges=edges
    )
    shot.save(layer)
    return names
