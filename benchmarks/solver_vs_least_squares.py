"""Closed-form repositioning (paper 3.5) against scipy.optimize.least_squares.

The same problems for both: the built-in human (19 segments, 6 contour
points a segment, anchored at a known pose 1), targets the projections of the
anchors under a known pose 2 (root shift, in-plane turns up to 30 degrees,
out-of-plane up to 20), exact or with 1 px of Gaussian noise, both solvers
started at pose 1. The generic alternative minimises the same residuals
(projected anchor minus contour point, every point) over the root's plate
translation and a rotation vector per segment, with finite-difference
Jacobians (its defaults). Prints accuracies and time per frame of each.

Two settings: "recovery", independent problems with large motion (the
exact-recovery tests' generator); and "tracking", a 1 px-noise sequence of
small frame-to-frame motion (up to 3 degrees in the plate, 2 out of it,
1 cm) where each frame starts from the previous frame's solution, as the
tracker does.

Run: ``PYTHONPATH=. python benchmarks/solver_vs_least_squares.py [--frames 12]``
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from lsq import least_squares_solve  # noqa: E402
from solve_helpers import (anchored_problem, angle_diff, axis_angles,  # noqa: E402
                           pose_from_directions, random_problem)

from fauna_usd import rotations as rot  # noqa: E402
from fauna_usd.kinematics import forward_kinematics  # noqa: E402
from fauna_usd.models import builtin_model  # noqa: E402
from fauna_usd.solve import solve_frame  # noqa: E402

PX = 2.4 / 480  # world units a pixel: a 640 x 480 plate 2.4 m high


def lsq_solve(h, q1, t1, seg, loc, tgt):
    """Generic least squares over the same residuals (:mod:`lsq`)."""
    r = least_squares_solve(h, q1, t1, seg, loc, tgt)
    return r.rotations, r.root_translation, r.residuals, r.nfev


def errors(h, q_true, t_true, q, t):
    a2, ar = axis_angles(h, q_true, t_true), axis_angles(h, q, t)
    return np.abs(angle_diff(a2[0], ar[0])), np.abs(a2[1] - ar[1])


def run(frames: int, noise_px: float, influence: str | None):
    h = builtin_model("human").hierarchy
    if influence:
        h = dataclasses.replace(h, influence=(influence,) * len(h), _index=None)
    base = np.tile(rot.IDENTITY, (len(h), 1))
    for f in ("footL", "footR"):
        base[h.index(f)] = rot.from_axis_angle([1, 0, 0], np.radians(60))
    out = {"closed": [[], [], [], []], "lsq": [[], [], [], []]}
    for seed in range(frames):
        rng = np.random.default_rng(seed)
        q1, t1, q2, t2 = random_problem(h, rng, base=base)
        seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2, designated="owner")
        tgt = tgt + rng.normal(0.0, noise_px * PX, tgt.shape)
        t0 = time.perf_counter()
        r = solve_frame(h, q1, t1, seg, loc, tgt, translate=seg == 0, out_of_plane=True)
        dt_c = time.perf_counter() - t0
        t0 = time.perf_counter()
        ql, tl, res_l, _ = lsq_solve(h, q1, t1, seg, loc, tgt)
        dt_l = time.perf_counter() - t0
        for key, q, t, res, dt in (("closed", r.rotations, r.root_translation, r.residuals, dt_c),
                                   ("lsq", ql, tl, res_l, dt_l)):
            e_in, e_out = errors(h, q2, t2, q, t)
            out[key][0].append(e_in)
            out[key][1].append(e_out)
            out[key][2].append(np.sqrt(np.mean(res ** 2)) / PX)
            out[key][3].append(dt)
    return _print(f"recovery, noise {noise_px:g} px, influence {influence or 'built-in'}",
                  frames, out)


def run_tracking(frames: int, noise_px: float, influence: str | None):
    h = builtin_model("human").hierarchy
    if influence:
        h = dataclasses.replace(h, influence=(influence,) * len(h), _index=None)
    n = len(h)
    base = np.tile(rot.IDENTITY, (n, 1))
    for f in ("footL", "footR"):
        base[h.index(f)] = rot.from_axis_angle([1, 0, 0], np.radians(60))
    rng = np.random.default_rng(11)
    q0, t0_, _, _ = random_problem(h, rng, base=base)
    seg, loc, pts, _ = anchored_problem(h, q0, t0_, q0, t0_, designated="owner")
    truth_q, truth_t = q0, t0_
    state = {"closed": (q0, t0_), "lsq": (q0, t0_)}
    out = {"closed": [[], [], [], []], "lsq": [[], [], [], []]}
    for k in range(frames):
        az, el = axis_angles(h, truth_q, truth_t)
        el_new = np.clip(el + rng.uniform(-2, 2, n), -60, 60)
        el_new = np.where(np.abs(el_new) < 15, el, el_new)  # stay off the plate
        truth_t = truth_t + np.append(rng.uniform(-0.01, 0.01, 2), 0.0)
        truth_q = pose_from_directions(h, truth_q, truth_t, az + rng.uniform(-3, 3, n), el_new)
        wr, wp = forward_kinematics(h, truth_q, truth_t)
        tgt = (np.einsum("pij,pj->pi", wr[seg], loc) + wp[seg])[:, :2]
        tgt = tgt + rng.normal(0.0, noise_px * PX, tgt.shape)
        q, t = state["closed"]
        t0 = time.perf_counter()
        r = solve_frame(h, q, t, seg, loc, tgt, translate=seg == 0, out_of_plane=True)
        dt_c = time.perf_counter() - t0
        state["closed"] = (r.rotations, r.root_translation)
        q, t = state["lsq"]
        t0 = time.perf_counter()
        ql, tl, res_l, _ = lsq_solve(h, q, t, seg, loc, tgt)
        dt_l = time.perf_counter() - t0
        state["lsq"] = (ql, tl)
        for key, qq, tt, res, dt in (("closed", r.rotations, r.root_translation, r.residuals, dt_c),
                                     ("lsq", ql, tl, res_l, dt_l)):
            e_in, e_out = errors(h, truth_q, truth_t, qq, tt)
            out[key][0].append(e_in)
            out[key][1].append(e_out)
            out[key][2].append(np.sqrt(np.mean(res ** 2)) / PX)
            out[key][3].append(dt)
    return _print(f"tracking, noise {noise_px:g} px, influence {influence or 'built-in'}",
                  frames, out)


#: Accuracy floors (degrees) below which errors count as equal: the exact-recovery
#: tolerances (tests/test_solve_recovery.py), in-plane and out-of-plane.
FLOORS = (0.1, 1.0)
#: Closed-form p90 and max errors within this factor of least_squares' count as comparable.
COMPARABLE = 2.0


def _stats(e):
    return np.median(e), np.percentile(e, 90), e.max()


def _print(label, frames, out):
    print(f"\n{label}, {frames} frames")
    print(f"{'solver':<22}{'in-plane med/p90/max deg':>28}{'out-of-plane med/p90/max':>28}"
          f"{'rms px':>10}{'ms/frame':>10}")
    stats = {}
    for key, name in (("closed", "closed form (paper)"), ("lsq", "least_squares 2-point")):
        e_in, e_out = np.concatenate(out[key][0]), np.concatenate(out[key][1])
        stats[key] = (_stats(e_in), _stats(e_out), 1e3 * np.mean(out[key][3]))
        f = lambda e: "{:7.3f} {:7.3f} {:8.3f}".format(*_stats(e))
        print(f"{name:<22}{f(e_in):>28}{f(e_out):>28}{np.median(out[key][2]):10.3f}"
              f"{1e3 * np.mean(out[key][3]):10.1f}")
    ratio = np.mean(out["lsq"][3]) / np.mean(out["closed"][3])
    print(f"time ratio least_squares / closed form: {ratio:.1f}x")
    return label, ratio, stats


def comparable(stats) -> bool:
    """Closed-form p90 and max errors, in- and out-of-plane, at most COMPARABLE times
    least_squares' (or under the exact-recovery floors)."""
    for axis, floor in enumerate(FLOORS):
        for q in (1, 2):  # p90, max
            c, ls = stats["closed"][axis][q], stats["lsq"][axis][q]
            if c > max(COMPARABLE * ls, floor):
                return False
    return True


def summary(rows):
    print(f"\nsummary (comparable: closed-form p90 and max errors within {COMPARABLE:g}x of "
          f"least_squares', or under {FLOORS[0]:g} / {FLOORS[1]:g} deg)")
    for label, ratio, stats in rows:
        c, ls = stats["closed"], stats["lsq"]
        ok = comparable(stats)
        print(f"{label}: closed {c[2]:.1f} ms, least_squares {ls[2]:.1f} ms, {ratio:.1f}x faster; "
              f"p90/max in-plane {c[0][1]:.2f}/{c[0][2]:.2f} vs {ls[0][1]:.2f}/{ls[0][2]:.2f}, "
              f"out-of-plane {c[1][1]:.2f}/{c[1][2]:.2f} vs {ls[1][1]:.2f}/{ls[1][2]:.2f} deg; "
              f"accuracy {'comparable' if ok else 'NOT comparable'}; "
              f"target (>= 10x, comparable) {'met' if ok and ratio >= 10 else 'NOT met'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--track-frames", type=int, default=30)
    args = ap.parse_args(argv)
    rows = []
    for noise in (0.0, 1.0):
        for infl in ("own", None):
            rows.append(run(args.frames, noise, infl))
    for infl in ("own", None):
        rows.append(run_tracking(args.track_frames, 1.0, infl))
    summary(rows)


if __name__ == "__main__":
    main()
