"""Place fsnakes automatically on the visible segment edges of the keyed pose at a frame.

  fauna-usd snake-auto shots/sh010 --frame 1 --segments upperArmL,lowerArmL
  fauna-usd snake-auto shots/sh010 --frame 1 --max-snakes 6 --layer corrections
  fauna-usd snake-auto shots/sh010 --frame 1 --band 15      # search 15 px either side
  fauna-usd snake-auto shots/sh010 --frame 1 --on-model     # stay on the model's outline

--segments takes the model's segment names (the built-in human's: pelvis,
abdomen, chest, neck, head, clavicleL, upperArmL, lowerArmL, handL, thighL,
shinL, footL and the same ending in R; `fauna-usd key SHOT --list` prints a
shot's). A snake that exists already is placed again.

Key a pose at (or around) FRAME first: the pose there is interpolated from the
key poses. One snake per segment (named after it), along the long side of its
silhouette with more visible edge points, points about 10 px apart, each
anchored at FRAME to that segment. Default segments: limb and trunk segments
longer than 7% of the model height, longest first.

Then each point moves onto the subject's edge in the plate: along its normal,
within --band pixels (default 30) either side of the model's outline, the
strongest edge whose inside looks like the body there (the colour between
the segment's axis and its outline) and whose outside does not; then the
snake is snapped with the side term (--side-weight, default 1, written as the
snakes' fauna:weight:side; fauna:insideSide is the model's side). Points that
find no edge in the band are left out, not placed inside the body.
"""

from __future__ import annotations

from ._common import (
    add_layer,
    add_shot,
    bounded_float,
    frame_number,
    name_list,
    parser,
    positive_float,
    positive_int,
)


def main(argv=None) -> int:
    from ..autosnakes import auto_snakes
    from ..stage.lock import shot_lock

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--frame", type=frame_number, required=True, help="anchor frame")
    p.add_argument("--segments", type=name_list, help="comma-separated segment names (default: automatic)")
    p.add_argument("--max-snakes", type=positive_int(max=1000), help="at most this many snakes")
    p.add_argument(
        "--band",
        type=positive_float(max=1000.0),
        default=30.0,
        help="half-width of the edge search along the normals, pixels (default 30)",
    )
    p.add_argument(
        "--side-weight",
        type=bounded_float(min=0.0, max=1.0),
        default=1.0,
        help="side-term weight of the snap and of the snakes, 0..1 (default 1)",
    )
    p.add_argument(
        "--on-model",
        action="store_true",
        help="keep the points on the model's outline (no edge search, no snap)",
    )
    add_layer(p)
    a = p.parse_args(argv)
    with shot_lock(a.shot, "snake auto"):
        names = auto_snakes(
            a.shot,
            a.frame,
            segments=a.segments,
            max_snakes=a.max_snakes,
            layer=a.layer,
            band=None if a.on_model else a.band,
            side_weight=a.side_weight,
        )
    print(f"placed {len(names)} snakes at frame {a.frame}: {', '.join(names) or '(none)'}")
    return 0
