"""Hand the solved animation off to DCC tools: UsdSkel and BVH.

  fauna-usd export shots/sh010 --skel sh010_skel.usda --bvh sh010.bvh --filtered
  fauna-usd export shots/sh010 --bvh sh010_cm.bvh --bvh-scale 100    # centimetres

The UsdSkel file holds one SkelRoot with a Skeleton (joint names are the
segment names), its SkelAnimation and the ellipsoids as rigidly skinned
meshes; Blender, Maya and Houdini import it with its animation. --filtered
exports the curves written by fauna-usd filter. Both carry the creature's
proportions (fauna-usd model --scale / --fit): joint offsets, end sites and
meshes are the scaled model's, so the exported joints are where the tracked
model's joints are.
"""

from __future__ import annotations

from ..errors import InputError
from ._common import add_shot, parser, path_text, positive_float
from ._outputs import check_output_file

#: Largest --bvh-scale (1e3 turns kilometres into metres; beyond, lengths overflow a BVH reader).
MAX_BVH_SCALE = 1e6


def main(argv=None) -> int:
    from ..export.bvh import export_bvh
    from ..export.usdskel import export_usdskel
    from ..stage.filter_io import solved_frames
    from ..stage.metadata import meters_per_unit
    from ..stage.model_io import read_poses
    from ..stage.shot import Shot

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--skel", type=path_text, metavar="OUT.usda", help="UsdSkel file to write")
    p.add_argument("--bvh", type=path_text, metavar="OUT.bvh", help="BVH file to write")
    p.add_argument("--filtered", action="store_true", help="export the filtered curves")
    p.add_argument(
        "--bvh-scale",
        type=positive_float(max=MAX_BVH_SCALE),
        default=1.0,
        help="factor on BVH lengths (100 turns metres into centimetres; default 1)",
    )
    a = p.parse_args(argv)
    if not a.skel and not a.bvh:
        raise InputError("nothing to export: give --skel OUT.usda and/or --bvh OUT.bvh")
    shot = Shot.open(a.shot)
    outs = [
        check_output_file(path, option=opt, shot=shot, create_parent=opt == "--skel")
        for opt, path in (("--skel", a.skel), ("--bvh", a.bvh))
        if path
    ]
    if len(set(outs)) < len(outs):
        raise InputError(f"--skel {a.skel} and --bvh {a.bvh} are the same file")
    frames = solved_frames(shot)
    if not frames:
        raise InputError(f"{shot.root_path}: no solved frames to export; run fauna-usd track first")
    trans, rots = read_poses(shot.stage, shot.segment_paths, frames, filtered=a.filtered)
    model = shot.model
    if a.skel:
        export_usdskel(
            model,
            frames,
            trans,
            rots,
            a.skel,
            fps=shot.fps,
            meters_per_unit=meters_per_unit(shot.stage),
            name=shot.model_prim.GetName(),
        )
        print(f"wrote {a.skel} ({len(frames)} frames, {len(model.hierarchy)} joints)")
    if a.bvh:
        export_bvh(model, trans, rots, a.bvh, fps=shot.fps, scale=a.bvh_scale)
        print(f"wrote {a.bvh}")
    return 0
