"""Closed-form repositioning (paper 3.5) against scipy.optimize.least_squares.

The same problems for both: the built-in human (19 segments, 6 contour
points a segment, anchored at a known pose 1), targets the projections of the
anchors under a known pose 2 (root shift, in-plane turns up to 30 degrees,
out-of-plane up to 20), exact or with 1 px of Gaussian noise, both solvers
started at pose 1. The generic alternative minimises the same residuals
(projected anchor minus contour point, every point) over the root's plate
translation and a rotation vector per segment, with finite-difference
Jacobians (its defaults); it is told which points translate the root, like
the closed form. Prints accuracies and time per frame of each (the best of
``--repeats`` runs of every solve, so other load on the machine counts less),
then a summary line per setting: the time ratio, whether the accuracy is
comparable (see :func:`comparable`) and whether the issue's target (at least
10x faster at comparable accuracy) is met.

Three influences (each segment by its own points, by its distal points, the
built-in model's settings) in two settings: "recovery", independent problems with large motion (the
exact-recovery tests' generator); and "tracking", a 1 px-noise sequence of
small frame-to-frame motion (up to 3 degrees in the plate, 2 out of it,
1 cm) where each frame starts from the previous frame's solution, as the
tracker does.

Run: ``PYTHONPATH=. python benchmarks/solver_vs_least_squares.py [--frames 12]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# One BLAS thread for both solvers (set before numpy loads): the problems are far
# too small for threads to help (least_squares takes the same time either way on an
# idle machine), and threads waiting on a busy one made its times vary 5-fold.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from lsq import least_squares_solve  # noqa: E402
from solve_helpers import anchored_problem, angle_diff, axis_angles, human, random_problem, tracking_sequence  # noqa: E402

from fauna_usd.solve import SolveOptions, solve_frame  # noqa: E402
from fauna_usd.track import TrackOptions  # noqa: E402

PX = 2.4 / 480  # world units a pixel: a 640 x 480 plate 2.4 m high
#: The closed form's stop, as the tracker sets it: no anchor moved by more than this.
CLOSED_OPTIONS = SolveOptions(tolerance=TrackOptions.solve_tolerance * PX)


def closed_solve(h, q, t, seg, loc, tgt):
    """The closed form (paper 3.5), default options but the tracker's tolerance in pixels."""
    r = solve_frame(h, q, t, seg, loc, tgt, translate=seg == 0, out_of_plane=True, options=CLOSED_OPTIONS)
    return r.rotations, r.root_translation, r.residuals


def lsq_solve(h, q, t, seg, loc, tgt):
    """Generic least squares over the same residuals (:mod:`lsq`), its defaults."""
    r = least_squares_solve(h, q, t, seg, loc, tgt, translate=seg == 0)
    return r.rotations, r.root_translation, r.residuals


SOLVERS = {"closed": closed_solve, "lsq": lsq_solve}


def timed(solver, repeats, *args):
    """Result of ``solver(*args)`` and its best wall time over ``repeats`` runs (s)."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = solver(*args)
        best = min(best, time.perf_counter() - t0)
    return out, best


def errors(h, q_true, t_true, q, t):
    a2, ar = axis_angles(h, q_true, t_true), axis_angles(h, q, t)
    return np.abs(angle_diff(a2[0], ar[0])), np.abs(a2[1] - ar[1])


def record(out, key, h, q_true, t_true, q, t, res, dt):
    e_in, e_out = errors(h, q_true, t_true, q, t)
    out[key][0].append(e_in)
    out[key][1].append(e_out)
    out[key][2].append(np.sqrt(np.mean(res**2)) / PX)
    out[key][3].append(dt)


def run(frames: int, noise_px: float, influence: str | None, repeats: int):
    h, base = human(influence)
    out = {key: [[], [], [], []] for key in SOLVERS}
    for seed in range(frames):
        rng = np.random.default_rng(seed)
        q1, t1, q2, t2 = random_problem(h, rng, base=base)
        seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2, designated="owner")
        tgt = tgt + rng.normal(0.0, noise_px * PX, tgt.shape)
        for key, solver in SOLVERS.items():
            (q, t, res), dt = timed(solver, repeats, h, q1, t1, seg, loc, tgt)
            record(out, key, h, q2, t2, q, t, res, dt)
    return _print(f"recovery, noise {noise_px:g} px, influence {influence or 'built-in'}", frames, out)


def run_tracking(frames: int, noise_px: float, influence: str | None, repeats: int):
    h, base = human(influence)
    seg, loc, q0, t0, seq = tracking_sequence(
        h, np.random.default_rng(11), frames, base=base, noise=noise_px * PX
    )
    state = {key: (q0, t0) for key in SOLVERS}
    out = {key: [[], [], [], []] for key in SOLVERS}
    for q_true, t_true, tgt in seq:
        for key, solver in SOLVERS.items():
            (q, t, res), dt = timed(solver, repeats, h, *state[key], seg, loc, tgt)
            state[key] = (q, t)
            record(out, key, h, q_true, t_true, q, t, res, dt)
    return _print(f"tracking, noise {noise_px:g} px, influence {influence or 'built-in'}", frames, out)


#: Accuracy floors (degrees) below which errors count as equal: the exact-recovery
#: tolerances (tests/test_solve_recovery.py), in-plane and out-of-plane.
FLOORS = (0.1, 1.0)
#: Closed-form p90 and max errors within this factor of least_squares' count as comparable.
COMPARABLE = 2.0


def _stats(e):
    return np.median(e), np.percentile(e, 90), e.max()


def _print(label, frames, out):
    print(f"\n{label}, {frames} frames")
    print(
        f"{'solver':<22}{'in-plane med/p90/max deg':>28}{'out-of-plane med/p90/max':>28}"
        f"{'rms px':>10}{'ms/frame':>10}"
    )
    stats = {}
    for key, name in (("closed", "closed form (paper)"), ("lsq", "least_squares 2-point")):
        e_in, e_out = np.concatenate(out[key][0]), np.concatenate(out[key][1])
        stats[key] = (_stats(e_in), _stats(e_out), 1e3 * np.mean(out[key][3]))
        f = lambda e: "{:7.3f} {:7.3f} {:8.3f}".format(*_stats(e))
        print(
            f"{name:<22}{f(e_in):>28}{f(e_out):>28}{np.median(out[key][2]):10.3f}"
            f"{1e3 * np.mean(out[key][3]):10.1f}"
        )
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
    print(
        f"\nsummary (comparable: closed-form p90 and max errors within {COMPARABLE:g}x of "
        f"least_squares', or under {FLOORS[0]:g} / {FLOORS[1]:g} deg)"
    )
    for label, ratio, stats in rows:
        c, ls = stats["closed"], stats["lsq"]
        ok = comparable(stats)
        print(
            f"{label}: closed {c[2]:.1f} ms, least_squares {ls[2]:.1f} ms, {ratio:.1f}x faster; "
            f"p90/max in-plane {c[0][1]:.2f}/{c[0][2]:.2f} vs {ls[0][1]:.2f}/{ls[0][2]:.2f}, "
            f"out-of-plane {c[1][1]:.2f}/{c[1][2]:.2f} vs {ls[1][1]:.2f}/{ls[1][2]:.2f} deg; "
            f"accuracy {'comparable' if ok else 'NOT comparable'}; "
            f"target (>= 10x, comparable) {'met' if ok and ratio >= 10 else 'NOT met'}"
        )


#: Influence of every segment: its own points, the paper's "any distal points" (the
#: segment and everything below it), and the built-in model's own settings (None).
INFLUENCES = ("own", "distal", None)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--track-frames", type=int, default=30)
    ap.add_argument(
        "--repeats", type=int, default=3, help="time of a solve: the best of this many runs (default 3)"
    )
    args = ap.parse_args(argv)
    rows = []
    for noise in (0.0, 1.0):
        for infl in INFLUENCES:
            rows.append(run(args.frames, noise, infl, args.repeats))
    for infl in INFLUENCES:
        rows.append(run_tracking(args.track_frames, 1.0, infl, args.repeats))
    summary(rows)


if __name__ == "__main__":
    main()
