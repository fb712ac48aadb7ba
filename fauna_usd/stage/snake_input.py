"""What the tracker reads of a FaunaSnake: :class:`SnakeInput`, enable samples."""

from __future__ import annotations

from dataclasses import dataclass, field

from pxr import Sdf, Usd

from ..contours.params import SnakeParams
from ..errors import StageError
from .snake_base import _get, point_count, snake_prims
from .snake_params import snake_params
from .snake_points import user_points
from .sparse import held_value, sparse_samples


def reference_frames(prim: Usd.Prim) -> list[int]:
    """``fauna:referenceFrames`` as sorted ints (may be empty)."""
    v = prim.GetAttribute("fauna:referenceFrames").Get()
    return sorted(int(f) for f in (v or []))


def enabled_samples(prim: Usd.Prim) -> dict:
    """Sparse ``fauna:enabled`` samples merged across layers (held)."""
    return sparse_samples(prim.GetAttribute("fauna:enabled"))


def enabled_default(prim: Usd.Prim) -> bool:
    """``fauna:enabled`` outside its time samples: its default value (true)."""
    v = prim.GetAttribute("fauna:enabled").Get(Usd.TimeCode.Default())
    return True if v is None else bool(v)


def is_enabled(samples: dict, frame: int, default: bool) -> bool:
    """Whether a snake acts at ``frame`` given its merged enable samples."""
    return bool(held_value(samples, frame, default))


@dataclass
class SnakeInput:
    """Everything the tracker reads of one FaunaSnake, read once per track.

    Attributes
    ----------
    name : str
    path : Sdf.Path
    params : SnakeParams
    user : dict int -> ndarray (K, 2)
        User points per frame, pixels, merged across layers.
    count : int
        Points per frame (K >= 2).
    reference_frames : list of int
        ``fauna:referenceFrames`` entries that have user points, sorted;
        never empty (the first user frame when none is usable).
    translate, in_plane, out_of_plane : bool
        What the snake's points may do to the model (section 3.5).
    segment : str
        ``fauna:segment`` ("" nearest, "world", or a segment name).
    """

    name: str
    path: Sdf.Path
    params: SnakeParams
    user: dict
    count: int
    reference_frames: list
    translate: bool = True
    in_plane: bool = True
    out_of_plane: bool = False
    segment: str = ""
    enabled_samples: dict = field(default_factory=dict)
    enabled_default: bool = True

    def enabled_at(self, frame: int) -> bool:
        """``fauna:enabled`` at ``frame`` (sparse, held, merged across layers)."""
        return is_enabled(self.enabled_samples, frame, self.enabled_default)

    def reference_frame(self, frame: int, *, later: bool = False) -> int:
        """The reference frame for ``frame``: the latest at or before it, else the first.

        Always a frame with user points (entries of fauna:referenceFrames
        without user points are ignored), so the shape is the user's. With
        ``later`` (a backward pass), the earliest at or after it, else the last.
        """
        if later:
            after = [r for r in self.reference_frames if r >= frame]
            return after[0] if after else self.reference_frames[-1]
        before = [r for r in self.reference_frames if r <= frame]
        return before[-1] if before else self.reference_frames[0]


def read_snake(prim: Usd.Prim) -> SnakeInput:
    """Read one FaunaSnake prim for the tracker.

    Raises
    ------
    fauna_usd.errors.StageError
        No user points at all, or user frames whose point counts differ from
        each other or from curveVertexCounts.
    """
    user = user_points(prim)
    if not user:
        raise StageError(
            f"{prim.GetPath()}.fauna:userPoints: the snake has no user points; "
            "add them with fauna-usd snake add"
        )
    counts = {len(p) for p in user.values()}
    k = point_count(prim)
    if len(counts) != 1 or (k is not None and counts != {k}) or min(counts) < 2:
        raise StageError(
            f"{prim.GetPath()}.fauna:userPoints: point counts {sorted(counts)} per "
            f"frame, expected one count >= 2 (curveVertexCounts {k})"
        )
    refs = [r for r in reference_frames(prim) if r in user] or [min(user)]
    return SnakeInput(
        name=prim.GetName(),
        path=prim.GetPath(),
        params=snake_params(prim),
        user=user,
        count=counts.pop(),
        reference_frames=refs,
        translate=bool(_get(prim, "fauna:translate")),
        in_plane=bool(_get(prim, "fauna:inPlane")),
        out_of_plane=bool(_get(prim, "fauna:outOfPlane")),
        segment=str(_get(prim, "fauna:segment") or ""),
        enabled_samples=enabled_samples(prim),
        enabled_default=enabled_default(prim),
    )


def read_snake_inputs(stage: Usd.Stage) -> list[SnakeInput]:
    """:func:`read_snake` of every FaunaSnake under /Shot/Snakes, by name."""
    return [read_snake(p) for p in snake_prims(stage)]
