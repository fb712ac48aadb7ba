"""Add or make the subject's mattes of a shot: a roto sequence, a screen keyer or a background model.

  fauna-usd matte shots/sh010 --key blue
  fauna-usd matte shots/sh010 --key green --threshold 0.3
  fauna-usd matte shots/sh010 --background --method median
  fauna-usd matte shots/sh010 --from roto/m.####.png
  fauna-usd matte shots/sh010 --weight 0.5
  fauna-usd matte shots/sh010 --show
  fauna-usd matte shots/sh010 --clear

A matte is 1 on the subject and 0 on the background, one per frame, the
plate's size. The shot keeps them as files under SHOT/mattes/, named on the
plate prim by the time-sampled asset fauna:matte in setup.usda (usdview and
other layers see them); a new set replaces the old one. Mattes are optional:
without them every verb works as before.

--from PATTERN: a studio's roto or keyer output (a pattern or a folder like
ingest's plates, numbered like the plate's frames: a video plate's from 1),
one for every frame of the shot and of the plate's size; the file's alpha
channel if it has one, else its first channel. (ingest --mattes does the
same while ingesting.)

--key blue|green: a colour-difference keyer (screen channel minus the larger
other one), thresholded by Otsu's method over a few frames of the shot
together unless --threshold T (0..1) is given, then a 3 px opening and
regions under 0.1 % of the frame dropped (fauna_usd.mattes.key).

--background: for a locked-off camera only, a background model learned from
the shot's own frames (--method median, the default: the temporal median of
--samples frames spread over the shot, 25; mog2: the background image of
OpenCV's MOG2 subtractor after every frame), a pixel differing from it by
more than Otsu's threshold is subject (fauna_usd.mattes.background). The subject must move: where she
stays for most of the shot she becomes background.

What the mattes do: the snakes' edge image gains the matte's outline
(fauna:prep:matteWeight, default 1: as strong as the frame's strongest image
edge; --weight W sets it, 0 turns the mattes off for the snakes), in track,
snake snap and snake auto; model --fit pulls the model's outline onto the
matte's.

--show prints how many frames have a matte and the weight; --clear removes them.
"""

from __future__ import annotations

from ..errors import InputError
from ._common import Progress, add_shot, bounded_float, parser, path_text, positive_int


def main(argv=None) -> int:
    from ..stage import mattes_io as mio
    from ..stage.lock import shot_lock
    from ..stage.shot import Shot

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument(
        "--from", dest="source", type=path_text, metavar="PATTERN", help="matte sequence to copy in"
    )
    p.add_argument("--key", choices=("blue", "green"), help="key the plate's blue or green screen")
    p.add_argument(
        "--threshold",
        type=bounded_float(min=0.0, max=1.0),
        help="with --key: colour difference above which a pixel is screen, 0..1 (default: Otsu's)",
    )
    p.add_argument("--background", action="store_true", help="background model of a locked-off camera")
    p.add_argument(
        "--method",
        choices=("median", "mog2"),
        default="median",
        help="with --background: the model (default median)",
    )
    p.add_argument(
        "--samples",
        type=positive_int(max=10000),
        default=25,
        help="with --background: frames the median and the threshold are taken over (default 25)",
    )
    p.add_argument(
        "--weight",
        type=bounded_float(min=0.0, max=100.0),
        help="fauna:prep:matteWeight: the matte outline's weight in the snakes' edge image",
    )
    p.add_argument("--show", action="store_true", help="print the shot's mattes and weight")
    p.add_argument("--clear", action="store_true", help="remove the shot's mattes")
    a = p.parse_args(argv)
    makers = [x for x in (a.source, a.key, a.background or None, a.clear or None) if x]
    if len(makers) > 1:
        raise InputError("give one of --from, --key, --background and --clear at a time")
    if a.threshold is not None and not a.key:
        raise InputError("--threshold goes with --key")
    shot = Shot.open(a.shot)
    if a.show or (not makers and a.weight is None):
        if not a.show:
            raise InputError("nothing to do: give --from, --key, --background, --weight, --show or --clear")
        return _show(shot, mio)
    with shot_lock(shot, "matte"):
        if a.weight is not None:
            mio.set_matte_weight(shot, a.weight)
            print(f"fauna:prep:matteWeight = {a.weight:g}")
        if a.clear:
            print(f"removed the mattes of {mio.clear_shot_mattes(shot)} frames")
        elif a.source:
            n = mio.import_shot_mattes(shot, a.source)
            print(f"copied {n} mattes from {a.source} into {shot.dir / mio.MATTES_DIR}")
        elif a.key or a.background:
            n = mio.store_shot_mattes(shot, _made(shot, a), progress=Progress("matte"))
            print(f"wrote {n} mattes ({_what(a)}) into {shot.dir / mio.MATTES_DIR}")
    return 0


def _what(a) -> str:
    return f"{a.key}-screen key" if a.key else f"background model, {a.method}"


def _made(shot, a):
    """``(frame, matte)`` of every frame of the shot, by the keyer or the background model."""
    import numpy as np

    from ..mattes import background_mattes, key_threshold, screen_key

    frames = list(shot.frames)
    if a.background:
        yield from background_mattes(shot.read_frame, frames, method=a.method, samples=a.samples)
        return
    t = a.threshold
    if t is None:
        picks = sorted({frames[int(i)] for i in np.linspace(0, len(frames) - 1, min(10, len(frames)))})
        t = key_threshold([shot.read_frame(f) for f in picks], a.key)
        print(f"key threshold {t:.3f} (Otsu's, over {len(picks)} frames)")
    for f in frames:
        yield f, screen_key(shot.read_frame(f), a.key, threshold=t)


def _show(shot, mio) -> int:
    paths = mio.matte_paths(shot)
    w = shot.plate_prim.GetAttribute("fauna:prep:matteWeight").Get()
    if not paths:
        print(f"no mattes (fauna:prep:matteWeight {w:g})")
        return 0
    fr = sorted(paths)
    print(
        f"mattes at {len(fr)} of {len(shot.frames)} frames ({fr[0]}..{fr[-1]}), fauna:prep:matteWeight {w:g}"
    )
    print(f"  first: {paths[fr[0]]}")
    return 0
