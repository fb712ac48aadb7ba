"""A solve over the frames between two keys (issue 15, item 2), after the forward track reaches the second.

Pure numpy. The forward track solves each frame alone, from the evidence of
that frame and the keys; :class:`IntervalSolve` keeps what each frame's solve
read (anchors, tracked contour points, which of them pull, freedoms, pins) and
what the points' misfit was (:func:`fauna_usd.solve.solve_snakes` with
``prior_turn``: per segment ``n``, the sum of its points' weights, and ``s^2``,
their mean squared misfit without the prior), up to the next key frame.
There the frames between the two keys are solved again (``sweeps`` times,
alternately forward and backward, Gauss-Seidel) from the same points, with the
key prior weighed by what the whole interval shows (:meth:`IntervalSolve._reweigh`):

* the keys' expected error at a segment's tip is ``(L key_turn)^2 4ab/N^2`` at
  ``a`` frames after the first key and ``b`` before the second (``N = a + b``;
  a Brownian bridge: 0 at the keys, ``(L key_turn)^2`` half way; ``key_turn``
  squared is the one the frame's forward solve used, which its evidence may
  have raised, :attr:`fauna_usd.solve.FrameSolve.key_turn2`);
* the points' is ``s^2 + rate a``: their own misfit plus the forward contours'
  drift, a random walk from the first key whose rate is measured next to the
  second key (the squared distance of that frame's pulling points from their
  anchors at its key pose, where the keys are right, over its ``a``);
* the tip weight is ``key_prior n (s^2 + rate a) / ((L key_turn)^2 4ab/N^2)``
  contour points, and the root's translate point weighs ``N^2 / 4ab`` times
  the track's.

Optionally (``smooth_turn``) the neighbours' poses are one more prior: the
target is the key's local rotation turned by ``m rho / (1 + m rho)`` times the
neighbours' mean correction of their keys (``c_j = K_j^-1 P_j``, rotation
vectors; ``m`` neighbours, ``rho = (key_turn / smooth_turn)^2``) and the weights
grow ``1 + m rho`` times (inverse variances add); off by default (measured
worse: the neighbours' corrections share the drift).

Key frames (anything keyed there, :meth:`fauna_usd.prediction.KeyPoses.pins`)
are never solved again: they hold both ends. An open interval (no key after
it) keeps the forward track's solve. The contour points and the poses that
carry to the next frame are the forward track's, so the frames after a key
track as without the interval solve.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import rotations as rot
from .contours.carry import anchor_world
from .kinematics import forward_kinematics
from .results import as_stored

__all__ = ["IntervalMixin", "IntervalSolve", "PendingFrame", "interval_start", "make_interval"]


def key_frames(inputs) -> set:
    """Frames with a rotation key of any segment or a root translation key."""
    keyed = set()
    for kt, _ in inputs.rotation_keys.values():
        keyed.update(int(t) for t in np.asarray(kt).reshape(-1))
    if inputs.translation_keys is not None:
        keyed.update(int(t) for t in np.asarray(inputs.translation_keys[0]).reshape(-1))
    return keyed


def interval_start(inputs, frames: range, start: int) -> int:
    """First frame an incremental track re-tracks with the interval solve when ``start`` is the
    first whose inputs changed: the frame after the last key frame before ``start`` (the
    frames since then are solved together), or ``frames.start``; ``start`` itself when no key
    frame follows (those frames are solved once, as tracked)."""
    keyed = key_frames(inputs)
    if not any(start <= k < frames.stop for k in keyed):
        return start  # after the last key, frames are solved once, as they are tracked
    before = [k for k in keyed if frames.start <= k < start]
    return max(before) + 1 if before else frames.start


@dataclass
class PendingFrame:
    """One tracked frame waiting for its interval's sweeps.

    Attributes
    ----------
    frame : int
    result : fauna_usd.results.FrameResult
        What the forward track found (rewritten by the sweeps).
    key : tuple (root translation (3,), rotations (N, 4))
        The key-interpolated pose there (root translation relative to the
        root's rest offset, world units; local quaternions (x, y, z, w)).
    solve : dict or None
        The keyword arguments of the frame's :func:`fauna_usd.solve.solve_snakes`
        call other than ``pose`` and ``prior`` (None: not re-solved).
    tip_weights : ndarray, shape (N,), or None
        The key prior's tip weights the frame's solve used.
    held : bool
        A key frame: an end of the interval, never re-solved.
    """

    frame: int
    result: object
    key: tuple
    solve: dict | None = None
    tip_weights: np.ndarray | None = None
    held: bool = False
    pose: tuple = field(default=None)
    evidence: np.ndarray | None = None
    misfit2: np.ndarray | None = None
    key_turn2: np.ndarray | None = None
    translation_gain: float = 1.0
    user: frozenset = frozenset()


class IntervalSolve:
    """Frames kept until the next key frame, then solved together (see the module docstring).

    Parameters
    ----------
    solve : callable
        :func:`fauna_usd.solve.solve_snakes`-like: ``solve(pose=..., prior=..., **kwargs)``.
    make_prior : callable
        ``make_prior(rotations (N, 4), root_translation (3,), weight (N,), translation_weight)``
        -> a :class:`fauna_usd.solve.KeyPrior`.
    rest_root : ndarray, shape (3,)
        The root's rest offset (a result's ``root_translate`` less it is the pose's).
    sweeps : int
        Gauss-Seidel sweeps per interval (0: none, the forward track's poses).
    key_turn, smooth_turn : float
        Expected errors, radians: of the key interpolation, and of a
        neighbour's correction as this frame's.
    translation_weight : float
        The key prior's root translation weight (translate points).
    lengths : ndarray, shape (N,), optional
        Segment lengths, world units; None: no reweighing (the forward
        track's tip weights, with the smoothness prior alone).
    units_per_pixel : float
        The plate's, for residuals in pixels.
    key_prior : float
        Factor on the tip weights (``TrackOptions.key_prior``).
    drift : bool
        Whether the forward contours' measured drift enters the points' error.
    """

    def __init__(
        self,
        solve,
        make_prior,
        rest_root,
        *,
        sweeps,
        key_turn,
        smooth_turn,
        translation_weight,
        lengths=None,
        units_per_pixel=1.0,
        key_prior=1.0,
        drift=True,
    ):
        self.solve = solve
        self.make_prior = make_prior
        self.rest_root = np.asarray(rest_root, float)
        self.sweeps = int(sweeps)
        self.key_turn = float(key_turn)
        self.rho = 0.0 if smooth_turn is None else (float(key_turn) / float(smooth_turn)) ** 2
        self.translation_weight = float(translation_weight)
        self.lengths = None if lengths is None else np.maximum(np.asarray(lengths, float), 1e-12)
        self.upp = float(units_per_pixel)
        self.key_prior = float(key_prior)
        self.drift = bool(drift)
        self.pending: list[PendingFrame] = []
        #: The shot's key frames (:func:`make_interval`): after the last, frames are not held back.
        self.key_frames = np.zeros(0, dtype=int)
        #: The last frame written before the pending ones (a held end), or None.
        self.before: PendingFrame | None = None

    def hold(self, frame: int, key: tuple, pose: tuple) -> None:
        """The pose written at ``frame`` (a resumed run's last): the held end before the next frames."""
        self.before = PendingFrame(int(frame), None, key, held=True, pose=pose)

    def add(self, item: PendingFrame) -> None:
        res = item.result
        item.pose = (np.asarray(res.root_translate, float) - self.rest_root, np.asarray(res.rotations, float))
        if self.pending and item.frame != self.pending[-1].frame + 1:
            raise ValueError(f"interval solve: frame {item.frame} does not follow {self.pending[-1].frame}")
        self.pending.append(item)

    def flush(self) -> list[PendingFrame]:
        """Sweep the pending frames and hand them back (in frame order); the last is kept
        as the held end before the next interval."""
        items = self.pending
        chain = (
            [self.before]
            if self.before is not None and items and self.before.frame == items[0].frame - 1
            else []
        ) + items
        free = [
            k
            for k, it in enumerate(chain)
            if not it.held and it.solve is not None and it.tip_weights is not None
        ]
        if free and not (self.lengths is not None and self._reweigh(chain, free)) and self.rho == 0:
            free = []  # an open interval without smoothness: the forward track's solve stands
        for s in range(self.sweeps if free else 0):
            for k in free if s % 2 == 0 else free[::-1]:
                self._resolve(chain, k)
        self.pending = []
        if items:
            self.before = items[-1]
        return items

    def _reweigh(self, chain: list, free: list) -> bool:
        """Tip weights from the interval's two ends: the keys' error falls toward each key
        frame (a Brownian bridge), the forward contours' drift grows from the first (its rate
        measured next to the second, where the keys are right). False: an open interval."""
        start, end = chain[0], chain[-1]
        if not (start.held and end.held and end.frame > start.frame):
            return False  # an open interval: the forward track's weights
        n = end.frame - start.frame
        rate = np.zeros(len(self.lengths))
        if self.drift:
            # Where a snake's points at the key frame were tracked, their distance from their
            # anchors at the key pose is the drift; where the user's points replace them there,
            # the frame before stands in (its keys are one frame from exact).
            sq, cnt = np.zeros(len(self.lengths)), np.zeros(len(self.lengths))
            tracked = [] if end.solve is None else [n_ for n_ in end.solve["anchors"] if n_ not in end.user]
            if tracked:
                q, c = self._key_misfit2(end, tracked)
                sq, cnt = sq + q / n, cnt + c
            last = chain[-2]
            if last.solve is not None and end.frame - last.frame == 1:
                names = [n_ for n_ in last.solve["anchors"] if n_ not in tracked]
                q, c = self._key_misfit2(last, names)
                sq, cnt = sq + q / max(last.frame - start.frame, 1), cnt + c
            rate = np.divide(sq, cnt, out=np.zeros_like(sq), where=cnt > 0)
        for k in free:
            it = chain[k]
            if it.evidence is None or it.misfit2 is None:
                continue
            a, b = it.frame - start.frame, end.frame - it.frame
            bridge = 4.0 * a * b / float(n * n)
            turn2 = self.key_turn**2 if it.key_turn2 is None else it.key_turn2
            key_err2 = self.lengths**2 * turn2 * bridge
            it.tip_weights = self.key_prior * it.evidence * (it.misfit2 + rate * a) / key_err2
            it.translation_gain = 1.0 / bridge
        return True

    def _key_misfit2(self, it: PendingFrame, names) -> tuple:
        """Per segment, the summed squared distance of the pulling points of snakes ``names``
        from their anchors at the frame's key pose (plate units squared), and their count."""
        kw = it.solve
        h = kw["hierarchy"]
        wr, wp = forward_kinematics(h, it.key[1], it.key[0])
        sq, cnt = np.zeros(len(self.lengths)), np.zeros(len(self.lengths))
        for name in names:
            segs, local = kw["anchors"][name]
            segs = np.asarray(segs, int)
            m = np.asarray(kw["visible"][name], bool) & (segs >= 0)
            if not np.any(m):
                continue
            aw = anchor_world(wr, wp, segs[m], np.asarray(local)[m], plate_depth=kw["plate_depth"])
            d = (kw["plane"].world_to_pixels(aw) - np.asarray(kw["points"][name], float)[m]) * self.upp
            np.add.at(sq, segs[m], np.sum(d**2, axis=1))
            np.add.at(cnt, segs[m], 1.0)
        return sq, cnt

    def _correction(self, it: PendingFrame):
        kt, kr = it.key
        t, r = it.pose
        r = np.where(np.sum(r * kr, axis=-1, keepdims=True) < 0, -r, r)
        return t - kt, rot.to_rotvec(rot.multiply(rot.conjugate(kr), r))

    def _resolve(self, chain: list, k: int) -> None:
        it = chain[k]
        nbs = [chain[j] for j in (k - 1, k + 1) if 0 <= j < len(chain)]
        if not nbs:
            return
        m = len(nbs)
        cs = [self._correction(nb) for nb in nbs]
        ct = np.mean([c[0] for c in cs], axis=0)
        cr = np.mean([c[1] for c in cs], axis=0)
        share = m * self.rho / (1.0 + m * self.rho)
        kt, kr = it.key
        target_r = rot.normalize(rot.multiply(kr, rot.from_rotvec(share * cr)))
        target_t = kt + share * ct
        gain = 1.0 + m * self.rho
        tw = self.translation_weight * gain * it.translation_gain
        prior = self.make_prior(target_r, target_t, it.tip_weights * gain, tw)
        fit = self.solve(pose=it.pose, prior=prior, **it.solve)
        it.pose = (np.asarray(fit.root_translation, float), np.asarray(fit.rotations, float))
        res = it.result
        res.rotations = as_stored(rot.normalize(it.pose[1]))
        res.root_translate = it.pose[0] + self.rest_root
        res.world = fit.world if fit.world is not None else res.world
        for name, r in fit.residuals.items():
            if name in res.snakes:
                res.snakes[name].residual = r
        res.anchors_world = {}  # the caller fills them again for the new pose


def make_interval(inputs, options, plane, direction: int, keys) -> IntervalSolve | None:
    """The :class:`IntervalSolve` of a track (``TrackOptions.interval_sweeps``), or None: none
    asked for, no model or keys, no key prior with expected-error weights, or a backward pass."""
    o = options
    if not (
        o.interval_sweeps > 0
        and o.key_prior > 0
        and o.key_prior_turn is not None
        and direction > 0
        and keys is not None
        and not o.snakes_only
    ):
        return None
    from .solve import KeyPrior, solve_snakes

    h = inputs.model.hierarchy
    solve = IntervalSolve(
        solve_snakes,
        lambda r, t, w, tw: KeyPrior(r, t, weight=w, translation_weight=tw),
        h.rest_offsets[0],
        sweeps=o.interval_sweeps,
        key_turn=o.key_prior_turn,
        smooth_turn=o.interval_turn,
        translation_weight=o.key_prior_translation,
        lengths=h.lengths,
        units_per_pixel=plane.units_per_pixel,
        key_prior=o.key_prior,
    )
    solve.key_frames = np.array(sorted(key_frames(inputs)), dtype=int)
    return solve


class IntervalMixin:
    """:class:`fauna_usd.track_state.TrackState`'s hooks of the interval solve: a frame's
    result waits for its interval's key frame (``self.interval``, None: written at once)."""

    @property
    def pending(self) -> int:
        """Frames tracked but not yet written (waiting for their interval's key frame)."""
        return 0 if self.interval is None else len(self.interval.pending)

    def _interval_add(self, f: int, result, solve_kw, fit, user=()) -> None:
        held = self.keys.pins(f) is not None
        if not held and not self.pending and not np.any(self.interval.key_frames > f):
            self.writer.write_frame(f, result)  # no key ahead: nothing to wait for, frames stream
            return
        self.interval.add(
            PendingFrame(
                f,
                result,
                self.keys.pose(f),
                solve=None if solve_kw is None else dict(solve_kw, prior_turn=None),
                tip_weights=None if fit is None else fit.prior_weights,
                held=held,
                evidence=None if fit is None else fit.evidence,
                misfit2=None if fit is None else fit.misfit2,
                key_turn2=None if fit is None else fit.key_turn2,
                user=frozenset(user),
            )
        )
        if held:
            self.flush()

    def flush(self) -> None:
        """Sweep the pending interval and write its frames (:mod:`fauna_usd.track_interval`)."""
        if not self.pending:
            return
        with self.timer("interval"):
            items = self.interval.flush()
        h = self.inputs.model.hierarchy
        with self.timer("author"):
            for it in items:
                res = it.result
                if it.solve is not None and not res.anchors_world:
                    wr, wp = forward_kinematics(h, res.rotations, res.root_translate - h.rest_offsets[0])
                    for n, (segs, local) in it.solve["anchors"].items():
                        res.anchors_world[n] = self._anchor_world(wr, wp, segs, local)
                    vis = it.solve["visible"]
                    got = [res.snakes[n].residual[vis[n]] for n in vis if res.snakes[n].residual is not None]
                    allv = np.concatenate(got) if got else np.zeros(0)
                    res.mean_residual = float(allv.mean()) if len(allv) else float("nan")
                    self.summary.mean_residual[it.frame] = res.mean_residual
                self.writer.write_frame(it.frame, res)
