"""A generated shot with known motion, like the paper's Figure 1, for tracker tests.

A planar chain of three ellipsoid segments (root ``a`` -> ``b`` -> ``c``)
translates and bends in the image plane. The plates are real pyrender
renders (fauna_usd.render) over a cluttered background; the shot is made by
the real ingest; keys sit at the first and last frame only (so key
interpolation alone misses the bend in between), and snakes at frame 1 run
around the free ends and along the middle segment (:data:`SNAKES`), anchored
there to their segments.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Vt

from fauna_usd import rotations as rot
from fauna_usd.contours.snap import snap_to_edges
from fauna_usd.images import write_image
from fauna_usd.ingest import ingest
from fauna_usd.kinematics import forward_kinematics
from fauna_usd.models import model_from_table
from fauna_usd.prep import prepare
from fauna_usd.projection import ImagePlane
from fauna_usd.render import ShadedRenderer, cluttered_background
from fauna_usd.stage import snakes as S
from fauna_usd.stage.model_io import write_model_asset
from fauna_usd.stage.shot import Shot, anchors_path
from fauna_usd.stage.snakes import prep_settings

W, H, UPP = 320, 240, 0.00625
# name, parent, offset, axis, length, chain, influence, radii (across, along, across)
TABLE = [
    ("a", None, (-0.55, 0.05, 0.0), (1, 0, 0), 0.45, "", "own", (0.09, 0.24, 0.09)),
    ("b", "a", (0.45, 0.0, 0.0), (1, 0, 0), 0.38, "", "own", (0.07, 0.20, 0.07)),
    ("c", "b", (0.38, 0.0, 0.0), (1, 0, 0), 0.30, "", "own", (0.055, 0.16, 0.055)),
]


def figure_model():
    return model_from_table("figure", TABLE)


def true_motion(n: int):
    """Root translation ``(n, 3)`` and rotations ``(n, 3, 4)``: in-plane turns (degrees)
    that are far from linear in time, so key interpolation misses them."""
    t = np.linspace(0.0, 1.0, n)
    trans = np.stack([0.15 * t, 0.05 * np.sin(np.pi * t), np.zeros(n)], axis=1)
    ang = np.stack(
        [
            8.0 * np.sin(np.pi * t),  # root turns and comes back
            25.0 * np.sin(np.pi * t),  # b bends up to 25 degrees mid-shot
            -20.0 * np.sin(np.pi * t),
        ],
        1,
    )  # c bends the other way
    z = np.tile([0.0, 0.0, 1.0], (n, 3, 1))
    return trans, rot.from_axis_angle(z, np.radians(ang)), ang


def outline_points(model, wr, wp, plane: ImagePlane, segment: int, u_deg: np.ndarray):
    """Pixels on a segment's silhouette (exact: its outline ellipse) at outline angles
    ``u_deg`` (0: the distal tip, 90: the +across side, 180: the joint end)."""
    a = model.anatomy
    e = int(np.flatnonzero(a.segments == segment)[0])
    centre = wr[segment] @ a.centers[e] + wp[segment]
    axes = wr[segment] @ rot.to_matrix(a.orientations[e])
    along, across = axes[:, 1] * a.radii[e, 1], axes[:, 0] * a.radii[e, 0]
    u = np.radians(np.asarray(u_deg, float))[:, None]
    return plane.world_to_pixels(centre + np.cos(u) * along + np.sin(u) * across)


#: Snakes of the figure: (name, segment, outline angles). Only free ends are wrapped:
#: where two segments meet, their outlines overlap and hide each other.
SNAKES = [
    ("a_end", 0, np.linspace(60.0, 300.0, 11)),  # around the root's free end
    ("b_top", 1, np.linspace(125.0, 55.0, 6)),  # the middle segment's two sides
    ("b_bottom", 1, np.linspace(-125.0, -55.0, 6)),
    ("c_end", 2, np.linspace(-120.0, 120.0, 11)),  # around the free tip
]


def build(
    folder: Path, n: int = 24, *, seed: int = 0, motion=None, snakes=None, flow_along: float | None = None
) -> Path:
    """Render, ingest and set up the shot; return its folder. Also writes truth.npz.

    ``motion``: a function of ``n`` like :func:`true_motion` (the default); ``snakes``: a list
    like :data:`SNAKES` (the default); the root's snakes translate, the others do not;
    ``flow_along``: every snake's ``fauna:flowAlong`` (None: not authored, the default 1)."""
    folder = Path(folder)
    model = figure_model()
    h = model.hierarchy
    plane = ImagePlane(W, H, UPP)
    trans, rots, angles = (motion or true_motion)(n)
    bg = cluttered_background(W, H, seed=seed)
    plates = folder / "plates_src"
    plates.mkdir(parents=True, exist_ok=True)
    r = ShadedRenderer(model, plane)
    try:
        for k in range(n):
            wr, wp = forward_kinematics(h, rots[k], trans[k])
            rgb, mask = r.render(wr, wp)
            write_image(plates / f"fig.{k + 1:04d}.png", np.where(mask[..., None], rgb, bg))
    finally:
        r.close()
    asset = folder / "figure_model.usda"
    write_model_asset(model, asset)
    shot_dir = folder / "shot"
    ingest(plates / "fig.####.png", shot_dir, model=str(asset), units_per_pixel=UPP)
    shot = Shot.open(shot_dir)
    stage, setup = shot.stage, shot.layer("setup")
    with shot.editing("setup"):
        for f in (1, n):
            for i, p in enumerate(shot.segment_paths):
                q = rots[f - 1, i]
                stage.GetPrimAtPath(p).GetAttribute("fauna:keyRotation").Set(
                    Gf.Quatf(*map(float, (q[3], q[0], q[1], q[2]))), f
                )
            stage.GetPrimAtPath(shot.segment_paths[0]).GetAttribute("fauna:keyTranslation").Set(
                Gf.Vec3f(*map(float, trans[f - 1] + h.rest_offsets[0])), f
            )
    wr, wp = forward_kinematics(h, rots[0], trans[0])
    from fauna_usd.anchoring import make_anchors

    for sname, i, u in SNAKES if snakes is None else snakes:
        if True:
            name = h.names[i]
            # The user places points on the outline and snaps them to the edge
            # (sub-pixel), as fauna-usd snake snap does.
            px = outline_points(model, wr, wp, plane, i, u)
            px = snap_to_edges(px, prepare(shot.read_frame(1), prep_settings(shot.plate_prim)))
            S.add_snake(
                stage,
                setup,
                sname,
                1,
                px,
                plate_size=(W, H),
                frames=shot.frames,
                units_per_pixel=UPP,
                segment=name,
            )
            with shot.editing("setup"):  # only the root's snakes translate (paper 3.5.1)
                snake_prim = stage.GetPrimAtPath(f"/Shot/Snakes/{sname}")
                snake_prim.GetAttribute("fauna:translate").Set(i == 0)
                if flow_along is not None:
                    snake_prim.GetAttribute("fauna:flowAlong").Set(float(flow_along))
            segs, local = make_anchors(
                h, wr, wp, plane.pixels_to_world(px)[:, :2], designated=np.full(len(px), i)
            )
            with shot.editing("setup"):
                anc = stage.DefinePrim(anchors_path(sname), "FaunaAnchors")
                anc.CreateRelationship("fauna:snake").SetTargets([f"/Shot/Snakes/{sname}"])
                anc.GetAttribute("fauna:segments").Set(Vt.TokenArray([h.names[s] for s in segs]), 1)
                anc.GetAttribute("fauna:positions").Set(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)), 1)
    shot.save("setup")
    np.savez(folder / "truth.npz", trans=trans, rots=rots, angles=angles)
    return shot_dir
