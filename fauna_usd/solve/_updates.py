"""The closed-form updates of one pass (paper 3.5.1-3.5.3), vectorised over a level.

World frame throughout: X right, Y up, Z the plate normal toward the viewer,
world units; angles in radians. "Projected" means with Z dropped (the
paper's superscript ``pw``). Where these depart from the paper's text, see
``docs/design_notes/solve.md``.
"""

from __future__ import annotations

import numpy as np

from ._matrices import _mv, _rot_about_xy, _rot_z_cs

#: Smallest tilt (radians) an out-of-plane update leaves a segment with: a segment
#: whose best fit lies in the plate stays this close to it on its own side, so
#: the side is still known in the next frame (design notes, "Smallest tilt").
_MIN_TILT = 1e-5
#: Largest elevation (radians, either side) an update leaves an axis at: at least
#: ``_MIN_TILT`` off Z, where it would have no projected direction to turn about.
_MAX_TILT = 0.5 * np.pi - _MIN_TILT


def _translation(w: np.ndarray, targets: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Root translation ``(2,)`` on the plate (3.5.1): the ``w``-weighted mean of
    ``P - A^pw`` over targets ``(n, 2)`` and world anchors ``(n, 3)``; ``w.sum() > 0``."""
    return (w[:, None] * (targets - anchors[:, :2])).sum(0) / w.sum()


def _in_plane_angles(k, lab, wi, c, Ai, tgt):
    """Image-plane rotation angles ``(k,)`` about world Z (3.5.2).

    Parameters
    ----------
    k : int
        Number of level segments.
    lab : ndarray of int, shape (n,)
        Level position of the segment each point pulls.
    wi : ndarray, shape (n,)
        Point weights (0: no in-plane pull).
    c : ndarray, shape (n, 2)
        Centre of the turn of each point's segment, projected.
    Ai : ndarray, shape (n, 3)
        World anchors.
    tgt : ndarray, shape (n, 2)
        Targets ``P`` on the plate.

    Returns
    -------
    ndarray, shape (k,)
        Per segment, the ``w r^2``-weighted mean angle from ``A^pw - c`` to
        ``P - c`` (0 for a segment without pulling points).
    """
    u = Ai[:, :2] - c
    v = tgt - c
    uv = u[:, :, None] * v[:, None, :]  # u_a v_b: the products of the cross and dot products
    theta = np.arctan2(uv[:, 0, 1] - uv[:, 1, 0], uv[:, 0, 0] + uv[:, 1, 1])
    uu = u * u
    r2 = wi * (uu[:, 0] + uu[:, 1])
    den = np.bincount(lab, r2, k)
    return np.divide(np.bincount(lab, r2 * theta, k), den, out=np.zeros(k), where=den > 0)


def _out_of_plane(group, L, lab, wo, ctr, A_ids, pt, side):
    """Angles ``phi (k,)`` and world axes ``(k, 3)`` of the out-of-plane turns (3.5.3).

    In the frame turned by alpha about Z that lays the projected axis on X,
    the turn is about Y by ``phi`` and the error of a point is its X
    difference: the paper's ``E = sum w (P_x - A_x cos phi - A_z sin phi)^2``.
    ``E`` is a trigonometric polynomial of degree 2 in ``phi``; its minimum
    is found over the turns that keep the axis on its side of the plate,
    elevation ``el - phi`` between ``_MIN_TILT`` and ``_MAX_TILT`` on the
    side of ``el`` (``side`` where ``el`` is 0; both sides where ``side`` is
    0), on a grid (and no turn) polished by Newton steps; it never increases
    ``E``. This replaces the paper's first-order ``tan phi`` (design notes,
    "Out-of-plane angle").

    Parameters
    ----------
    group : ndarray, shape (k, n)
        1 where point ``j`` pulls level segment ``i`` (``lab``), else 0.
    L : ndarray, shape (k, 3)
        World longitudinal axes of the level segments.
    lab : ndarray of int, shape (n,)
        Level position of the segment each point pulls.
    wo : ndarray, shape (n,)
        Point weights (0: no out-of-plane pull).
    ctr : ndarray, shape (k, 3)
        World centres of the turns (joints; the root: its pivot).
    A_ids : ndarray, shape (n, 3)
        World anchors of the pulling points.
    pt : ndarray, shape (n, 2)
        The pulling points' targets on the plate.
    side : ndarray, shape (k,)
        Side of the plate (+1, -1, 0 for either) of an axis in the plate.

    Returns
    -------
    phi : ndarray, shape (k,)
        Turns, radians; 0 where the axis is along Z, no point pulls, or the
        turn found would not lower ``E``.
    axis : ndarray, shape (k, 3)
        Unit axes ``Z x (projected axis)`` in the plate.
    """
    lp = np.hypot(L[:, 0], L[:, 1])
    okax = lp > 1e-6
    inv = 1.0 / np.where(okax, lp, 1.0)
    ex, ey = L[:, 0] * inv, L[:, 1] * inv
    c = ctr[lab]
    exl, eyl = ex[lab], ey[lab]
    a = A_ids - c
    ax = a[:, 0] * exl + a[:, 1] * eyl
    az = a[:, 2]
    wpx = wo * ((pt[:, 0] - c[:, 0]) * exl + (pt[:, 1] - c[:, 1]) * eyl)
    wax, waz = wo * ax, wo * az
    # E(phi) - const = k . (cos phi, cos 2phi, sin phi, sin 2phi), coefficients k (k, 4)
    sums = group @ np.stack([wpx * ax, wax * ax - waz * az, wpx * az, wax * az, wo], axis=1)
    coef = sums[:, :4] * _OOP_COEF
    el = np.arctan2(L[:, 2], lp)
    sgn = np.where(el != 0.0, np.sign(el), side)
    lo = np.where(sgn < 0, el + _MIN_TILT, el - _MAX_TILT)
    hi = np.where(sgn > 0, el - _MIN_TILT, el + _MAX_TILT)
    grid = lo[:, None] + (hi - lo)[:, None] * _OOP_STEPS
    grid[:, 0] = np.minimum(np.maximum(0.0, lo), hi)  # no turn: where passes end
    phi = grid[np.arange(len(lo)), np.argmin(_trig_basis(grid) @ coef[:, :, None], axis=1)[:, 0]]
    # first and second derivatives of E as coefficients of the same basis
    dk = np.stack([coef @ _OOP_D1, coef @ _OOP_D2], axis=1)  # (k, 2, 4)
    for _ in range(2):  # Newton polish of the best grid point
        d = dk @ _trig_basis(phi[:, None])[:, 0, :, None]
        d1, d2 = d[:, 0, 0], d[:, 1, 0]
        step = np.where(d2 > 0, d1 / np.where(d2 > 0, d2, 1.0), 0.0)
        phi = np.minimum(np.maximum(phi - step, lo), hi)
    worse = (_trig_basis(phi[:, None])[:, 0] * coef).sum(axis=1) >= coef[:, 0] + coef[:, 1]
    phi = np.where(okax & ~worse & (sums[:, 4] > 0), phi, 0.0)
    axis = np.zeros((len(lo), 3))
    axis[:, 0], axis[:, 1] = -ey, ex
    return phi, axis


#: Factors turning the grouped sums (px ax, ax^2 - az^2, px az, ax az) into the
#: coefficients of cos phi, cos 2phi, sin phi, sin 2phi in ``E`` (3.5.3).
_OOP_COEF = np.array([-2.0, 0.5, -2.0, 1.0])
#: ``coef @ _OOP_D1`` / ``_OOP_D2``: the first / second derivative of ``E`` in the same basis.
_OOP_D1 = np.array([[0, 0, -1, 0], [0, 0, 0, -2], [1, 0, 0, 0], [0, 2, 0, 0]], float)
_OOP_D2 = np.array([[-1, 0, 0, 0], [0, -4, 0, 0], [0, 0, -1, 0], [0, 0, 0, -4]], float)
#: Grid of the out-of-plane search over the allowed turns (a quarter turn on one
#: side of the plate, half a turn where either side is allowed), then Newton
#: polish, as fractions of that range: 17 points (``E`` has at most two minima a
#: turn) after a first column that :func:`_out_of_plane` sets to "no turn".
_OOP_STEPS = np.concatenate([[0.0], np.linspace(0.0, 1.0, 17)])
_ONE_TWO = np.array([1.0, 2.0])


def _trig_basis(phi: np.ndarray) -> np.ndarray:
    """``(cos phi, cos 2phi, sin phi, sin 2phi)`` of angles ``(k, m)`` as ``(k, m, 4)``."""
    a = phi[..., None] * _ONE_TWO
    return np.concatenate([np.cos(a), np.sin(a)], axis=-1)


def _canonical_frames(lv, wr, parent_rot, flip, *, init=None, minimal=False):
    """World motions giving a level's segments their canonical frames, and their axes.

    Twist: the segment's frame is reset to its initial local rotation
    carried by the current parent, swung onto the current axis direction by
    a turn about Z then about (Z x projected axis): the axis does not move,
    and the twist about it is the initial pose's (paper section 5: the keyed
    twist remains; design notes, "Twist").

    Side: where ``flip (k,)`` is given, it holds per segment the side of the
    plate (+1, -1, 0 for none) its axis must point to; an axis found on the
    other side (a parent's turn carried it through the plate; the segment's
    own update never crosses) is mirrored about the plate, which keeps its
    projection (the orthographic depth ambiguity, 3.5.3).

    Parameters
    ----------
    lv : _Level
        The level (its ``segs``, ``init`` local rotations and ``axes``).
    wr : ndarray, shape (N, 3, 3)
        Current world rotations of all segments.
    parent_rot : ndarray, shape (k, 3, 3)
        World rotations of the level segments' parents (identity for the root).
    flip : ndarray, shape (k,), or None

    init : ndarray, shape (k, 3, 3), optional
        The local rotations whose twist is kept (default ``lv.init``, the
        initial pose's).
    minimal : bool
        Swing by the shortest turn from the axis ``init`` gives to the
        current one (about their cross product) instead of a turn about Z
        then one about Z x (projected axis); the two differ by a twist about
        the axis, large where the axis is near the view direction.

    Returns
    -------
    R : ndarray, shape (k, 3, 3)
        World rotations about the joints taking the current frames to the
        canonical ones (identity where an axis points along Z).
    axes : ndarray, shape (k, 3)
        The world longitudinal axes after them.
    """
    base = parent_rot @ (lv.init if init is None else init)
    cur = wr[lv.segs]
    lf = _mv(base, lv.axes)
    lt = _mv(cur, lv.axes)
    hf, ht = np.hypot(lf[:, 0], lf[:, 1]), np.hypot(lt[:, 0], lt[:, 1])
    ok = (hf > 1e-9) & (ht > 1e-9)
    if flip is not None:
        mirror = ok & (lt[:, 2] * flip < 0)
        if mirror.any():
            lt = lt.copy()
            lt[mirror, 2] *= -1.0
    if minimal:  # the shortest turn taking the axis lf to lt (no twist about either)
        # (np.linalg.norm, np.sum and np.cross without their per-call overhead: the same sums,
        # products and differences)
        a0 = lf / np.maximum(np.sqrt((lf * lf).sum(axis=1, keepdims=True)), 1e-300)
        a1 = lt / np.maximum(np.sqrt((lt * lt).sum(axis=1, keepdims=True)), 1e-300)
        c = (a0 * a1).sum(axis=1)
        v = np.empty_like(a0)
        v[:, 0] = a0[:, 1] * a1[:, 2] - a0[:, 2] * a1[:, 1]
        v[:, 1] = a0[:, 2] * a1[:, 0] - a0[:, 0] * a1[:, 2]
        v[:, 2] = a0[:, 0] * a1[:, 1] - a0[:, 1] * a1[:, 0]
        K = np.zeros((len(c), 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
        good = c > -1.0 + 1e-6
        D = np.eye(3) + K + (K @ K) / np.where(good, 1.0 + c, 1.0)[:, None, None]
        if not good.all():  # opposite axes: the turn about Z, then about Z x (projected axis)
            D = np.where(good[:, None, None], D, _swing(lf, lt, hf, ht, ok))
    else:
        D = _swing(lf, lt, hf, ht, ok)
    R = D @ base @ cur.swapaxes(1, 2)
    if ok.all():
        return R, lt
    R[~ok] = np.eye(3)
    return R, np.where(ok[:, None], lt, _mv(cur, lv.axes))


def _swing(lf, lt, hf, ht, ok):
    """Rotations ``(k, 3, 3)``: the turn about Z taking the projected axis direction of ``lf``
    to that of ``lt`` (``hf``, ``ht`` their projected lengths), then the turn about Z x (that
    direction) by the difference of their elevations; cosines and sines from the unit axes.
    Where not ``ok`` (an axis along Z) the result is not used."""
    hf_, ht_ = np.where(ok, hf, 1.0), np.where(ok, ht, 1.0)
    ufx, ufy = lf[:, 0] / hf_, lf[:, 1] / hf_
    utx, uty = lt[:, 0] / ht_, lt[:, 1] / ht_
    cz, sz = ufx * utx + ufy * uty, ufx * uty - ufy * utx
    cp, sp = hf * ht + lf[:, 2] * lt[:, 2], lf[:, 2] * ht - hf * lt[:, 2]
    n = np.hypot(cp, sp)  # 1 up to the rounding drift of the axes
    n = np.where(n > 0, n, 1.0)
    cp, sp = cp / n, sp / n
    return _rot_about_xy(-uty, utx, cp, sp) @ _rot_z_cs(cz, sz)
