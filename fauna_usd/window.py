"""The track's per-frame windows: prepare and flow only around the snakes.

At studio resolutions the snakes cover a fraction of the plate, yet the
image preparation (:func:`fauna_usd.prep.prepare`) and the grey frames of the
optical flow cost in proportion to the whole plate. :class:`FrameWindow`
is a layer around those calls; it changes no contour internals:

1. **Flow window** (before the snakes are carried): the bounding box of the
   snakes' previous points and of the user points at the frame, padded by
   :func:`flow_margin` (the dense flow's ``pad``, and the reach of the
   Lucas-Kanade pyramid when a snake propagates by "flow" or "model"). The
   grey frames (:func:`plate_grey`, the luma of ``Prepared.grey``) are made
   there, for the current frame and, where the previous frame's window did
   not cover it, again from the previous plate (kept: one frame). The dense
   flow's own region (:class:`fauna_usd.contours.dense.DenseFlow`, the
   previous points padded by ``pad``) lies inside it, so the carry reads
   exactly the pixels it reads on the whole plate.
2. **Snap window** (after the carry, the occlusion and the model's
   prediction, before the snap): the bounding box of the carried points of
   every active snake (carried with the model's predicted pose where the
   snake is anchored, so the window follows the predicted outline), padded
   by :func:`snap_margin`: the farthest a point can move in the snap (one
   pixel an iteration, ``snap_iterations``), the sub-pixel refinement's
   reach, the side strips and the bilinear cells read around a point. The
   preparation runs on that crop enlarged by :func:`prep_apron` (the
   filters' support, so the window's pixels do not see the crop's border)
   and is placed back at its offset in plate-sized images that are zero
   outside the window: snake coordinates stay plate pixels, and every
   consumer (snap, refinement, references, confidence) reads what it reads
   on the whole plate.

3. **Flow per snake group**: the dense flow runs over one region per group
   of snakes (:class:`GroupedFlow`: each snake's previous points padded by
   ``pad``; two regions are merged while their union costs no more pixels
   than the two apart) instead of one box around every snake, whose corners
   hold no snake on a whole body. Each snake is carried by its group's
   flow.

4. **Flow at a working scale**: above :data:`FLOW_HEIGHT` rows of plate the
   grey frames are shrunk (area averaging) to that height for the dense
   flow and the carried points, pads and errors scaled back
   (:class:`ScaledFlow`), so the flow's cost stops growing with the plate
   (a 1920x1080 plate flows at 960x540, a 3840x2160 one too). The snap
   then works at the full resolution.

What differs from the whole plate: the edge energy is normalised to the
window's strongest edge (``Prepared.energy``, maximum 1) instead of the
plate's, so where a stronger edge lies outside the window the window's
energy is larger by the ratio of the two maxima; the flow's working scale (item 4) and its region borders
(per group, item 3: Farneback's pyramid sees the region's border, so a
point's flow changes slightly with the region); and, with "flow"/"model"
snakes moving farther than the documented reach, the Lucas-Kanade pyramid
sees zeros outside. ``benchmarks/resolution_speed.py`` measures both
against the whole-plate track (``TrackOptions.window=False``).

Pixels: x right, y down, origin at the top-left corner of the top-left
pixel; a box ``(x0, y0, x1, y1)`` holds columns x0..x1-1, rows y0..y1-1.
Pure numpy + OpenCV, no ``pxr``.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from .contours.dense import DenseFlow, FlowSettings, flow_region
from .prep import Prepared, PrepSettings, add_matte_edges, prepare

__all__ = [
    "LK_REACH",
    "SNAP_SLACK",
    "FLOW_HEIGHT",
    "FrameWindow",
    "GroupedFlow",
    "ScaledFlow",
    "embed",
    "flow_groups",
    "flow_margin",
    "plate_grey",
    "prep_apron",
    "snap_margin",
]

#: Pixels a Lucas-Kanade point reads around itself in the previous frame and
#: around its destination in the current one (``track_points`` window 21 px
#: at pyramid level 3: (21 / 2 + 2) * 2**3 = 100, rounded up).
LK_REACH = 128
#: Plate rows above which the dense flow runs on frames shrunk to this height
#: (:class:`ScaledFlow`): the snap finds edges at full resolution; the flow
#: only has to bring points within its reach.
FLOW_HEIGHT = 540
#: Pixels read beyond a snapped point's travel: the sub-pixel refinement's
#: reach (1.5), the bilinear cell (1), the central differences of the side
#: match (1), rounding (0.5), and a safety pixel each; the side strips'
#: width is added per snake (:func:`snap_margin`).
SNAP_SLACK = 8.0


def plate_grey(rgb: np.ndarray) -> np.ndarray:
    """uint8 luma ``(H, W)`` of an RGB frame, as :attr:`fauna_usd.prep.Prepared.grey`
    (the input clipped to 0..1, OpenCV's RGB to grey, times 255, rounded)."""
    a = np.clip(np.asarray(rgb, np.float32), 0.0, 1.0)
    return np.round(cv2.cvtColor(a, cv2.COLOR_RGB2GRAY) * 255.0).astype(np.uint8)


def prep_apron(settings: PrepSettings) -> int:
    """Pixels around a window whose values the preparation's filters mix into
    the window's (median half-aperture, Gaussian reach of 4 sigma, the 3x3
    Sobel, Canny's second blur), plus one; the crop is enlarged by this."""
    blur = int(math.ceil(4.0 * float(settings.blur_sigma)))
    apron = int(settings.median) // 2 + blur + 1
    if settings.edges == "canny":
        apron += blur + 1
    return apron + 1


def snap_margin(params_list) -> float:
    """Pixels from a carried point within which its snap, refinement, side
    strips and confidence read the prepared frame: the largest
    ``snap_iterations`` (one pixel an iteration) plus the widest
    ``side_width`` plus :data:`SNAP_SLACK`."""
    if not params_list:
        return SNAP_SLACK
    travel = max(float(p.snap_iterations) for p in params_list)
    strips = max(float(p.side_width) + 1.0 for p in params_list)
    return travel + strips + SNAP_SLACK


def flow_margin(propagations, settings: FlowSettings) -> float:
    """Pixels around the previous points within which the carry reads the grey
    frames: the dense flow's ``pad`` (its region) and, for "flow" or "model"
    snakes, :data:`LK_REACH`, plus 8 (the working scale's rounding of the
    region, up to 1 / scale pixels, and one)."""
    m = float(settings.pad)
    if any(p in ("flow", "model") for p in propagations):
        m = max(m, float(LK_REACH))
    return m + 8.0


def _contains(outer, inner) -> bool:
    return outer[0] <= inner[0] and outer[1] <= inner[1] and outer[2] >= inner[2] and outer[3] >= inner[3]


def _grey_in(rgb: np.ndarray, box) -> np.ndarray:
    h, w = rgb.shape[:2]
    x0, y0, x1, y1 = box
    if (x0, y0, x1, y1) == (0, 0, w, h):
        return plate_grey(rgb)
    out = np.zeros((h, w), np.uint8)
    out[y0:y1, x0:x1] = plate_grey(rgb[y0:y1, x0:x1])
    return out


def embed(crop: Prepared, box, inner, shape, buffers: dict | None = None) -> Prepared:
    """``crop`` (prepared over the plate's ``box``) placed in plate-sized images
    of ``shape`` (H, W): pixels of ``inner`` (a box inside ``box``) hold the
    crop's values, all others 0. Every image field of :class:`Prepared` is
    placed (so fields added to it later are too).

    ``buffers`` (a dict kept by the caller) reuses the plate-sized images of
    an earlier call: only the box written then is cleared, so a frame costs
    its window, not the plate (fresh images would be paged in each frame).
    The images of a call are then valid until the next call with the same
    ``buffers``."""
    h, w = shape
    bx0, by0 = box[0], box[1]
    x0, y0, x1, y1 = inner
    values = {}
    last = None if buffers is None else buffers.get("_box")
    for fld in dataclasses.fields(crop):
        v = getattr(crop, fld.name)
        if isinstance(v, np.ndarray) and v.shape[:2] == (box[3] - box[1], box[2] - box[0]):
            full = None if buffers is None else buffers.get(fld.name)
            if full is None or full.dtype != v.dtype or full.shape != (h, w) + v.shape[2:]:
                full = np.zeros((h, w) + v.shape[2:], v.dtype)
            elif last is not None:
                full[last[1] : last[3], last[0] : last[2]] = 0
            full[y0:y1, x0:x1] = v[y0 - by0 : y1 - by0, x0 - bx0 : x1 - bx0]
            values[fld.name] = full
            if buffers is not None:
                buffers[fld.name] = full
    if buffers is not None:
        buffers["_box"] = tuple(inner)
    return dataclasses.replace(crop, **values)


def _area(b) -> int:
    return (b[2] - b[0]) * (b[3] - b[1])


def _union(a, b):
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def flow_groups(boxes) -> list:
    """Indices of ``boxes`` grouped so that each group's bounding box costs no
    more pixels than its members' boxes apart: two groups are merged while
    the union of their boxes is at most the sum of their areas (largest
    saving first). Returns ``[(box, [index, ...]), ...]``, deterministic."""
    groups = [(tuple(int(v) for v in b), [i]) for i, b in enumerate(boxes)]
    while len(groups) > 1:
        b = np.array([g[0] for g in groups], np.int64)  # (G, 4)
        lo = np.minimum(b[:, None, :2], b[None, :, :2])
        hi = np.maximum(b[:, None, 2:], b[None, :, 2:])
        union = np.prod(hi - lo, axis=-1)
        area = np.prod(b[:, 2:] - b[:, :2], axis=-1)
        saving = area[:, None] + area[None, :] - union
        saving[np.tril_indices(len(b))] = -1  # each pair once, i < j
        i, j = np.unravel_index(int(np.argmax(saving)), saving.shape)  # the first largest
        if saving[i, j] < 0:
            break
        merged = (_union(groups[i][0], groups[j][0]), groups[i][1] + groups[j][1])
        groups = [g for k, g in enumerate(groups) if k not in (i, j)] + [merged]
    return groups


class GroupedFlow:
    """Dense flow (:class:`fauna_usd.contours.dense.DenseFlow`) over one region
    per group of snakes (:func:`flow_groups`); :meth:`carry` as DenseFlow's.

    Parameters
    ----------
    prev_grey, cur_grey : ndarray (H, W) uint8
    points : list of ndarray (K_s, 2)
        The previous points of each snake to carry, pixels.
    settings : FlowSettings, keyword-only
    """

    def __init__(self, prev_grey, cur_grey, points, *, settings: FlowSettings | None = None):
        settings = settings or FlowSettings()
        self.settings = settings
        self._grey = (prev_grey, cur_grey)
        pts = [np.asarray(p, float).reshape(-1, 2) for p in points]
        shape = cur_grey.shape
        boxes = [flow_region(p, shape, settings.pad) for p in pts]
        self.groups = [
            (box, DenseFlow(prev_grey, cur_grey, [pts[i] for i in idx], settings=settings))
            for box, idx in flow_groups(boxes)
        ]
        self._extra: dict = {}  # regions made for snakes no group holds (:meth:`_flow_of`)

    def carry(self, points):
        """Carry one snake's ``points`` (K, 2) by the smallest group region holding
        their padded box (a new region when none does)."""
        p = np.asarray(points, float).reshape(-1, 2)
        return self._flow_of(p).carry(p)

    def _flow_of(self, p):
        """The flow of the smallest group region holding the padded box of ``p``, or of a
        new region made for it (kept, so the snake's :meth:`along_share` reads the same)."""
        need = flow_region(p, self._grey[1].shape, self.settings.pad)
        fits = [(_area(box), k) for k, (box, _) in enumerate(self.groups) if _contains(box, need)]
        if fits:
            return self.groups[min(fits)[1]][1]
        if need not in self._extra:
            self._extra[need] = DenseFlow(*self._grey, p, settings=self.settings)
        return self._extra[need]

    def along_share(self, points):
        """:meth:`fauna_usd.contours.dense.DenseFlow.along_share` by the region :meth:`carry` uses."""
        p = np.asarray(points, float).reshape(-1, 2)
        return self._flow_of(p).along_share(p)


class ScaledFlow:
    """:class:`GroupedFlow` on grey frames shrunk by ``scale`` (0 < scale <= 1);
    :meth:`carry` takes and returns plate pixels (errors in plate pixels too).

    Parameters
    ----------
    prev_grey, cur_grey : ndarray (H, W) uint8
    points : list of ndarray (K_s, 2)
        Previous points of each snake, plate pixels.
    scale : float
        Working size over plate size.
    settings : FlowSettings, keyword-only
        As at the plate's size (its ``pad`` is scaled here).
    """

    def __init__(self, prev_grey, cur_grey, points, scale: float, *, settings: FlowSettings | None = None):
        from .contours.dense import flow_confidence

        self._confidence = flow_confidence
        settings = settings or FlowSettings()
        self.settings, self.scale = settings, float(scale)
        h, w = cur_grey.shape
        size = (max(2, int(round(w * self.scale))), max(2, int(round(h * self.scale))))
        # The exact ratio of the two sizes per axis (pixel edges map to pixel edges).
        self._s = np.array([size[0] / w, size[1] / h], float)
        a, b = (cv2.resize(g, size, interpolation=cv2.INTER_AREA) for g in (prev_grey, cur_grey))
        small = dataclasses.replace(settings, pad=float(settings.pad) * self.scale)
        self.flow = GroupedFlow(
            a, b, [np.asarray(p, float).reshape(-1, 2) * self._s for p in points], settings=small
        )
        self.shape = (h, w)

    def carry(self, points):
        """Carry ``points`` (K, 2), plate pixels of the previous frame."""
        from .contours.dense import FlowCarry

        got = self.flow.carry(np.asarray(points, float).reshape(-1, 2) * self._s)
        q = np.clip(got.points / self._s, 0.0, [self.shape[1], self.shape[0]])
        err = got.error / float(self._s.min())
        return FlowCarry(q, err, self._confidence(err, self.settings.consistency))

    def along_share(self, points):
        """:meth:`fauna_usd.contours.dense.DenseFlow.along_share` at the working scale."""
        return self.flow.along_share(np.asarray(points, float).reshape(-1, 2) * self._s)


class FrameWindow:
    """The flow and snap windows of one track (see the module docstring).

    Parameters
    ----------
    shape : (int, int)
        Plate ``(height, width)``, pixels.
    propagations : iterable of str
        The snakes' ``fauna:propagation`` values (for :func:`flow_margin`).
    flow_settings : FlowSettings
        The dense flow's settings (its ``pad``).
    enabled : bool
        False: the whole plate, as before the window (one ``prepare`` a frame).

    Attributes
    ----------
    area : list of float
        Per frame, the snap window's share of the plate (0..1).
    """

    def __init__(self, shape, propagations, flow_settings: FlowSettings, *, enabled: bool = True):
        self.shape = (int(shape[0]), int(shape[1]))
        self.enabled = bool(enabled)
        self.flow_pad = flow_margin(list(propagations), flow_settings)
        self.area: list = []
        self._whole = None  # the whole plate's Prepared of this frame (enabled=False)
        self._prev_rgb = None
        self._prev_box = None  # where the previous frame's grey is valid
        self._prev_grey = None
        self._buffers = ({}, {})  # plate-sized images of the snap window, in turn (embed)
        self._turn = 0

    @property
    def _plate(self):
        return (0, 0, self.shape[1], self.shape[0])

    def remember(self, rgb: np.ndarray, grey: np.ndarray) -> None:
        """A frame read outside :meth:`greys` (a resumed run's previous frame):
        its plate and its whole grey."""
        self._prev_rgb, self._prev_grey, self._prev_box = rgb, grey, self._plate

    def greys(self, rgb: np.ndarray, settings: PrepSettings, points, prev_grey=None):
        """The current and previous grey frames over the flow window.

        Parameters
        ----------
        rgb : ndarray (H, W, 3)
            The current plate.
        settings : PrepSettings
            The shot's preparation (used for the whole plate when disabled).
        points : list of ndarray (K, 2)
            The previous points of the snakes and the user points at this
            frame, pixels.
        prev_grey : ndarray (H, W) uint8 or None
            The previous frame's grey as the track holds it.

        Returns
        -------
        grey, prev_grey : ndarray (H, W) uint8
            Valid (equal to the whole plate's) inside the flow window.
        """
        if not self.enabled:
            self._whole = prepare(rgb, settings)
            return self._whole.grey, prev_grey
        pts = [np.asarray(p, float).reshape(-1, 2) for p in points if p is not None and len(p)]
        box = flow_region(pts, self.shape, self.flow_pad) if pts else self._plate
        grey = _grey_in(rgb, box)
        if prev_grey is not None and self._prev_rgb is not None:
            if self._prev_box is None or not _contains(self._prev_box, box):
                prev_grey = _grey_in(self._prev_rgb, box)
        self._prev_rgb, self._prev_grey, self._prev_box = rgb, grey, box
        return grey, prev_grey

    def dense_flow(self, prev_grey, grey, points, settings: FlowSettings):
        """The frame pair's dense flow for the previous ``points`` of the "dense"
        snakes: per snake group (:class:`GroupedFlow`), at the working scale
        above :data:`FLOW_HEIGHT` rows (:class:`ScaledFlow`), or one region
        around all of them at full size when disabled."""
        if not self.enabled:
            return DenseFlow(prev_grey, grey, points, settings=settings)
        if self.shape[0] > FLOW_HEIGHT:
            return ScaledFlow(prev_grey, grey, points, FLOW_HEIGHT / self.shape[0], settings=settings)
        return GroupedFlow(prev_grey, grey, points, settings=settings)

    def prepare(self, rgb: np.ndarray, settings: PrepSettings, points, params_list, matte=None) -> Prepared:
        """The prepared frame, valid inside the snap window around ``points``.

        Parameters
        ----------
        rgb : ndarray (H, W, 3)
        settings : PrepSettings
        points : list of ndarray (K_s, 2)
            The carried points of every active snake, pixels.
        params_list : list of SnakeParams
            Their parameters (:func:`snap_margin`).
        matte : ndarray (H, W) or None
            The frame's matte (0..1): its outline joins the edge energy
            (:func:`fauna_usd.prep.add_matte_edges`), cropped with the frame.

        Returns
        -------
        Prepared
            Plate-sized; equal to ``prepare(rgb, settings)`` inside the window
            up to the energy's normalisation (module docstring), 0 outside.
            Its images are reused two calls later (:func:`embed`): valid
            while the next frame is prepared, not after.
        """
        if not self.enabled:
            whole, self._whole = self._whole, None
            whole = whole if whole is not None else prepare(rgb, settings)
            return add_matte_edges(whole, matte, settings)
        pts = [np.asarray(p, float).reshape(-1, 2) for p in points if p is not None and len(p)]
        h, w = self.shape
        if not pts:
            self.area.append(1.0)
            return add_matte_edges(prepare(rgb, settings), matte, settings)
        inner = flow_region(pts, self.shape, snap_margin(params_list))
        box = flow_region([np.array([inner[:2], inner[2:]], float)], self.shape, prep_apron(settings))
        self.area.append((inner[2] - inner[0]) * (inner[3] - inner[1]) / float(h * w))
        if box == self._plate:
            return add_matte_edges(prepare(rgb, settings), matte, settings)
        crop = prepare(rgb[box[1] : box[3], box[0] : box[2]], settings)
        if matte is not None:
            crop = add_matte_edges(crop, matte[box[1] : box[3], box[0] : box[2]], settings)
        # Two sets of plate-sized images in turn: a frame's prepared images stay
        # valid while the next frame is prepared.
        self._turn = 1 - self._turn
        return embed(crop, box, inner, self.shape, self._buffers[self._turn])
