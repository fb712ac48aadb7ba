"""Write review material: overlay frames like the paper's Figure 3, an mp4, curve plots.

  fauna-usd preview shots/sh010 --out review
  fauna-usd preview shots/sh010 --out review_keys --frames 1:4 --no-video

DIR/overlay.####.png: the plate with the model's ellipsoid outlines, the
snakes, anchors with lines to their segment axes, hidden points crossed.
The outlines are the solved pose where solve.usda has the frame (labelled
"solved"), else the pose interpolated from the key poses (labelled "keys"),
so a key pose can be checked before any snake or track exists.
DIR/overlay.mp4: the same as a video (mp4v). DIR/curves_<segment>.png: joint
angles (raw, and filtered when fauna-usd filter has run); DIR/root.png.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..images import write_image
from ..kinematics import forward_kinematics
from ..preview import draw_overlay, ellipse_outlines, euler_curves, nearest_axis_points, plot_curves
from ._common import Progress, add_shot, frame_range, parser, path_text
from ._outputs import check_output_dir
from .track import parse_frames


def _array(attr, t):
    v = attr.Get(t) if attr and attr.HasAuthoredValue() else None
    return None if v is None else np.array(v)


def main(argv=None) -> int:
    import cv2

    from ..stage import keys as K
    from ..stage.filter_io import solved_frames
    from ..stage.model_io import read_poses, segment_colors
    from ..stage.shot import Shot, anchors_path
    from ..stage.sparse import held_value, sparse_samples

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--out", type=path_text, required=True, metavar="DIR")
    p.add_argument(
        "--frames", type=frame_range, metavar="A:B", help="frame range, inclusive (default: the shot)"
    )
    p.add_argument("--no-video", action="store_true", help="skip the mp4")
    a = p.parse_args(argv)
    shot = Shot.open(a.shot)
    check_output_dir(a.out, option="--out", shot=shot, create=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    frames = list(parse_frames(a.frames, shot) or shot.frames)
    solved = set(solved_frames(shot)) if shot.segment_paths else set()
    model = shot.model
    h = model.hierarchy
    colors = segment_colors(len(h))[model.anatomy.segments]
    plane = shot.plane
    snakes = shot.snake_prims()
    writer = None
    prog = Progress("preview")
    seg_index = {n: i for i, n in enumerate(h.names)}
    rkeys, tkeys = K.read_key_poses(shot.stage, shot.segment_paths)
    has_keys = bool(rkeys) or tkeys is not None
    for k, f in enumerate(frames):
        img = shot.read_frame(f)
        outlines = None
        anchors = {}
        source = ""
        if f in solved:
            tr, rots = read_poses(shot.stage, shot.segment_paths, [f])
            wr, wp = forward_kinematics(h, rots[0], tr[0] - h.rest_offsets[0])
            source = "solved"
        elif has_keys:  # no solve here: the key-interpolated pose
            t, r = K.key_pose(h, rkeys, tkeys, f)
            wr, wp = forward_kinematics(h, r, t)
            source = "keys"
        if source:
            outlines = ellipse_outlines(model, wr, wp, plane)
        snake_draw = {}
        for s in snakes:
            pts = _array(s.GetAttribute("fauna:points"), f)
            if pts is None:  # not tracked here: show the user's points of this frame, if any
                user = sparse_samples(s.GetAttribute("fauna:userPoints")).get(float(f))
                pts = None if user is None else np.array(user)
            if pts is None or len(pts) == 0:
                continue
            vis = _array(s.GetAttribute("fauna:visible"), f)
            lost = _array(s.GetAttribute("fauna:lost"), f)
            snake_draw[s.GetName()] = (pts, vis, lost)
            anc = shot.stage.GetPrimAtPath(anchors_path(s.GetName()))
            if outlines is not None and anc:
                aw = _array(anc.GetAttribute("points"), f)
                seg_names = held_value(sparse_samples(anc.GetAttribute("fauna:segments")), f)
                if aw is not None and seg_names is not None and len(aw) == len(seg_names):
                    segs = np.array([seg_index.get(str(n), -1) for n in seg_names])
                    near = nearest_axis_points(wr, wp, h, segs, aw)
                    anchors[s.GetName()] = (plane.world_to_pixels(aw), plane.world_to_pixels(near))
        over = draw_overlay(
            img,
            plane=plane,
            outlines=outlines,
            outline_colors=colors,
            snakes=snake_draw,
            anchors=anchors,
            label=f"frame {f} {source}".strip(),
        )
        write_image(out / f"overlay.{f:04d}.png", over)
        if not a.no_video:
            if writer is None:
                writer = cv2.VideoWriter(
                    str(out / "overlay.mp4"),
                    cv2.VideoWriter_fourcc(*"mp4v"),
                    shot.fps,
                    (over.shape[1], over.shape[0]),
                )
            writer.write(cv2.cvtColor(over, cv2.COLOR_RGB2BGR))
        prog(k + 1, len(frames))
    if writer is not None:
        writer.release()
    plots = 0
    if solved:
        sf = np.array(sorted(solved))
        tr, rots = read_poses(shot.stage, shot.segment_paths, sf)
        has_filtered = (
            shot.stage.GetPrimAtPath(shot.segment_paths[0])
            .GetAttribute("fauna:filtered:orient")
            .HasAuthoredValue()
        )
        if has_filtered:
            ftr, frots = read_poses(shot.stage, shot.segment_paths, sf, filtered=True)
        curves = {"raw": (tr, "XYZ", "-")}
        if has_filtered:
            curves["filtered"] = (ftr, "XYZ", "--")
        plot_curves(sf, curves, out / "root.png", title="root position", ylabel="world units")
        plots += 1
        for i, name in enumerate(h.names):
            c = {"raw": (euler_curves(rots[:, i]), "XYZ", "-")}
            if has_filtered:
                c["filtered"] = (euler_curves(frots[:, i]), "XYZ", "--")
            plot_curves(
                sf, c, out / f"curves_{name}.png", title=f"{name} joint angles (Rz Ry Rx)", ylabel="degrees"
            )
            plots += 1
    print(
        f"wrote {len(frames)} overlays{'' if a.no_video else ' and overlay.mp4'} and {plots} plots to {out}"
    )
    return 0
