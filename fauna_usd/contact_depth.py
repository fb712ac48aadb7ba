"""Root depth from foot contacts: a pass over a solved track (``TrackOptions.contact_depth``).

The orthographic plate does not show the root's depth (world Z): the track
keeps the keys' interpolated root depth. While a foot is planted, though, its
world position does not move, and the solved pose says how far in depth it
lies from the root (the out-of-plane turns the plate shows as
foreshortening). So during a contact the root's depth is the planted tip's
depth less the chain's offset from the root to it::

    root_z(t) = tip_z - (tip_z(t) - root_z(t)) in the solved pose

The pass, pure numpy, for any hierarchy (biped or quadruped):

1. **Contacts** (:func:`detect_contacts`): the tips of leaf segments (the
   segment's origin plus its axis times its length) that are near-still on
   the plate and low. Near-still: the tip's projection moves by less than
   ``still`` times the model's size on the plate per second between two
   frames; low: it lies less than ``low`` times the model's size above the
   lowest leaf tip of the frame (plate y). The model's size is the largest
   extent of its rest-pose joints and tips in pixels. A contact run is at
   least ``min_run`` consecutive such frames.
2. **Depth in a run** (:func:`depth_correction`): the root depth per frame
   so that the planted tip's world Z stays at the run's value at its most
   trusted frame: a key frame inside the run (the keys are the truth there),
   else the run's mean under the keys' depth (the correction then averages
   zero over the run). Where several runs overlap, their corrections are
   averaged, a run holding a key frame counting ``KEYED_WEIGHT`` times.
3. **Elsewhere**: the correction is interpolated linearly between the frames
   runs set and the key frames, where it is held at zero; before the first
   and after the last of those it is held at their value.

The correction is added to the keys' interpolated root depth, which the
track keeps, so the pass gives the same result when run again.
"""

from __future__ import annotations

import numpy as np

from .kinematics import Hierarchy, forward_kinematics

__all__ = [
    "KEYED_WEIGHT",
    "LOW",
    "MIN_RUN",
    "STILL",
    "contact_depth",
    "depth_correction",
    "detect_contacts",
    "leaf_tips",
    "model_size",
]

#: Near-still: a tip's plate speed below this fraction of the model's size per second.
STILL = 0.15
#: Low: a tip less than this fraction of the model's size above the frame's lowest tip.
LOW = 0.05
#: Fewest consecutive frames of a contact run.
MIN_RUN = 3
#: Weight of a run that holds a key frame where runs overlap (the others: 1).
KEYED_WEIGHT = 10.0


def leaves(hierarchy: Hierarchy) -> np.ndarray:
    """Indices of the segments with no children."""
    return np.array([i for i in range(len(hierarchy)) if not np.any(hierarchy.parents == i)], dtype=int)


def leaf_tips(hierarchy: Hierarchy, world_rot: np.ndarray, world_pos: np.ndarray) -> np.ndarray:
    """World tips ``(..., L, 3)`` of the leaf segments (:func:`leaves`) from world frames."""
    lv = leaves(hierarchy)
    ax = hierarchy.axes[lv] * hierarchy.lengths[lv, None]
    return world_pos[..., lv, :] + np.einsum("...jab,jb->...ja", world_rot[..., lv, :, :], ax)


def model_size(hierarchy: Hierarchy) -> float:
    """Largest extent of the rest pose's joints and leaf tips, world units."""
    t, r = hierarchy.rest_pose()
    wr, wp = forward_kinematics(hierarchy, r, t)
    pts = np.concatenate([wp, leaf_tips(hierarchy, wr, wp)])
    return float(np.max(pts.max(axis=0) - pts.min(axis=0)))


def _runs(mask: np.ndarray) -> list:
    """``[(start, stop), ...]`` of the runs of True in a 1-D mask."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(int)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def detect_contacts(
    tips_px: np.ndarray,
    size_px: float,
    fps: float,
    *,
    still: float = STILL,
    low: float = LOW,
    min_run: int = MIN_RUN,
) -> np.ndarray:
    """Contact frames of each leaf tip from its plate positions (module notes, step 1).

    Parameters
    ----------
    tips_px : ndarray, shape (T, L, 2)
        Leaf tips on the plate, pixels (x right, y down), consecutive frames.
    size_px : float
        The model's size on the plate, pixels (:func:`model_size` over units per pixel).
    fps : float
        Frames per second of the shot.
    still, low : float
        Thresholds, fractions of ``size_px`` (per second for ``still``).
    min_run : int
        Fewest consecutive contact frames.

    Returns
    -------
    ndarray of bool, shape (T, L)
    """
    p = np.asarray(tips_px, float)
    t, n = p.shape[:2]
    out = np.zeros((t, n), bool)
    if t < 2 or n == 0:
        return out
    is_low = (np.max(p[..., 1], axis=1, keepdims=True) - p[..., 1]) < low * size_px
    step = np.linalg.norm(np.diff(p, axis=0), axis=-1) < still * size_px / fps  # (T-1, L)
    pair = step & is_low[1:] & is_low[:-1]
    for j in range(n):
        for s, e in _runs(pair[:, j]):  # pairs s..e-1 join frames s..e
            if e + 1 - s >= min_run:
                out[s : e + 1, j] = True
    return out


def depth_correction(
    contacts: np.ndarray, offsets: np.ndarray, root_z: np.ndarray, keyed: np.ndarray
) -> np.ndarray:
    """Correction of the root depth per frame (module notes, steps 2 and 3).

    Parameters
    ----------
    contacts : ndarray of bool, shape (T, L)
        Contact frames per tip; each run of True is one contact.
    offsets : ndarray, shape (T, L)
        World Z of each tip less the root's, in the solved pose.
    root_z : ndarray, shape (T,)
        The keys' interpolated root depth (world Z).
    keyed : ndarray of bool, shape (T,)
        Key frames: the correction is zero there.

    Returns
    -------
    ndarray, shape (T,)
        Add to ``root_z``. Zero everywhere when there is no contact.
    """
    contacts = np.asarray(contacts, bool)
    offsets = np.asarray(offsets, float)
    root_z = np.asarray(root_z, float)
    keyed = np.asarray(keyed, bool)
    t = len(root_z)
    acc, wsum = np.zeros(t), np.zeros(t)
    for j in range(contacts.shape[1]):
        for s, e in _runs(contacts[:, j]):
            tip = root_z[s:e] + offsets[s:e, j]  # the tip's depth under the keys' root depth
            k = np.flatnonzero(keyed[s:e])
            c, w = (tip[k[0]], KEYED_WEIGHT) if len(k) else (tip.mean(), 1.0)
            acc[s:e] += w * (c - tip)
            wsum[s:e] += w
    if not np.any(wsum > 0):
        return np.zeros(t)
    d = np.full(t, np.nan)
    d[wsum > 0] = acc[wsum > 0] / wsum[wsum > 0]
    d[keyed] = 0.0
    known = np.flatnonzero(~np.isnan(d))
    return np.interp(np.arange(t), known, d[known])


def contact_depth(
    hierarchy: Hierarchy,
    rotations: np.ndarray,
    root_translate: np.ndarray,
    key_root_z: np.ndarray,
    keyed: np.ndarray,
    units_per_pixel: float,
    fps: float,
    **thresholds,
) -> tuple[np.ndarray, np.ndarray]:
    """The solved track's root translations with their depth from the foot contacts.

    Parameters
    ----------
    hierarchy : Hierarchy
    rotations : ndarray, shape (T, N, 4)
        Solved joint rotations of consecutive frames.
    root_translate : ndarray, shape (T, 3)
        Solved root ``xformOp:translate`` values (rest offset included).
    key_root_z : ndarray, shape (T,)
        The keys' interpolated root ``xformOp:translate`` Z at those frames.
    keyed : ndarray of bool, shape (T,)
        Frames where the root translation is keyed.
    units_per_pixel : float
        The plate's scale.
    fps : float
    **thresholds
        ``still``, ``low``, ``min_run`` of :func:`detect_contacts`.

    Returns
    -------
    root_translate : ndarray, shape (T, 3)
        X and Y as solved, Z the keys' depth plus the correction.
    contacts : ndarray of bool, shape (T, L)
        Contact frames of the leaf tips (:func:`leaves` order).
    """
    root = np.array(root_translate, float)
    wr, wp = forward_kinematics(hierarchy, rotations, root - hierarchy.rest_offsets[0])
    tips = leaf_tips(hierarchy, wr, wp)
    px = np.stack([tips[..., 0], -tips[..., 1]], axis=-1) / units_per_pixel  # plate x right, y down
    contacts = detect_contacts(px, model_size(hierarchy) / units_per_pixel, fps, **thresholds)
    offsets = tips[..., 2] - wp[:, :1, 2]
    root[:, 2] = np.asarray(key_root_z, float) + depth_correction(
        contacts, offsets, np.asarray(key_root_z, float), keyed
    )
    return root, contacts
