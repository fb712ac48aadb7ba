"""Creating a new shot on disk: its layer stack, and the plate and camera it starts with."""

from __future__ import annotations

from pathlib import Path

from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

from ..errors import InputError
from ..projection import ImagePlane
from .layout import CAMERA_PRIM, CREATURE_PRIM, LAYER_DOCS, LAYER_NAMES, PLATE_PRIM, SHOT_PRIM, SNAKES_PRIM
from .metadata import author_stage_metadata
from .usd_errors import usd_errors


@usd_errors("cannot write the shot")
def create_shot(
    shot_dir: Path,
    frame_files: list,
    *,
    width: int,
    height: int,
    fps: float,
    model_asset: Path,
    units_per_pixel: float,
    first_frame: int = 1,
    meters_per_unit: float = 1.0,
) -> None:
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
        layer.documentation = LAYER_DOCS[name]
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
    root.documentation = (
        "fauna_usd shot. Sublayers, strongest first: corrections (user), "
        "solve (tracker), setup (ingest and setup)."
    )
    root.Save()
    stage = Usd.Stage.Open(root)
    _author_metadata(stage, start, end, fps, meters_per_unit)
    stage.SetDefaultPrim(stage.GetPrimAtPath(SHOT_PRIM))
    root.Save()


def _author_metadata(stage: Usd.Stage, start: int, end: int, fps: float, mpu: float) -> None:
    author_stage_metadata(stage, meters_per_unit=mpu, fps=fps, start=start, end=end)


def _author_plate(stage: Usd.Stage, plane: ImagePlane, frame_files: list, start: int, fps: float) -> None:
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
    st = UsdGeom.PrimvarsAPI(prim).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
    )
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
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    file_in = tex.CreateInput("file", Sdf.ValueTypeNames.Asset)
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surf.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(tex.ConnectableAPI(), "rgb")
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
