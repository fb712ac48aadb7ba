"""The key prior's weights where the points say little (issue 15: joint angles no worse than the keys).

``solve_snakes``: a segment's points are weighed against the keys by at least the frame's
pooled misfit (and ``misfit_floor``); a segment no point of its own pulls gets the weight of the points that pull
it (chain influence), so the refinement that turns it also holds it; ``start_from_prior``: the
solve starts from the keys' joint rotations; ``prior_from_evidence``: keys far from what the
points show count for less. End to end on the playground sample's first key
interval (real renders, truth.usda): the default track against the keys.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from fauna_usd import rotations as rot
from fauna_usd.kinematics import Hierarchy, forward_kinematics
from fauna_usd.projection import ImagePlane
from fauna_usd.solve import KeyPrior, SolveOptions, solve_snakes

UPP = 0.01  # world units per pixel
TURN = 0.25  # the key's expected error, radians


def _arm():
    """Root, an upper arm and a forearm along +X (1 unit each), the arm a "chain"."""
    return Hierarchy(
        names=["root", "upper", "fore", "hand"],
        parents=np.array([-1, 0, 1, 0]),
        rest_offsets=np.array([[0.0, 0, 0], [0.0, 0, 0], [1.0, 0, 0], [0.0, -1.0, 0]]),
        axes=np.array([[1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [0.0, -1.0, 0]]),
        lengths=np.array([1.0, 1.0, 1.0, 0.5]),
        influence=["own", "chain", "chain", "own"],
        chains=["", "arm", "arm", ""],
    )


def _solve(
    floor=0.0,
    start_from_prior=False,
    key_deg=10.0,
    predicted_deg=0.0,
    refine=0,
    hand=0.0,
    evidence=False,
    fore_key_deg=0.0,
):
    """Five forearm points seen exactly where the arm turned 20 degrees about Z puts them;
    the keys turn the upper arm by ``key_deg``, the prediction by ``predicted_deg``; the
    "hand" (a second child of the root) has no points, or with ``hand`` four points that no
    turn fits (every other one ``hand`` units across the segment)."""
    h = _arm()
    n = 5
    local = np.column_stack([np.linspace(0.2, 1.0, n), np.zeros(n), np.zeros(n)])
    seen = np.tile([0.0, 0, 0, 1], (4, 1))
    seen[1] = rot.from_rotvec([0, 0, np.radians(20.0)])
    wr, wp = forward_kinematics(h, seen, np.zeros(3))
    xy = (np.einsum("ij,kj->ki", wr[2], local) + wp[2])[:, :2]
    plane = ImagePlane(400, 400, UPP)
    key = np.tile([0.0, 0, 0, 1], (4, 1))
    key[1] = rot.from_rotvec([0, 0, np.radians(key_deg)])
    key[2] = rot.from_rotvec([0, 0, np.radians(fore_key_deg)])
    key[3] = rot.from_rotvec([0, 0, np.radians(15.0)])
    start = np.tile([0.0, 0, 0, 1], (4, 1))
    start[1] = rot.from_rotvec([0, 0, np.radians(predicted_deg)])
    start[3] = rot.from_rotvec([0, 0, np.radians(-25.0)])  # the prediction's drift
    anchors = {"s": (np.full(n, 2), local)}
    points = {"s": plane.world_to_pixels(np.column_stack([xy, np.zeros(n)]))}
    if hand:
        hl = np.column_stack([np.zeros(4), -np.linspace(0.1, 0.5, 4), np.zeros(4)])
        hxy = np.column_stack([hand * np.array([1.0, -1.0, 1.0, -1.0]), hl[:, 1], np.zeros(4)])
        hxy[:, 1] -= 1.0  # the hand's joint is at (0, -1)
        anchors["h"] = (np.full(4, 3), hl)
        points["h"] = plane.world_to_pixels(hxy)
    return h, solve_snakes(
        h,
        (np.zeros(3), start),
        anchors,
        points,
        {k: np.ones(len(v[0]), bool) for k, v in anchors.items()},
        {k: (False, True, False) for k in anchors},
        plane,
        plate_depth=0.0,
        solve_options=SolveOptions(refine_iterations=refine),
        prior=KeyPrior(key, np.zeros(3), weight=1.0, translation_weight=0.0),
        prior_turn=TURN,
        misfit_floor=floor,
        prior_from_evidence=evidence,
        start_from_prior=start_from_prior,
    )


def test_a_tight_fit_is_weighed_by_the_floor():
    """Exact points fit with no misfit: without the floor the keys get no weight at all; with
    it the tip weight is ``n (floor upp / (L turn))^2``."""
    _, free = _solve(floor=0.0)
    assert free.prior_weights[2] == pytest.approx(0.0, abs=1e-9)
    _, held = _solve(floor=2.0)
    n = held.evidence[2]
    assert n == pytest.approx(5.0, rel=1e-6)  # converged exact points keep robust weight 1
    assert held.misfit2[2] == pytest.approx((2.0 * UPP) ** 2)
    assert held.prior_weights[2] == pytest.approx(n * (2.0 * UPP / (1.0 * TURN)) ** 2, rel=1e-9)
    # The keys now hold the arm a little: the solve lands between them and the points.
    ang = lambda f: np.degrees(rot.to_rotvec(f.rotations[1])[2])  # noqa: E731
    assert 10.0 < ang(held) < ang(free) - 1e-3
    assert ang(free) == pytest.approx(20.0, abs=0.05)


def test_no_segment_is_taken_as_more_precise_than_the_frame():
    """The forearm's points fit exactly, the hand's four do not (0.05 units across, alternately):
    the forearm is weighed by the frame's pooled misfit, not by its own zero."""
    _, fit = _solve(hand=0.05)
    assert fit.misfit2[3] > (0.02) ** 2  # the hand's own misfit
    n = fit.evidence
    pooled = (n[2] * 0.0 + n[3] * fit.misfit2[3]) / (n[2] + n[3])
    assert fit.misfit2[2] == pytest.approx(pooled, rel=1e-6)
    assert fit.prior_weights[2] == pytest.approx(n[2] * pooled / (1.0 * TURN) ** 2, rel=1e-6)
    _, alone = _solve()
    assert alone.prior_weights[2] == pytest.approx(0.0, abs=1e-9)  # nothing else to pool


def test_a_segment_pulled_only_through_its_chain_gets_their_weight():
    """The upper arm has no points of its own; the forearm's pull it (chain): it gets their
    evidence and misfit, so a prior weight (it had none: free in the refinement)."""
    _, fit = _solve(floor=2.0)
    assert fit.evidence[1] == pytest.approx(fit.evidence[2])
    assert fit.misfit2[1] == pytest.approx(fit.misfit2[2])
    assert fit.prior_weights[1] > 0
    assert fit.evidence[3] == 0 and fit.prior_weights[3] == 0  # nothing pulls the hand
    # With the refinement the held upper arm stays between keys and points as well.
    _, ref = _solve(floor=2.0, refine=20)
    assert 10.0 < np.degrees(rot.to_rotvec(ref.rotations[1])[2]) < 20.0


def test_start_from_the_keys_keeps_the_key_where_nothing_turns():
    """The hand has no points: from the prediction it keeps the prediction's drift (-25
    degrees), from the keys it ends at its key (15 degrees)."""
    _, pred = _solve(floor=2.0)
    _, keys = _solve(floor=2.0, start_from_prior=True)
    hand = lambda f: np.degrees(rot.to_rotvec(f.rotations[3])[2])  # noqa: E731
    assert hand(pred) == pytest.approx(-25.0, abs=1e-6)
    assert hand(keys) == pytest.approx(15.0, abs=1e-6)
    # The arm the points pull ends at the same fit either way (one minimum here).
    up = lambda f: np.degrees(rot.to_rotvec(f.rotations[1])[2])  # noqa: E731
    assert up(keys) == pytest.approx(up(pred), abs=0.05)


def test_keys_far_from_what_the_points_show_count_for_less():
    """The points put the forearm straight on the upper arm, its key turns it by -40 degrees
    (the points fit tightly, a 2 px floor): the keys' expected error is raised to what the
    points show, so the solve ends nearer the points. With the forearm's key near the points
    (0 degrees) the expected error stays at its floor, and the solve is the same with or
    without the evidence."""
    fore = lambda f: np.degrees(rot.to_rotvec(f.rotations[2])[2])  # noqa: E731
    _, fixed = _solve(floor=2.0, fore_key_deg=-40.0)
    _, shown = _solve(floor=2.0, fore_key_deg=-40.0, evidence=True)
    assert shown.prior_weights[2] < 0.5 * fixed.prior_weights[2]
    assert abs(fore(shown)) < 0.5 * abs(fore(fixed))
    _, near_fixed = _solve(floor=2.0)
    _, near_shown = _solve(floor=2.0, evidence=True)
    assert near_shown.prior_weights[2] == pytest.approx(near_fixed.prior_weights[2])
    assert fore(near_shown) == pytest.approx(fore(near_fixed))


SAMPLE = Path(__file__).resolve().parents[1] / "sample_stages" / "playground"


def _first_interval(tmp_path, name, *args):
    shot = tmp_path / name
    shutil.copytree(SAMPLE, shot)
    run_cli("track", shot, "--frames", "1:22", "--all", *args, check=True)
    out = tmp_path / f"{name}.json"
    run_cli("eval", shot, "--truth", shot / "truth.usda", "--json", out, check=True)
    r = json.loads(out.read_text())
    return r["track"]["overall"], r["keys"]["overall"]


def test_playground_first_interval_no_worse_than_the_keys(tmp_path):
    """The playground's first key interval (frames 1-22, two-way): its spine snake has five
    points that fit tightly while they drift, and they alone weighed the spine against its
    keys. Measured: default 130.8 mm / 24.0 deg, the keys 159.0 / 24.2; before the pooled
    misfit (main at f838e8f) 156.0 / 34.6, with a fixed 2 px floor instead 128.1 / 27.2.
    2026-12-22, evening (the flow along the snakes): 106.0 / 23.9; with
    ``--key-error-from-evidence`` 105.4 / 23.9, and with the evidence raising every segment's,
    also those only their chain turns, 108.6 / 24.8 (which fails here)."""
    new, keys = _first_interval(tmp_path, "new")
    print(f"\nplayground 1-22: default {new}, keys {keys}")
    assert new["angle_deg"] < 1.02 * keys["angle_deg"]
    assert new["position_mm"] < 0.9 * keys["position_mm"]
