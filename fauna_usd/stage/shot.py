"""A shot on disk: the layer stack of DESIGN.md and the prims every verb reads.

::

    SHOT/
      shot.usda          root layer: stage metadata, subLayers below (strongest first)
      corrections.usda   the user's corrections; fauna_usd's tracker never writes it
      solve.usda         written only by the tracker
      setup.usda         ingest and user setup: plate, camera, creature, snakes, keys
      model.usda         the creature asset, referenced by /Shot/Creature
      plates/            the frames

Prims: ``/Shot`` (defaultPrim), ``/Shot/Camera`` (orthographic, looking down
-Z at the plate), ``/Shot/Plate`` (FaunaImagePlane), ``/Shot/Creature``
(FaunaModel), ``/Shot/Snakes/<name>`` (FaunaSnake) and
``/Shot/Anchors/<name>`` (FaunaAnchors of that snake; Gprims may not nest).
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

from ..errors import InputError, StageError
from ..projection import ImagePlane
from .model_io import find_model_prim, read_model
from .usd_errors import usd_errors

LAYER_NAMES = ("corrections", "solve", "setup")
SHOT_PRIM = "/Shot"
PLATE_PRIM = "/Shot/Plate"
CAMERA_PRIM = "/Shot/Camera"
CREATURE_PRIM = "/Shot/Creature"
SNAKES_PRIM = "/Shot/Snakes"
ANCHORS_PRIM = "/Shot/Anchors"


def anchors_path(snake_name: str) -> Sdf.Path:
    """Path of the FaunaAnchors prim of snake ``snake_name``."""
    return Sdf.Path(ANCHORS_PRIM).AppendChild(snake_name)


def save_layer_atomically(layer: Sdf.Layer, path: str | Path | None = None) -> None:
    """Save ``layer`` to ``path`` (default: its own file) via a temporary file and a rename.

    A reader or a killed process never sees a half-written layer.
    """
    path = Path(path or layer.realPath)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}.usda")
    try:
        with usd_errors(f"{path}: could not write the layer"):
            ok = layer.Export(str(tmp))
        if not ok:
            raise StageError(f"{path}: could not write the layer")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@usd_errors("cannot write the shot")
def create_shot(shot_dir: Path, frame_files: list, *, width: int, height: int, fps: float,
                model_asset: Path, units_per_pixel: float, first_frame: int = 1,
                meters_per_unit: float = 1.0) -> None:
    """Write the layer stack of a new shot into ``shot_dir`` (which must exist).

    Parameters
    ----------
    shot_dir : Path
        Folder that receives the layers; ``plates/`` is expected inside it.
    frame_files : list of str
        Frame file names relative to ``shot_dir`` (``plates/f.0001.png`` ...),
        one per time code from ``first_frame`` on.
    width, height : int
        Frame size, pixels.
    fps : float
        Frame rate, frames per second.
    model_asset : Path
        Model asset layer to copy in as ``model.usda`` and reference.
    units_per_pixel : float
        World units covered by one plate pixel.
    """
    shot_dir = Path(shot_dir)
    start, end = first_frame, first_frame + len(frame_files) - 1
    # The creature asset travels with the shot so the shot is self-contained.
    asset = Sdf.Layer.FindOrOpen(str(model_asset))
    if asset is None:
        raise InputError(f"{model_asset}: cannot open the model asset")
    asset.Export(str(shot_dir / "model.usda"))
    asset_prim = asset.defaultPrim
    if not asset_prim:
        raise InputError(f"{model_asset}: the model asset has no defaultPrim")

    for name in ("solve", "corrections"):
        layer = Sdf.Layer.CreateNew(str(shot_dir / f"{name}.usda"))
        layer.documentation = {
            "solve": "Written only by fauna-usd track: solved poses, tracked points, "
                     "visibility and residuals. Regenerated on every run.",
            "corrections": "The user's corrections (sparse inputs: key poses, user-placed "
                           "snake points, anchors, enable flags). fauna-usd track reads it "
                           "and never writes it.",
        }[name]
        # Without its own rate a sublayer's time codes are rescaled by USD
        # (stage rate / 24), so frame 2 authored there would land on another frame.
        layer.timeCodesPerSecond = fps
        layer.framesPerSecond = fps
        layer.Save()

    setup = Usd.Stage.CreateNew(str(shot_dir / "setup.usda"))
    _author_metadata(setup, start, end, fps, meters_per_unit)
    shot = UsdGeom.Xform.Define(setup, SHOT_PRIM)
    setup.SetDefaultPrim(shot.GetPrim())
    plane = ImagePlane(width, height, units_per_pixel)
    _author_plate(setup, plane, frame_files, start, fps)
    _author_camera(setup, plane)
    creature = setup.DefinePrim(CREATURE_PRIM, "FaunaModel")
    creature.GetReferences().AddReference("./model.usda", Sdf.Path(f"/{asset_prim}"))
    UsdGeom.Scope.Define(setup, SNAKES_PRIM)
    setup.GetRootLayer().documentation = "Ingest and user setup of a fauna_usd shot."
    setup.GetRootLayer().Save()

    root = Sdf.Layer.CreateNew(str(shot_dir / "shot.usda"))
    for name in LAYER_NAMES:
        root.subLayerPaths.append(f"./{name}.usda")
    root.documentation = ("fauna_usd shot. Sublayers, strongest first: corrections (user), "
                          "solve (tracker), setup (ingest and setup).")
    root.Save()
    stage = Usd.Stage.Open(root)
    _author_metadata(stage, start, end, fps, meters_per_unit)
    stage.SetDefaultPrim(stage.GetPrimAtPath(SHOT_PRIM))
    root.Save()


def _author_metadata(stage: Usd.Stage, start: int, end: int, fps: float, mpu: float) -> None:
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(end)


def _author_plate(stage: Usd.Stage, plane: ImagePlane, frame_files: list, start: int,
                  fps: float) -> None:
    prim = stage.DefinePrim(PLATE_PRIM, "FaunaImagePlane")
    w, h = plane.world_size
    depth = -max(w, h)
    prim.GetAttribute("fauna:resolution").Set(Gf.Vec2i(plane.width, plane.height))
    prim.GetAttribute("fauna:unitsPerPixel").Set(float(plane.units_per_pixel))
    prim.GetAttribute("fauna:framesPerSecond").Set(float(fps))
    prim.GetAttribute("fauna:depth").Set(float(depth))
    mesh = UsdGeom.Mesh(prim)
    pts = [(-w / 2, -h / 2, depth), (w / 2, -h / 2, depth), (w / 2, h / 2, depth), (-w / 2, h / 2, depth)]
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in pts]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-w / 2, -h / 2, depth), Gf.Vec3f(w / 2, h / 2, depth)]))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    st = UsdGeom.PrimvarsAPI(prim).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                  UsdGeom.Tokens.vertex)
    st.Set(Vt.Vec2fArray([Gf.Vec2f(0, 0), Gf.Vec2f(1, 0), Gf.Vec2f(1, 1), Gf.Vec2f(0, 1)]))
    frame_attr = prim.CreateAttribute("fauna:frame", Sdf.ValueTypeNames.Asset)
    mat = UsdShade.Material.Define(stage, PLATE_PRIM + "/PlateMaterial")
    surf = UsdShade.Shader.Define(stage, PLATE_PRIM + "/PlateMaterial/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    tex = UsdShade.Shader.Define(stage, PLATE_PRIM + "/PlateMaterial/Texture")
    tex.CreateIdAttr("UsdUVTexture")
    reader = UsdShade.Shader.Define(stage, PLATE_PRIM + "/PlateMaterial/StReader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.ConnectableAPI(), "result")
    file_in = tex.CreateInput("file", Sdf.ValueTypeNames.Asset)
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surf.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        tex.ConnectableAPI(), "rgb")
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0, 0, 0))
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(mat)
    with Sdf.ChangeBlock():
        layer = stage.GetRootLayer()
        fp = frame_attr.GetPath()
        tp = file_in.GetAttr().GetPath()
        for k, f in enumerate(frame_files):
            layer.SetTimeSample(fp, float(start + k), Sdf.AssetPath(f"./{f}"))
            layer.SetTimeSample(tp, float(start + k), Sdf.AssetPath(f"./{f}"))


def _author_camera(stage: Usd.Stage, plane: ImagePlane) -> None:
    w, h = plane.world_size
    cam = UsdGeom.Camera.Define(stage, CAMERA_PRIM)
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    # Apertures are in tenths of a scene unit.
    cam.CreateHorizontalApertureAttr(float(w * 10.0))
    cam.CreateVerticalApertureAttr(float(h * 10.0))
    dist = 2.0 * max(w, h)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.01, 4.0 * dist))
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, dist))


class Shot:
    """An opened shot: its stage, layers, plate and creature.

    Use :meth:`open`. ``SHOT`` may be the folder or its ``shot.usda``.
    """

    def __init__(self, root_path: Path, stage: Usd.Stage):
        self.root_path = root_path
        self.dir = root_path.parent
        self.stage = stage
        self._model = None
        self._plane = None

    @classmethod
    def open(cls, path: str | Path) -> "Shot":
        """Open a shot folder or ``shot.usda``, as its files are on disk now.

        Raises
        ------
        StageError
            When the path holds no shot or a layer of the stack is missing.
        """
        p = Path(path)
        root = p / "shot.usda" if p.is_dir() else p
        if not root.is_file():
            raise StageError(f"{path}: no shot here (expected a folder with shot.usda, "
                             "or the path of a shot.usda)")
        for name in LAYER_NAMES:
            if not (root.parent / f"{name}.usda").is_file():
                raise StageError(f"{root.parent}: layer {name}.usda is missing from the shot")
        # A layer already open in this process (USD keeps a registry) may be older than
        # its file (another process, e.g. a resumed track, rewrote it): read it again.
        for name in ("shot",) + LAYER_NAMES:
            known = Sdf.Layer.Find(str((root.parent / f"{name}.usda").resolve()))
            if known is not None and not known.dirty:
                with usd_errors(f"{root.parent / (name + '.usda')}: cannot read the layer"):
                    known.Reload()
        with usd_errors(f"{root}: USD cannot open the shot"):
            stage = Usd.Stage.Open(str(root.resolve()))
        if stage is None:
            raise StageError(f"{root}: USD cannot open this layer")
        shot = cls(root.resolve(), stage)
        if not shot.plate_prim:
            raise StageError(f"{root}: no FaunaImagePlane at {PLATE_PRIM}")
        return shot

    # --- layers ---------------------------------------------------------
    def layer(self, name: str) -> Sdf.Layer:
        """The sublayer ``"setup"``, ``"solve"`` or ``"corrections"``."""
        if name not in LAYER_NAMES:
            raise InputError(f"unknown layer {name!r}; expected one of {', '.join(LAYER_NAMES)}")
        want = (self.dir / f"{name}.usda").resolve()
        for layer in self.stage.GetLayerStack(includeSessionLayers=False):
            if layer.realPath and Path(layer.realPath).resolve() == want:
                return layer
        raise StageError(f"{self.root_path}: {name}.usda is not in the layer stack")

    @contextlib.contextmanager
    def editing(self, name: str):
        """Context in which Usd edits go to the sublayer ``name``."""
        old = self.stage.GetEditTarget()
        self.stage.SetEditTarget(Usd.EditTarget(self.layer(name)))
        try:
            yield self.layer(name)
        finally:
            self.stage.SetEditTarget(old)

    def save(self, name: str) -> None:
        """Save the sublayer ``name`` atomically (temporary file, then rename)."""
        save_layer_atomically(self.layer(name))

    # --- plate ----------------------------------------------------------
    @property
    def plate_prim(self) -> Usd.Prim:
        return self.stage.GetPrimAtPath(PLATE_PRIM)

    @property
    def plane(self) -> ImagePlane:
        """The plate's pixel <-> world mapping."""
        if self._plane is None:
            p = self.plate_prim
            w, h = p.GetAttribute("fauna:resolution").Get()
            self._plane = ImagePlane(int(w), int(h), float(p.GetAttribute("fauna:unitsPerPixel").Get()))
        return self._plane

    @property
    def frames(self) -> range:
        """The shot's frame numbers (time codes), inclusive of the end."""
        return range(int(self.stage.GetStartTimeCode()), int(self.stage.GetEndTimeCode()) + 1)

    @property
    def fps(self) -> float:
        return float(self.stage.GetTimeCodesPerSecond())

    def check_frame(self, frame: int) -> int:
        """Return ``frame`` as int, or raise InputError naming the valid range."""
        try:
            f = int(frame)
        except (TypeError, ValueError):
            raise InputError(f"frame {frame!r} is not an integer") from None
        r = self.frames
        if f != frame or f not in r:
            raise InputError(f"frame {frame} is outside the plate's range {r.start}..{r.stop - 1}")
        return f

    def frame_path(self, frame: int) -> Path:
        """Absolute path of the plate file at ``frame``."""
        f = self.check_frame(frame)
        attr = self.plate_prim.GetAttribute("fauna:frame")
        asset = attr.Get(f)
        if asset is None:
            raise StageError(f"{PLATE_PRIM}.fauna:frame has no value at frame {f}")
        resolved = asset.resolvedPath
        if resolved:
            return Path(resolved)
        # Unresolved (missing file): report the path relative to the authoring layer.
        layer = attr.GetPropertyStack(f)[0].layer
        return Path(layer.ComputeAbsolutePath(asset.path))

    def read_frame(self, frame: int) -> np.ndarray:
        """The plate at ``frame`` as float32 RGB ``(H, W, 3)`` in 0..1."""
        from ..errors import PlateError
        from ..images import read_image

        path = self.frame_path(frame)
        img = read_image(path)
        if img.shape[1] != self.plane.width or img.shape[0] != self.plane.height:
            raise PlateError(f"{path}: frame {frame} is {img.shape[1]}x{img.shape[0]}, expected "
                             f"{self.plane.width}x{self.plane.height}")
        return img

    # --- creature and snakes -------------------------------------------
    @property
    def model_prim(self) -> Usd.Prim:
        return find_model_prim(self.stage, CREATURE_PRIM)

    def _load_model(self):
        if self._model is None:
            self._model = read_model(self.model_prim)
        return self._model

    @property
    def model(self):
        """The creature as :class:`fauna_usd.kinematics.Model`."""
        return self._load_model()[0]

    @property
    def segment_paths(self) -> list:
        """Segment prim paths, in hierarchy order."""
        return self._load_model()[1]

    def snake_prims(self) -> list:
        """FaunaSnake prims under /Shot/Snakes, sorted by name."""
        scope = self.stage.GetPrimAtPath(SNAKES_PRIM)
        if not scope:
            return []
        return sorted((p for p in scope.GetChildren() if p.GetTypeName() == "FaunaSnake"),
                      key=lambda p: p.GetName())
