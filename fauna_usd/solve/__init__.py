"""Automatic repositioning of the model from anchored contour points (paper 3.5, 3.6).

Pure numpy. In a frame, each contour point ``P`` (world units on the plate,
world X right, Y up, Z the plate normal toward the viewer) pulls on its
anchor ``A`` (a fixed position in its segment's frame, see
:mod:`fauna_usd.anchoring`). Points anchored to the world segment
(:data:`fauna_usd.anchoring.WORLD`) first give the world's motion (3.6), a
2D rigid motion of the plate that is removed from the other points, so the
model's pose is in the world frame and the world motion is the camera's
curve. The model is then moved by the paper's closed-form updates, root
outward, in passes until no anchor moves by more than a tolerance: the
root's translation parallel to the image plane (3.5.1), then per segment an
image-plane rotation about world Z (3.5.2) and an out-of-plane rotation
about (world Z) x (its projected axis) (3.5.3). Beyond the paper: joint
limits clamp each update, robust (Tukey or Huber) weights re-estimated
every pass stop a single wild point from dragging a segment, and the
passes are accelerated. Departures from the paper's text, and why:
``docs/design_notes/solve.md``.

Modules, in the order a pass uses them:

- ``_options``: :class:`SolveOptions`, :class:`SolveResult`, :class:`KeyPrior`.
- ``_frame``: :func:`solve_frame`, input checks, world then model.
- ``_world``: :func:`fit_world_motion` and its robust loop (3.6).
- ``_robust``: :func:`robust_weights` and its per-solve tables.
- ``_passes``: plain, Anderson-accelerated and Newton-stepped passes.
- ``_newton``: the Newton step on the passes' fixed-point equations.
- ``_model``: the model's state, influence sets, levels, one pass (3.5).
- ``_updates``: the closed-form updates (3.5.1-3.5.3) and the twist reset.
- ``_refine``: optional Levenberg-Marquardt refinement after the passes.
- ``_silhouette``: :class:`Silhouette`, the refinement's matte term (fill the
  matte, stay inside it).
- ``_matrices``: batched rotation matrices and rotation vectors.
- ``across_edges``: the tracker's fit of anchors to their snakes across the edge
  (point-to-line targets, re-projected), on :func:`solve_frame`.
"""

from ._frame import solve_frame
from ._options import ACCELERATIONS, ROBUST_MODES, KeyPrior, SolveOptions, SolveResult
from ._robust import robust_weights
from ._silhouette import Silhouette
from ._world import fit_world_motion
from .across_edges import AcrossEdgeOptions, key_turn_from_evidence, solve_snakes

__all__ = [
    "ACCELERATIONS",
    "ROBUST_MODES",
    "AcrossEdgeOptions",
    "KeyPrior",
    "SolveOptions",
    "Silhouette",
    "SolveResult",
    "fit_world_motion",
    "key_turn_from_evidence",
    "robust_weights",
    "solve_frame",
    "solve_snakes",
]
