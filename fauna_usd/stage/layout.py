"""The layout of a shot: its layer names and the paths of the prims every verb reads.

See :mod:`fauna_usd.stage.shot` for the layer stack on disk.
"""

from __future__ import annotations

from pxr import Sdf

LAYER_NAMES = ("corrections", "solve", "setup")
SHOT_PRIM = "/Shot"
PLATE_PRIM = "/Shot/Plate"
CAMERA_PRIM = "/Shot/Camera"
CREATURE_PRIM = "/Shot/Creature"
SNAKES_PRIM = "/Shot/Snakes"
ANCHORS_PRIM = "/Shot/Anchors"
LAYER_DOCS = {
    "solve": "Written only by fauna-usd track: solved poses, tracked points, "
    "visibility and residuals. Regenerated on every run.",
    "corrections": "The user's corrections (sparse inputs: key poses, user-placed "
    "snake points, anchors, enable flags). fauna-usd track reads it "
    "and never writes it.",
}


def anchors_path(snake_name: str) -> Sdf.Path:
    """Path of the FaunaAnchors prim of snake ``snake_name``."""
    return Sdf.Path(ANCHORS_PRIM).AppendChild(snake_name)
