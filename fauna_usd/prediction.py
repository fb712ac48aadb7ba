"""Pose prediction from the user's key poses and the previous solves (paper section 3.3).

Pure numpy. A pose is ``(root_translation (3,), rotations (N, 4))``: the root
translation relative to the root's rest offset, world units, and local joint
rotations as quaternions (x, y, z, w) in hierarchy order
(:mod:`fauna_usd.kinematics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import rotations as rot
from .kinematics import Hierarchy, interpolate_pose

__all__ = ["KeyPoses", "Pins", "TrackKeyPoses", "predict_pose"]


class Pins(NamedTuple):
    """What the user keyed at one frame, held by the solve there.

    Attributes
    ----------
    segments : ndarray of int, shape (M,)
        Keyed segments, sorted.
    rotations : ndarray, shape (M, 4)
        Their key rotations, quaternions (x, y, z, w).
    root_translation : ndarray, shape (3,), or None
        The keyed root translation (relative to the root's rest offset, world
        units), or None when the root translation is not keyed at the frame.
    """

    segments: np.ndarray
    rotations: np.ndarray
    root_translation: np.ndarray | None


@dataclass
class KeyPoses:
    """The user's key poses of a shot, interpolated between the keys (section 3.3).

    Attributes
    ----------
    hierarchy : fauna_usd.kinematics.Hierarchy
    rotation_keys : dict of int to tuple
        ``{segment index: (key frames (K,), quaternions (K, 4))}``.
    translation_keys : tuple or None
        ``(key frames (K,), root translations (K, 3))``: the root's
        ``xformOp:translate`` keys, world units; None when not keyed.
    """

    hierarchy: Hierarchy
    rotation_keys: dict = field(default_factory=dict)
    translation_keys: tuple | None = None

    def pose(self, f: int) -> tuple[np.ndarray, np.ndarray]:
        """The key-interpolated pose at frame ``f``: ``(root translation (3,), rotations (N, 4))``."""
        h = self.hierarchy
        t, r = interpolate_pose(h, self.rotation_keys, self.translation_keys, [f])
        return t[0] - h.rest_offsets[0], r[0]

    def beyond_scales(self, f: int, fps: float) -> tuple[np.ndarray, float]:
        """How much larger the keys' expected error is at frame ``f`` beyond the keys.

        Before the first key and after the last, key interpolation holds a
        key's pose: its error grows with the time from that key like a random
        walk, a variance ``4 a`` for ``a`` seconds away, the growth of a
        Brownian bridge between keys one second apart, whose middle (half a
        second from both) is where the expected error is the one given
        (``TrackOptions.key_prior_turn``). Between the keys, and up to a
        quarter of a second beyond them, the factor is 1.

        Parameters
        ----------
        f : int
            The frame.
        fps : float
            Frames per second of the shot (the stage's time codes per second).

        Returns
        -------
        rotations : ndarray, shape (N,)
            Per segment, from that segment's own rotation keys (1 without keys).
        translation : float
            From the root translation's keys (1 without keys).
        """
        rate = max(float(fps), 1e-9)
        g = np.ones(len(self.hierarchy))
        for i, (kt, _) in self.rotation_keys.items():
            g[i] = _beyond(np.asarray(kt), f, rate)
        gt = 1.0 if self.translation_keys is None else _beyond(np.asarray(self.translation_keys[0]), f, rate)
        return g, gt

    def rotation_keyed_at(self, f: int) -> list:
        """Indices of the segments with a rotation key at frame ``f``."""
        return [i for i, (kt, _) in self.rotation_keys.items() if np.any(np.asarray(kt) == f)]

    def translation_keyed_at(self, f: int) -> bool:
        """Whether the root translation has a key at frame ``f``."""
        return self.translation_keys is not None and bool(np.any(np.asarray(self.translation_keys[0]) == f))

    def pins(self, f: int) -> Pins | None:
        """What the user keyed at ``f``, or None when nothing is keyed there.

        A keyed pose holds at its key frame: the solve may move the other
        segments there, not these (paper section 3.3: the user positions the
        model in key frames; the automatic repositioning is for the frames
        between).
        """
        idx = self.rotation_keyed_at(f)
        t_keyed = self.translation_keyed_at(f)
        if not idx and not t_keyed:
            return None
        key_t, key_r = self.pose(f)
        idx = np.array(sorted(idx), dtype=int)
        return Pins(idx, key_r[idx], key_t if t_keyed else None)


def _beyond(key_frames: np.ndarray, f: int, fps: float) -> float:
    """:meth:`KeyPoses.beyond_scales` for one set of key frames."""
    if len(key_frames) == 0:
        return 1.0
    a = max(float(key_frames.min()) - f, f - float(key_frames.max()), 0.0) / fps
    return max(1.0, 4.0 * a)


class TrackKeyPoses(KeyPoses):
    """:class:`KeyPoses` that remember the last few frames' interpolated poses.

    A track asks for the key pose of a frame several times (the prediction,
    the key prior, the pins, and the next frame's prediction) and its keys do
    not change while it runs; the poses are computed once and returned as
    copies, the same numbers as :meth:`KeyPoses.pose`.
    """

    #: How many frames' poses are kept (the frame, the one before and the one before that).
    KEEP = 4

    def pose(self, f: int) -> tuple[np.ndarray, np.ndarray]:
        memo = self.__dict__.setdefault("_memo", {})
        got = memo.get(f)
        if got is None:
            got = memo[f] = super().pose(f)
            while len(memo) > self.KEEP:
                del memo[next(iter(memo))]
        return got[0].copy(), got[1].copy()


def predict_pose(
    keys: KeyPoses,
    f: int,
    prev_pose: tuple | None = None,
    prev2_pose: tuple | None = None,
    *,
    direction: int = 1,
    velocity: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted pose at frame ``f`` from the keys and the previous solves.

    The solve's correction of the key pose, ``c = key^-1 * solve`` per joint
    (and ``solve - key`` for the root translation), is carried from the
    previous frame to ``f`` and extrapolated with its velocity over the last
    two frames (times ``velocity``): so a shot keyed once follows its own
    motion, and longitudinal and out-of-plane turns come from the keys as
    section 3.3 wants. Segments (and the root translation) keyed exactly at
    ``f`` take their key.

    Parameters
    ----------
    keys : KeyPoses
    f : int
        The frame predicted.
    prev_pose : tuple or None
        The solved pose at ``f - direction``; None: no solve there (the key
        pose is returned).
    prev2_pose : tuple or None
        The solved pose at ``f - 2 * direction`` (velocity only).
    direction : {1, -1}
        +1: frames tracked in increasing order; -1: a backward pass, where the
        previous frame is the next one.
    velocity : float
        Factor on the extrapolated velocity of the correction (0: hold the
        previous correction; 1: constant velocity).

    Returns
    -------
    root_translation : ndarray, shape (3,)
    rotations : ndarray, shape (N, 4)
    """
    key_t, key_r = keys.pose(f)
    d = direction
    if prev_pose is None:
        return key_t, key_r
    k1_t, k1_r = keys.pose(f - d)
    p1_t, p1_r = prev_pose
    c1_r = rot.multiply(rot.conjugate(k1_r), p1_r)
    c1_t = p1_t - k1_t
    c_r, c_t = c1_r, c1_t
    if prev2_pose is not None and velocity > 0:
        k2_t, k2_r = keys.pose(f - 2 * d)
        p2_t, p2_r = prev2_pose
        c2_r = rot.multiply(rot.conjugate(k2_r), p2_r)
        vel = rot.to_rotvec(rot.multiply(rot.conjugate(c2_r), c1_r)) * velocity
        c_r = rot.multiply(c1_r, rot.from_rotvec(vel))
        c_t = c1_t + velocity * (c1_t - (p2_t - k2_t))
    pred_r = rot.normalize(rot.multiply(key_r, c_r))
    pred_t = key_t + c_t
    for i in keys.rotation_keyed_at(f):
        pred_r[i] = key_r[i]
    if keys.translation_keyed_at(f):
        pred_t = key_t
    return pred_t, pred_r
