"""The generic alternative to the closed-form solve, shared by the benchmarks:
``scipy.optimize.least_squares`` over the same residuals (projected anchor
minus contour point), every joint with three rotation parameters and the root
with an image-plane translation. World-segment points are not handled."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from scipy.optimize import least_squares

from fauna_usd import rotations as rot
from fauna_usd.kinematics import forward_kinematics


def least_squares_solve(
    hierarchy,
    rotations,
    root_translation,
    segments,
    local,
    targets,
    *,
    translate=True,
    in_plane=True,
    out_of_plane=False,
    weights=None,
    options=None,
    max_nfev=None,
    prior=None,
):
    """Same signature and result fields as :func:`fauna_usd.solve.solve_frame`
    (plus ``nfev``); ``weights`` scale the residuals like the closed form's.
    ``prior`` (the key prior of the closed-form solve) is accepted and not used: this is the
    plain least-squares fit of the points."""
    n = len(hierarchy)
    segments = np.asarray(segments, int)
    w = np.sqrt(np.ones(len(segments)) if weights is None else np.asarray(weights, float))
    q0, t0 = np.asarray(rotations, float), np.asarray(root_translation, float)
    moves = bool(np.any(np.broadcast_to(np.asarray(translate, bool), w.shape) & (w > 0)))

    def pose(x):
        q = rot.multiply(q0, rot.from_rotvec(x[2:].reshape(n, 3)))
        return q, t0 + (np.array([x[0], x[1], 0.0]) if moves else 0.0)

    def anchors(x):
        q, t = pose(x)
        wr, wp = forward_kinematics(hierarchy, q, t)
        return np.einsum("pij,pj->pi", wr[segments], local)[:, :2] + wp[segments, :2]

    sol = least_squares(
        lambda x: ((anchors(x) - targets) * w[:, None]).ravel(), np.zeros(2 + 3 * n), max_nfev=max_nfev
    )
    q, t = pose(sol.x)
    return SimpleNamespace(
        rotations=q,
        root_translation=t,
        world_translation=None,
        world_rotation=None,
        nfev=sol.nfev,
        weights=w**2,
        residuals=np.linalg.norm(anchors(sol.x) - targets, axis=1),
    )
