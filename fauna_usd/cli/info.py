"""Print a summary of a shot: frames, plate size, rate, mattes, model, snakes and keys.

fauna-usd info shots/sh010
fauna-usd info shots/sh010 --json
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from ._common import add_shot, parser

if TYPE_CHECKING:
    from ..stage.shot import Shot


def summary(shot: Shot) -> dict:
    """The facts ``info`` prints, as a dict."""
    from ..stage.mattes_io import matte_paths
    from ..stage.sparse import sparse_samples

    model = shot.model
    key_frames = set()
    for p in shot.segment_paths:
        prim = shot.stage.GetPrimAtPath(p)
        key_frames |= set(sparse_samples(prim.GetAttribute("fauna:keyRotation")))
        key_frames |= set(sparse_samples(prim.GetAttribute("fauna:keyTranslation")))
    snakes = {}
    for s in shot.snake_prims():
        user = sparse_samples(s.GetAttribute("fauna:userPoints"))
        snakes[s.GetName()] = {
            "user_frames": [int(t) for t in user],
            "points": len(next(iter(user.values()))) if user else 0,
            "tracked_frames": len(s.GetAttribute("fauna:points").GetTimeSamples()),
        }
    solved = shot.stage.GetPrimAtPath(shot.segment_paths[0]).GetAttribute("xformOp:orient")
    return {
        "shot": str(shot.root_path),
        "frames": [shot.frames.start, shot.frames.stop - 1],
        "frame_count": len(shot.frames),
        "size": [shot.plane.width, shot.plane.height],
        "fps": shot.fps,
        "units_per_pixel": shot.plane.units_per_pixel,
        "model": model.name,
        "segments": len(model.hierarchy),
        "ellipsoids": len(model.anatomy),
        "snakes": snakes,
        "key_frames": sorted(int(k) for k in key_frames),
        "solved_frames": solved.GetNumTimeSamples(),
        "matte_frames": len(matte_paths(shot)),
    }


def main(argv=None) -> int:
    from ..stage.shot import Shot

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = p.parse_args(argv)
    s = summary(Shot.open(a.shot))
    if a.json:
        print(json.dumps(s, indent=2))
        return 0
    print(f"shot      {s['shot']}")
    print(f"frames    {s['frames'][0]}..{s['frames'][1]} ({s['frame_count']} frames) at {s['fps']:g} fps")
    print(f"plate     {s['size'][0]}x{s['size'][1]} px, {s['units_per_pixel']:.6g} units/px")
    print(f"mattes    {s['matte_frames']} frames")
    print(f"model     {s['model']}: {s['segments']} segments, {s['ellipsoids']} ellipsoids")
    print(f"keys      {len(s['key_frames'])} key frames {s['key_frames'][:10]}")
    print(f"snakes    {len(s['snakes'])}")
    for name, d in s["snakes"].items():
        print(
            f"  {name:16s} {d['points']} points, user frames {d['user_frames'][:8]}, "
            f"{d['tracked_frames']} tracked frames"
        )
    print(f"solved    {s['solved_frames']} frames")
    return 0
