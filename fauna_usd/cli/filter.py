"""Filter the solved motion curves; the filtered curves are kept beside the raw ones.

  fauna-usd filter shots/sh010 --mean 3         # the paper's mean filter, K frames (odd)
  fauna-usd filter shots/sh010 --savgol 5,2      # Savitzky-Golay, window W, order P
  fauna-usd filter shots/sh010 --gaussian 1.5    # Gaussian on the rotation group, SIGMA frames

Each run replaces the filtered curves of the previous one.

Rotations are filtered on the rotation group (tangent-space average of
sign-continuous quaternions), translations per component. Results go to
fauna:filtered:orient / fauna:filtered:translate in solve.usda; the raw
solve is untouched. export --filtered uses them.
"""

from __future__ import annotations

from ..filters import make_weights
from ._common import add_shot, bounded_int, parser, positive_float, positive_int

#: Widest filter window, frames (wider only averages the whole shot away, slowly).
MAX_WINDOW = 10_001
#: Largest Gaussian sigma, frames.
MAX_SIGMA = 1000.0


def savgol_spec(text) -> tuple[int, int]:
    """An argparse type: ``"W,P"``, window ``1 <= W <= MAX_WINDOW`` and order ``0 <= P < W``."""
    import argparse

    parts = str(text).split(",")
    expected = f"W,P integers, window 1..{MAX_WINDOW} and order 0 <= P < W"
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{text!r}: expected {expected}")
    w = bounded_int(min=1, max=MAX_WINDOW, what="a window")(parts[0])
    order = bounded_int(min=0, max=MAX_WINDOW - 1, what="an order")(parts[1])
    if order >= w:
        raise argparse.ArgumentTypeError(f"{text!r}: expected {expected}")
    return w, order


def main(argv=None) -> int:
    from ..stage.filter_io import write_filtered
    from ..stage.lock import shot_lock
    from ..stage.shot import Shot

    p = parser(__name__, __doc__)
    add_shot(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument(
        "--mean", type=positive_int(max=MAX_WINDOW), metavar="K", help="mean filter of K frames (odd)"
    )
    g.add_argument(
        "--gaussian", type=positive_float(max=MAX_SIGMA), metavar="SIGMA", help="Gaussian, sigma in frames"
    )
    g.add_argument(
        "--savgol", type=savgol_spec, metavar="W,P", help="Savitzky-Golay window and polynomial order"
    )
    a = p.parse_args(argv)
    if a.mean is not None:
        w, desc = make_weights("mean", width=a.mean), f"mean width={a.mean}"
    elif a.gaussian is not None:
        w, desc = make_weights("gaussian", sigma=a.gaussian), f"gaussian sigma={a.gaussian:g}"
    else:
        win, order = a.savgol
        w, desc = make_weights("savgol", width=win, order=order), f"savgol window={win} order={order}"
    shot = Shot.open(a.shot)
    with shot_lock(shot, "filter"):
        n = write_filtered(shot, w, desc)
    print(f"filtered {n} frames ({desc}) into {shot.layer('solve').realPath}")
    return 0
