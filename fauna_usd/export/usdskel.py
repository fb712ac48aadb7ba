"""Export a solved creature as UsdSkel: SkelRoot, Skeleton, SkelAnimation.

Follows the rules every DCC importer needs (see DESIGN.md): joints ordered
parents first with paths as joint names (each joint's last path element is
the segment name); SkelBindingAPI applied wherever bindings are authored;
restTransforms and bindTransforms always; translations, rotations and scales
authored with the same time samples; unit, sign-continuous quaternions; one
SkelRoot per creature with each ellipsoid as a rigidly skinned mesh so every
DCC shows geometry (rest transforms and meshes are the given model's, a
shot's with its proportions applied); stage metadata (metersPerUnit, upAxis, rates, range).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from .. import rotations as rot
from ..kinematics import Model, forward_kinematics
from ..stage.metadata import author_stage_metadata
from ..stage.model_io import segment_colors
from ..stage.shot import save_layer_atomically


def joint_paths(model: Model) -> list:
    """UsdSkel joint paths (``pelvis``, ``pelvis/abdomen`` ...), parents first."""
    h = model.hierarchy
    out = []
    for i, name in enumerate(h.names):
        out.append(name if h.parents[i] < 0 else f"{out[h.parents[i]]}/{name}")
    return out


def _matrix(r: np.ndarray, t: np.ndarray) -> Gf.Matrix4d:
    """Gf.Matrix4d (row-vector convention) of rotation ``r`` (column convention) and ``t``."""
    m = np.eye(4)
    m[:3, :3] = r.T
    m[3, :3] = t
    return Gf.Matrix4d(m.tolist())


def ellipsoid_mesh(rings: int = 10, segments: int = 16) -> tuple[np.ndarray, list, list]:
    """Unit-sphere UV mesh: points ``(V, 3)``, face vertex counts and indices."""
    pts = [(0.0, -1.0, 0.0)]
    for i in range(1, rings):
        phi = np.pi * i / rings - np.pi / 2
        for j in range(segments):
            th = 2 * np.pi * j / segments
            pts.append((np.cos(phi) * np.cos(th), np.sin(phi), -np.cos(phi) * np.sin(th)))
    pts.append((0.0, 1.0, 0.0))
    counts, idx = [], []
    top = len(pts) - 1
    for j in range(segments):
        counts.append(3)
        idx += [0, 1 + (j + 1) % segments, 1 + j]
    for i in range(rings - 2):
        a, b = 1 + i * segments, 1 + (i + 1) * segments
        for j in range(segments):
            k = (j + 1) % segments
            counts.append(4)
            idx += [a + j, a + k, b + k, b + j]
    last = 1 + (rings - 2) * segments
    for j in range(segments):
        counts.append(3)
        idx += [last + j, last + (j + 1) % segments, top]
    return np.array(pts), counts, idx


def export_usdskel(
    model: Model,
    times: np.ndarray,
    root_translate: np.ndarray,
    rotations: np.ndarray,
    out_path: str | Path,
    *,
    fps: float,
    meters_per_unit: float = 1.0,
    name: str = "Creature",
) -> None:
    """Write ``out_path`` with a SkelRoot holding the skeleton, animation and meshes.

    Parameters
    ----------
    model : Model
    times : ndarray, shape (T,)
        Time codes of the samples.
    root_translate : ndarray, shape (T, 3)
        Root joint positions in world (its xformOp:translate), world units.
    rotations : ndarray, shape (T, N, 4)
        Joint rotations (x, y, z, w), joint frame relative to its parent.
    out_path : path
        The .usda/.usdc file to write (atomically).
    fps : float
        Time codes per second.
    """
    h = model.hierarchy
    n = len(h)
    times = np.asarray(times, float)
    rotations = rot.make_continuous(rot.normalize(np.asarray(rotations, float)), axis=0)
    out_path = Path(out_path)
    layer = Sdf.Layer.CreateAnonymous(out_path.suffix)
    stage = Usd.Stage.Open(layer)
    author_stage_metadata(
        stage, meters_per_unit=meters_per_unit, fps=fps, start=float(times[0]), end=float(times[-1])
    )
    root = UsdSkel.Root.Define(stage, f"/{name}")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, f"/{name}/Skeleton")
    joints = joint_paths(model)
    skel.CreateJointsAttr(Vt.TokenArray(joints))
    skel.CreateJointNamesAttr(Vt.TokenArray(list(h.names)))
    rest_local = [_matrix(np.eye(3), h.rest_offsets[i]) for i in range(n)]
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray(rest_local))
    ident = np.tile(rot.IDENTITY, (n, 1))
    wr0, wp0 = forward_kinematics(h, ident, np.zeros(3))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([_matrix(wr0[i], wp0[i]) for i in range(n)]))
    binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
    anim = UsdSkel.Animation.Define(stage, f"/{name}/Skeleton/Motion")
    anim.CreateJointsAttr(Vt.TokenArray(joints))
    binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    tr_attr = anim.CreateTranslationsAttr()
    rot_attr = anim.CreateRotationsAttr()
    sc_attr = anim.CreateScalesAttr()
    scales = Vt.Vec3hArray.FromNumpy(np.ones((n, 3), np.float16))
    for k, t in enumerate(times):
        tr = h.rest_offsets.copy()
        tr[0] = root_translate[k]
        tc = Usd.TimeCode(float(t))
        tr_attr.Set(Vt.Vec3fArray.FromNumpy(tr.astype(np.float32)), tc)
        rot_attr.Set(Vt.QuatfArray.FromNumpy(rotations[k].astype(np.float32)), tc)
        sc_attr.Set(scales, tc)
    # Rigidly skinned ellipsoid meshes, points in world space at the bind pose.
    a = model.anatomy
    unit, counts, idx = ellipsoid_mesh()
    colors = segment_colors(n)
    geo = UsdGeom.Scope.Define(stage, f"/{name}/Geometry")
    for e in range(len(a)):
        s = int(a.segments[e])
        local = (rot.to_matrix(a.orientations[e]) @ (unit * a.radii[e]).T).T + a.centers[e]
        world = (wr0[s] @ local.T).T + wp0[s]
        mesh = UsdGeom.Mesh.Define(stage, geo.GetPath().AppendChild(a.names[e]))
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(world.astype(np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray(counts))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(idx))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*colors[s])]))
        lo, hi = world.min(axis=0), world.max(axis=0)
        mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*lo), Gf.Vec3f(*hi)]))
        mb = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        mb.CreateSkeletonRel().SetTargets([skel.GetPath()])
        mb.CreateJointIndicesPrimvar(constant=True, elementSize=1).Set(Vt.IntArray([s]))
        mb.CreateJointWeightsPrimvar(constant=True, elementSize=1).Set(Vt.FloatArray([1.0]))
        mb.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    root_binding = UsdSkel.BindingAPI.Apply(root.GetPrim())
    root_binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    out_path.parent.mkdir(parents=True, exist_ok=True)
    save_layer_atomically(layer, out_path)
