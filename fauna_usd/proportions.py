"""Segment proportions: per-segment length and width scales (paper section 3.3).

"First the user must find a correct segment size by adjusting the model to
the image." A segment's proportions are two dimensionless factors: its
**length scale** ``L`` (along its longitudinal axis ``a``, a unit vector in
the segment frame) and its **width scale** ``W`` (across it). They stretch
everything the segment frame holds by the linear map

    S = W * I + (L - W) * a a^T          (segment frame, world units)

so that

* the rest offsets of its children (their joints, in this frame) become
  ``S @ restOffset`` (the root's own rest offset, a world position, stays);
* its ``length`` becomes ``L * length`` (``S a = L a``; the axis direction stays);
* each of its ellipsoids becomes the image of the old one under ``S``: the
  centre ``S @ center`` and the ellipsoid ``S O diag(r)`` (an ellipsoid aligned
  with the axis keeps its orientation, its radii along ``a`` times ``L``,
  across times ``W``; any other one is re-oriented exactly by an SVD).

Joint rotations, axes, limits and the hierarchy do not change, so a pose
(root translation and rotations) means the same thing at any proportions;
the joint positions of forward kinematics move with the scaled offsets.
Anchors (section 3.4) are positions in segment frames in world units: they
do **not** stretch with a segment whose scales change after they were
made; re-anchor after changing proportions (``fauna-usd model --reanchor``
or ``fauna-usd anchor``).

Pure numpy; :mod:`fauna_usd.stage.proportions_io` reads and writes the
scales as ``fauna:lengthScale`` / ``fauna:widthScale`` opinions.
"""

from __future__ import annotations

import re

import numpy as np

from . import rotations as rot
from .errors import InputError
from .kinematics import Anatomy, Hierarchy, Model

#: Smallest and largest scale a user may author (a factor of 10 either way is
#: no longer a proportion but another creature).
SCALE_LIMITS = (0.1, 10.0)


def check_scales(length: np.ndarray, width: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(length (N,), width (N,))`` as float arrays; InputError outside :data:`SCALE_LIMITS`."""
    length = np.broadcast_to(np.asarray(length, float), (n,)).copy()
    width = np.broadcast_to(np.asarray(width, float), (n,)).copy()
    lo, hi = SCALE_LIMITS
    for what, v in (("length", length), ("width", width)):
        bad = ~(np.isfinite(v) & (v >= lo) & (v <= hi))
        if np.any(bad):
            raise InputError(
                f"{what} scale {v[bad][0]!r} (segment {int(np.flatnonzero(bad)[0])}) is outside {lo}..{hi}"
            )
    return length, width


def stretch_matrices(hierarchy: Hierarchy, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """``S_i = W_i I + (L_i - W_i) a_i a_i^T`` per segment, shape ``(N, 3, 3)``."""
    a = hierarchy.axes
    eye = np.eye(3)[None]
    return width[:, None, None] * eye + (length - width)[:, None, None] * np.einsum("ni,nj->nij", a, a)


def _stretch_ellipsoid(s: np.ndarray, orient: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Image of the ellipsoid ``(orientation quat, radii)`` under the linear map ``s``."""
    o = rot.to_matrix(orient)
    m = s @ o * radii[None, :]  # columns: stretched semi-axes
    g = m.T @ m
    off = g - np.diag(np.diag(g))
    if np.abs(off).max() <= 1e-12 * np.trace(g):  # axes stay orthogonal: keep them
        return orient.copy(), np.sqrt(np.diag(g))
    u, sig, _ = np.linalg.svd(m)
    # Keep each original axis's slot: match the new axes to the old ones.
    order = np.zeros(3, int)
    free = [0, 1, 2]
    for k in np.argsort(-np.abs(u.T @ o).max(axis=0)):
        j = max(free, key=lambda c: abs(u[:, c] @ o[:, k]))
        order[k] = j
        free.remove(j)
    u, sig = u[:, order], sig[order]
    u = u * np.sign(np.sum(u * o, axis=0) + 1e-300)[None, :]
    if np.linalg.det(u) < 0:
        u[:, 0] = -u[:, 0]
    return rot.from_matrix(u), sig


def scale_model(model: Model, length, width=1.0) -> Model:
    """The model with per-segment proportions applied (see the module notes).

    Parameters
    ----------
    model : Model
        The unscaled model (as in its asset).
    length, width : float or array_like, shape (N,)
        Length and width scales per segment, dimensionless, within
        :data:`SCALE_LIMITS`; 1 leaves a segment as it is.

    Returns
    -------
    Model
        ``model`` itself when every scale is exactly 1, else a new model.

    Examples
    --------
    >>> from fauna_usd.models import builtin_model
    >>> m = builtin_model("human")
    >>> i = m.hierarchy.index("thighL")
    >>> L = np.ones(len(m.hierarchy)); L[i] = 1.5
    >>> s = scale_model(m, L)
    >>> bool(np.isclose(s.hierarchy.lengths[i], 1.5 * m.hierarchy.lengths[i]))
    True
    """
    h, a = model.hierarchy, model.anatomy
    length, width = check_scales(length, width, len(h))
    if np.all(length == 1.0) and np.all(width == 1.0):
        return model
    s = stretch_matrices(h, length, width)
    offsets = h.rest_offsets.copy()
    for j in range(1, len(h)):
        offsets[j] = s[h.parents[j]] @ h.rest_offsets[j]
    hier = Hierarchy(
        names=h.names,
        parents=h.parents,
        rest_offsets=offsets,
        axes=h.axes,
        lengths=h.lengths * length,
        chains=h.chains,
        influence=h.influence,
        limits_enabled=h.limits_enabled,
        limits_min=h.limits_min,
        limits_max=h.limits_max,
    )
    centers = np.einsum("eij,ej->ei", s[a.segments], a.centers) if len(a) else a.centers
    orients, radii = a.orientations.copy(), a.radii.copy()
    for e in range(len(a)):
        orients[e], radii[e] = _stretch_ellipsoid(s[a.segments[e]], a.orientations[e], a.radii[e])
    anat = Anatomy(segments=a.segments, centers=centers, radii=radii, orientations=orients, names=a.names)
    return Model(name=model.name, hierarchy=hier, anatomy=anat)


_MIRRORS = (("Left", "Right"), ("left", "right"), ("LEFT", "RIGHT"))


def mirror_name(name: str) -> str | None:
    """The name of the other side's segment (``LeftArm`` <-> ``RightArm``, ``thighL`` <->
    ``thighR``, ``LHipJoint`` <-> ``RHipJoint``, ``lfemur`` <-> ``rfemur``, ``foot_l`` <->
    ``foot_r``), or None for a name with no side."""
    for a, b in _MIRRORS:
        if a in name:
            return name.replace(a, b)
        if b in name:
            return name.replace(b, a)
    swap = {"L": "R", "R": "L", "l": "r", "r": "l"}
    m = re.match(
        r"^([LRlr])(?=[A-Z]|femur|tibia|foot|toes|humerus|radius|wrist|hand|"
        r"fingers|thumb|clavicle|hip)(.*)$",
        name,
    )
    if m:
        return swap[m.group(1)] + m.group(2)
    m = re.match(r"^(.*?)(_?)([LRlr])(\d*)$", name)
    if m and (m.group(2) or m.group(3).isupper()) and m.group(1) and not m.group(1).endswith(("L", "R")):
        return m.group(1) + m.group(2) + swap[m.group(3)] + m.group(4)
    return None


def mirror_pairs(names) -> dict:
    """``{index: index of the other side}`` for every segment whose mirror name exists."""
    idx = {n: i for i, n in enumerate(names)}
    out = {}
    for i, n in enumerate(names):
        m = mirror_name(n)
        if m is not None and m in idx and idx[m] != i:
            out[i] = idx[m]
    return out


def random_proportions(names, amount: float, *, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Seeded per-segment ``(length, width)`` factors uniform in ``[1 - amount, 1 + amount]``.

    Left/right pairs (:func:`mirror_pairs`) get equal factors (the first of
    the pair in ``names`` order draws them), so a synthetic body stays symmetric.
    """
    if not 0.0 <= amount < 1.0:
        raise InputError(f"--proportions must be a fraction in [0, 1), got {amount}")
    rng = np.random.default_rng(seed)
    n = len(names)
    f = rng.uniform(1.0 - amount, 1.0 + amount, size=(n, 2))
    for i, j in mirror_pairs(names).items():
        if j < i:
            f[i] = f[j]
    return f[:, 0].copy(), f[:, 1].copy()
