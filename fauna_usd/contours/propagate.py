"""Carrying fsnakes across frames (paper section 3.2) and moving them.

Section 3.2: fsnakes in intervening frames are created "by copying from
another frame, by interpolating between fsnakes already created, or by
extrapolating positions in two previous frames"; a rigid fsnake is
interpolated as one rotation + translation, a non-rigid one point by point.
Beyond the paper, pyramidal Lucas-Kanade optical flow (OpenCV) carries the
points from the previous frame. User-placed points always win.

Points are image pixels (x right, y down, origin at the top-left corner of
the top-left pixel), arrays ``(K, 2)``. Angles are radians, positive from +x
toward +y (clockwise on screen, since y points down). Pure numpy + OpenCV.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import InputError
from .dense import FlowSettings, dense_carry
from .params import PROPAGATIONS, check_points


def rigid_fit(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares rotation + translation taking ``src`` (K, 2) onto ``dst``.

    Returns ``(angle, centre_src, centre_dst)``: ``dst ~ R(angle) (src -
    centre_src) + centre_dst`` (2D Procrustes without scale).
    """
    cs = src.mean(axis=0)
    cd = dst.mean(axis=0)
    a = src - cs
    b = dst - cd
    num = np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    den = np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    angle = float(np.arctan2(num, den)) if (num or den) else 0.0
    return angle, cs, cd


def rotate(v: np.ndarray, angle: float) -> np.ndarray:
    """Rotate vectors (K, 2) by ``angle`` radians (from +x toward +y)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=-1)


def interpolate(
    p0: np.ndarray, f0: float, p1: np.ndarray, f1: float, f: float, *, rigid: bool = False
) -> np.ndarray:
    """Points at frame ``f`` between ``p0`` at ``f0`` and ``p1`` at ``f1`` (f0 < f1).

    Non-rigid: each point linearly. Rigid: the best rotation + translation
    from ``p0`` to ``p1`` is interpolated (angle and centroid linearly) and
    both shapes, carried to that pose, are blended (identical for a truly
    rigid pair).
    """
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    if p0.shape != p1.shape:
        raise InputError(f"interpolate: {len(p0)} points at frame {f0:g} but {len(p1)} at {f1:g}")
    if not f1 > f0:
        raise InputError(f"interpolate: frames must increase, got {f0:g} and {f1:g}")
    s = (f - f0) / (f1 - f0)
    if not rigid:
        return (1 - s) * p0 + s * p1
    angle, c0, c1 = rigid_fit(p0, p1)
    c = (1 - s) * c0 + s * c1
    shape0 = rotate(p0 - c0, s * angle)
    shape1 = rotate(p1 - c1, -(1 - s) * angle)
    return c + (1 - s) * shape0 + s * shape1


def extrapolate(p_prev2: np.ndarray, p_prev: np.ndarray, *, rigid: bool = False) -> np.ndarray:
    """Points one frame after ``p_prev``, continuing the motion from ``p_prev2``.

    Non-rigid: ``2 p_prev - p_prev2`` per point. Rigid: the rotation +
    translation from ``p_prev2`` to ``p_prev`` applied once more to ``p_prev``.
    """
    a = np.asarray(p_prev2, float)
    b = np.asarray(p_prev, float)
    if a.shape != b.shape:
        raise InputError(f"extrapolate: {len(a)} and {len(b)} points")
    if not rigid:
        return 2 * b - a
    angle, ca, cb = rigid_fit(a, b)
    return rotate(b - cb, angle) + cb + (cb - ca)


def flow(
    points: np.ndarray,
    prev_grey: np.ndarray,
    cur_grey: np.ndarray,
    *,
    rigid: bool = False,
    window: int = 21,
    levels: int = 3,
    max_error: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Carry ``points`` from ``prev_grey`` to ``cur_grey`` by pyramidal Lucas-Kanade.

    Parameters
    ----------
    points : ndarray (K, 2)
        Pixels in the previous frame.
    prev_grey, cur_grey : ndarray (H, W) uint8
        The two frames, grey (:attr:`fauna_usd.prep.Prepared.grey`).
    rigid : bool, keyword-only
        Fit one rotation + translation to the tracked points and apply it to all.
    window : int, keyword-only
        Lucas-Kanade window size, pixels (21).
    levels : int, keyword-only
        Pyramid levels above the full image (3).
    max_error : float, optional
        Points whose LK error exceeds it count as lost.

    Returns
    -------
    points : ndarray (K, 2)
        Lost points move with the median displacement of the tracked ones
        (non-rigid) or with the fitted rigid motion; if every point is lost
        they stay where they were.
    tracked : ndarray (K,) bool
        Which points the flow found.
    """
    for name, img in (("prev_grey", prev_grey), ("cur_grey", cur_grey)):
        if not (isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim == 2):
            raise InputError(f"flow: {name} must be a (H, W) uint8 image")
    if prev_grey.shape != cur_grey.shape:
        raise InputError(f"flow: frames of shapes {prev_grey.shape} and {cur_grey.shape}")
    p = np.asarray(points, float)
    # OpenCV's LK works with pixel centres at integer coordinates.
    src = (p - 0.5).astype(np.float32).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    dst, status, err = cv2.calcOpticalFlowPyrLK(
        prev_grey, cur_grey, src, None, winSize=(window, window), maxLevel=levels, criteria=crit
    )
    dst = dst.reshape(-1, 2).astype(float) + 0.5
    ok = status.reshape(-1).astype(bool) & np.all(np.isfinite(dst), axis=1)
    if max_error is not None:
        ok &= err.reshape(-1) <= max_error
    h, w = cur_grey.shape
    ok &= (dst[:, 0] >= 0) & (dst[:, 0] <= w) & (dst[:, 1] >= 0) & (dst[:, 1] <= h)
    if not np.any(ok):
        return p.copy(), ok
    if rigid and np.count_nonzero(ok) >= 2:
        angle, cs, cd = rigid_fit(p[ok], dst[ok])
        return rotate(p - cs, angle) + cd, ok
    out = dst.copy()
    out[~ok] = p[~ok] + np.median(dst[ok] - p[ok], axis=0)
    return out, ok


def initial_points(
    frame: int,
    mode: str,
    *,
    tracked: dict,
    user: dict,
    rigid: bool = False,
    prev_grey: np.ndarray | None = None,
    cur_grey: np.ndarray | None = None,
    flow_settings: FlowSettings = FlowSettings(),  # noqa: B008 - an immutable settings record
    dense=None,
) -> tuple[np.ndarray | None, str]:
    """The points a snake starts from in ``frame`` before snapping.

    Parameters
    ----------
    frame : int
    mode : {"copy", "interpolate", "extrapolate", "flow", "model", "dense"}
        The snake's ``fauna:propagation`` ("model" is LK flow here and
        "dense" the dense flow alone: the model's part is
        :func:`fauna_usd.contours.carry.carry_with_model`).
    tracked : dict int -> ndarray (K, 2)
        Points already tracked in earlier frames of this run.
    user : dict int -> ndarray (K, 2)
        User-placed points (``fauna:userPoints`` merged across layers).
    rigid : bool, keyword-only
    prev_grey, cur_grey : ndarray (H, W) uint8, optional
        Grey frames ``frame - 1`` and ``frame``, for ``mode="flow"`` and ``"dense"``.
    flow_settings : FlowSettings, keyword-only
        The dense flow's settings (``mode="dense"``).
    dense : callable, optional
        ``dense(points) -> FlowCarry``: the dense flow already computed for
        the frame pair (:meth:`fauna_usd.contours.dense.DenseFlow.carry`), used
        in place of computing one for this snake.

    Returns
    -------
    points : ndarray (K, 2) or None
        None before the snake's first user frame (nothing to carry).
    source : str
        "user" (user points at this frame: they win), or the mode actually
        used: "copy", "interpolate", "extrapolate", "flow", "dense". Fallbacks: with
        no user frame after ``frame``, interpolate copies; with fewer than
        two previous frames, extrapolate copies; with no previous frame or
        no grey images, flow and dense copy.

    Notes
    -----
    The "previous" points of a frame are those of the latest earlier frame
    with points, user points winning over tracked ones at equal frames.
    Interpolation runs from those to the next user frame, so the estimate is
    pulled back to the user's points as the next user frame approaches.
    """
    if mode not in PROPAGATIONS:
        raise InputError(f"propagation {mode!r}, expected one of {PROPAGATIONS}")
    if mode == "model":  # carried by the model in a full track (fauna_usd.track); here: flow
        mode = "flow"
    if frame in user:
        return check_points(user[frame], what=f"user points at frame {frame}").copy(), "user"
    known = dict(tracked)
    known.update(user)  # user wins at equal frames
    before = sorted(f for f in known if f < frame)
    if not before:
        return None, "none"
    f1 = before[-1]
    p1 = np.asarray(known[f1], float)
    if mode == "interpolate":
        after = sorted(f for f in user if f > frame)
        if after:
            return interpolate(
                p1, f1, np.asarray(user[after[0]], float), after[0], frame, rigid=rigid
            ), "interpolate"
    elif mode == "extrapolate":
        if len(before) >= 2 and f1 == frame - 1 and before[-2] == frame - 2:
            return extrapolate(np.asarray(known[before[-2]], float), p1, rigid=rigid), "extrapolate"
    elif mode == "flow":
        if prev_grey is not None and cur_grey is not None and f1 == frame - 1:
            return flow(p1, prev_grey, cur_grey, rigid=rigid)[0], "flow"
    elif mode == "dense":
        if prev_grey is not None and cur_grey is not None and f1 == frame - 1:
            moved = (
                dense(p1)
                if dense is not None
                else dense_carry(p1, prev_grey, cur_grey, settings=flow_settings)
            ).points
            if rigid:
                angle, cs, cd = rigid_fit(p1, moved)
                moved = rotate(p1 - cs, angle) + cd
            return moved, "dense"
    return p1.copy(), "copy"


def move_rigid(points: np.ndarray, by=(0.0, 0.0), rotate_degrees: float = 0.0, centre=None) -> np.ndarray:
    """Move a snake as a rigid body (section 3.2: "adjust an fsnake ... as a rigid body").

    Rotation by ``rotate_degrees`` (positive from +x toward +y, clockwise on
    screen) about ``centre`` (default the centroid), then translation ``by``
    (pixels).
    """
    p = check_points(points)
    by = np.asarray(by, float)
    if by.shape != (2,) or not np.all(np.isfinite(by)) or not np.isfinite(rotate_degrees):
        raise InputError(
            f"move: got offset {by!r} and rotation {rotate_degrees!r}, expected two finite numbers and one"
        )
    c = p.mean(axis=0) if centre is None else np.asarray(centre, float)
    return rotate(p - c, np.radians(rotate_degrees)) + c + by


def move_point(points: np.ndarray, index: int, to) -> np.ndarray:
    """Move point ``index`` of a snake to ``to`` (pixels); others stay."""
    p = check_points(points).copy()
    if not (-len(p) <= index < len(p)) or int(index) != index:
        raise InputError(f"move: point index {index} outside 0..{len(p) - 1}")
    to = np.asarray(to, float)
    if to.shape != (2,) or not np.all(np.isfinite(to)):
        raise InputError(f"move: target {to!r}, expected two finite numbers")
    p[int(index)] = to
    return p
