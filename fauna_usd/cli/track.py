"""Track a shot: every time code from the first to the last, results to solve.usda.

  fauna-usd track SHOT [--all | --frames A:B | --resume] [--snakes-only] [--one-way]
                      [--checkpoint-every N] [--occlusion egl|analytic|none]
                      [--solve-tolerance PX] [--key-prior W] [--key-prior-turn RAD] [--refine N]
                      [--key-prior-floor PX] [--from-keys]
                      [--silhouette-weight W] [--whole-frame] [--interval-sweeps N] [--interval-turn RAD]
                      [--contact-depth] [--backward-restarts clean|user] [--jobs N]

Reads the composed stage (corrections > solve > setup), writes only
solve.usda (atomically, checkpointed every N frames). After a complete track
of the shot, the next one re-tracks only from the earliest frame whose inputs
changed (user points, keys, anchors, enable flags, snake settings), with the
same result as a full track, and says where and why; a change of the track
options, the model or the plate settings re-tracks every frame, and so does
--all. --resume continues an interrupted run from its last checkpoint. --snakes-only tracks the snakes
with no model (a roto tool: no anchoring, occlusion or solve). The track
is two-way by default (--both-ways): a backward pass from every key-pose or
user-point frame, blended with the forward pass (weights falling linearly
from each such frame to the next); --one-way is the fast one-way track, the
forward pass alone (about half the time, less accurate: README, "What has been
measured"). The backward pass starts afresh from the forward result at every
frame where each snake has user points (--backward-restarts user, the
default; clean: only where the frame is also keyed), so it falls into chunks
that need nothing from each other: with --jobs 2 (the default on a machine
with two or more cores, outside a Dask worker) a second process tracks the
chunks behind the forward pass while it runs, with the same result as --jobs 1.
--interval-sweeps 1: when the track reaches a key frame, the frames since
the previous key are solved again with the key prior weighed by both keys
and the contours' drift measured at the second (default 0: each frame
solved once in each pass). --solve-tolerance: each frame's solve stops when no anchor moves by more than
this many pixels in a pass (default 0.01). Every tracked segment is also
pulled toward its key pose by a virtual contour point at its tip, weighed
against its snake's points by their expected errors (the keys'
--key-prior-turn radians between the keys, growing beyond the first and
last keys unless --fixed-key-error, raised to what the frame's points show
with --key-error-from-evidence; the points' measured misfit, at least the
frame's pooled misfit and --key-prior-floor pixels), so it follows the keys
where its snake says little; its twist follows the keys; --key-prior 0 gives the paper's solve.
Each frame's solve starts from the prediction; --from-keys starts it from
the keys' joint rotations (the root from the prediction). --refine N adds, after each frame's closed-form
passes, up to N Levenberg-Marquardt steps over all its segments at once
(default 20: better on the CMU takes and most samples, worse on clean
rounded ends; --refine 0 gives the closed-form passes alone;
benchmarks/BENCHMARKS.md). Where a frame has a matte (from ingest --mattes
or the matte verb), the refinement also fits the projected model to it: its
outline stays inside the matte and the matte's outline pulls the nearest
model outline, also on segments no snake pulls (held by the key prior);
--silhouette-weight W weighs each matte outline sample as W contour points
(default 1; 0: mattes stay out of the solve). The plate is prepared only in windows padded
around the snakes (fauna_usd/window.py); --whole-frame prepares all of it.
--contact-depth: after the track, the root's depth (world Z, which the plate
does not show) from the foot contacts: leaf tips still and low on the plate
keep their world depth through a contact (fauna_usd/contact_depth.py; off by
default: it measured too little gain, benchmarks/BENCHMARKS.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import InputError
from ..track import TrackOptions, track
from ._common import (
    MAX_FRAME,
    Progress,
    add_shot,
    bounded_float,
    bounded_int,
    frame_range,
    parser,
    positive_float,
    positive_int,
)

if TYPE_CHECKING:
    from ..stage.shot import Shot


def parse_frames(text, shot: Shot) -> range | None:
    """``"A:B"`` or ``(A, B)`` (inclusive) into a range checked against the shot."""
    if not text:
        return None
    if isinstance(text, str):
        import argparse

        try:
            text = frame_range(text)
        except argparse.ArgumentTypeError as exc:
            raise InputError(f"--frames {exc}") from None
    a, b = text
    shot.check_frame(a)
    shot.check_frame(b)
    return range(a, b + 1)


def print_summary(summary, *, solved: bool) -> None:
    plan = summary.plan
    if plan is not None and plan.start is None:
        print(f"nothing to re-track: {plan.reason} (--all re-tracks every frame)")
        return
    if plan is not None:
        print(
            f"re-tracking all frames ({plan.reason})"
            if plan.full
            else f"re-tracking from frame {plan.start} ({plan.reason})"
        )
    if summary.resumed_from is not None and not summary.frames and not summary.backward_frames:
        print("nothing to resume: the last track finished")
        return
    if summary.resumed_from is not None:
        print(f"resumed at frame {summary.resumed_from}")
    n = len(summary.frames)
    two_way = (
        f", two-way ({summary.backward_frames} frames tracked backward)" if summary.backward_frames else ""
    )
    print(
        f"tracked {n} frames in {summary.wall:.1f} s ({summary.fps:.1f} fps), "
        f"occlusion: {summary.occlusion_method}{two_way}"
    )
    if solved and summary.mean_residual:
        print(
            f"mean residual {summary.overall_residual():.3f} px; worst frames: "
            + ", ".join(f"{f} ({r:.2f} px)" for f, r in summary.worst())
        )
    if summary.timings:
        total = sum(summary.timings.values()) or 1.0
        print(
            "time per stage: "
            + ", ".join(
                f"{k} {1000 * v / max(n, 1):.1f} ms ({100 * v / total:.0f}%)"
                for k, v in summary.timings.items()
            )
        )


def main(argv=None) -> int:
    from ..stage.lock import shot_lock
    from ..stage.shot import Shot
    from ..stage.validate import require_ready_for_track

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument(
        "--frames", type=frame_range, metavar="A:B", help="frame range, inclusive (default: the shot)"
    )
    p.add_argument(
        "--all",
        action="store_true",
        help="re-track every frame, even those whose inputs did not change; an unreadable "
        "solve.usda is kept aside and regenerated",
    )
    p.add_argument("--resume", action="store_true", help="continue an interrupted track")
    p.add_argument("--snakes-only", action="store_true", help="track the snakes only, no model")
    p.add_argument(
        "--checkpoint-every",
        type=positive_int(max=MAX_FRAME),
        default=10,
        metavar="N",
        help="checkpoint every N frames (default 10): the frames since the last checkpoint go to a journal "
        "beside solve.usda; with the interval solve, at the first key frame after that",
    )
    p.add_argument(
        "--occlusion",
        choices=("egl", "analytic", "none"),
        default="egl",
        help="visibility of anchors: pyrender render (default), analytic, or off",
    )
    p.add_argument(
        "--velocity",
        type=bounded_float(min=0.0, max=10.0),
        default=0.0,
        help="factor on the extrapolated velocity of the solve's correction in the "
        "pose prediction (default 0: keys plus the last correction)",
    )
    p.add_argument(
        "--across-edges",
        action="store_true",
        help="points pull their anchors mostly across their snake (point-to-edge fit); "
        "best when snakes wrap the free ends of segments",
    )
    p.add_argument(
        "--adjacent-occlusion",
        action="store_true",
        help="a segment's parent and children may hide its anchors too (the plain "
        "rule; by default their overlap at the joint does not)",
    )
    ways = p.add_mutually_exclusive_group()
    ways.add_argument(
        "--both-ways",
        dest="both_ways",
        action="store_true",
        default=TrackOptions.both_ways,
        help="two-way track (the default): a backward pass from each key or user-point frame, "
        "blended with the forward one so neither drifts far (twice the time of one pass)",
    )
    ways.add_argument(
        "--one-way",
        dest="both_ways",
        action="store_false",
        help="the fast one-way track: the forward pass alone (about half the time, less "
        "accurate; for quick looks while correcting a shot)",
    )
    p.add_argument(
        "--backward-restarts",
        choices=("clean", "user"),
        default=TrackOptions.backward_restarts,
        help="where the two-way track's backward pass starts afresh from the forward result: "
        "at clean frames only (keyed, every snake's user points) or also at every frame where "
        f"every snake has user points (default {TrackOptions.backward_restarts})",
    )
    p.add_argument(
        "--jobs",
        type=bounded_int(min=0, max=2),
        default=TrackOptions.jobs,
        metavar="N",
        help="processes of a two-way track: 2 tracks the backward pass's chunks on a second "
        "process while the forward pass runs, 1 all in this one; the same result either way "
        "(default 0: $FAUNA_USD_TRACK_JOBS, else 2 on a machine with 2 or more cores)",
    )
    p.add_argument(
        "--solve-tolerance",
        type=positive_float(max=1000.0),
        default=0.01,
        metavar="PX",
        help="each frame's solve stops when no anchor moves by more than this, pixels (default 0.01)",
    )
    p.add_argument(
        "--key-prior",
        type=bounded_float(min=0.0, max=1000.0),
        default=1.0,
        metavar="W",
        help="pull of each tracked segment toward its key pose: a factor on the "
        "weights --key-prior-turn gives (default 1), or with --fixed-key-prior "
        "the weight of a contour point at its tip; 0: no prior (the paper's solve)",
    )
    p.add_argument(
        "--key-prior-translation",
        type=bounded_float(min=0.0, max=1000.0),
        default=1.0,
        metavar="W",
        help="pull of the root toward its key position, in translate points (default 1; 0: none)",
    )
    p.add_argument(
        "--key-prior-turn",
        type=positive_float(max=3.2),
        default=0.25,
        metavar="RAD",
        help="expected error of the key poses between the keys, radians (default 0.25; more "
        "beyond them unless --fixed-key-error): the keys and "
        "each segment's points are weighed by their expected errors, the points' "
        "measured as their misfit without the prior",
    )
    p.add_argument(
        "--fixed-key-error",
        action="store_true",
        help="the keys' expected error is --key-prior-turn in every frame (default: it grows "
        "beyond the first and last keys, where they hold a pose, as a random walk: variance "
        "4a times its square, a seconds away, from a quarter of a second on)",
    )
    p.add_argument(
        "--key-error-from-evidence",
        action="store_true",
        help="the keys' expected error is also at least what the frame's points as a whole "
        "show of it (a solve without the keys against them; not the default: better on the "
        "benchmark's samples, worse on motions keyed every second)",
    )
    p.add_argument(
        "--key-prior-floor",
        type=bounded_float(min=0.0, max=1000.0),
        default=TrackOptions.key_prior_floor,
        metavar="PX",
        help="the smallest misfit a segment's points are weighed by against the keys, pixels "
        f"(default {TrackOptions.key_prior_floor:g}: the frame's pooled misfit, all its points "
        "together, is the floor)",
    )
    p.add_argument(
        "--from-keys",
        action="store_true",
        help="start each frame's solve from the keys' joint rotations instead of the "
        "prediction's (the root always from the prediction)",
    )
    p.add_argument(
        "--interval-sweeps",
        type=bounded_int(min=0, max=100),
        default=TrackOptions.interval_sweeps,
        metavar="N",
        help="the solve over each interval between key frames: its frames are solved again "
        "with the key prior weighed by both keys and the contours' drift measured at the "
        f"second (default {TrackOptions.interval_sweeps}: each frame solved once a pass)",
    )
    p.add_argument(
        "--interval-turn",
        type=positive_float(max=3.2),
        default=None,
        metavar="RAD",
        help="with --interval-sweeps: expected change of the correction of the keys from one "
        "frame to the next, radians; the neighbours' poses become a prior (default: none)",
    )
    p.add_argument(
        "--fixed-key-prior",
        action="store_true",
        help="--key-prior is a fixed weight (contour points at each segment's tip) "
        "instead of a factor on the expected-error weights",
    )
    p.add_argument(
        "--refine",
        type=bounded_int(min=0, max=1000),
        default=TrackOptions.solve_refine,
        metavar="N",
        help="after each frame's closed-form passes, at most N Levenberg-Marquardt steps "
        f"over all segments at once on the same objective (default {TrackOptions.solve_refine}; "
        "0: the closed-form passes alone)",
    )
    p.add_argument(
        "--silhouette-weight",
        type=bounded_float(min=0.0, max=1000.0),
        default=TrackOptions.silhouette_weight,
        metavar="W",
        help="where a frame has a matte, the refinement fits the projected model to it (fill "
        "it, stay inside it); each matte outline sample counts W contour points "
        f"(default {TrackOptions.silhouette_weight}; 0: mattes do not enter the solve)",
    )
    p.add_argument(
        "--contact-depth",
        action="store_true",
        help="after the track, set the root's depth from the foot contacts (leaf tips still "
        "and low on the plate keep their world depth; zero change on key frames)",
    )
    p.add_argument(
        "--whole-frame",
        action="store_true",
        help="prepare the plate and its flow frames over the whole plate, not only in "
        "windows padded around the snakes (slower; for comparison)",
    )
    a = p.parse_args(argv)
    shot = Shot.open(a.shot, quarantine_corrupt_solve=a.all)
    if shot.quarantined_solve is not None:
        print(f"solve.usda could not be read: kept aside as {shot.quarantined_solve}; tracking every frame")
    if a.resume and a.frames:
        raise InputError("--resume continues the interrupted range; do not pass --frames with it")
    opts = TrackOptions(
        frames=parse_frames(a.frames, shot),
        snakes_only=a.snakes_only,
        resume=a.resume,
        checkpoint_every=a.checkpoint_every,
        occlusion=a.occlusion,
        velocity=a.velocity,
        across_edges=a.across_edges,
        adjacent_occlusion=a.adjacent_occlusion,
        both_ways=a.both_ways,
        backward_restarts=a.backward_restarts,
        jobs=a.jobs,
        solve_tolerance=a.solve_tolerance,
        key_prior=a.key_prior,
        key_prior_translation=a.key_prior_translation,
        key_prior_turn=None if a.fixed_key_prior else a.key_prior_turn,
        key_prior_floor=a.key_prior_floor,
        key_prior_evidence=a.key_error_from_evidence,
        key_prior_beyond=not a.fixed_key_error,
        solve_from_keys=a.from_keys,
        interval_sweeps=a.interval_sweeps,
        interval_turn=a.interval_turn,
        solve_refine=a.refine,
        silhouette_weight=a.silhouette_weight,
        incremental=not a.all,
        window=not a.whole_frame,
        contact_depth=a.contact_depth,
    )
    with shot_lock(shot, "track"):
        require_ready_for_track(shot.stage, a.shot)  # validate is the gate
        summary = track(shot, opts, progress=Progress("track"))
    print_summary(summary, solved=not a.snakes_only)
    if summary.frames or summary.backward_frames:
        print(f"wrote {shot.layer('solve').realPath}")
    return 0
