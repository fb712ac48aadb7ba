"""Make a synthetic shot with known truth from a motion-capture clip.

  fauna-usd synth --motion take.bvh --out shots/syn01 --count 8 --step 2 --size 160x120 --keys-every 4
  fauna-usd track shots/syn01 --occlusion analytic     # then measure it with fauna-usd eval
  fauna-usd synth --motion take.bvh --out shots/syn02 --count 6 --size 160x120 --proportions 0.1 --perspective 35

An AMC clip takes its ASF with --skeleton (--motion 05_02.amc --skeleton 05.asf),
a DeepMimic motion its character file.

Renders the motion's ellipsoid model (one segment per joint) over a cluttered
background into plates/, sets up key poses every M frames from the motion and
fsnakes placed automatically on visible segment edges, anchored in the key
frames. The truth (poses at every frame) goes to SHOT_DIR/truth.usda, outside
the shot's layer stack; compare a solve with `fauna-usd eval SHOT --truth`.
Motion frame start + k*step is shot frame 1 + k; the view (front: motion X
right; side: motion Z right; auto: the more planar of the two) and the plate
scale follow the rule in fauna_usd/synth.py.

Honest tests of the tracker: --proportions P renders a body whose segment
lengths and widths differ from the shot's model by seeded factors in
[1-P, 1+P] (left/right pairs equal; the shot gets the unscaled model, the
truth the body), and --perspective MM renders through a perspective lens of
that 35 mm-equivalent focal length (the shot and its tracker stay
orthographic; the truth stays the 3D joints).
"""

from __future__ import annotations

import argparse
import math

from ._common import (
    MAX_FRAME,
    Progress,
    bounded_float,
    name_arg,
    name_list,
    nonneg_float,
    nonneg_int,
    parser,
    path_text,
    positive_float,
    positive_int,
)
from ._outputs import check_new_shot_dir

#: Largest plate side, pixels (8K); every frame is rendered at this size.
MAX_SIDE = 8192


def plate_size(text) -> tuple[int, int]:
    """An argparse type: ``"WxH"``, each side 16..MAX_SIDE pixels."""
    expected = f"WxH pixels like 320x240, each side 16..{MAX_SIDE}"
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected {expected}") from None
    if not (16 <= w <= MAX_SIDE and 16 <= h <= MAX_SIDE):
        raise argparse.ArgumentTypeError(f"{text!r}: expected {expected}")
    return w, h


def view(text) -> str:
    """An argparse type: front, side, auto, or a finite angle in degrees within +-3600."""
    s = str(text).strip()
    if s in ("front", "side", "auto"):
        return s
    try:
        v = float(s)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and abs(v) <= 3600):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected front, side, auto or an angle in degrees within +-3600"
        )
    return s


def main(argv=None) -> int:
    from ..mocap import load_motion
    from ..synth import DEFAULT_BLUR, DEFAULT_MARGIN, DEFAULT_NOISE, synth

    p = parser(__name__, __doc__)
    p.add_argument(
        "--motion", type=path_text, required=True, help="motion file: .bvh, .amc or DeepMimic .txt"
    )
    p.add_argument("--skeleton", type=path_text, help="ASF of an AMC, or DeepMimic character file")
    p.add_argument("--out", type=path_text, required=True, metavar="SHOT_DIR", help="shot folder to create")
    p.add_argument(
        "--start", type=nonneg_int(max=MAX_FRAME), default=0, help="first motion frame, 0-based (default 0)"
    )
    p.add_argument(
        "--count", type=positive_int(max=MAX_FRAME), help="number of shot frames (default: to the end)"
    )
    p.add_argument(
        "--step", type=positive_int(max=MAX_FRAME), default=1, help="take every K-th motion frame (default 1)"
    )
    p.add_argument("--size", type=plate_size, default="320x240", help="plate size WxH (default 320x240)")
    p.add_argument(
        "--keys-every",
        type=positive_int(max=MAX_FRAME),
        metavar="M",
        help="key poses at frames 1, 1+M, ... (default: frame 1 only)",
    )
    p.add_argument(
        "--snakes",
        choices=("auto", "none"),
        default="auto",
        help="place fsnakes automatically (default auto)",
    )
    p.add_argument(
        "--snake-segments",
        type=name_list,
        help="comma-separated segments that get a snake "
        "(default: limb and trunk segments longer than 7%% of the model height)",
    )
    p.add_argument("--max-snakes", type=positive_int(max=1000), help="at most this many snakes")
    p.add_argument(
        "--snake-every",
        type=positive_int(max=MAX_FRAME),
        metavar="P",
        help="user points also at frames 1, 1+P, ... (default: key frames only)",
    )
    p.add_argument(
        "--view",
        type=view,
        default="front",
        help="front, side (motion Z to the right), auto (the more planar of the "
        "two) or an angle about Y in degrees (default front)",
    )
    p.add_argument(
        "--margin",
        type=bounded_float(min=0.0, max=0.45),
        default=DEFAULT_MARGIN,
        help=f"plate margin, fraction per side (default {DEFAULT_MARGIN})",
    )
    p.add_argument(
        "--blur",
        type=nonneg_float(max=100.0),
        default=DEFAULT_BLUR,
        help=f"plate blur sigma, pixels (default {DEFAULT_BLUR})",
    )
    p.add_argument(
        "--noise",
        type=nonneg_float(max=1.0),
        default=DEFAULT_NOISE,
        help=f"plate noise sigma, 0..1 (default {DEFAULT_NOISE})",
    )
    p.add_argument(
        "--seed", type=nonneg_int(max=2**32 - 1), default=0, help="background and noise seed (default 0)"
    )
    p.add_argument(
        "--name", type=name_arg, default="creature", help="model name in the shot (default creature)"
    )
    p.add_argument(
        "--proportions",
        type=bounded_float(min=0.0, max=0.5),
        default=0.0,
        metavar="P",
        help="body segment lengths and widths differ from the model's by up to this fraction (default 0)",
    )
    p.add_argument(
        "--perspective",
        type=positive_float(max=10000.0),
        metavar="MM",
        help="render through a perspective lens of this 35 mm-equivalent focal "
        "length (default: orthographic)",
    )
    p.add_argument(
        "--force", action="store_true", help="rebuild an existing shot folder (its corrections.usda is kept)"
    )
    a = p.parse_args(argv)
    check_new_shot_dir(a.out, option="--out", force=a.force)
    motion = load_motion(a.motion, a.skeleton)
    root = synth(
        motion,
        a.out,
        start=a.start,
        count=a.count,
        step=a.step,
        size=a.size,
        keys_every=a.keys_every,
        snakes=a.snakes,
        snake_segments=a.snake_segments,
        max_snakes=a.max_snakes,
        snake_every=a.snake_every,
        view=a.view,
        margin=a.margin,
        blur=a.blur,
        noise=a.noise,
        seed=a.seed,
        name=a.name,
        force=a.force,
        progress=Progress("synth"),
        proportions=a.proportions,
        perspective=a.perspective,
    )
    print(f"wrote {root} (truth: {root.parent / 'truth.usda'})")
    return 0
