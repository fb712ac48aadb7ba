"""Place fsnakes automatically on the visible segment edges of the keyed pose at a frame.

  fauna-usd snake-auto shots/sh010 --frame 1 --segments upperArmL,lowerArmL
  fauna-usd snake-auto shots/sh010 --frame 1 --max-snakes 6 --layer corrections

--segments takes the model's segment names (the built-in human's: pelvis,
abdomen, chest, neck, head, clavicleL, upperArmL, lowerArmL, handL, thighL,
shinL, footL and the same ending in R; `fauna-usd key SHOT --list` prints a
shot's). A snake that exists already is placed again.

Key a pose at (or around) FRAME first: the pose there is interpolated from the
key poses. One snake per segment (named after it), along the long side of its
silhouette with more visible edge points, points about 10 px apart, each
anchored at FRAME to that segment. Default segments: limb and trunk segments
longer than 7% of the model height, longest first.
"""
from __future__ import annotations

from ._common import add_layer, add_shot, frame_number, name_list, parser, positive_int


def main(argv=None) -> int:
    from ..autosnakes import auto_snakes
    from ..stage.lock import shot_lock

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--frame", type=frame_number, required=True, help="anchor frame")
    p.add_argument("--segments", type=name_list, help="comma-separated segment names (default: automatic)")
    p.add_argument("--max-snakes", type=positive_int(max=1000), help="at most this many snakes")
    add_layer(p)
    a = p.parse_args(argv)
    with shot_lock(a.shot, "snake auto"):
        names = auto_snakes(a.shot, a.frame, segments=a.segments, max_snakes=a.max_snakes, layer=a.layer)
    print(f"placed {len(names)} snakes at frame {a.frame}: {', '.join(names) or '(none)'}")
    return 0
