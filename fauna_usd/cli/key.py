"""Author key poses (paper section 3.3): a whole pose, one segment, the root position.

  fauna-usd key shots/sh010 --frame 1                     # whole pose the shot shows at 1
  fauna-usd key shots/sh010 --frame 1 --segment upperArmL --rotate 0,0,-40
  fauna-usd key shots/sh010 --frame 1 --translate -0.38,0,0
  fauna-usd key shots/sh010 --frame 12 --from-bvh take.bvh --bvh-frame 3
  fauna-usd key shots/sh010 --list

Keys are sparse time samples of fauna:keyRotation / fauna:keyTranslation
written to --layer setup (default) or corrections; frames between keys are
interpolated (slerp, a smooth curve for the root). Without --segment,
--rotate, --translate or --from-bvh, every segment and the root are keyed at
the pose the shot shows at F (solved if solve.usda has F, else the
interpolated keys; segments keyed exactly at F keep their key).

--rotate: Euler angles in degrees, R = Rz Ry Rx, of the segment frame in its
parent's frame (absolute, not added). --translate: the root joint's world
position, world units (its xformOp:translate value, rest offset included).
Values may start with a minus sign as typed (--translate -0.38,0,0).

World frame: the origin is the centre of the plate, on the camera's Z axis;
X right, Y up, Z toward the viewer (out of the plate; the orthographic
camera looks down -Z, so Z never shows on the plate). One world unit is one
metre (ingest authors metersPerUnit 1). A pixel is fauna:unitsPerPixel world units
(`fauna-usd info` prints it; ingest's default makes the plate 2.4 m tall, so
on a 480-pixel-high plate a pixel is 5 mm). Image pixel (x, y) (x right,
y down, origin at the plate's top-left corner) is world
X = (x - W/2) * unitsPerPixel, Y = (H/2 - y) * unitsPerPixel for a W x H
plate: the root at 0,0,0 stands at the plate centre, and --translate 0.1,0,0
moves it 0.1 / unitsPerPixel pixels to the right.

--from-bvh takes the whole pose of frame K (0-based data line) of a BVH file
whose skeleton matches the model (same joint names after
fauna_usd.mocap.segment_names, same parents, offsets within 2 % of the
largest offset); its unit is fitted to the model's offsets unless --bvh-unit
(metres per file unit) is given.
"""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ..errors import InputError
from ._common import (
    MAX_FRAME,
    MAX_WORLD,
    add_layer,
    add_shot,
    float_tuple,
    frame_number,
    name_arg,
    nonneg_int,
    parser,
    path_text,
    positive_float,
)

#: Largest |Euler angle| of --rotate, degrees (ten turns: anything more is a typo).
MAX_DEGREES = 3600.0


def bvh_pose(path, bvh_frame: int, hierarchy, *, scale: float | None = None):
    """Local rotations ``{index: quat}``, root xformOp:translate and scale of a BVH frame.

    ``scale`` (world units per file unit) defaults to the least-squares fit of
    the file's joint offsets to the model's, so the file's unit needs no
    guessing. Raises InputError when the BVH skeleton does not match
    ``hierarchy`` (names, parents, offsets within 2 % of the largest).
    """
    from ..mocap import joint_name_map, read_bvh

    motion = read_bvh(path)
    names = joint_name_map(motion)
    seg_of = {names[j]: k for k, j in enumerate(motion.names)}
    missing = [n for n in hierarchy.names if n not in seg_of]
    extra = [n for n in seg_of if n not in hierarchy.names]
    if missing or extra:
        raise InputError(
            f"{path}: its skeleton does not match the model: model segments "
            f"missing from the file: {_few(missing)}; joints the model lacks: "
            f"{_few(extra)}"
        )
    idx = np.array([seg_of[n] for n in hierarchy.names])
    par = np.array([-1 if motion.parents[j] < 0 else motion.parents[j] for j in idx])
    want = np.array([-1 if p < 0 else idx[p] for p in hierarchy.parents])
    if np.any(par != want):
        bad = hierarchy.names[int(np.flatnonzero(par != want)[0])]
        raise InputError(f"{path}: joint {bad} has a different parent in the file than in the model")
    fo, mo = motion.offsets[idx][1:], hierarchy.rest_offsets[1:]
    if scale is None:
        den = float(np.sum(fo * fo))
        scale = float(np.sum(fo * mo)) / den if den > 0 else 1.0
    if not scale > 0:
        raise InputError(f"{path}: its joint offsets do not fit the model's at any positive scale")
    off = motion.offsets[idx] * scale
    tol = 0.02 * max(float(np.linalg.norm(hierarchy.rest_offsets[1:], axis=1).max(initial=0.0)), 1e-9)
    dev = np.linalg.norm(off[1:] - hierarchy.rest_offsets[1:], axis=1)
    if len(dev) and dev.max() > tol:
        bad = hierarchy.names[1 + int(np.argmax(dev))]
        raise InputError(
            f"{path}: joint {bad}'s offset differs from the model's by "
            f"{dev.max():.4g} world units (tolerance {tol:.4g}); the skeleton "
            "does not match the model"
        )
    k = int(bvh_frame)
    if not 0 <= k < motion.n_frames:
        raise InputError(f"--bvh-frame {bvh_frame}: {path} has frames 0..{motion.n_frames - 1}")
    q, root = motion.rotations[k][idx], motion.root_positions[k] * scale
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(root))):
        raise InputError(f"{path}: frame {k} has values that are not finite numbers")
    if np.any(np.linalg.norm(q, axis=1) < 1e-6):
        raise InputError(f"{path}: frame {k} has a zero rotation")
    if np.abs(root).max() > MAX_WORLD:
        raise InputError(
            f"{path}: frame {k} puts the root {np.abs(root).max():.4g} world units "
            f"from the origin (at most {MAX_WORLD:g}); check --bvh-unit"
        )
    rots = {i: rot.normalize(q[i]) for i in range(len(idx))}
    return rots, root, scale


def _few(names: list, n: int = 12) -> str:
    """``names`` for a message: the first ``n`` and how many more."""
    if not names:
        return "none"
    more = f" and {len(names) - n} more" if len(names) > n else ""
    return f"{names[:n]}{more}"


def _list(shot) -> int:
    from ..stage import keys as K

    h = shot.model.hierarchy
    rk, tk = K.read_key_poses(shot.stage, shot.segment_paths)
    if not rk and tk is None:
        print("no key poses")
        return 0
    for i, (t, q) in sorted(rk.items()):
        e = np.round(rot.to_euler_xyz(q), 1) + 0.0  # no "-0.0"
        row = "  ".join(f"{int(f)}:({a:.1f},{b:.1f},{c:.1f})" for f, (a, b, c) in zip(t, e))
        print(f"{h.names[i]:<12} rotation keys {row}")
    if tk is not None:
        row = "  ".join(f"{int(f)}:({x:.3f},{y:.3f},{z:.3f})" for f, (x, y, z) in zip(*tk))
        print(f"{h.names[0]:<12} translation keys {row}")
    return 0


def main(argv=None) -> int:
    from ..stage import keys as K
    from ..stage.lock import shot_lock
    from ..stage.metadata import meters_per_unit
    from ..stage.shot import Shot

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--frame", type=frame_number, help="frame (time code) of the key")
    p.add_argument("--segment", type=name_arg, help="segment to key (default: the whole pose)")
    p.add_argument(
        "--rotate",
        type=float_tuple(3, max_abs=MAX_DEGREES, what="degrees"),
        metavar="RX,RY,RZ",
        help="Euler XYZ degrees of the segment in its parent (R = Rz Ry Rx)",
    )
    p.add_argument(
        "--translate",
        type=float_tuple(3, max_abs=MAX_WORLD, what="world units"),
        metavar="X,Y,Z",
        help="world position of the root joint, metres from the plate centre "
        "(X right, Y up, Z toward the viewer)",
    )
    p.add_argument("--from-bvh", dest="bvh", type=path_text, help="BVH file whose skeleton matches the model")
    p.add_argument(
        "--bvh-frame", type=nonneg_int(max=MAX_FRAME), default=0, help="0-based frame of --from-bvh"
    )
    p.add_argument(
        "--bvh-unit",
        type=positive_float(max=1e3),
        help="metres per BVH file unit (default: fitted to the model's offsets)",
    )
    p.add_argument("--list", action="store_true", help="print the key poses and exit")
    add_layer(p)
    a = p.parse_args(argv)
    shot = Shot.open(a.shot)
    if a.list:
        return _list(shot)
    if a.frame is None:
        raise InputError("--frame is required (or --list)")
    f = shot.check_frame(a.frame)
    h = shot.model.hierarchy
    rotations, translate, what = {}, None, ""
    if a.bvh:
        if a.segment or a.rotate or a.translate:
            raise InputError(
                "--from-bvh keys the whole pose; do not combine it with --segment, --rotate or --translate"
            )
        scale = None
        if a.bvh_unit is not None:
            scale = a.bvh_unit / meters_per_unit(shot.stage)
        rotations, translate, scale = bvh_pose(a.bvh, a.bvh_frame, h, scale=scale)
        what = f"whole pose from {a.bvh} frame {a.bvh_frame} ({scale:.6g} world units a file unit)"
    elif a.rotate or a.translate:
        if a.rotate:
            if not a.segment:
                raise InputError("--rotate needs --segment SEG")
            rotations[h.index(a.segment)] = rot.from_euler_xyz(np.array(a.rotate))
            what = f"{a.segment} rotation"
        if a.translate:
            if a.segment and h.index(a.segment) != 0 and not a.rotate:
                raise InputError(f"--translate: only the root ({h.names[0]}) translates, not {a.segment}")
            translate = np.array(a.translate)
            what = (what + " and " if what else "") + f"{h.names[0]} position"
    elif a.segment:
        raise InputError("--segment needs --rotate (or give --translate for the root)")
    else:
        t, r, source = K.current_pose(shot, f)
        rotations = {i: r[i] for i in range(len(h))}
        translate = t + h.rest_offsets[0]
        what = f"whole pose ({source})"
    with shot_lock(shot, "key"):
        n = K.write_key(
            shot.layer(a.layer), shot.segment_paths, f, rotations=rotations, root_translate=translate
        )
        shot.save(a.layer)
    print(f"key at frame {f}: {what}, {n} samples in {a.layer}.usda")
    return 0
