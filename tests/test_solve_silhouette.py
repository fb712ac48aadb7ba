"""The refinement's silhouette term (issue 15 item 3): the projected model fills the matte and stays inside it."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from conftest import copy_shot, cut_sample

from fauna_usd import rotations as rot
from fauna_usd.anchoring import make_anchors
from fauna_usd.errors import InputError
from fauna_usd.kinematics import forward_kinematics
from fauna_usd.models import builtin_model
from fauna_usd.occlusion.analytic import analytic_segment_image
from fauna_usd.projection import ImagePlane
from fauna_usd.solve import KeyPrior, Silhouette, SolveOptions, solve_snakes
from fauna_usd.solve._refine import _Problem
from fauna_usd.track_options import TrackOptions

OFF = ("lowerArmL", "handL")  # no snake pulls them


def _human_scene():
    """The human in a T pose at the centre of a 400x400 plate; the truth bends the left
    forearm 35 degrees in the plate, the key (and the prediction) does not. Snake points
    sit exactly on the truth's union outline of every segment but the forearm and hand."""
    m = builtin_model("human")
    h = m.hierarchy
    key = np.tile(rot.IDENTITY, (len(h), 1))
    for f in ("footL", "footR"):
        key[h.index(f)] = rot.from_axis_angle([1, 0, 0], np.radians(60))
    truth = key.copy()
    truth[h.index("lowerArmL")] = rot.from_axis_angle([0, 0, 1], np.radians(35))
    t0 = -h.rest_offsets[0].copy()
    t0[2] = 0.0
    plane = ImagePlane(400, 400, 0.006)
    wr, wp = forward_kinematics(h, truth, t0)
    matte = (analytic_segment_image(m, wr, wp, plane) >= 0).astype(np.float32)
    sil = Silhouette(matte, plane, m)
    X, xs, _ = sil.outline(wr, wp)
    keep = ~np.isin(xs, [h.index(s) for s in OFF])
    segs, loc = make_anchors(h, wr, wp, X[keep, :2], designated=xs[keep])
    kw = dict(
        hierarchy=h,
        pose=(t0, key),
        anchors={"a": (segs, loc)},
        points={"a": plane.world_to_pixels(X[keep])},
        visible={"a": np.ones(len(segs), bool)},
        freedoms={"a": (True, True, False)},
        plane=plane,
        plate_depth=0.0,
        solve_options=SolveOptions(
            refine_iterations=20,
            tolerance=0.01 * plane.units_per_pixel,
            robust_min_scale=0.1 * plane.units_per_pixel,
        ),
        prior=KeyPrior(key, t0),
        prior_turn=0.25,
    )
    return m, plane, (wr, wp), matte, sil, kw


def _axis_errors(h, fit, truth_frames):
    w1, _ = forward_kinematics(h, fit.rotations, fit.root_translation)
    a = np.einsum("nij,nj->ni", w1, h.axes)
    b = np.einsum("nij,nj->ni", truth_frames[0], h.axes)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


def _iou(m, plane, fit, matte):
    wr, wp = forward_kinematics(m.hierarchy, fit.rotations, fit.root_translation)
    img = analytic_segment_image(m, wr, wp, plane) >= 0
    return (img & (matte > 0.5)).sum() / (img | (matte > 0.5)).sum()


def test_silhouette_gradient_matches_finite_differences():
    """The Jacobian holds the rim points as material points and the matches fixed: close to
    finite differences of the exact residuals (the rim slides), the gradient's direction exact."""
    m, plane, _, _, sil, kw = _human_scene()
    h = m.hierarchy
    segs, loc = kw["anchors"]["a"]
    tgt = plane.pixels_to_world(kw["points"]["a"])[:, :2]
    key = kw["pose"][1]
    pb = _Problem(
        h,
        segs,
        loc,
        tgt,
        np.ones(len(segs)),
        (rot.to_matrix(key), kw["pose"][0], np.full(len(h), 0.5), 1.0),
        sil,
    )
    local, tr = rot.to_matrix(key), np.array(kw["pose"][0], float)
    r, J = pb.residuals(local, tr, jac=True)
    ns = len(r) - len(sil.residuals(*pb.fk(local, tr))[0])
    eps, Jn = 1e-6, np.zeros_like(J)
    for k in range(J.shape[1]):
        x = np.zeros(J.shape[1])
        x[k] = eps
        Jn[:, k] = (pb.residuals(*pb.step(local, tr, x)) - r) / eps
    A, B = J[ns:], Jn[ns:]
    assert np.abs(B).max() > 0.5  # the silhouette rows do move
    assert np.linalg.norm(A - B) < 0.2 * np.linalg.norm(B)
    g, gn = A.T @ r[ns:], B.T @ r[ns:]
    assert g @ gn > 0.999 * np.linalg.norm(g) * np.linalg.norm(gn)


def test_matte_brings_back_a_segment_no_snake_pulls():
    m, plane, truth, matte, sil, kw = _human_scene()
    h = m.hierarchy
    off = [h.index(s) for s in OFF]
    plain = solve_snakes(**kw)
    fit = solve_snakes(**kw, silhouette=sil)
    e0, e1 = _axis_errors(h, plain, truth), _axis_errors(h, fit, truth)
    assert np.all(e0[off] > 34.0)  # without the matte the forearm keeps the key
    assert np.delete(e0, off).max() < 0.1
    assert np.all(e1[off] < 6.0)  # the matte brings it back
    assert np.delete(e1, off).max() < 6.0  # the snaked segments stay near their points
    assert _iou(m, plane, fit, matte) > _iou(m, plane, plain, matte) + 0.05
    assert fit.prior_weights[off].min() > 0  # freed only with the key prior on them


def test_matte_frees_nothing_without_the_key_prior():
    m, plane, truth, matte, sil, kw = _human_scene()
    h = m.hierarchy
    off = [h.index(s) for s in OFF]
    fit = solve_snakes(**dict(kw, prior=None, prior_turn=None), silhouette=sil)
    key = kw["pose"][1]
    dots = np.abs(np.sum(fit.rotations[off] * key[off], axis=1))
    assert np.all(dots > 1 - 1e-12)  # their own turns stay the key's (their parents may move)


def test_silhouette_refuses_bad_input():
    m = builtin_model("human")
    plane = ImagePlane(40, 30, 0.05)
    with pytest.raises(InputError, match="matte is"):
        Silhouette(np.zeros((31, 40)), plane, m)
    with pytest.raises(InputError, match="weight"):
        Silhouette(np.zeros((30, 40)), plane, m, weight=0.0)


def test_track_options_record_the_silhouette_weight():
    assert TrackOptions().record()["silhouetteWeight"] == 1.0
    assert "silhouetteWeight" not in TrackOptions(silhouette_weight=0.0).record()
    old = TrackOptions(silhouette_weight=0.0).record()  # a record made before the option
    assert TrackOptions().with_record(old).silhouette_weight == 0.0


def _samples(path):
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(str(path))
    out = {}

    def visit(spec):
        for a in spec.attributes:
            out[str(a.path)] = [
                (t, layer.QueryTimeSample(a.path, t)) for t in layer.ListTimeSamplesForPath(a.path)
            ]
        for c in spec.nameChildren:
            visit(c)

    for p in layer.rootPrims:
        visit(p)
    return out


def test_without_a_matte_the_silhouette_weight_changes_nothing(tmp_path):
    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import track

    base = cut_sample(tmp_path / "base", 6)
    runs = {}
    for w in (0.0, 1.0):
        shot_dir = copy_shot(base, tmp_path / f"w{w}")
        track(Shot.open(shot_dir), TrackOptions(occlusion="analytic", silhouette_weight=w))
        runs[w] = _samples(shot_dir / "solve.usda")
    assert runs[0.0] and runs[0.0] == runs[1.0]


def test_figure_shot_matte_corrects_the_segment_without_a_snake(tmp_path, monkeypatch):
    """The figure shot (real pyrender plates) without the tip's snake, keyed at its ends only
    (so the keys miss the tip's 20-degree bend mid-shot), with the renderer's mask at the
    true pose as every frame's matte; the figure's tracker settings with the refinement on."""
    import figure_shot
    from conftest import FIGURE_OPTIONS

    from fauna_usd.occlusion.analytic import analytic_segment_image
    from fauna_usd.render import ShadedRenderer
    from fauna_usd.stage.keys import solved_pose
    from fauna_usd.stage.mattes_io import store_shot_mattes
    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import track

    n = 12
    monkeypatch.setattr(figure_shot, "SNAKES", [s for s in figure_shot.SNAKES if s[1] != 2])
    shot_dir = figure_shot.build(tmp_path, n=n)
    truth = np.load(tmp_path / "truth.npz")
    model = figure_shot.figure_model()
    h = model.hierarchy
    shot = Shot.open(shot_dir)
    r = ShadedRenderer(model, shot.plane)
    try:
        mattes = []
        for k in range(n):
            wr, wp = forward_kinematics(h, truth["rots"][k], truth["trans"][k])
            mattes.append((k + 1, r.render(wr, wp)[1].astype(np.float32)))
    finally:
        r.close()
    store_shot_mattes(shot, mattes)
    opts = dict(FIGURE_OPTIONS, solve_refine=20, occlusion="analytic")
    bend, tip, iou = {}, {}, {}
    for w in (0.0, 1.0):
        s = Shot.open(copy_shot(shot_dir, tmp_path / f"w{w}"))
        track(s, TrackOptions(silhouette_weight=w, **opts))
        rows = []
        for f in range(2, n):
            t, q = solved_pose(s.stage, s.layer("solve"), s.segment_paths, h, f)
            d = rot.multiply(rot.conjugate(truth["rots"][f - 1, 2]), q[2])  # the tip's bend error
            wr, wp = forward_kinematics(h, q, t)
            wt, pt = forward_kinematics(h, truth["rots"][f - 1], truth["trans"][f - 1])
            end = [p[2] + w_[2] @ (h.axes[2] * h.lengths[2]) for w_, p in ((wr, wp), (wt, pt))]
            m, mt = analytic_segment_image(model, wr, wp, s.plane) >= 0, mattes[f - 1][1] > 0.5
            rows.append(
                [
                    np.degrees(2 * np.arccos(min(1.0, abs(d[3])))),
                    np.linalg.norm(end[0] - end[1]) / s.plane.units_per_pixel,
                    (m & mt).sum() / (m | mt).sum(),
                ]
            )
        bend[w], tip[w], iou[w] = np.array(rows).T
    assert bend[0.0].max() > 15.0  # without the matte the tip keeps the keys' miss
    assert bend[1.0].mean() < 0.5 * bend[0.0].mean()
    assert tip[1.0].mean() < 0.4 * tip[0.0].mean()  # the free end, pixels
    assert iou[0.0].min() < 0.85 and iou[1.0].min() > 0.9


def test_refine_pose_without_silhouette_is_unchanged():
    """``silhouette=None`` is the refinement as it was (same code path, same numbers)."""
    _, _, _, _, _, kw = _human_scene()
    a = solve_snakes(**kw)
    b = solve_snakes(**kw, silhouette=None)
    assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.root_translation, b.root_translation)
    opts = dataclasses.replace(kw["solve_options"], refine_iterations=0)
    c = solve_snakes(**dict(kw, solve_options=opts), silhouette=_human_scene()[4])
    d = solve_snakes(**dict(kw, solve_options=opts))
    assert np.array_equal(c.rotations, d.rotations)  # the passes never read the matte


def test_a_keyers_speckle_adds_no_outline_and_changes_no_distance():
    """Isolated pixels keyed in around the body and out inside it (a noisy keyer): the
    outline samples and the distance outside the matte are those of the clean matte, and a
    region of one sample spacing squared or more (a real gap) is kept."""
    m, plane, (wr, wp), matte, sil, _ = _human_scene()
    rng = np.random.default_rng(7)
    inside = matte >= 0.5
    dt_in = cv2.distanceTransform(inside.astype(np.uint8), cv2.DIST_L2, 3)
    dt_out = cv2.distanceTransform((~inside).astype(np.uint8), cv2.DIST_L2, 3)
    noisy = matte.copy()
    ys, xs = np.nonzero(dt_out > 4)
    pick = rng.choice(len(ys), 300, replace=False)
    noisy[ys[pick], xs[pick]] = 1.0  # specks keyed in
    ys, xs = np.nonzero(dt_in > 4)
    pick = rng.choice(len(ys), 300, replace=False)
    noisy[ys[pick], xs[pick]] = 0.0  # holes keyed out
    speckled = Silhouette(noisy, plane, m)
    assert np.array_equal(speckled.matte_xy, sil.matte_xy)
    assert np.array_equal(speckled.dist_out, sil.dist_out)
    # A 5x5 block (25 px, above 4 px spacing squared) away from the body is a region.
    far = dt_out > 12
    far[:20], far[-20:], far[:, :20], far[:, -20:] = False, False, False, False
    ys, xs = np.nonzero(far)
    y, x = ys[len(ys) // 2], xs[len(xs) // 2]
    block = matte.copy()
    block[y - 2 : y + 3, x - 2 : x + 3] = 1.0
    assert len(Silhouette(block, plane, m).matte_xy) > len(sil.matte_xy)
