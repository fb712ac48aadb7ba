"""The proportions fit where limbs touch the body (issue 15 item 4, the dancer's arms).

A rendered human whose arms hang against a wide torso: at the key frame only
the outer edge of each arm is on the subject's outline, and the key is rough
(arms turned 2 degrees off, the root 2-3 px off), so the only way the old fit
could bring an arm's outline onto the matte's was to widen the arm. The fit
now corrects the key's in-plane pose with the scales; the arms' width comes
back near the truth instead of 1.7-1.9 times the model's.
"""

from __future__ import annotations

import numpy as np
from conftest import run_cli

from fauna_usd import rotations as rot
from fauna_usd.images import write_image
from fauna_usd.kinematics import forward_kinematics
from fauna_usd.mattes import write_matte
from fauna_usd.models import builtin_model
from fauna_usd.occlusion.analytic import analytic_segment_image
from fauna_usd.projection import ImagePlane
from fauna_usd.proportions import scale_model
from fauna_usd.render import ShadedRenderer
from fauna_usd.stage.keys import key_pose, read_key_poses
from fauna_usd.stage.model_io import segment_prims
from fauna_usd.stage.proportions_io import read_scales
from fauna_usd.stage.shot import Shot

SIZE, UPP = 400, 0.006
ARMS = ("upperArmL", "upperArmR", "lowerArmL", "lowerArmR")
#: The body's proportions (the tracker's model is the unscaled human).
TRUE_WIDTH = {"pelvis": 1.35, "abdomen": 1.35, "chest": 1.35, "thighL": 1.2, "thighR": 1.2}
TRUE_WIDTH.update({s: 0.9 for s in ARMS})
TRUE_LENGTH = {"upperArmL": 1.05, "upperArmR": 1.05}


def _pose(h, root_px, arm_deg):
    """Root translation (the root joint ``root_px`` pixels from the plate centre) and rotations
    (identity but the upper arms turned down ``arm_deg`` degrees), as ``fauna-usd key`` makes them."""
    r = np.tile(rot.IDENTITY, (len(h), 1))
    r[h.index("upperArmL")] = rot.from_euler_xyz(np.array([0.0, 0.0, -arm_deg]))
    r[h.index("upperArmR")] = rot.from_euler_xyz(np.array([0.0, 0.0, arm_deg]))
    return np.array([root_px[0] * UPP, root_px[1] * UPP, 0.0]) - h.rest_offsets[0], r


def _touching_shot(tmp_path):
    """The shot (plate, matte, rough key at frame 1) and the true model."""
    m = builtin_model("human")
    h = m.hierarchy
    length, width = np.ones(len(h)), np.ones(len(h))
    for s, v in TRUE_WIDTH.items():
        width[h.index(s)] = v
    for s, v in TRUE_LENGTH.items():
        length[h.index(s)] = v
    truth = scale_model(m, length, width)
    plane = ImagePlane(SIZE, SIZE, UPP)
    t, r = _pose(h, (2.0, -3.0), 86.0)
    wr, wp = forward_kinematics(truth.hierarchy, r, t)
    with ShadedRenderer(truth, plane) as ren:
        rgb, cover = ren.render(wr, wp)
    plate = np.where(cover[..., None], rgb, np.array([0.1, 0.2, 0.8], np.float32))
    (tmp_path / "plates").mkdir()
    (tmp_path / "mattes").mkdir()
    write_image(tmp_path / "plates" / "f.0001.png", plate)
    write_matte(tmp_path / "mattes" / "m.0001.png", cover)
    shot = tmp_path / "shot"
    run_cli(
        "ingest",
        tmp_path / "plates" / "f.####.png",
        "--out",
        shot,
        "--model",
        "human",
        "--units-per-pixel",
        UPP,
        "--mattes",
        tmp_path / "mattes" / "m.####.png",
        check=True,
    )
    run_cli("key", shot, "--frame", 1, check=True)
    run_cli("key", shot, "--frame", 1, "--translate", "0,0,0", check=True)
    for s, deg in (("upperArmL", -84), ("upperArmR", 84)):
        run_cli("key", shot, "--frame", 1, "--segment", s, "--rotate", f"0,0,{deg}", check=True)
    return shot, cover, length, width


def test_fit_keeps_arms_against_the_torso_at_their_width(tmp_path):
    """Arms against a torso 1.35 wide, true width 0.9: the fit keeps them near it (at the held
    key they come out 1.9: the test below), and the model at the fitted key and scales covers
    the matte. The upper arm's inner edge is hidden by the torso, so its width is held by the
    prior (1) more than measured: its tolerance is 0.25, the forearm's 0.12."""
    shot, cover, true_l, true_w = _touching_shot(tmp_path)
    proc = run_cli("model", shot, "--fit", 1, check=True)
    assert "key at frame 1 corrected" in proc.stdout, proc.stdout
    sh = Shot.open(shot)
    h = sh.model.hierarchy
    assert np.allclose(sh.plane.world_to_pixels(np.zeros((1, 3))), [[SIZE / 2, SIZE / 2]])
    length, width = read_scales(segment_prims(sh.model_prim))
    got = {s: round(float(width[h.index(s)]), 3) for s in ARMS}
    print(f"arm widths {got} (truth 0.9); fit output:\n{proc.stdout}")
    for s in ARMS:
        tol = 0.25 if s.startswith("upper") else 0.12
        assert abs(width[h.index(s)] - true_w[h.index(s)]) < tol, (s, got)
        assert abs(length[h.index(s)] - true_l[h.index(s)]) < 0.06, s
    # the corrected key and the fitted scales together cover the subject
    rk, tk = read_key_poses(sh.stage, sh.segment_paths)
    t, r = key_pose(h, rk, tk, 1)
    wr, wp = forward_kinematics(h, r, t)
    model = analytic_segment_image(sh.model, wr, wp, sh.plane) >= 0
    iou = (model & cover).sum() / (model | cover).sum()
    assert iou > 0.9, iou


def test_fit_keep_key_leaves_the_key(tmp_path):
    """``--keep-key``: the key at the fit frame is not touched, and the scales are fitted at it:
    there the only way to bring the rough key's arms onto the matte's outline is to widen them
    (the failure the key's correction removes)."""
    shot, _, _, _ = _touching_shot(tmp_path)
    before = (shot / "setup.usda").read_text()
    proc = run_cli("model", shot, "--fit", 1, "--keep-key", check=True)
    assert "corrected" not in proc.stdout
    sh = Shot.open(shot)
    h = sh.model.hierarchy
    rk, tk = read_key_poses(sh.stage, sh.segment_paths)
    t, r = key_pose(h, rk, tk, 1)
    t0, r0 = _pose(h, (0.0, 0.0), 84.0)
    assert np.allclose(t, t0, atol=1e-6)
    assert np.allclose(np.abs(np.sum(r * r0, axis=1)), 1.0, atol=1e-6)
    assert before != (shot / "setup.usda").read_text()  # the scales were written
    _, width = read_scales(segment_prims(sh.model_prim))
    widened = [round(float(width[h.index(s)]), 3) for s in ARMS]
    print(f"arm widths at the held key {widened} (truth 0.9)")
    assert min(widened) > 1.3, widened


def test_matte_interior_recovers_the_torso_hidden_behind_the_arms(tmp_path):
    """The API's ``interior`` term (samples inside the matte, ``matte_interior``): the torso's
    sides are hidden behind the arms, so the outline alone leaves its width at the prior (1);
    with the interior the abdomen's width comes most of the way to the truth, 1.35."""
    from fauna_usd.proportions_fit import fit_proportions
    from fauna_usd.stage.model_io import read_model
    from fauna_usd.stage.proportions_io import fit_inputs, matte_interior

    shot, cover, _, true_w = _touching_shot(tmp_path)
    sh = Shot.open(shot)
    inner = matte_interior(sh, 1)
    px = sh.plane.world_to_pixels(np.c_[inner, np.zeros(len(inner))])
    assert len(inner) > 100 and cover[px[:, 1].astype(int), px[:, 0].astype(int)].all()
    base = read_model(sh.model_prim, proportions=False)[0]
    h = base.hierarchy
    poses, pts, segs, _ = fit_inputs(sh, [1])
    kw = dict(units_per_pixel=sh.plane.units_per_pixel)
    plain = fit_proportions(base, poses, pts, segs, **kw)
    filled = fit_proportions(base, poses, pts, segs, interior=[inner], **kw)
    i = h.index("abdomen")
    print(
        f"abdomen width: outline {plain.width[i]:.3f}, with the interior {filled.width[i]:.3f} (truth 1.35)"
    )
    assert abs(filled.width[i] - true_w[i]) < 0.5 * abs(plain.width[i] - true_w[i])
    assert abs(filled.width[i] - true_w[i]) < 0.15
