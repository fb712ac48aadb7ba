"""A small shot on disk for the contours room's USD and CLI tests.

Builds the layout of DESIGN.md (shot.usda with subLayers corrections, solve,
setup; /Shot/Plate a FaunaImagePlane; plates/ PNG frames) from the generated
ellipse sequence, and opens it with fauna_usd.stage.shot.Shot when main has
it, else with the stand-in below, which implements only the part of the
Shot API described in the brief that the contours room uses."""
from __future__ import annotations

import contextlib
from pathlib import Path

import cv2
import numpy as np

import fauna_usd  # noqa: F401  registers the schema
from pxr import Gf, Sdf, Usd, UsdGeom

from fauna_usd.projection import ImagePlane

import contours_synth as S


def build_shot(folder: Path, n_frames: int = 12, first: int = 1, units_per_pixel=0.01) -> Path:
    folder = Path(folder)
    (folder / "plates").mkdir(parents=True, exist_ok=True)
    for i in range(n_frames):
        rgb = S.frame(i, n_frames=n_frames)
        bgr = cv2.cvtColor(np.round(rgb * 255).astype(np.uint8), cv2.COLOR_RGB2BGR)
        cv2.imwrite(str(folder / "plates" / f"frame.{first + i:04d}.png"), bgr)
    for name in ("corrections", "solve"):
        Sdf.Layer.CreateNew(str(folder / f"{name}.usda")).Save()
    setup = Usd.Stage.CreateNew(str(folder / "setup.usda"))
    shot = UsdGeom.Xform.Define(setup, "/Shot")
    plate = setup.DefinePrim("/Shot/Plate", "FaunaImagePlane")
    plate.GetAttribute("fauna:resolution").Set(Gf.Vec2i(S.W, S.H))
    plate.GetAttribute("fauna:unitsPerPixel").Set(units_per_pixel)
    plate.GetAttribute("fauna:prep:blurSigma").Set(1.5)
    fa = plate.GetAttribute("fauna:frame")
    for i in range(n_frames):
        fa.Set(Sdf.AssetPath(f"plates/frame.{first + i:04d}.png"), first + i)
    setup.SetDefaultPrim(shot.GetPrim())
    setup.GetRootLayer().Save()
    root = Usd.Stage.CreateNew(str(folder / "shot.usda"))
    root.GetRootLayer().subLayerPaths = ["corrections.usda", "solve.usda", "setup.usda"]
    root.SetStartTimeCode(first)
    root.SetEndTimeCode(first + n_frames - 1)
    root.SetTimeCodesPerSecond(24)
    root.SetFramesPerSecond(24)
    UsdGeom.SetStageUpAxis(root, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(root, 1.0)
    root.SetDefaultPrim(root.GetPrimAtPath("/Shot"))
    root.GetRootLayer().Save()
    return folder


class StandInShot:
    """The subset of the brief's Shot API that the contours room uses."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.stage = Usd.Stage.Open(str(self.folder / "shot.usda"))
        self._layers = {n: Sdf.Layer.FindOrOpen(str(self.folder / f"{n}.usda"))
                        for n in ("setup", "solve", "corrections")}

    @classmethod
    def open(cls, path):
        path = Path(path)
        return cls(path.parent if path.suffix == ".usda" else path)

    def layer(self, name):
        return self._layers[name]

    @contextlib.contextmanager
    def editing(self, name):
        old = self.stage.GetEditTarget()
        self.stage.SetEditTarget(Usd.EditTarget(self._layers[name]))
        try:
            yield
        finally:
            self.stage.SetEditTarget(old)

    def save(self, name):
        self._layers[name].Save()

    @property
    def plate_prim(self):
        return self.stage.GetPrimAtPath("/Shot/Plate")

    @property
    def plane(self):
        w, h = self.plate_prim.GetAttribute("fauna:resolution").Get()
        return ImagePlane(int(w), int(h), self.plate_prim.GetAttribute("fauna:unitsPerPixel").Get())

    @property
    def frames(self):
        return range(int(self.stage.GetStartTimeCode()), int(self.stage.GetEndTimeCode()) + 1)

    def frame_path(self, f):
        return self.folder / self.plate_prim.GetAttribute("fauna:frame").Get(f).path

    def read_frame(self, f):
        bgr = cv2.imread(str(self.frame_path(f)), cv2.IMREAD_COLOR)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0

    def snake_prims(self):
        p = self.stage.GetPrimAtPath("/Shot/Snakes")
        return list(p.GetChildren()) if p else []


def open_shot(folder):
    try:
        from fauna_usd.stage.shot import Shot
    except ImportError:
        return StandInShot.open(folder)
    return Shot.open(folder)
