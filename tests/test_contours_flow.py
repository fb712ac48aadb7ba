"""Dense-flow carrying with a forward-backward check, confidence and loss, on
generated clips that are hard the way real footage is: 20 px a frame of motion,
an occluder crossing the contour, motion blur. Truth is analytic (the drawn
ellipse); pixels x right, y down, origin at the top-left corner."""

import json

import contours_shot
import contours_synth as SY
import cv2
import numpy as np
import pytest

from fauna_usd.contours import Reference, SnakeParams, snap_frame
from fauna_usd.contours.carry import flow_weight
from fauna_usd.contours.confidence import edge_confidence, follow_found, lost_points, point_confidence
from fauna_usd.contours.dense import DenseFlow, FlowSettings, dense_carry, flow_confidence
from fauna_usd.contours.propagate import initial_points
from fauna_usd.errors import InputError
from fauna_usd.prep import PrepSettings, prepare

W, H = 320, 160
SUPER = 4


def ellipse(f, speed):
    """(cx, cy, a, b, angle) at frame f: moving right by ``speed`` px a frame, turning."""
    return (70.0 + speed * f, 80.0 + 3.0 * np.sin(0.4 * f), 34.0, 24.0, np.radians(4.0 * f))


def draw(e, occluder=None, seed=0):
    """Float RGB (H, W, 3): a bright ellipse over a smooth texture, with an optional
    dark occluder rectangle (x0, y0, x1, y1) in front of it."""
    rng = np.random.default_rng(seed)
    low = rng.normal(size=(H // 8 + 2, W // 8 + 2)).astype(np.float32)
    bg = 0.3 + 0.05 * cv2.resize(low, (W, H), interpolation=cv2.INTER_CUBIC)
    cx, cy, a, b, th = e
    mask = np.zeros((H * SUPER, W * SUPER), np.uint8)
    k = 1 << 8
    cv2.ellipse(
        mask,
        (int(round((cx * SUPER - 0.5) * k)), int(round((cy * SUPER - 0.5) * k))),
        (int(round(a * SUPER * k)), int(round(b * SUPER * k))),
        np.degrees(th),
        0,
        360,
        255,
        -1,
        cv2.LINE_8,
        8,
    )
    m = cv2.resize(mask.astype(np.float32) / 255.0, (W, H), interpolation=cv2.INTER_AREA)
    # texture on the subject too, so that dense flow has something to hold
    fg = 0.8 + 0.06 * cv2.resize(
        np.random.default_rng(seed + 1).normal(size=(H // 6 + 2, W // 6 + 2)).astype(np.float32),
        (W, H),
        interpolation=cv2.INTER_CUBIC,
    )
    shift = np.float32([[1, 0, cx - 70.0], [0, 1, cy - 80.0]])
    fg = cv2.warpAffine(fg, shift, (W, H), borderMode=cv2.BORDER_REFLECT)
    img = bg * (1 - m) + fg * m
    if occluder is not None:
        x0, y0, x1, y1 = occluder
        img[int(y0) : int(y1), int(x0) : int(x1)] = 0.12
    return np.repeat(img[..., None], 3, axis=2)


def frame(f, speed, *, blur=0, occluder=None, noise=0.02):
    """Frame f; ``blur``: motion blur over that many px of the frame's motion
    (the mean of sub-frame renders)."""
    if blur:
        subs = np.linspace(-0.5, 0.5, 9) * blur / speed
        img = np.mean([draw(ellipse(f + s, speed), occluder(f) if occluder else None) for s in subs], axis=0)
    else:
        img = draw(ellipse(f, speed), occluder(f) if occluder else None)
    img = img + np.random.default_rng(100 + f).normal(0, noise, img.shape)
    return np.clip(img, 0, 1).astype(np.float32)


def seeds(e, k=24):
    return SY.ellipse_points(e, np.linspace(0, 2 * np.pi, k, endpoint=False))


#: The snake settings tracked: the paper's snap (side term off) and the default
#: (side term and the search along the normals on, the inside found by the closed
#: snake's centroid rule).
SETTINGS = {"paper": SnakeParams(side=0.0), "default": SnakeParams()}


def run(frames, speed, *, n, threshold=0.2, params=SETTINGS["paper"]):
    """Track one snake frame to frame the way ``track --snakes-only`` does with
    propagation "dense": carry, lost points follow the found ones, snap, score."""
    prep = PrepSettings(blur_sigma=1.5)
    prepared = [prepare(img, prep) for img in frames]
    p = seeds(ellipse(0, speed))
    ref = Reference.from_points(p, prepared[0], frame=0, params=params)
    lost = np.zeros(len(p), bool)
    out = {"err": [], "conf": [], "lost": [], "points": [p]}
    for f in range(1, n):
        fc = dense_carry(p, prepared[f - 1].grey_u8, prepared[f].grey_u8)
        q = follow_found(p, fc.points, lost, fc.confidence)
        q = snap_frame([q], prepared[f], [params], [ref])[0]
        conf = point_confidence(fc.confidence, edge_confidence(prepared[f].energy, q))
        lost = lost_points(conf, threshold)
        out["err"].append(SY.edge_distance(ellipse(f, speed), q))
        out["conf"].append(conf)
        out["lost"].append(lost)
        out["points"].append(q)
        p = q
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("setting", sorted(SETTINGS))
def test_twenty_pixels_a_frame(setting):
    n, speed = 9, 20.0
    r = run([frame(f, speed) for f in range(n)], speed, n=n, params=SETTINGS[setting])
    print(f"\n20 px/frame: mean {r['err'].mean():.2f} px, worst frame {r['err'].mean(1).max():.2f}")
    assert r["err"].mean() < 1.0
    assert r["err"].mean(axis=1).max() < 1.5
    assert r["lost"].mean() < 0.1


@pytest.mark.parametrize("setting", sorted(SETTINGS))
def test_motion_blur(setting):
    n, speed = 9, 12.0
    r = run([frame(f, speed, blur=10) for f in range(n)], speed, n=n, params=SETTINGS[setting])
    print(f"\nblur 10 px: mean {r['err'].mean():.2f} px, worst frame {r['err'].mean(1).max():.2f}")
    assert r["err"].mean() < 1.5
    assert r["err"].mean(axis=1).max() < 2.5


def test_still_points_would_fail_the_same_clip():
    """Control: the clip moves, so the tolerance above can fail."""
    speed = 20.0
    still = SY.edge_distance(ellipse(4, speed), seeds(ellipse(0, speed)))
    assert still.mean() > 10.0


def occluder_at(f):
    """A dark bar 14 px wide sweeping down over the ellipse's right side at frames 3..6."""
    if 3 <= f <= 6:
        y = 30 + 22 * (f - 3)
        return (55 + 8 * f, y, 125 + 8 * f, y + 14)
    return None


@pytest.mark.parametrize("setting", sorted(SETTINGS))
def test_occluder_points_are_lost_then_found(setting):
    n, speed = 12, 8.0
    frames = [frame(f, speed, occluder=occluder_at) for f in range(n)]
    r = run(frames, speed, n=n, params=SETTINGS[setting])
    covered = []  # (frame index in r, point) under the bar
    for f in range(1, n):
        box = occluder_at(f)
        if box is not None:
            q = r["points"][f]
            inside = (
                (q[:, 0] > box[0] - 1)
                & (q[:, 0] < box[2] + 1)
                & (q[:, 1] > box[1] - 1)
                & (q[:, 1] < box[3] + 1)
            )
            covered += [(f - 1, i) for i in np.nonzero(inside)[0]]
    assert covered, "the bar never covered a point: the test would prove nothing"
    conf_covered = np.mean([r["conf"][k, i] for k, i in covered])
    lost_covered = np.mean([r["lost"][k, i] for k, i in covered])
    free = np.ones(r["conf"].shape, bool)
    for k, i in covered:
        free[k, i] = False
    print(
        f"\noccluder: confidence under it {conf_covered:.2f} vs {r['conf'][free].mean():.2f} "
        f"elsewhere; {100 * lost_covered:.0f} % of covered points lost; last frames' error "
        f"{r['err'][-3:].mean():.2f} px, lost {r['lost'][-3:].mean():.2f}"
    )
    assert conf_covered < 0.5 * r["conf"][free].mean()
    assert lost_covered > 0.5
    # after the bar has gone: found again, on the true edge
    assert r["lost"][-2:].mean() < 0.1
    assert r["err"][-2:].mean() < 1.5


def test_forward_backward_error_is_zero_for_pure_translation():
    rng = np.random.default_rng(0)
    a = cv2.GaussianBlur((rng.random((120, 160)) * 255).astype(np.uint8), (0, 0), 2)
    b = np.roll(a, (2, 5), axis=(0, 1))
    pts = np.array([[60.0, 50.0], [90.0, 70.0], [100.0, 40.0]])
    for method in ("farneback", "dis"):
        c = dense_carry(pts, a, b, settings=FlowSettings(method=method))
        np.testing.assert_allclose(c.points, pts + [5, 2], atol=0.3)
        assert c.error.max() < 0.3 and c.confidence.min() > 0.9


def test_flow_region_is_around_the_points_not_the_frame():
    a = np.zeros((400, 600), np.uint8)
    d = DenseFlow(a, a, [np.array([[100.0, 100.0], [140.0, 120.0]])], settings=FlowSettings(pad=20))
    assert d.box == (80, 80, 160, 140)
    assert d.forward.shape[:2] == (60, 80)


def test_confidence_terms():
    assert flow_confidence([0.0, 1.0, np.inf], 1.0).tolist() == [1.0, 0.5, 0.0]
    e = np.zeros((10, 10), np.float32)
    e[:, 5] = 1.0
    c = edge_confidence(e, np.array([[5.5, 5.0], [1.5, 5.0]]))
    assert c[0] > 0.9 and c[1] == 0.0
    assert point_confidence(n=3).tolist() == [1, 1, 1]
    np.testing.assert_allclose(point_confidence([0.5, 1.0], [0.5, 0.2]), [0.25, 0.2])


def test_flow_weight_lets_the_model_win_where_the_flow_is_inconsistent():
    w = flow_weight([0.0, 1.0, 10.0, np.inf], 2.0)
    assert w[0] > 0.9 and w[0] > w[1] > w[2] > w[3] and w[3] == 0.0


def test_follow_found_moves_lost_points_with_their_snake():
    prev = np.array([[0.0, 0], [10, 0], [20, 0]])
    moved = prev + [[3, 1], [50, 50], [3, 1]]
    out = follow_found(prev, moved, np.array([False, True, False]))
    np.testing.assert_allclose(out[1], [13, 1])


def test_dense_is_a_propagation_mode_and_bad_settings_are_refused():
    a = np.zeros((40, 40), np.uint8)
    p, src = initial_points(
        1, "dense", tracked={0: np.array([[10.0, 10], [20, 20]])}, user={}, prev_grey=a, cur_grey=a
    )
    assert src == "dense" and p.shape == (2, 2)
    with pytest.raises(InputError, match="flow method"):
        FlowSettings(method="lk")
    with pytest.raises(InputError, match="lostThreshold"):
        SnakeParams(lost_threshold=1.5)


def test_confidence_and_lost_are_written_and_shown_by_points_json(tmp_path):
    from fauna_usd.cli import snake as cli
    from fauna_usd.stage import snakes as S
    from fauna_usd.track import TrackOptions, track

    shot_dir = contours_shot.build_shot(tmp_path / "shot", n_frames=6)
    pts = " ".join(f"{x:.2f},{y:.2f}" for x, y in SY.seed_points(0, k=12, n_frames=6))
    assert cli.main(["add", str(shot_dir), "--name", "ring", "--frame", "1", "--points", pts]) == 0
    shot = contours_shot.open_shot(shot_dir)
    with shot.editing("setup"):
        # 0.999: nearly every point is lost, so the lost flags are exercised
        S.find_snake(shot.stage, "ring").GetAttribute("fauna:lostThreshold").Set(0.999)
    shot.save("setup")
    shot = contours_shot.open_shot(shot_dir)
    track(shot, TrackOptions(snakes_only=True))
    out = tmp_path / "p.json"
    assert cli.main(["points", str(shot_dir), "--name", "ring", "--json", str(out)]) == 0
    got = json.loads(out.read_text())["ring"]
    assert got["1"]["confidence"] == [1.0] * 12 and not any(got["1"]["lost"])
    later = [got[str(f)] for f in range(2, 7)]
    assert all(0.0 <= c <= 1.0 for rec in later for c in rec["confidence"])
    assert any(any(rec["lost"]) for rec in later)
    assert all(l == (c < 0.999) for rec in later for c, l in zip(rec["confidence"], rec["lost"]))


def test_preview_draws_lost_points_as_hollow_rings():
    from fauna_usd.preview import draw_overlay
    from fauna_usd.projection import ImagePlane

    plane = ImagePlane(width=80, height=60, units_per_pixel=0.01)
    img = np.zeros((60, 80, 3), np.float32)
    pts = np.array([[20.5, 30.5], [60.5, 30.5]])
    over = draw_overlay(img, plane=plane, snakes={"s": (pts, None, np.array([False, True]))})
    assert tuple(over[30, 20]) == (255, 60, 60)  # found: a filled dot
    near_lost = over[26:35, 56:65].reshape(-1, 3).astype(int)
    assert not np.any(np.all(near_lost == (255, 60, 60), axis=1))  # lost: no dot ...
    ring = over[27, 60].astype(int)  # ... a grey ring
    assert ring.min() > 60 and ring.max() - ring.min() < 30


def test_the_flow_pair_is_the_one_computed_in_turn_and_works_in_a_forked_child():
    # The backward field is computed on a helper thread (dense._fields): the same
    # fields as one after the other, and a child forked after the pool was made
    # gets a pool of its own (the parent's thread is not in the child).
    import multiprocessing

    import cv2

    from fauna_usd.contours import dense

    rng = np.random.default_rng(1)
    a = cv2.GaussianBlur((rng.random((90, 120)) * 255).astype(np.uint8), (0, 0), 2)
    b = np.roll(a, 2, axis=1)
    s = dense.FlowSettings()
    f, bk = dense._fields(a, b, s)
    np.testing.assert_array_equal(f, dense._field(a, b, s))
    np.testing.assert_array_equal(bk, dense._field(b, a, s))
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        got = pool.apply_async(dense._fields, (a, b, s)).get(timeout=60)
    np.testing.assert_array_equal(got[0], f)
    np.testing.assert_array_equal(got[1], bk)
