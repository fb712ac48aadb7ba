"""Key poses on the stage (paper section 3.3): sparse fauna:key* samples of FaunaSegments.

A key is a time sample of ``fauna:keyRotation`` (quatf, the segment frame in
its parent's frame, like ``xformOp:orient``) on any segment, and of
``fauna:keyTranslation`` (float3) on the root segment. Convention:
``fauna:keyTranslation`` holds the root's ``xformOp:translate`` value, the
world position of the root joint **including its rest offset**; the
solver's and :func:`fauna_usd.kinematics.forward_kinematics`'s
``root_translation`` is that value minus ``hierarchy.rest_offsets[0]``.
Keys are sparse inputs: they are read merged across layers
(:func:`fauna_usd.stage.sparse.sparse_samples`), so a key in
corrections.usda adds to (or, at the same frame, overrides) the keys of
setup.usda and hides none of them. Frames between keys are interpolated by
:func:`fauna_usd.kinematics.interpolate_pose` (slerp; a smooth curve for
the root).
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd

from .. import rotations as rot
from ..errors import InputError, StageError
from ..kinematics import Hierarchy, interpolate_pose
from .model_io import quat_array, quatf
from .sparse import sparse_samples

KEY_ROTATION = "fauna:keyRotation"
KEY_TRANSLATION = "fauna:keyTranslation"


def read_key_poses(stage: Usd.Stage, segment_paths: list) -> tuple[dict, tuple | None]:
    """Key poses merged across layers, in :func:`~fauna_usd.kinematics.interpolate_pose` format.

    Parameters
    ----------
    stage : Usd.Stage
    segment_paths : list of Sdf.Path
        Segment prims in hierarchy order (root first).

    Returns
    -------
    rotation_keys : dict
        ``{segment index: (times (K,), quats (K, 4) x, y, z, w)}`` for keyed segments.
    translation_keys : tuple or None
        ``(times (K,), root xformOp:translate values (K, 3))``, world units,
        rest offset included (subtract ``rest_offsets[0]`` for a root translation).
    """
    rot_keys = {}
    for i, p in enumerate(segment_paths):
        prim = stage.GetPrimAtPath(p)
        if not prim:
            raise StageError(f"{p}: segment prim missing on the stage")
        s = sparse_samples(prim.GetAttribute(KEY_ROTATION))
        if s:
            rot_keys[i] = (np.array(list(s), float), np.array([quat_array(q) for q in s.values()]))
    s = sparse_samples(stage.GetPrimAtPath(segment_paths[0]).GetAttribute(KEY_TRANSLATION))
    trans = (np.array(list(s), float), np.array([tuple(v) for v in s.values()], float)) if s else None
    return rot_keys, trans


def key_pose(
    hierarchy: Hierarchy, rotation_keys: dict, translation_keys: tuple | None, frame: float
) -> tuple[np.ndarray, np.ndarray]:
    """Interpolated key pose at ``frame``: ``(root_translation (3,), rotations (N, 4))``.

    ``root_translation`` is relative to the root's rest offset (solver
    convention); unkeyed segments keep the identity (rest) rotation and an
    unkeyed root its rest position.
    """
    if translation_keys is not None:
        translation_keys = (
            translation_keys[0],
            np.asarray(translation_keys[1], float) - hierarchy.rest_offsets[0],
        )
    t, r = interpolate_pose(hierarchy, rotation_keys, translation_keys, [frame])
    return t[0], r[0]


def _attr_spec(layer: Sdf.Layer, prim_path: Sdf.Path, name: str, type_name) -> Sdf.Path:
    spec = layer.GetPrimAtPath(prim_path)
    if spec is None:
        spec = Sdf.CreatePrimInLayer(layer, prim_path)  # "over" specs down to the segment
    if name not in spec.attributes:
        Sdf.AttributeSpec(spec, name, type_name, Sdf.VariabilityVarying)
    return prim_path.AppendProperty(name)


def write_key(
    layer: Sdf.Layer, segment_paths: list, frame: float, *, rotations: dict | None = None, root_translate=None
) -> int:
    """Author key samples at ``frame`` in ``layer`` (Sdf, one change block).

    Parameters
    ----------
    layer : Sdf.Layer
        Usually setup.usda or corrections.usda (never solve.usda).
    segment_paths : list of Sdf.Path
        Segment prims in hierarchy order (root first).
    frame : float
        Time code of the key.
    rotations : dict, optional
        ``{segment index: quaternion (4,) x, y, z, w}``, the segment frame in
        its parent's frame.
    root_translate : array_like, shape (3,), optional
        The root's xformOp:translate value at the key, world units, rest
        offset included.

    Returns
    -------
    int
        Number of samples written.
    """
    rotations = rotations or {}
    n = len(segment_paths)
    for i in rotations:
        if not 0 <= int(i) < n:
            raise InputError(f"segment index {i} is not in 0..{n - 1}")
    if root_translate is not None:
        root_translate = np.asarray(root_translate, float).reshape(-1)
        if root_translate.shape != (3,) or not np.all(np.isfinite(root_translate)):
            raise InputError(f"root translation must be 3 finite numbers, got {root_translate}")
    paths = {}
    for i in rotations:
        paths[i] = _attr_spec(layer, segment_paths[i], KEY_ROTATION, Sdf.ValueTypeNames.Quatf)
    tpath = (
        _attr_spec(layer, segment_paths[0], KEY_TRANSLATION, Sdf.ValueTypeNames.Float3)
        if root_translate is not None
        else None
    )
    with Sdf.ChangeBlock():
        for i, q in rotations.items():
            layer.SetTimeSample(paths[i], float(frame), quatf(rot.normalize(q)))
        if tpath is not None:
            layer.SetTimeSample(tpath, float(frame), Gf.Vec3f(*map(float, root_translate)))
    return len(rotations) + (tpath is not None)


def solved_pose(
    stage: Usd.Stage, solve_layer: Sdf.Layer, segment_paths: list, hierarchy: Hierarchy, frame: float
):
    """The tracker's pose at ``frame`` from solve.usda, or None when it has none.

    Returns ``(root_translation (3,), rotations (N, 4))`` in the solver's
    convention (root translation relative to the rest offset).
    """
    op = segment_paths[0].AppendProperty("xformOp:orient")
    if float(frame) not in set(solve_layer.ListTimeSamplesForPath(op)):
        return None
    rots = []
    for p in segment_paths:
        path = p.AppendProperty("xformOp:orient")
        if float(frame) in set(solve_layer.ListTimeSamplesForPath(path)):
            rots.append(quat_array(solve_layer.QueryTimeSample(path, float(frame))))
        else:
            rots.append(rot.IDENTITY.copy())
    t = np.array(
        solve_layer.QueryTimeSample(segment_paths[0].AppendProperty("xformOp:translate"), float(frame)), float
    )
    return t - hierarchy.rest_offsets[0], np.array(rots)


def current_pose(shot, frame: int) -> tuple[np.ndarray, np.ndarray, str]:
    """The pose the shot shows at ``frame``: solved if solve.usda has it, else the keys.

    Segments keyed exactly at ``frame`` (and the root position, if keyed
    there) take their key even over a solved pose: the user said so.

    Returns ``(root_translation (3,), rotations (N, 4), source)`` with
    ``source`` "solve", "solve+keys" or "keys".
    """
    h = shot.model.hierarchy
    rk, tk = read_key_poses(shot.stage, shot.segment_paths)
    t, r = key_pose(h, rk, tk, frame)
    solved = solved_pose(shot.stage, shot.layer("solve"), shot.segment_paths, h, frame)
    if solved is None:
        return t, r, "keys"
    st, sr = solved[0].copy(), solved[1].copy()
    keyed = False
    for i, (kt, _) in rk.items():
        if np.any(np.asarray(kt) == frame):
            sr[i], keyed = r[i], True
    if tk is not None and np.any(np.asarray(tk[0]) == frame):
        st, keyed = t, True
    return st, sr, "solve+keys" if keyed else "solve"
