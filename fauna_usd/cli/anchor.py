"""Anchor snakes' contour points to the model at an anchor frame (paper section 3.4).

  fauna-usd anchor shots/sh010 --frame 1                    # every snake with points at 1
  fauna-usd anchor shots/sh010 --frame 1 --name armL --layer corrections

Each contour point of the snake at F (its user points there, else its
tracked points) is anchored to the segment named by the snake's
fauna:segment, or, when that is empty, to the segment whose projected
longitudinal axis is nearest; "world" anchors it to the world (camera)
segment. The model is taken at the pose the shot shows at F (solved if
solve.usda has F, else the interpolated key poses; segments keyed exactly
at F always take their key): align it first. The
anchors are written as one sample at F of <snake>/Anchors (FaunaAnchors) and
hold until the next anchor frame. Without --name every snake with points at
F is anchored.
"""

from __future__ import annotations

import numpy as np

from ..anchoring import WORLD, make_anchors
from ..errors import InputError
from ..kinematics import forward_kinematics
from ._common import add_layer, add_shot, frame_number, name_arg, parser


def designated_for(segment: str, hierarchy, count: int, where: str):
    """The ``designated`` array of :func:`make_anchors` for a snake's fauna:segment."""
    from ..stage import anchors as AN

    if not segment:
        return None
    if segment == AN.WORLD_NAME:
        return np.full(count, WORLD)
    try:
        return np.full(count, hierarchy.index(segment))
    except InputError as exc:
        raise InputError(f"{where}.fauna:segment: {exc}") from None


def anchor_frame(shot, frame: int, layer_name: str, name: str | None = None, *, pose=None) -> list:
    """Anchor the snakes with points at ``frame`` (or snake ``name``) into ``layer_name``.

    The caller saves the layer. Returns one line per snake written (what
    ``fauna-usd anchor`` prints); empty when no snake has points at ``frame``
    (InputError for a named snake without points there). ``pose``, a
    ``(root translation (3,), rotations (N, 4), source)`` triple, is the model's
    pose to anchor to (the editor's unkeyed draft); None: the pose the shot
    shows at ``frame`` (:func:`fauna_usd.stage.keys.current_pose`).
    """
    from ..stage import anchors as AN
    from ..stage import snakes as S
    from ..stage.keys import current_pose

    f = shot.check_frame(frame)
    h = shot.model.hierarchy
    prims = [S.find_snake(shot.stage, name)] if name else S.snake_prims(shot.stage)
    t, r, source = current_pose(shot, f) if pose is None else pose
    wr, wp = forward_kinematics(h, r, t)
    layer = shot.layer(layer_name)
    lines = []
    for prim in prims:
        px = S.current_points(prim, f)
        if px is None:
            if name:
                raise InputError(f"snake {name} has no points at frame {f} (neither user-placed nor tracked)")
            continue
        xy = shot.plane.pixels_to_world(px)[:, :2]
        seg_attr = prim.GetAttribute("fauna:segment")
        segment = str(seg_attr.Get() or "") if seg_attr else ""
        designated = designated_for(segment, h, len(xy), str(prim.GetPath()))
        segs, local = make_anchors(h, wr, wp, xy, designated=designated)
        path = AN.write_anchors(layer, prim.GetName(), f, segs, local, h.names)
        counts = np.unique(segs, return_counts=True)
        where = ", ".join(f"{AN.WORLD_NAME if s == WORLD else h.names[s]} {c}" for s, c in zip(*counts))
        lines.append(f"{path}: {len(segs)} anchors at frame {f} ({where}); pose from {source}")
    return lines


def main(argv=None) -> int:
    from ..stage.lock import shot_lock
    from ..stage.shot import Shot

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--frame", type=frame_number, required=True, help="the anchor frame")
    p.add_argument(
        "--name", type=name_arg, help="the snake to anchor (default: every snake with points at F)"
    )
    add_layer(p)
    a = p.parse_args(argv)
    shot = Shot.open(a.shot)
    f = shot.check_frame(a.frame)
    lines = anchor_frame(shot, f, a.layer, a.name)
    for line in lines:
        print(line)
    if not lines:
        raise InputError(f"no snake has points at frame {f}; add them with `fauna-usd snake add`")
    with shot_lock(shot, "anchor"):
        shot.save(a.layer)
    return 0
