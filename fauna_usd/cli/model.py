"""Adjust the creature to the image: segment proportions and the plate's scale (section 3.3).

  fauna-usd model shots/sh010 --show
  fauna-usd model shots/sh010 --segment thighL --scale 1.1          # length only
  fauna-usd model shots/sh010 --segment upperArmR --scale 1.05,0.9  # length and width
  fauna-usd model shots/sh010 --all --scale 1,1
  fauna-usd model shots/sh010 --fit 1 --dry-run

--scale L[,W] sets (does not multiply) the segment's length scale L, along its
longitudinal axis, and its width scale W, across it: dimensionless factors,
0.1..10, 1 for the model as its asset has it. With one number only the length
changes and the width keeps its current value (1 unless set before): lengths
are what a model gets wrong first. --all sets every segment (--all --scale
1.1,1.1 makes the whole creature 10 % bigger about its root). What a scale
stretches: the children's joints (rest offsets), the segment's length and its
ellipsoids (the stretch is W across and L along the axis, in the segment
frame); the model asset (model.usda) is never touched: the scales are sparse
opinions fauna:lengthScale / fauna:widthScale on /Shot/Creature/... in
setup.usda before the first track and in corrections.usda after it (--layer
chooses). Every verb then reads the scaled creature (track, anchor, preview,
export: the exported skeleton has the scaled offsets).

Anchors are positions in their segment's frame: they do not stretch with it.
With --reanchor every anchor frame is anchored again with the new proportions
(as fauna-usd anchor --frame F does), into the same layer; otherwise the verb
says which frames hold anchors made before the change.

--fit F estimates every segment's scales at frame F from the snakes' user
points there (contour points on the body's edges) and the matte's outline
against the silhouette outline of the model at the key pose of F: a bounded
least-squares fit (fauna_usd.proportions_fit.fit_proportions), prints the
fitted scales and authors them (--dry-run only prints). Key the pose at F
first. A key made by eye is a few pixels off; the fit corrects it in the
plate with the scales (the root shifted up to 10 px, each segment turned up
to 11.5 degrees about its joint, each at a cost) and authors the corrected
key at F beside the scales (into the same layer), so the scales are not
widened to make up for a misplaced segment; --keep-key holds the key as it
is (and fits the scales at it). The fit
assumes the tracker's orthographic plate: through a strong perspective lens it
takes the magnification of the parts nearer the camera for proportions
(benchmarks/BENCHMARKS.md, honest synthetic shots).

--units-per-pixel U changes the plate's scale (world units one pixel covers)
without re-ingesting: the plate, its camera, and the root's translation keys
(scaled by U_new / U_old, so the creature keeps its place on the plate) are
updated; keys, snakes, user points and every other setup stay. Solved frames
are stale afterwards: track again.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ._common import add_shot, bounded_float, name_arg, parser, path_text


def parse_scale(text: str) -> tuple[float, float | None]:
    """``"L"`` -> ``(L, None)``; ``"L,W"`` -> ``(L, W)``; InputError names the expected form."""
    parts = text.replace(" ", "").split(",")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise InputError(
            f"--scale {text!r}: expected L or L,W (numbers, for example 1.1 or 1.1,0.9)"
        ) from None
    if len(vals) not in (1, 2):
        raise InputError(f"--scale {text!r}: expected L or L,W (one or two numbers)")
    return vals[0], (vals[1] if len(vals) == 2 else None)


def _scale_arg(text: str) -> tuple[float, float | None]:
    """The argparse type of ``--scale``: :func:`parse_scale`, finite values only."""
    import argparse

    try:
        length, width = parse_scale(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not all(np.isfinite(v) for v in (length, width) if v is not None):
        raise argparse.ArgumentTypeError(f"--scale {text!r}: expected finite numbers")
    return length, width


def default_layer(shot) -> str:
    """``setup`` before the shot's first track, ``corrections`` once solve.usda has frames."""
    from ..stage.filter_io import solved_frames

    return "corrections" if solved_frames(shot) else "setup"


def show(shot) -> int:
    from ..stage.model_io import read_model, segment_prims
    from ..stage.proportions_io import authored_in, read_scales

    segs = segment_prims(shot.model_prim)
    length, width = read_scales(segs)
    base = read_model(shot.model_prim, proportions=False)[0].hierarchy
    h = shot.model.hierarchy
    where = authored_in(shot.stage, shot.segment_paths)
    print(f"{'segment':<16} {'length':>7} {'width':>7} {'length (world units)':>22}  authored in")
    for i, name in enumerate(h.names):
        print(
            f"{name:<16} {length[i]:7.3f} {width[i]:7.3f} "
            f"{base.lengths[i]:10.4f} -> {h.lengths[i]:8.4f}  {', '.join(where.get(i, [])) or '-'}"
        )
    print(f"plate: {shot.plane.units_per_pixel:.6g} world units per pixel")
    return 0


def anchor_frames(shot) -> list:
    """Every frame that holds anchors of some snake."""
    from ..stage.anchors import read_anchor_frames
    from ..stage.snakes import snake_prims

    idx = {n: i for i, n in enumerate(shot.model.hierarchy.names)}
    frames = set()
    for prim in snake_prims(shot.stage):
        frames |= {int(f) for f in read_anchor_frames(shot.stage, prim.GetName(), idx)}
    return sorted(frames)


def after_change(shot_path, layer: str, reanchor: bool) -> None:
    """Re-anchor (or tell about the anchors made before the change)."""
    from ..stage.shot import Shot
    from .anchor import anchor_frame

    shot = Shot.open(shot_path)
    frames = anchor_frames(shot)
    if not frames:
        return
    if not reanchor:
        print(
            f"note: anchors at frames {', '.join(map(str, frames))} were made with the old "
            "proportions and do not stretch; re-anchor them (--reanchor, or fauna-usd anchor "
            "SHOT --frame F)"
        )
        return
    for f in frames:
        for line in anchor_frame(shot, f, layer):
            print(line)
    shot.save(layer)


def main(argv=None) -> int:
    from ..stage.lock import shot_lock
    from ..stage.shot import Shot

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--segment", type=name_arg, help="segment whose scales --scale sets")
    p.add_argument("--all", action="store_true", help="--scale sets every segment")
    p.add_argument(
        "--scale",
        type=_scale_arg,
        metavar="L[,W]",
        help="length scale along the axis [and width scale across it], e.g. 1.1 or 1.1,0.9",
    )
    p.add_argument("--show", action="store_true", help="print the current scales and exit")
    p.add_argument(
        "--fit",
        type=path_text,
        metavar="FRAME[,FRAME...]",
        help="fit the scales at key frames from the snakes' user points there",
    )
    p.add_argument("--no-width", action="store_true", help="with --fit: fit lengths only")
    p.add_argument(
        "--keep-key",
        action="store_true",
        help="with --fit: hold the key at the fit frame as it is (do not correct it in the plate)",
    )
    p.add_argument("--dry-run", action="store_true", help="with --fit: print, author nothing")
    p.add_argument(
        "--units-per-pixel",
        type=bounded_float(min=1e-6, max=100.0),
        metavar="U",
        help="new plate scale, world units per pixel (keeps keys and setup)",
    )
    p.add_argument(
        "--reanchor", action="store_true", help="anchor every anchor frame again with the new proportions"
    )
    p.add_argument(
        "--layer",
        choices=("setup", "corrections"),
        help="layer that receives the opinions (default: setup before the first track, corrections after it)",
    )
    a = p.parse_args(argv)
    shot = Shot.open(a.shot)
    actions = [x for x in (a.scale is not None, a.fit is not None, a.units_per_pixel is not None) if x]
    if a.show or not actions:
        if not a.show:
            raise InputError(
                "nothing to do: give --show, --segment S --scale L[,W], --all "
                "--scale L[,W], --fit FRAME or --units-per-pixel U"
            )
        return show(shot)
    if len(actions) > 1:
        raise InputError("give one of --scale, --fit and --units-per-pixel at a time")
    layer = a.layer or default_layer(shot)
    with shot_lock(a.shot, "model"):
        if a.scale is not None:
            return _scale(shot, a, layer)
        if a.fit is not None:
            return _fit(shot, a, layer)
        return _units_per_pixel(shot, a, layer)


def _scale(shot, a, layer: str) -> int:
    from ..proportions import check_scales
    from ..stage.proportions_io import write_scales

    if bool(a.segment) == bool(a.all):
        raise InputError("--scale needs --segment S or --all (one of them)")
    length, width = a.scale
    h = shot.model.hierarchy
    targets = range(len(h)) if a.all else [h.index(a.segment)]
    check_scales(length, 1.0 if width is None else width, 1)
    n = write_scales(shot.layer(layer), shot.segment_paths, {i: (length, width) for i in targets})
    shot.save(layer)
    what = "every segment" if a.all else a.segment
    ws = "" if width is None else f", width {width:g}"
    print(f"{what}: length {length:g}{ws} ({n} opinions in {layer}.usda)")
    after_change(shot.root_path, layer, a.reanchor)
    return 0


def _fit(shot, a, layer: str) -> int:
    from ..proportions_fit import POSE_WEIGHT, fit_proportions
    from ..stage.keys import write_key
    from ..stage.model_io import read_model, segment_prims
    from ..stage.proportions_io import fit_inputs, read_scales, write_scales

    if a.segment or a.all:
        raise InputError(
            "--fit fits every segment it has points for; do not combine it with --segment or --all"
        )
    try:
        frames = [int(v) for v in str(a.fit).replace(" ", "").split(",") if v]
    except ValueError:
        raise InputError(f"--fit {a.fit!r}: expected a frame or frames F1,F2,...") from None
    if not frames:
        raise InputError("--fit needs a frame")
    poses, pts, segs, counts = fit_inputs(shot, frames)
    if not sum(len(p) for p in pts):
        raise InputError(
            f"no snake has user points at frame(s) {a.fit}; place snakes there "
            "first (fauna-usd snake add / snake-auto)"
        )
    base = read_model(shot.model_prim, proportions=False)[0]
    length, width = read_scales(segment_prims(shot.model_prim))
    res = fit_proportions(
        base,
        poses,
        pts,
        segs,
        units_per_pixel=shot.plane.units_per_pixel,
        length=length,
        width=width,
        fit_width=not a.no_width,
        pose_weight=0.0 if a.keep_key else POSE_WEIGHT,
    )
    h = base.hierarchy
    used = ", ".join(f"{n} {c}" for fc in counts for n, c in fc.items())
    print(f"fit at frame(s) {', '.join(map(str, frames))}: {res.points} points ({used})")
    print(f"{'segment':<16} {'length':>7} {'width':>7}")
    for i in np.flatnonzero(res.fitted):
        print(f"{h.names[i]:<16} {res.length[i]:7.3f} {res.width[i]:7.3f}")
    print(f"outline residual rms {res.rms_before:.2f} px -> {res.rms_after:.2f} px")
    if res.relabeled:
        print(
            f"{res.relabeled} snake points lie far from their segment and on the body's outline: "
            "fitted as the outline"
        )
    keyed = []
    for k, f in enumerate(frames):
        if not np.any(res.turns[k]) and not np.any(res.shifts[k]):
            continue
        keyed.append(k)
        dx, dy = res.shifts[k]
        shown = np.flatnonzero(np.abs(np.degrees(res.turns[k])) >= 0.05)
        turns = ", ".join(f"{h.names[i]} {np.degrees(res.turns[k, i]):+.1f}" for i in shown)
        print(
            f"key at frame {f} corrected: root shifted {dx:+.1f},{dy:+.1f} px; turned (deg) {turns or 'none'}"
        )
    if a.dry_run:
        return 0
    n = write_scales(
        shot.layer(layer),
        shot.segment_paths,
        {int(i): (res.length[i], None if a.no_width else res.width[i]) for i in np.flatnonzero(res.fitted)},
    )
    for k in keyed:
        t, q = res.poses[k]
        n += write_key(
            shot.layer(layer),
            shot.segment_paths,
            frames[k],
            rotations={int(i): q[i] for i in np.flatnonzero(res.turns[k])},
            root_translate=t + h.rest_offsets[0],
        )
    shot.save(layer)
    print(f"{n} opinions in {layer}.usda")
    after_change(shot.root_path, layer, a.reanchor)
    return 0


def _units_per_pixel(shot, a, layer: str) -> int:
    from ..stage.filter_io import solved_frames
    from ..stage.plate_scale import set_units_per_pixel

    if a.segment or a.all:
        raise InputError("--units-per-pixel changes the plate; do not combine it with --segment or --all")
    stale = solved_frames(shot)
    done = set_units_per_pixel(shot, layer, a.units_per_pixel)
    shot.save("setup")
    shot.save("corrections")
    print(
        f"plate: {done['old']:.6g} -> {done['new']:.6g} world units per pixel (x{done['factor']:.6g}) "
        f"in {layer}.usda; {done['keys']} root translation key samples and "
        f"{done['anchors']} world anchor frames scaled alike; keys, snakes and anchors kept"
    )
    if stale:
        print(f"note: solve.usda holds {len(stale)} frames solved at the old scale: track again")
    return 0
