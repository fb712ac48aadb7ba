"""The fsnake forces of paper section 3.2, vectorised over every contour point
of every snake of a frame.

All positions and forces are image pixels, x right, y down, origin at the
top-left corner of the top-left pixel; image arrays are indexed ``[y, x]``
and pixel ``(col, row)`` has its centre at ``(col + 0.5, row + 0.5)``.

Points of many snakes are concatenated into one ``(N, 2)`` array; ``edges``
``(E, 2)`` and ``triplets`` ``(T, 3)`` index into it (see
:func:`fauna_usd.contours.snap.pack`). Every function returns an ``(N, 2)``
force (a displacement in pixels before weighting). Pure numpy.
"""

from __future__ import annotations

import threading

import numpy as np

from .params import perpendiculars, row_norms


def _cells(shape, xy):
    """Top-left corner indices and fractions of the bilinear cell of each point."""
    h, w = shape
    u = xy[:, 0] - 0.5
    v = xy[:, 1] - 0.5
    # np.minimum / np.maximum: np.clip's numbers without its per-call overhead (hot loop)
    c0 = np.minimum(np.maximum(np.floor(u), 0), w - 2).astype(np.intp)
    r0 = np.minimum(np.maximum(np.floor(v), 0), h - 2).astype(np.intp)
    fx = np.minimum(np.maximum(u - c0, 0.0), 1.0)
    fy = np.minimum(np.maximum(v - r0, 0.0), 1.0)
    return r0, c0, fx, fy


def _flat(image: np.ndarray) -> np.ndarray:
    """``image`` as one row (a view of a C-contiguous image): gathers by flat index
    (``take``) read the pixels of 2-D fancy indexing, faster."""
    return image.reshape(-1)


def bilinear_gradient(image: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear value and gradient of ``image`` at pixel positions ``xy`` (N, 2).

    Section 3.2.1: with x, y the position inside the cell of the four pixel
    centres around the point,
    ``e(x, y) = (1 - y)((1 - x) e00 + x e10) + y((1 - x) e01 + x e11)``
    and the force is its gradient. Outside the outermost pixel centres the
    border cell is used with clamped fractions (the value is held).

    Returns
    -------
    value : ndarray (N,)
    gradient : ndarray (N, 2)
        ``(de/dx, de/dy)``, image units per pixel.
    """
    r0, c0, fx, fy = _cells(image.shape, xy)
    w = image.shape[1]
    flat, i00 = _flat(image), r0 * w + c0
    e00 = flat.take(i00)
    e10 = flat.take(i00 + 1)
    e01 = flat.take(i00 + w)
    e11 = flat.take(i00 + (w + 1))
    return _bilinear(e00, e10, e01, e11, fx, fy)


def _bilinear(e00, e10, e01, e11, fx, fy):
    value = (1 - fy) * ((1 - fx) * e00 + fx * e10) + fy * ((1 - fx) * e01 + fx * e11)
    gx = (1 - fy) * (e10 - e00) + fy * (e11 - e01)
    gy = (1 - fx) * (e01 - e00) + fx * (e11 - e10)
    grad = np.empty(np.shape(gx) + (2,))
    grad[..., 0], grad[..., 1] = gx, gy
    return value, grad


def intensity_force(
    energy: np.ndarray, points: np.ndarray, edges: np.ndarray, *, samples_per_edge: int = 0
) -> np.ndarray:
    """The intensity force: the gradient of the bilinear edge energy (3.2.1).

    Parameters
    ----------
    energy : ndarray (H, W)
        The prepared edge energy (:attr:`fauna_usd.prep.Prepared.energy`).
    points : ndarray (N, 2)
    edges : ndarray (E, 2) int
        Point indices of each polyline edge.
    samples_per_edge : int, keyword-only
        Section 3.2: "the intensity force may be calculated all along an
        edge". With S > 0 the gradient is also taken at S evenly spaced
        interior points of every edge and shared between its two end points
        in proportion to their closeness (linear hat weights); each point's
        force is then the weighted mean of its own gradient and its share of
        the edge samples. 0 (default): at the points only. On a curved
        contour the samples lie on the chords, inside the curve, so they pull
        the points slightly inward (about 0.3 px more error on the test
        ellipse with S = 3): use it for sparse points on straight-ish edges.
    """
    _, force = bilinear_gradient(energy, points)
    if samples_per_edge <= 0 or len(edges) == 0:
        return force
    s = int(samples_per_edge)
    t = (np.arange(1, s + 1) / (s + 1))[None, :, None]  # (1, S, 1)
    a = points[edges[:, 0]][:, None, :]
    b = points[edges[:, 1]][:, None, :]
    samples = (a + t * (b - a)).reshape(-1, 2)
    _, g = bilinear_gradient(energy, samples)
    g = g.reshape(len(edges), s, 2)
    t2 = t[..., 0]  # (1, S)
    n = len(points)
    total = force.copy()
    weight = np.ones(n)
    wa = np.broadcast_to(1 - t2, (len(edges), s))
    wb = np.broadcast_to(t2, (len(edges), s))
    for col, w in ((0, wa), (1, wb)):
        contrib = np.einsum("es,esk->ek", w, g)
        np.add.at(total, edges[:, col], contrib)
        np.add.at(weight, edges[:, col], w.sum(axis=1))
    return total / weight[:, None]


def circular_difference(a, b) -> np.ndarray:
    """Unsigned circular difference of hues in degrees, 0..180."""
    d = np.abs(np.mod(np.asarray(a, float) - np.asarray(b, float), 360.0))
    return np.minimum(d, 360.0 - d)


def hue_force(hue: np.ndarray, points: np.ndarray, initial_hues: np.ndarray) -> np.ndarray:
    """The hue force (3.2.1): toward the hue each point had when created.

    The four corner values of the bilinear function are the circular hue
    differences ``|h_corner - h_initial|`` (degrees, divided by 180 so they
    run 0..1); the force is the negative gradient, so it drives the point
    toward the most similar hue.

    Parameters
    ----------
    hue : ndarray (H, W)
        Degrees 0..360 (:attr:`fauna_usd.prep.Prepared.hue`).
    points : ndarray (N, 2)
    initial_hues : ndarray (N,)
        Degrees, from the reference (:class:`fauna_usd.contours.params.Reference`).
    """
    r0, c0, fx, fy = _cells(hue.shape, points)
    h0 = np.asarray(initial_hues, float)
    corners = [
        circular_difference(hue[r, c], h0) / 180.0
        for r, c in ((r0, c0), (r0, c0 + 1), (r0 + 1, c0), (r0 + 1, c0 + 1))
    ]
    _, grad = _bilinear(*corners, fx, fy)
    return -grad


def _perp(v):
    """``[-v_y, v_x]``, the paper's perpendicular."""
    return perpendiculars(v)


def angle_force(
    points: np.ndarray, triplets: np.ndarray, ref_angles: np.ndarray, triplet_weights=None
) -> np.ndarray:
    """The angle-preserving force of section 3.2.2, exactly as given.

    For each interior point ``P_i`` with neighbours ``P_{i-1}``, ``P_{i+1}``
    and ``alpha`` = reference angle - present angle (radians, signed turning
    angle, see :func:`fauna_usd.contours.params.turning_angles`, wrapped to
    -pi..pi):
    ``F(P_{i-1}) = 0.25 alpha perp(P_i - P_{i-1})``,
    ``F(P_{i+1}) = 0.25 alpha perp(P_{i+1} - P_i)``,
    ``F(P_i) = -F(P_{i-1}) - F(P_{i+1})``, with ``perp(v) = [-v_y, v_x]``.
    Forces of all triplets are summed per point. A zero-length edge gives
    no angle (alpha = 0), so no NaN.
    """
    force = np.zeros((len(points), 2))
    if len(triplets) == 0:
        return force
    p0 = points[triplets[:, 0]]
    p1 = points[triplets[:, 1]]
    p2 = points[triplets[:, 2]]
    a = p1 - p0
    b = p2 - p1
    present = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b))
    alpha = np.mod(np.asarray(ref_angles, float) - present + np.pi, 2 * np.pi) - np.pi
    degenerate = (np.einsum("ij,ij->i", a, a) == 0) | (np.einsum("ij,ij->i", b, b) == 0)
    alpha = np.where(degenerate, 0.0, alpha)
    if triplet_weights is not None:
        alpha = alpha * np.asarray(triplet_weights, float)
    fa = 0.25 * alpha[:, None] * _perp(a)
    fb = 0.25 * alpha[:, None] * _perp(b)
    np.add.at(force, triplets[:, 0], fa)
    np.add.at(force, triplets[:, 2], fb)
    np.add.at(force, triplets[:, 1], -fa - fb)
    return force


def length_force(
    points: np.ndarray,
    edges: np.ndarray,
    ref_lengths: np.ndarray,
    *,
    mode: str = "absolute",
    prev_edge=None,
    next_edge=None,
    edge_weights=None,
) -> np.ndarray:
    """The length-preserving force of section 3.2.2.

    For each edge from ``P_a`` to ``P_b`` with unit direction ``u`` the
    difference ``d`` = target length - present length is applied in equal
    and opposite directions: ``F(P_b) = d u``, ``F(P_a) = -d u`` (so weight
    0.5 restores an isolated edge in one step).

    ``mode="absolute"``: the target is the reference length.
    ``mode="relative"``: the target keeps the edge's reference ratio to its
    neighbouring edges, ``L0_k * (sum of neighbour lengths) / (sum of their
    reference lengths)``; an edge with no neighbour (a two-point snake) gets
    no force. A zero-length edge has no direction and gets no force (no NaN).

    Parameters
    ----------
    prev_edge, next_edge : ndarray (E,) int, optional
        Index of the neighbouring edge of the same snake, -1 for none
        (needed for ``mode="relative"``).
    edge_weights : ndarray (E,), optional
        Per-edge weights (the snake's ``fauna:weight:length``).
    """
    force = np.zeros((len(points), 2))
    if len(edges) == 0:
        return force
    v = points[edges[:, 1]] - points[edges[:, 0]]
    length = row_norms(v)
    ref = np.asarray(ref_lengths, float)
    if mode == "absolute":
        target = ref
        active = np.ones(len(edges), bool)
    elif mode == "relative":
        if prev_edge is None or next_edge is None:
            raise ValueError("relative length mode needs prev_edge and next_edge")
        cur_sum = np.zeros(len(edges))
        ref_sum = np.zeros(len(edges))
        for nb in (np.asarray(prev_edge), np.asarray(next_edge)):
            has = nb >= 0
            cur_sum[has] += length[nb[has]]
            ref_sum[has] += ref[nb[has]]
        active = ref_sum > 0
        target = np.where(active, ref * cur_sum / np.where(active, ref_sum, 1.0), length)
    else:
        raise ValueError(f"length mode {mode!r}, expected 'absolute' or 'relative'")
    safe = length > 0
    u = np.where(safe[:, None], v / np.where(safe, length, 1.0)[:, None], 0.0)
    d = np.where(active & safe, target - length, 0.0)
    if edge_weights is not None:
        d = d * np.asarray(edge_weights, float)
    f = d[:, None] * u
    np.add.at(force, edges[:, 1], f)
    np.add.at(force, edges[:, 0], -f)
    return force


# -- side appearance (beyond the paper: the hue force's idea for both sides) ----------------


def colour_features(prepared, rows, cols) -> np.ndarray:
    """Colour of pixels ``[rows, cols]`` as ``(..., 3)`` features for the side match.

    ``(luma, 0.5 S cos H, 0.5 S sin H)``: luma 0..1 (``prepared.grey`` / 255)
    and the chroma of the HSV hue H and saturation S at half weight, so a
    distance of 0.1 is a tenth of the black-to-white range, and two colours
    of one luma and opposite hues are 1 apart. Unfiltered frame colours.
    """
    return _features(prepared.grey[rows, cols], prepared.saturation[rows, cols], prepared.hue[rows, cols])


def _features(grey, saturation, hue) -> np.ndarray:
    g = grey.astype(float) / 255.0
    s = 0.5 * saturation.astype(float)
    h = np.radians(hue.astype(float))
    return np.stack([g, s * np.cos(h), s * np.sin(h)], axis=-1)


def _pixel(shape, xy):
    """Nearest pixel ``(row, col)`` of positions ``(..., 2)``, clipped to the image."""
    h, w = shape
    col = np.clip(np.floor(xy[..., 0]).astype(np.intp), 0, w - 1)
    row = np.clip(np.floor(xy[..., 1]).astype(np.intp), 0, h - 1)
    return row, col


def _strip_offsets(width: float) -> np.ndarray:
    """Distances (pixels) of a strip's samples from the point: 1, 2, .. round(width)."""
    return 1.0 + np.arange(max(1, int(round(width))), dtype=float)


def _strips(prepared, xy, normals, width):
    """Colours ``(..., 2, S, 3)`` of the left (+normal) and right strips of positions ``(..., 2)``."""
    d = _strip_offsets(width)
    side = np.array([1.0, -1.0])
    pos = xy[..., None, None, :] + side[:, None, None] * d[None, :, None] * normals[..., None, None, :]
    return colour_features(prepared, *_pixel(prepared.shape, pos))


def side_colours(prepared, points: np.ndarray, normals: np.ndarray, width: float):
    """Mean colour and spread of the two side strips of each point.

    Parameters
    ----------
    prepared : fauna_usd.prep.Prepared
    points, normals : ndarray (K, 2)
        Pixels and unit normals (:func:`fauna_usd.contours.params.polyline_normals`).
    width : float
        Strip width, pixels: samples at 1, 2, .. round(width) px along
        ``+normal`` (side 0, "left") and ``-normal`` (side 1), nearest pixel.

    Returns
    -------
    means : ndarray (K, 2, 3)
        :func:`colour_features` averaged over each strip.
    spreads : ndarray (K, 2)
        RMS distance of the strip's samples from its mean.
    """
    c = _strips(prepared, np.asarray(points, float), np.asarray(normals, float), width)
    means = c.mean(axis=-2)
    spreads = np.sqrt(np.mean(np.sum((c - means[..., None, :]) ** 2, axis=-1), axis=-1))
    return means, spreads


def side_match(
    prepared,
    positions: np.ndarray,
    normals: np.ndarray,
    means: np.ndarray,
    spreads: np.ndarray,
    inside: np.ndarray,
    *,
    width: float,
    sigma,
    outside: str = "learned",
    targets: tuple | None = None,
) -> np.ndarray:
    """How well an edge at each candidate position looks like the learned one, 0..1.

    For point ``i`` and candidate ``positions[i, m]``, with the point's unit
    normal ``n_i``: the two strips (:func:`side_colours`) there give colours
    ``c_in``, ``c_out`` (inside = the subject's side, ``inside[i]``), and

    * inside: ``exp(-|c_in - m_in|^2 / 2 s_in^2)``, strict: the subject's
      side must look like the learned subject;
    * outside: ``max(exp(-|c_out - m_out|^2 / 2 s_out^2),
      1 - exp(-|c_out - m_in|^2 / 2 s_in^2))``: like the learned background,
      or at least unlike the subject (the background changes behind a moving
      subject);
    * orientation: ``|cos|`` of the angle between the intensity gradient
      (central differences of ``prepared.intensity``) and ``n_i``;

    with ``s^2 = spread^2 + sigma^2``. The match is their product.
    ``outside="unlike"`` keeps only the second outside test (the outside
    was never seen: ``snake auto`` knows the subject from the model only).

    Parameters
    ----------
    positions : ndarray (N, M, 2)
        Pixels.
    normals : ndarray (N, 2)
    means : ndarray (N, 2, 3), spreads : ndarray (N, 2), inside : ndarray (N,) of 0/1
        The learned sides (:class:`fauna_usd.contours.params.SideModel`), per point.
    width : float
        Strip width, pixels.
    sigma : float or ndarray (N,)
        Colour tolerance (``fauna:sideSigma``).
    targets : tuple, optional
        :func:`side_targets` of ``means``, ``spreads``, ``inside``, ``sigma``.

    Returns
    -------
    ndarray (N, M)
    """
    pos = np.asarray(positions, float)
    k, m = pos.shape[:2]
    nrm = np.asarray(normals, float)
    # One flat axis of all k * m candidates, last (long inner loops); the numbers
    # and their order of operations are those of the (..., 2, S, 3) layout of
    # :func:`_strips`.
    x, y = pos[..., 0].reshape(-1), pos[..., 1].reshape(-1)
    nx, ny = np.repeat(nrm[:, 0], m), np.repeat(nrm[:, 1], m)
    m_in, m_out, s_in, s_out, first = targets or side_targets(means, spreads, inside, sigma)
    if m > 1 and len(s_in) == k:  # per point: repeat for the point's candidates
        m_in, m_out = np.repeat(m_in, m, axis=1), np.repeat(m_out, m, axis=1)
        s_in, s_out, first = np.repeat(s_in, m), np.repeat(s_out, m), np.repeat(first, m)
    d = _strip_offsets(width)
    sd = (np.array([1.0, -1.0])[:, None] * d[None, :]).reshape(-1, 1)  # (2S, 1) side * distance
    h, w = prepared.shape
    r = _index(y + sd * ny, h)
    c = _index(x + sd * nx, w)
    cur = _strip_mean(_pixel_channels(prepared, r * w + c).reshape(3, 2, len(d), -1))  # (3, 2, P)
    c_in = np.where(first, cur[:, 0], cur[:, 1])  # (3, P)
    c_out = np.where(first, cur[:, 1], cur[:, 0])
    d_in = _sum3((c_in - m_in) ** 2) / s_in
    d_out = _sum3((c_out - m_out) ** 2) / s_out
    d_oi = _sum3((c_out - m_in) ** 2) / s_in
    unlike = 1.0 - np.exp(-0.5 * d_oi)
    if outside == "unlike":
        match = np.exp(-0.5 * d_in) * unlike
    elif outside == "learned":
        match = np.exp(-0.5 * d_in) * np.maximum(np.exp(-0.5 * d_out), unlike)
    else:
        raise ValueError(f"outside: got {outside!r}, expected 'learned' or 'unlike'")
    img = prepared.intensity
    h, w = img.shape
    flat = _flat(img)
    r, c = _index(y, h), _index(x, w)
    rw = r * w
    gx = flat.take(rw + np.minimum(c + 1, w - 1)) - flat.take(rw + np.maximum(c - 1, 0))
    gy = flat.take(np.minimum(r + 1, h - 1) * w + c) - flat.take(np.maximum(r - 1, 0) * w + c)
    g = np.hypot(gx, gy)
    cos = np.abs(gx * nx + gy * ny) / np.maximum(g, 1e-9)
    return (match * np.where(g > 1e-9, cos, 0.0)).reshape(k, m)


def _index(v, n):
    """Nearest pixel index of coordinates ``v``, clipped to ``0 .. n - 1`` (as :func:`_pixel`)."""
    return np.minimum(np.maximum(np.floor(v).astype(np.intp), 0), n - 1)


def _colour_channels(prepared, at):
    """The three :func:`colour_features` channels of the pixels at flat indices ``at``
    (``row * width + col``), first (3, ...)."""
    out = np.empty((3,) + np.shape(at))
    np.divide(_flat(prepared.grey).take(at).astype(float), 255.0, out=out[0])
    s = 0.5 * _flat(prepared.saturation).take(at).astype(float)
    h = np.radians(_flat(prepared.hue).take(at).astype(float))
    np.multiply(s, np.cos(h), out=out[1])
    np.multiply(s, np.sin(h), out=out[2])
    return out


#: Below this many samples :func:`_pixel_channels` computes every sample's channels.
_DEDUP_MIN = 16384
#: Per thread, the scratch tables of :func:`_pixel_channels` (a mark and a position per
#: pixel of the span read), kept between calls so their pages are touched once.
_SCRATCH = threading.local()


def _pixel_channels(prepared, at):
    """:func:`_colour_channels` of flat pixel indices ``at``, each distinct pixel computed once.

    A search samples the strips of many candidates along each normal: the same pixels a dozen
    times over. Above ``_DEDUP_MIN`` samples the distinct pixels are found with a mark table
    over the span of ``at`` (no sort), their channels computed (the same numbers: elementwise)
    and gathered back to every sample."""
    at = np.asarray(at)
    if at.size < _DEDUP_MIN:
        return _colour_channels(prepared, at)
    lo, hi = int(at.min()), int(at.max())
    n = hi - lo + 1
    if n > 8 * at.size:  # a sparse span: marking it would cost more than it saves
        return _colour_channels(prepared, at)
    bufs = getattr(_SCRATCH, "bufs", None)
    if bufs is None or len(bufs[0]) < n:
        bufs = _SCRATCH.bufs = (np.zeros(n, bool), np.empty(n, np.intp))
    mark, pos = bufs[0][:n], bufs[1][:n]
    mark[:] = False
    f = at - lo
    mark[f] = True
    u = np.flatnonzero(mark)
    pos[u] = np.arange(len(u))
    return _colour_channels(prepared, u + lo).take(pos.take(f), axis=1)


def _strip_mean(f):
    """Mean over axis 2 of ``f`` (3, 2, S, P), adding the samples in order as :func:`numpy.mean` does."""
    total = f[:, :, 0]
    for i in range(1, f.shape[2]):
        total = total + f[:, :, i]
    return total / f.shape[2]


def _sum3(t):
    """``(t[0] + t[1]) + t[2]``: the order :func:`numpy.sum` over the colour axis adds in."""
    return (t[0] + t[1]) + t[2]


def side_targets(means, spreads, inside, sigma, per: int = 1) -> tuple:
    """The learned side colours :func:`side_match` compares with, per point.

    Returns ``(m_in, m_out, s_in, s_out, first)``: the inside and outside
    mean colours ``(3, N)``, the squared tolerances ``spread^2 + sigma^2``
    ``(N,)``, and ``first`` ``(N,)`` True where the inside is side 0.
    They depend on the snake only: compute them once per snap (``targets=``).
    ``per`` > 1: each repeated for that many candidates of each point
    (``(3, N * per)``, ..., for ``positions`` of ``(N, per, 2)``).
    """
    means = np.asarray(means, float)
    idx = np.arange(len(means))
    ins = np.asarray(inside, np.intp)
    out = 1 - ins
    sig2 = np.asarray(spreads, float) ** 2 + np.asarray(sigma, float).reshape(-1, 1) ** 2
    m_in, m_out = means[idx, ins].T, means[idx, out].T  # (3, N)
    t = m_in, m_out, sig2[idx, ins], sig2[idx, out], ins == 0
    return tuple(np.repeat(v, per, axis=-1) for v in t) if per > 1 else t


def side_intensity_force(
    prepared,
    points: np.ndarray,
    normals: np.ndarray,
    means,
    spreads,
    inside,
    *,
    weight,
    width: float,
    sigma,
    targets: tuple | None = None,
) -> np.ndarray:
    """The intensity force on the edge energy weighted by the side match (N, 2).

    The four corner values ``e_ij`` of each point's bilinear cell (3.2.1)
    become ``e_ij (1 - weight + weight * match_ij)``, the match
    (:func:`side_match`) evaluated at those pixel centres with the point's
    normal and learned sides; the force is the gradient of that bilinear
    function, as in :func:`intensity_force`. Only the 4 corners of each
    point are looked at (no full-frame image). ``weight`` 0 gives
    :func:`intensity_force` exactly. ``targets``: as in
    :func:`side_match`.
    """
    energy = prepared.energy
    r0, c0, fx, fy = _cells(energy.shape, points)
    n = len(r0)
    rr = np.empty((n, 4), np.intp)  # the corners 00, 10, 01, 11
    rr[:, :2], rr[:, 2:] = r0[:, None], (r0 + 1)[:, None]
    cc = np.empty((n, 4), np.intp)
    cc[:, 0::2], cc[:, 1::2] = c0[:, None], (c0 + 1)[:, None]
    centres = np.empty((n, 4, 2))  # (N, 4, 2)
    centres[..., 0], centres[..., 1] = cc + 0.5, rr + 0.5
    m = side_match(
        prepared,
        centres,
        normals,
        means,
        spreads,
        inside,
        width=width,
        sigma=sigma,
        targets=targets,
    )
    wgt = np.asarray(weight, float).reshape(-1, 1)
    e = _flat(energy).take(rr * energy.shape[1] + cc) * (1.0 - wgt + wgt * m)
    _, grad = _bilinear(e[:, 0], e[:, 1], e[:, 2], e[:, 3], fx, fy)
    return grad
