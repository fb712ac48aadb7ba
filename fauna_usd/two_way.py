"""The two-way track: where passes start afresh, their weights, and their blend.

A two-way track (``TrackOptions.both_ways``) runs a forward pass, then a
backward pass from the last reset frame (key pose or user points) to the
first, and blends the two frame by frame so neither pass's drift reaches the
far end of an interval between resets. Pure numpy; pixels are image pixels
(x right, y down), world units those of :mod:`fauna_usd.kinematics`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from . import rotations as rot
from .contours.carry import anchor_world
from .contours.params import polyline_normals
from .contours.propagate import rotate
from .kinematics import forward_kinematics
from .results import FrameResult, SnakeResult, WorldMotion, as_stored

if TYPE_CHECKING:
    from .kinematics import Hierarchy
    from .projection import ImagePlane
    from .stage.track_inputs import TrackInputs

__all__ = ["backward_restart_frames", "blend_frame", "clean_split_frames", "forward_weights", "reset_frames"]


def reset_frames(inputs: TrackInputs, frames: range) -> np.ndarray:
    """Frames in ``frames`` where the user gave the track fresh information.

    Key poses (of any segment, or the root translation) and user points (of
    any snake): the frames a forward or backward pass starts afresh from.

    Returns
    -------
    ndarray of int, shape (R,)
        Sorted, unique.
    """
    fs = set()
    for kt, _ in inputs.rotation_keys.values():
        fs.update(int(t) for t in np.asarray(kt).reshape(-1))
    if inputs.translation_keys is not None:
        fs.update(int(t) for t in np.asarray(inputs.translation_keys[0]).reshape(-1))
    for s in inputs.snakes:
        fs.update(int(u) for u in s.user)
    return np.array(sorted(f for f in fs if frames.start <= f < frames.stop), dtype=int)


def clean_split_frames(
    inputs, frames: range, *, velocity: float = 0.0, both_ways: bool = False
) -> np.ndarray:
    """Frames at which a pass may start afresh with exactly the result of one whole track.

    The tracker carries state from frame to frame (:class:`fauna_usd.track_state.TrackState`):
    the solve's correction of the key poses (the prediction), each snake's
    last two tracked frames and the previous grey plate (propagation). A
    track started at ``K`` with nothing carried gives the whole track's
    result from ``K`` on when at ``K`` none of it is read, and so does a
    backward pass started at ``K`` from the forward result there (the
    conditions are the same both ways):

    - every segment has a rotation key at ``K`` and the root translation a
      key (the prediction there is the key pose, with or without a correction);
    - every snake with user points at or before ``K`` has user points at ``K``
      (its points there are the user's, whatever was tracked before); with
      ``both_ways``, every snake with user points at all (the backward pass
      carries a snake down from its later user points);
    - a snake that propagates by ``extrapolate`` also has user points at
      ``K - 1`` or ``K + 1`` (it reads two earlier frames at ``K + 1``);
    - ``velocity`` is 0 (else the prediction at ``K + 1`` reads the solve at ``K - 1``).

    Parameters
    ----------
    inputs : fauna_usd.stage.track_inputs.TrackInputs
        With a model (a snakes-only track is not split).
    frames : range
        The shot's frames.
    velocity : float, keyword-only
        ``TrackOptions.velocity``.
    both_ways : bool, keyword-only
        For a two-way track (``TrackOptions.both_ways``).

    Returns
    -------
    ndarray of int, shape (C,)
        Sorted clean frames after the first frame.
    """
    model = getattr(inputs, "model", None)
    if model is None or velocity != 0.0:
        return np.zeros(0, int)
    n = len(model.hierarchy)
    keyed = None
    for i in range(n):
        kt = inputs.rotation_keys.get(i)
        got = set() if kt is None else {int(t) for t in np.asarray(kt[0]).reshape(-1)}
        keyed = got if keyed is None else keyed & got
    if inputs.translation_keys is None:
        return np.zeros(0, int)
    keyed = (keyed or set()) & {int(t) for t in np.asarray(inputs.translation_keys[0]).reshape(-1)}
    out = []
    for k in sorted(keyed):
        if not (frames.start < k < frames.stop):
            continue
        ok = True
        for s in inputs.snakes:
            users = sorted(int(u) for u in s.user)
            if not users or (users[0] > k and not both_ways):
                continue  # not started yet: nothing carried
            if k not in s.user:
                ok = False
            elif (
                s.params.propagation == "extrapolate"
                and (k - 1) not in s.user
                and (k + 1) not in s.user
                and k + 1 < frames.stop
            ):
                ok = False
            if not ok:
                break
        if ok:
            out.append(k)
    return np.array(out, dtype=int)


def backward_restart_frames(
    inputs, frames: range, *, velocity: float = 0.0, at_user_points: bool = True
) -> np.ndarray:
    """Frames at which the backward pass of a two-way track starts afresh from the forward result.

    Always the clean frames (:func:`clean_split_frames` with ``both_ways``:
    nothing the pass carried is read there, so a restart changes only
    rounding). With ``at_user_points`` also every frame where each snake that
    has user points at all has them, keyed or not: the snakes start there
    from the user's points either way, and the pose from the forward result
    there (the one solve.usda shows at that frame) instead of the backward
    pass's own. The backward pass then falls into independent intervals,
    each of which needs only the forward results at its upper end
    (:func:`fauna_usd.track._track_backward`).

    Parameters
    ----------
    inputs : fauna_usd.stage.track_inputs.TrackInputs
    frames : range
        The shot's frames.
    velocity : float, keyword-only
        ``TrackOptions.velocity``.
    at_user_points : bool, keyword-only
        ``TrackOptions.backward_restarts == "user"``.

    Returns
    -------
    ndarray of int, shape (R,)
        Sorted, after the first frame.
    """
    out = set(clean_split_frames(inputs, frames, velocity=velocity, both_ways=True).tolist())
    if at_user_points:
        users = [set(int(u) for u in s.user) for s in inputs.snakes if len(s.user)]
        if users:
            common = set.intersection(*users)
            out |= {f for f in common if frames.start < f < frames.stop}
    return np.array(sorted(out), dtype=int)


def forward_weights(frames: np.ndarray, resets: np.ndarray) -> np.ndarray:
    """Weight of the forward pass per frame in a two-way track (the backward pass: ``1 - w``).

    Each pass drifts from the last frame where it started afresh (a reset
    frame, :func:`reset_frames`): the forward pass from the latest reset at or
    before ``f`` (``a = f - r0``), the backward pass from the earliest at or
    after it (``b = r1 - f``). The weight of the forward pass is
    ``b / (a + b)``: 1 at a reset frame, falling linearly to 0 at the next
    one; 1 after the last reset (no backward pass there) and 0 before the first.

    Parameters
    ----------
    frames : ndarray of int, shape (F,)
    resets : ndarray of int, shape (R,), sorted

    Returns
    -------
    ndarray, shape (F,), values in [0, 1]
    """
    frames = np.asarray(frames, dtype=int)
    resets = np.asarray(resets, dtype=int)
    if len(resets) == 0:
        return np.ones(len(frames))
    i = np.searchsorted(resets, frames, side="right")  # resets[i - 1] <= f < resets[i]
    a = np.where(i > 0, frames - resets[np.maximum(i - 1, 0)], np.inf)
    j = np.searchsorted(resets, frames, side="left")  # resets[j] >= f
    b = np.where(j < len(resets), resets[np.minimum(j, len(resets) - 1)] - frames, np.inf)
    w = np.ones(len(frames))
    both = np.isfinite(a) & np.isfinite(b) & (a + b > 0)
    w[both] = b[both] / (a[both] + b[both])
    w[np.isinf(a) & np.isfinite(b)] = 0.0
    return w


def blend_frame(
    fwd: FrameResult,
    bwd: FrameResult,
    w: float,
    hierarchy: Hierarchy,
    anchors: dict,
    plane: ImagePlane,
    *,
    plate_depth: float,
    across_edges: bool = False,
) -> FrameResult:
    """One frame of a two-way track: the weighted mean of its forward and backward results.

    The pose by normalised linear interpolation of quaternions on one
    hemisphere, the root translation, world motion (its rotation the shorter
    way round) and snake points linearly, all with weight ``w`` on the forward
    pass. Residuals are measured again against the blended pose (across the
    snake with ``across_edges``, as the solve measures them; world points
    from their anchor moved by the blended world motion); visibility is the
    dominant pass's. A snake only the forward pass tracked keeps its forward
    points.

    Parameters
    ----------
    fwd, bwd : FrameResult
        The forward result (as written to solve.usda) and the backward one,
        both with a pose.
    w : float
        Weight of the forward pass (:func:`forward_weights`), 0..1.
    hierarchy : fauna_usd.kinematics.Hierarchy
    anchors : dict of str to tuple or None
        ``{name: (segments (K,) int, local (K, 3)) or None}``: each forward
        snake's anchors held at the frame.
    plane : fauna_usd.projection.ImagePlane
    plate_depth : float
        World Z of the plate (world-segment anchors).
    across_edges : bool
        Whether the track fitted across edges (how residuals are measured).

    Returns
    -------
    FrameResult
        Rotations rounded to what USD stores (:func:`fauna_usd.results.as_stored`).
    """
    h = hierarchy
    q_f, q_b = fwd.rotations, np.asarray(bwd.rotations, float)
    q_b = np.where(np.sum(q_f * q_b, axis=1, keepdims=True) < 0, -q_b, q_b)
    rots = rot.normalize(w * q_f + (1.0 - w) * q_b)
    root = w * fwd.root_translate + (1.0 - w) * np.asarray(bwd.root_translate, float)
    world = fwd.world
    if world is not None and bwd.world is not None:
        turn = float(bwd.world.rotation) - world.rotation
        turn = (turn + np.pi) % (2.0 * np.pi) - np.pi  # the shorter way round
        world = WorldMotion(
            w * world.translation + (1.0 - w) * np.asarray(bwd.world.translation, float),
            world.rotation + (1.0 - w) * turn,
        )
    wr, wp = forward_kinematics(h, rots, root - h.rest_offsets[0])
    snakes, anchors_world, res_all = {}, {}, []
    for name, sf in fwd.snakes.items():
        p_f, v_f = sf.points, sf.visible
        got = bwd.snakes.get(name)
        conf, lost = sf.confidence, sf.lost
        if got is None or len(got.points) != len(p_f):
            pts, vis = p_f, v_f  # only the forward pass tracked it here
        else:
            pts = w * p_f + (1.0 - w) * np.asarray(got.points, float)
            vis = v_f if w >= 0.5 else got.visible
            if w < 0.5:  # confidence and loss: the dominant pass's, like vis
                conf, lost = got.confidence, got.lost
        res = None
        a = anchors.get(name)
        if a is not None and len(a[0]) == len(pts):
            aw = anchor_world(wr, wp, *a, plate_depth=plate_depth)
            anchors_world[name] = aw
            diff = pts - plane.world_to_pixels(aw)
            if across_edges:  # the across-edge residual, as the solve reports it
                res = np.abs(np.sum(diff * polyline_normals(pts), axis=1))
            else:
                res = np.linalg.norm(diff, axis=1)
            if world is not None:  # world anchors are seen moved by the world motion
                body = np.asarray(a[0]) >= 0
                seen = rotate(aw[~body, :2], world.rotation) + world.translation
                res[~body] = np.linalg.norm(plane.world_to_pixels(seen) - pts[~body], axis=1)
            res_all.append(res if vis is None else res[np.asarray(vis, bool)])
        snakes[name] = SnakeResult(pts, vis, res, conf, lost)
    mean_res = float(np.concatenate(res_all).mean()) if res_all and sum(len(r) for r in res_all) else None
    return FrameResult(
        snakes=snakes,
        rotations=as_stored(rots),
        root_translate=root,
        world=world,
        anchors_world=anchors_world,
        mean_residual=mean_res,
    )
