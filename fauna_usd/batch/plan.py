"""What a batch does to each shot: its steps, its options, where a long shot may be split.

Pure Python and numpy (no USD, no Dask): the steps of ``fauna-usd batch``
(:data:`STEPS`) and their options (:class:`BatchOptions`); the frames at
which a shot can be split into intervals tracked apart with exactly the
result of one whole track (:func:`clean_split_frames`), and the intervals
chosen among them (:func:`choose_intervals`); the result of one shot
(:class:`ShotResult`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import FaunaError, InputError
from ..two_way import clean_split_frames

__all__ = [
    "STEPS",
    "BatchOptions",
    "ClusterError",
    "ShotResult",
    "choose_intervals",
    "clean_split_frames",
    "one_line",
    "parse_steps",
]

#: The steps a batch can run on a shot, in the order they run.
STEPS = ("track", "filter", "export", "preview")

#: ``--filter`` kinds and the fauna-usd filter option each stands for.
FILTERS = {"mean": "--mean", "gaussian": "--gaussian", "savgol": "--savgol"}


class ClusterError(FaunaError):
    """The Dask cluster cannot run the batch (dask missing, a worker lacks the package or a shot)."""


def parse_steps(text: str) -> tuple:
    """``"track,filter"`` -> ``("track", "filter")``, in :data:`STEPS` order.

    Raises
    ------
    InputError
        When a name is not a step (the message lists the valid ones) or none is given.
    """
    names = [s.strip() for s in str(text).split(",") if s.strip()]
    bad = [s for s in names if s not in STEPS]
    if bad or not names:
        raise InputError(f"--steps {text!r}: expected a comma-separated list of {', '.join(STEPS)}")
    return tuple(s for s in STEPS if s in names)


def parse_filter(text: str) -> list:
    """``"mean:3"`` -> ``["--mean", "3"]``: the arguments of ``fauna-usd filter``.

    Raises
    ------
    InputError
        When the kind is not one of :data:`FILTERS` or the value is missing.
    """
    kind, _, value = str(text).partition(":")
    if kind not in FILTERS or not value:
        raise InputError(
            f"--filter {text!r}: expected KIND:VALUE with KIND one of "
            f"{', '.join(FILTERS)} (mean:3, gaussian:1.5, savgol:5,2)"
        )
    return [FILTERS[kind], value]


@dataclass(frozen=True)
class BatchOptions:
    """What a batch does to every shot.

    Attributes
    ----------
    steps : tuple of str
        Steps to run, a subset of :data:`STEPS` in that order.
    occlusion : {"egl", "analytic", "none"}
        The track's visibility method (``fauna-usd track --occlusion``).
    checkpoint_every : int
        The track saves solve.usda every this many frames.
    filter : str
        The filter step's ``KIND:VALUE`` (:func:`parse_filter`).
    one_way : bool
        Track one way (``fauna-usd track --one-way``, the fast forward pass
        alone) instead of the default two-way track.
    split : bool
        Split a shot at its clean split frames (:func:`clean_split_frames`)
        into intervals tracked in parallel, then joined into solve.usda (the
        values of one whole track, one-way or two-way).
    parts : int
        Largest number of intervals a split shot is cut into; 0 (default):
        the cluster's worker threads (at least 2).
    topic : str
        Name of the Dask event topic the workers report progress on.
    """

    steps: tuple = ("track",)
    occlusion: str = "egl"
    checkpoint_every: int = 10
    filter: str = "mean:3"
    one_way: bool = False
    split: bool = False
    parts: int = 0
    topic: str = "fauna-batch"

    def __post_init__(self):
        parse_steps(",".join(self.steps))
        parse_filter(self.filter)
        if self.occlusion not in ("egl", "analytic", "none"):
            raise InputError(f"occlusion {self.occlusion!r}: expected egl, analytic or none")
        if self.checkpoint_every < 1:
            raise InputError(f"--checkpoint-every must be at least 1, got {self.checkpoint_every}")

    def record(self) -> dict:
        """The options that shape a shot's results (what a rerun compares; not split or topic:
        a split track equals a whole one)."""
        out = {"steps": list(self.steps)}
        if "track" in self.steps:
            out["occlusion"] = self.occlusion
            out["bothWays"] = not self.one_way
        if "filter" in self.steps:
            out["filter"] = self.filter
        if "export" in self.steps:
            out["exportFiltered"] = "filter" in self.steps
        return out

    def replace(self, **kw) -> BatchOptions:
        return dataclasses.replace(self, **kw)


@dataclass
class ShotResult:
    """What a batch did to one shot (plain values: it travels from a worker to the client).

    Attributes
    ----------
    shot : str
        The shot folder (absolute).
    status : {"ok", "skipped", "failed", "interrupted"}
    message : str
        One line: the steps done, why it was skipped, or the error.
    frames : int
        Frames tracked (0 when the track had nothing to do or did not run).
    seconds : float
        Wall time of the track, seconds (for frames per second).
    intervals : int
        Intervals the track was split into (1: not split).
    tasks : list of fauna_usd.batch.timings.TaskTime
        The shot's tasks as its workers ran them (the intervals', the backward
        chunks its track gave to other workers, then the finishing one's; the
        client adds the prepare task's).
    """

    shot: str
    status: str
    message: str = ""
    frames: int = 0
    seconds: float = 0.0
    intervals: int = 1
    tasks: list = dataclasses.field(default_factory=list)

    @property
    def fps(self) -> float | None:
        return self.frames / self.seconds if self.frames and self.seconds > 0 else None


def one_line(exc: BaseException) -> str:
    """An exception as one line: fauna_usd's own errors by their message, others with their type."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, FaunaError) and text:
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def choose_intervals(frames: range, cuts, parts: int, *, min_length: int = 2) -> list:
    """Cut ``frames`` at up to ``parts - 1`` of the frames ``cuts``, into intervals of even length.

    Each cut is the allowed frame nearest to an even division of the shot
    (``frames.start + k * len(frames) / parts``), no interval shorter than
    ``min_length``.

    Parameters
    ----------
    frames : range
    cuts : array_like of int
        Allowed first frames of an interval (:func:`clean_split_frames`).
    parts : int
        Largest number of intervals.
    min_length : int, keyword-only

    Returns
    -------
    list of range
        Consecutive intervals covering ``frames``; one when no cut fits.
    """
    cuts = sorted({int(c) for c in cuts if frames.start < int(c) < frames.stop})
    chosen: list = []
    n = len(frames)
    for k in range(1, max(int(parts), 1)):
        ideal = frames.start + k * n / parts
        free = [
            c
            for c in cuts
            if c not in chosen and all(abs(c - o) >= min_length for o in [frames.start, frames.stop, *chosen])
        ]
        if free:
            chosen.append(min(free, key=lambda c: (abs(c - ideal), c)))
    edges = [frames.start, *sorted(chosen), frames.stop]
    return [range(a, b) for a, b in zip(edges[:-1], edges[1:])]
