"""Create, move, list, remove and export fauna snakes (fsnakes) of a shot.

  fauna-usd snake add shots/sh010 --name armL --frame 1 --points "210,118 232,121 255,126" --segment upperArmL
  fauna-usd snake add shots/sh010 --name box --frame 1 --points "40,40 80,40 80,80" --rigid
  fauna-usd snake move shots/sh010 --name armL --frame 1 --by -2,1 --rotate -5
  fauna-usd snake move shots/sh010 --name armL --frame 1 --point 0 --to 208,117
  fauna-usd snake snap shots/sh010 --name armL --frame 1
  fauna-usd snake snap shots/sh010 --all --frame 1          # every snake with points at 1
  fauna-usd snake auto shots/sh010 --frame 1 --segments thighL,shinL   # see snake-auto
  fauna-usd snake list shots/sh010
  fauna-usd snake points shots/sh010 --name armL --json armL.json
  fauna-usd snake remove shots/sh010 --name box

Actions: add SHOT --name NAME --frame F --points "x,y x,y ..." [--rigid]
[--segment SEG]; move SHOT --name NAME --frame F (--by dx,dy [--rotate DEG] |
--point I --to x,y); snap SHOT (--name NAME | --all) --frame F; auto (the
verb snake-auto); list SHOT; remove SHOT --name NAME; points SHOT [--name
NAME] --json OUT. `fauna-usd snake ACTION --help` lists each one's options.

Points are image pixels: x right, y down, origin at the top-left corner of
the top-left pixel. add and move write one sparse fauna:userPoints sample
(the frame's user points, which always win over tracked ones) to
--layer setup (default) or corrections. snap moves the frame's points onto
the nearest image edges (the snake's own forces, then sub-pixel across the
snake) and writes them back as user points: place roughly, then snap; --all
snaps every snake that has points at F; it is side-aware (the two sides of
the points as placed are learned and edges with other sides are weaker,
--side-weight 0 turns that off; the snake's fauna:insideSide says which side
is the subject). remove deletes the snake from setup,
corrections and (its stale tracked points) solve. --rotate is in degrees,
positive from +x toward +y (clockwise on screen), about the snake's centroid.
Values may start with a minus sign as typed (--by -2,1).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ..contours.propagate import move_point, move_rigid
from ..errors import InputError
from ._common import (
    MAX_PIXELS,
    ArgumentParser,
    add_layer,
    add_shot,
    bounded_float,
    float_tuple,
    frame_number,
    name_arg,
    nonneg_int,
    path_text,
)
from ._outputs import check_output_file

#: Most points one snake may have (a contour around a 4K plate at 1 px spacing is ~25,000).
MAX_POINTS = 100_000


def parse_points(text: str, *, what: str = "--points") -> np.ndarray:
    """``"x,y x,y ..."`` -> (K, 2) float array; InputError on anything else."""
    items = text.replace(";", " ").split()
    out = []
    for item in items:
        parts = item.split(",")
        if len(parts) != 2:
            raise InputError(f'{what}: {item!r} is not a point; expected "x,y x,y ..."')
        try:
            xy = [float(v) for v in parts]
        except ValueError:
            raise InputError(f'{what}: {item!r} is not numeric; expected "x,y x,y ..."') from None
        if not all(np.isfinite(xy)) or max(abs(v) for v in xy) > MAX_PIXELS:
            raise InputError(
                f"{what}: {item!r} is not a finite pixel position (each coordinate within +-{MAX_PIXELS:g})"
            )
        out.append(xy)
        if len(out) > MAX_POINTS:
            raise InputError(f"{what}: more than {MAX_POINTS} points")
    if not out:
        raise InputError(f'{what}: no points given; expected "x,y x,y ..."')
    return np.array(out, dtype=float)


def _plate(shot):
    plane = shot.plane
    return dict(
        plate_size=(plane.width, plane.height),
        frames=list(shot.frames),
        units_per_pixel=plane.units_per_pixel,
    )


def _add(shot, a) -> int:
    from ..stage import snakes as S

    pts = parse_points(a.points)
    if a.segment:
        from ..stage.anchors import WORLD_NAME

        known = list(shot.model.hierarchy.names)
        if a.segment not in known and a.segment != WORLD_NAME:
            raise InputError(
                f"--segment {a.segment!r} is not a segment of the model; expected "
                f"one of {', '.join(known)} or {WORLD_NAME}"
            )
    layer = shot.layer(a.layer)
    path = S.add_snake(
        shot.stage,
        layer,
        a.name,
        a.frame,
        pts,
        rigid=True if a.rigid else None,
        segment=a.segment,
        **_plate(shot),
    )
    shot.save(a.layer)
    print(f"{path}: {len(pts)} user points at frame {a.frame} in {a.layer}.usda")
    return 0


def _move(shot, a) -> int:
    from ..stage import snakes as S

    prim = S.find_snake(shot.stage, a.name)
    shot.check_frame(a.frame)
    pts = S.current_points(prim, a.frame)
    if pts is None:
        raise InputError(
            f"snake {a.name} has no points at frame {a.frame} (neither user-placed "
            "nor tracked); add them with `snake add` or track first"
        )
    if a.by is not None:
        new = move_rigid(pts, np.array(a.by), a.rotate)
    else:
        if a.point >= len(pts):
            raise InputError(
                f"--point {a.point}: snake {a.name} has {len(pts)} points, index 0..{len(pts) - 1}"
            )
        new = move_point(pts, a.point, np.array(a.to))
    S.set_user_points(shot.stage, shot.layer(a.layer), a.name, a.frame, new, **_plate(shot))
    shot.save(a.layer)
    print(f"{prim.GetPath()}: moved at frame {a.frame} in {a.layer}.usda")
    return 0


def _snap(shot, a) -> int:
    from ..stage import snakes as S

    snapped = S.snap_snakes(
        shot,
        shot.layer(a.layer),
        a.frame,
        None if a.all else [a.name],
        side_weight=1.0 if a.side_weight is None else a.side_weight,
    )
    for path, pts, new in snapped:
        moved = np.linalg.norm(new - pts, axis=1)
        print(
            f"{path}: snapped {len(new)} points at frame {a.frame} (moved "
            f"{moved.mean():.2f} px on average, at most {moved.max():.2f}) in {a.layer}.usda"
        )
    shot.save(a.layer)
    return 0


def _list(shot, a) -> int:
    from ..stage import snakes as S

    prims = S.snake_prims(shot.stage)
    if not prims:
        print("no snakes")
    for prim in prims:
        p = S.snake_params(prim)
        user = sorted(S.user_points(prim))
        tracked = S.tracked_points(prim)
        seg = prim.GetAttribute("fauna:segment").Get() or "-"
        print(
            f"{prim.GetName()}: {S.point_count(prim)} points, "
            f"{'rigid' if p.rigid else 'non-rigid'}, propagation {p.propagation}, "
            f"segment {seg}, user frames {user}, tracked frames {len(tracked)}"
        )
    return 0


def _remove(shot, a) -> int:
    from ..stage import snakes as S

    names = ("setup", "corrections", "solve")
    layers = {n: shot.layer(n) for n in names}
    touched = S.remove_snake(shot.stage, list(layers.values()), a.name)
    for n, layer in layers.items():
        if layer.identifier in touched:
            shot.save(n)
    print(f"removed snake {a.name} from {len(touched)} layer(s)")
    return 0


def _points(shot, a) -> int:
    from ..stage import snakes as S

    out = Path(a.json)
    check_output_file(out, option="--json", shot=shot)
    data = S.points_json(shot.stage, a.name)
    out.write_text(json.dumps(data, indent=1))
    print(f"{out}: {sum(len(v) for v in data.values())} snake frames")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="fauna-usd snake", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="action", required=True)

    def common(p, layer=True):
        add_shot(p)
        if layer:
            add_layer(p)

    p = sub.add_parser("add", help="create a snake or add user points in one frame")
    common(p)
    p.add_argument("--name", type=name_arg, required=True)
    p.add_argument("--frame", type=frame_number, required=True)
    p.add_argument("--points", required=True, help='"x,y x,y ..." pixels')
    p.add_argument("--rigid", action="store_true", help="carry it as one rotation + translation")
    p.add_argument(
        "--segment", default=None, help="segment of the model to anchor to, or world (empty: nearest)"
    )
    p.set_defaults(run=_add)

    pixels = float_tuple(2, max_abs=MAX_PIXELS, what="pixels")
    p = sub.add_parser("move", help="move a snake rigidly, or one point, in one frame")
    common(p)
    p.add_argument("--name", type=name_arg, required=True)
    p.add_argument("--frame", type=frame_number, required=True)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--by", type=pixels, help="dx,dy pixels (rigid move)")
    g.add_argument("--point", type=nonneg_int(max=MAX_POINTS - 1), help="index of the point to move, 0-based")
    p.add_argument(
        "--rotate", type=bounded_float(min=-3600.0, max=3600.0), default=0.0, help="degrees, with --by"
    )
    p.add_argument("--to", type=pixels, help="x,y pixels, with --point")
    p.set_defaults(run=_move)

    p = sub.add_parser("snap", help="snap a frame's points onto the image edges")
    common(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--name", type=name_arg, help="the snake to snap")
    g.add_argument("--all", action="store_true", help="every snake with points at the frame")
    p.add_argument("--frame", type=frame_number, required=True)
    p.add_argument(
        "--side-weight",
        type=bounded_float(min=0.0, max=1.0),
        default=None,
        help="weight 0..1 of the side term (default 1: prefer edges whose two "
        "sides look like the snake's sides where it was placed; 0: the paper's "
        "plain snap)",
    )
    p.set_defaults(run=_snap)

    p = sub.add_parser("list", help="list the snakes")
    common(p, layer=False)
    p.set_defaults(run=_list)

    p = sub.add_parser("remove", help="remove a snake from every layer")
    common(p, layer=False)
    p.add_argument("--name", type=name_arg, required=True)
    p.set_defaults(run=_remove)

    p = sub.add_parser("points", help="write the points of every frame as JSON")
    common(p, layer=False)
    p.add_argument("--name", type=name_arg, default=None)
    p.add_argument("--json", type=path_text, required=True, help="output file")
    p.set_defaults(run=_points)
    return parser


def main(argv=None) -> int:
    """Run the ``snake`` verb; returns the exit code (FaunaError propagates to the dispatcher)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["auto"]:  # automatic placement lives in its own verb module
        from . import snake_auto

        return snake_auto.main(argv[1:])
    parser = build_parser()
    a = parser.parse_args(argv)
    if a.action == "move":
        if a.point is not None and a.to is None:
            parser.error("--point needs --to x,y")
        if a.by is not None and a.to is not None:
            parser.error("--to goes with --point, not --by")
        if a.point is not None and a.rotate:
            parser.error("--rotate goes with --by")
    from ..stage.lock import shot_lock
    from ..stage.shot import Shot

    shot = Shot.open(a.shot)
    if a.action in ("list", "points"):  # readers: no lock
        return a.run(shot, a)
    with shot_lock(shot, f"snake {a.action}"):
        return a.run(shot, a)


if __name__ == "__main__":  # python -m fauna_usd.cli.snake, without the dispatcher
    from . import run_verb

    sys.exit(run_verb("snake", main, sys.argv[1:]))
