"""Hidden anchors stop pulling (paper 3.6): a point the rendered anatomy hides does not
move the solved pose and does not feel the image force."""

import numpy as np

from fauna_usd import occlusion as occ
from fauna_usd import rotations as rot
from fauna_usd.anchoring import make_anchors
from fauna_usd.contours import Reference, SnakeParams
from fauna_usd.contours.snap import pack, total_force
from fauna_usd.kinematics import forward_kinematics, to_world
from fauna_usd.models import builtin_model
from fauna_usd.prep import PrepSettings, prepare
from fauna_usd.projection import ImagePlane
from fauna_usd.solve import SolveOptions, solve_frame

PLANE = ImagePlane(160, 120, 2.4 / 120)
Y, Z = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])


def arm_across_chest(h):
    _, q = h.rest_pose()
    q[h.index("upperArmR")] = rot.multiply(
        rot.from_axis_angle(Y, np.radians(120)), rot.from_axis_angle(Z, np.radians(30))
    )
    q[h.index("lowerArmR")] = rot.from_axis_angle(Y, np.radians(36))
    return q, np.array([0.0, -0.9, 0.0])


def chest_anchors():
    """Contour points across the chest and abdomen, anchored there (some behind the arm)."""
    model = builtin_model("human")
    h = model.hierarchy
    q, t = arm_across_chest(h)
    wr, wp = forward_kinematics(h, q, t)
    xs = np.linspace(-0.12, 0.12, 7)
    ys = np.linspace(0.05, 0.45, 6)
    pts = np.array([(x, wp[h.index("abdomen"), 1] + y) for y in ys for x in xs])
    designated = np.array([h.index("abdomen") if y < 0.2 else h.index("chest") for y in ys for x in xs])
    segs, local = make_anchors(h, wr, wp, pts, designated=designated)
    with occ.VisibilityRenderer(model, PLANE) as r:
        aw = to_world(wr, wp, segs, local)
        vis = r.visibility(wr, wp, segs, aw)
    return model, q, t, segs, local, vis


def test_hidden_points_do_not_move_the_solved_pose():
    model, q, t, segs, local, vis = chest_anchors()
    h = model.hierarchy
    assert 3 <= np.sum(~vis) < len(vis) - 6, f"{np.sum(~vis)} of {len(vis)} hidden"
    # The torso turned a little: targets are the anchors under that pose.
    q2 = q.copy()
    q2[h.index("chest")] = rot.from_axis_angle(Z, np.radians(6.0))
    wr2, wp2 = forward_kinematics(h, q2, t + [0.02, 0.0, 0.0])
    targets = to_world(wr2, wp2, segs, local)[:, :2]
    base = solve_frame(h, q, t, segs, local, targets, weights=vis)
    wild = targets.copy()
    wild[~vis] += [0.4, -0.3]  # 20 px and more off: a hidden point lost its edge
    moved = solve_frame(h, q, t, segs, local, wild, weights=vis)
    np.testing.assert_allclose(moved.rotations, base.rotations, atol=1e-12)
    np.testing.assert_allclose(moved.root_translation, base.root_translation, atol=1e-12)
    # ... while the same wild points, were they visible (and robust weights off, which
    # would reject them too), would drag the pose.
    plain = SolveOptions(robust=None)
    base = solve_frame(h, q, t, segs, local, targets, weights=vis, options=plain)
    dragged = solve_frame(h, q, t, segs, local, wild, weights=np.ones(len(vis)), options=plain)
    assert np.abs(dragged.rotations - base.rotations).max() > 1e-3
    hidden = solve_frame(h, q, t, segs, local, wild, weights=vis, options=plain)
    np.testing.assert_allclose(hidden.rotations, base.rotations, atol=1e-12)


def test_hidden_points_feel_no_image_force():
    rng = np.random.default_rng(0)
    img = np.clip(0.4 + 0.2 * rng.standard_normal((120, 160, 3)), 0, 1).astype(np.float32)
    img[40:80, 50:110] = (0.9, 0.8, 0.2)
    prepared = prepare(img, PrepSettings())
    pts = np.array([[52.0 + 6 * k, 43.0 + (k % 2)] for k in range(8)])
    ref = Reference.from_points(pts, prepared)
    packed = pack([len(pts)])
    vis = np.ones(len(pts), bool)
    vis[[2, 5]] = False
    params = SnakeParams(intensity=1.0, hue=0.5, gravity=0.3, length=0.2, angle=0.2)
    internal_only = SnakeParams(intensity=0.0, hue=0.0, gravity=0.0, length=0.2, angle=0.2)
    bent = pts + rng.normal(scale=1.0, size=pts.shape)
    f_all = total_force(bent, packed, prepared, [params], [ref], vis)
    f_int = total_force(bent, packed, prepared, [internal_only], [ref], np.ones(len(pts), bool))
    np.testing.assert_allclose(f_all[~vis], f_int[~vis], atol=1e-12)  # only the neighbours pull
    assert np.abs(f_all[vis] - f_int[vis]).max() > 1e-3  # the visible feel the image
