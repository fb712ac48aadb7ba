"""A small real shot for the contours room's USD and CLI tests: the generated
ellipse sequence written as PNG frames and ingested with fauna_usd.ingest."""

from __future__ import annotations

from pathlib import Path

import contours_synth as S

from fauna_usd.images import write_image
from fauna_usd.ingest import ingest
from fauna_usd.stage.shot import Shot


def build_shot(folder: Path, n_frames: int = 12, first: int = 1) -> Path:
    """Ingest ``n_frames`` ellipse frames (numbered from ``first``); returns the shot folder."""
    folder = Path(folder)
    plates = folder.parent / f"{folder.name}_plates"
    plates.mkdir(parents=True, exist_ok=True)
    for i in range(n_frames):
        write_image(plates / f"frame.{first + i:04d}.png", S.frame(i, n_frames=n_frames))
    ingest(plates, folder, model="human")
    shot = Shot.open(folder)
    with shot.editing("setup"):
        shot.plate_prim.GetAttribute("fauna:prep:blurSigma").Set(1.5)
    shot.save("setup")
    return folder


def open_shot(folder) -> Shot:
    return Shot.open(folder)
