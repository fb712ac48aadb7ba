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
import time
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt

from ..errors import InputError, StageError
from ..projection import ImagePlane
from .metadata import author_stage_metadata
from .model_io import find_model_prim, read_model
from .usd_errors import usd_errors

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


class LayerError(StageError):
    """A layer of a shot's stack cannot be used: unreadable, or outside the shot folder.

    ``path`` is the offending layer file; ``name`` its layer name (``"solve"``,
    ``"corrections"`` ...) when it is one of the shot's own layers, else "".
    """

    def __init__(self, message: str, path: Path, name: str = ""):
        super().__init__(message)
        self.path = Path(path)
        self.name = name


def anchors_path(snake_name: str) -> Sdf.Path:
    """Path of the FaunaAnchors prim of snake ``snake_name``."""
    return Sdf.Path(ANCHORS_PRIM).AppendChild(snake_name)


def temp_path(path: str | Path, suffix: str = ".usda") -> Path:
    """The temporary file written before it is renamed to ``path``: ``.<name>.tmp<pid><suffix>``.

    :func:`save_layer_atomically` exports text (``.usda``) whatever the name of ``path``.
    """
    path = Path(path)
    return path.with_name(f".{path.name}.tmp{os.getpid()}{suffix}")


def remove_orphan_temps(path: str | Path) -> list:
    """Remove the temporary files that killed saves of ``path`` left beside it.

    ``.<name>.tmp<pid>...`` files of :func:`save_layer_atomically`; call it
    under the shot's write lock (:func:`fauna_usd.stage.lock.shot_lock`), when
    no other writer can be saving ``path``. Returns the removed paths.
    """
    path = Path(path)
    mine = temp_path(path).name
    out = []
    for p in path.parent.glob(f".{path.name}.tmp*"):
        if p.name == mine:
            continue
        with contextlib.suppress(FileNotFoundError):
            p.unlink()
            out.append(p)
    return out


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomically(path: str | Path, write) -> None:
    """Call ``write(file)`` on a temporary file, then rename it to ``path``.

    The file is flushed to disk (fsync) before the rename, so a reader, a
    killed process or a power cut never leaves a half-written ``path``. On
    failure (a full disk: ENOSPC) the temporary file is removed and the error
    is one :class:`StageError` line naming ``path``.
    """
    path = Path(path)
    tmp = temp_path(path, path.suffix)
    try:
        with open(tmp, "wb") as f:
            write(f)
        _fsync(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise StageError(f"{path}: could not write it ({exc.strerror or exc}); nothing was changed") from None


def _write_error(exc: Exception) -> str:
    """The OS's reason in a Tf error of a failed export (``No space left on device``)."""
    text = " ".join(str(exc).split())
    key = "Error occurred writing file: "
    if key in text:
        return text.split(key, 1)[1].split("'", 1)[0].strip()
    return _usd_detail(exc)


def save_layer_atomically(layer: Sdf.Layer, path: str | Path | None = None) -> None:
    """Save ``layer`` to ``path`` (default: its own file) via a temporary file and a rename.

    A reader or a killed process never sees a half-written layer: the
    temporary file is fsynced before the rename. When the export fails (a
    full disk: ENOSPC) the temporary file is removed and the error is one
    :class:`StageError` line naming ``path``. A ``path`` that exists and is
    not a regular file (a device such as /dev/full, a pipe, a folder) is
    refused: the rename would replace it.
    """
    path = Path(path or layer.realPath)
    if path.exists() and not path.is_file():
        raise StageError(
            f"{path}: not a regular file; a layer is saved by writing a temporary file "
            "beside it and renaming it over the target, which would replace it"
        )
    tmp = temp_path(path)
    why = "USD could not export it"
    try:
        ok = layer.Export(str(tmp))
        if ok:
            _fsync(tmp)
            os.replace(tmp, path)
    except Tf.ErrorException as exc:
        ok, why = False, _write_error(exc)
    except OSError as exc:
        ok, why = False, exc.strerror or str(exc)
    if not ok:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise StageError(f"{path}: could not write it ({why}); nothing was changed")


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


def _usd_detail(exc: Exception) -> str:
    """The useful part of a Tf error: its last ``file : 'message'`` clause, on one line."""
    text = " ".join(str(exc).split())
    tail = text.rsplit(" : ", 1)[-1].strip().strip("'\"")
    return (tail or text)[:300]


def _layer_name(path: Path, shot_dir: Path) -> str:
    p = Path(path)
    for name in ("shot",) + LAYER_NAMES:
        if p == (shot_dir / f"{name}.usda").resolve():
            return name
    return ""


def _unreadable_message(path: Path, shot_dir: Path, detail: str, via: str = "") -> str:
    name = _layer_name(path, shot_dir)
    what = f"{path}: USD cannot read this layer ({detail})"
    if name == "solve":
        return (
            f"{what}; it holds only the tracker's output: `fauna-usd track --all {shot_dir}` "
            "regenerates it, keeping the bad file aside"
        )
    if name == "corrections":
        return (
            f"{what}; it holds the user's corrections, which the shot would silently lose: "
            "repair it (or move it aside) before using the shot"
        )
    return what + (f" (a sublayer of {via})" if via else "")


def _open_layer(path: Path, shot_dir: Path, via: str = "") -> Sdf.Layer:
    """``path`` as a layer, read again from disk when this process knows an older copy."""
    try:
        layer = Sdf.Layer.Find(str(path))
        if layer is not None:
            # A layer already open in this process (USD keeps a registry) may be older than
            # its file (another process, e.g. a resumed track, rewrote it): read it again.
            if not layer.dirty:
                layer.Reload()
        else:
            layer = Sdf.Layer.FindOrOpen(str(path))
    except Tf.ErrorException as exc:
        raise LayerError(
            _unreadable_message(path, shot_dir, _usd_detail(exc), via), path, _layer_name(path, shot_dir)
        ) from None
    if layer is None:
        raise LayerError(
            _unreadable_message(path, shot_dir, "unknown format", via), path, _layer_name(path, shot_dir)
        )
    return layer


def _inside(path: Path, folder: Path) -> bool:
    try:
        Path(path).resolve().relative_to(folder)
    except ValueError:
        return False
    return True


def check_layer_stack(root: str | Path) -> list:
    """Check every layer of a shot's stack before it is composed; return their paths.

    Each sublayer, recursively from ``shot.usda``, must lie inside the shot
    folder and load. Layers already known to this process are read again
    from disk first.

    Raises
    ------
    LayerError
        Naming the layer that does not load (with USD's reason) or that lies
        outside the shot folder (``@../outside/evil.usda@``).
    """
    root = Path(root).resolve()
    shot_dir = root.parent
    seen, todo = [], [(root, "")]
    while todo:
        path, via = todo.pop(0)
        if path in seen:
            continue
        seen.append(path)
        layer = _open_layer(path, shot_dir, via)
        for sub in layer.subLayerPaths:
            target = Path(layer.ComputeAbsolutePath(sub))
            if not _inside(target, shot_dir):
                raise LayerError(
                    f"{path}: sublayer @{sub}@ is {target.resolve()}, outside the "
                    f"shot folder {shot_dir}; a shot's layers must lie inside it",
                    target,
                )
            if not target.is_file():
                raise LayerError(f"{path}: sublayer @{sub}@ does not exist ({target})", target)
            todo.append((target.resolve(), str(path)))
        # Referenced and payload layers (the model asset) must load too; where they may
        # lie is checked once the stage is composed (_check_composed).
        subs = set(layer.subLayerPaths)
        for dep in sorted(layer.GetCompositionAssetDependencies()):
            if dep in subs:
                continue
            target = Path(layer.ComputeAbsolutePath(dep))
            if not target.is_file():
                raise LayerError(f"{path}: referenced layer @{dep}@ does not exist ({target})", target)
            try:
                asset = Sdf.Layer.FindOrOpen(str(target))
            except Tf.ErrorException as exc:
                raise LayerError(
                    f"{target}: USD cannot read this layer ({_usd_detail(exc)}), referenced by {path}", target
                ) from None
            if asset is None:
                raise LayerError(f"{target}: USD cannot read this layer, referenced by {path}", target)
    return seen


def _check_composed(stage: Usd.Stage, shot_dir: Path) -> None:
    """Composition errors, and used layers outside the folder that are not the model asset."""
    errors = stage.GetCompositionErrors()
    if errors:
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise LayerError(
            f"{stage.GetRootLayer().realPath}: {' '.join(str(errors[0]).split())}{more}",
            Path(stage.GetRootLayer().realPath),
        )
    creature = stage.GetPrimAtPath(CREATURE_PRIM)
    model = {spec.layer.identifier for spec in creature.GetPrimStack()} if creature else set()
    for layer in stage.GetUsedLayers(includeClipLayers=True):
        if layer.anonymous or not layer.realPath or _inside(layer.realPath, shot_dir):
            continue
        if layer.identifier not in model:
            raise LayerError(
                f"{layer.realPath}: a layer of the shot's stage outside the shot "
                f"folder {shot_dir} (only the model asset /Shot/Creature references "
                "may be elsewhere)",
                Path(layer.realPath),
            )


def _solve_unusable(shot_dir: Path) -> bool:
    path = (Path(shot_dir) / "solve.usda").resolve()
    if not path.is_file():
        return True
    try:
        _open_layer(path, Path(shot_dir).resolve())
    except LayerError:
        return True
    return False


def quarantine_solve_layer(shot_dir: str | Path) -> Path | None:
    """Keep an unreadable solve.usda aside and start an empty one (``track --all``).

    The file is renamed ``solve.usda.corrupt-<YYYYmmdd-HHMMSS>`` beside it (never
    deleted); the new solve.usda is empty, with the shot's frame rate, as
    :func:`create_shot` writes it. Runs under the shot's write lock.

    Returns
    -------
    Path or None
        The kept file, or None when there was no solve.usda.
    """
    from .lock import shot_lock

    shot_dir = Path(shot_dir).resolve()
    solve = shot_dir / "solve.usda"
    root = _open_layer(shot_dir / "shot.usda", shot_dir)
    with shot_lock(shot_dir, "track --all"):
        kept = None
        if solve.exists():
            stamp = time.strftime("%Y%m%d-%H%M%S")
            kept = solve.with_name(f"solve.usda.corrupt-{stamp}")
            k = 1
            while kept.exists():
                k += 1
                kept = solve.with_name(f"solve.usda.corrupt-{stamp}-{k}")
            os.replace(solve, kept)
        layer = Sdf.Layer.CreateAnonymous(".usda")
        layer.documentation = LAYER_DOCS["solve"]
        layer.timeCodesPerSecond = root.timeCodesPerSecond
        layer.framesPerSecond = root.framesPerSecond
        save_layer_atomically(layer, solve)
        known = Sdf.Layer.Find(str(solve))
        if known is not None:
            known.Reload(force=True)
    return kept


def _stamp(path: Path):
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size, st.st_ino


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
        self._stamps = {p: _stamp(p) for p in self.layer_files()}
        #: Where an unreadable solve.usda was kept aside by ``open(quarantine_corrupt_solve=True)``.
        self.quarantined_solve: Path | None = None

    @classmethod
    def open(cls, path: str | Path, *, quarantine_corrupt_solve: bool = False) -> Shot:
        """Open a shot folder or ``shot.usda``, as its files are on disk now.

        Every layer of the stack is checked before the stage is composed
        (:func:`check_layer_stack`): it must load and lie inside the shot folder;
        layers outside it are allowed only as the model asset /Shot/Creature
        references.

        Parameters
        ----------
        quarantine_corrupt_solve : bool, keyword-only
            ``track --all``: when solve.usda is unreadable (or missing), keep it
            aside as ``solve.usda.corrupt-<time>`` and start an empty one
            (:func:`quarantine_solve_layer`, under the shot's write lock); the
            kept path is in :attr:`quarantined_solve`.

        Raises
        ------
        StageError
            When the path holds no shot or a layer of the stack is missing.
        LayerError
            When a layer cannot be read, lies outside the shot folder, or the
            stage has composition errors (an unreadable model asset).
        """
        p = Path(path)
        root = p / "shot.usda" if p.is_dir() else p
        if not root.is_file():
            raise StageError(
                f"{path}: no shot here (expected a folder with shot.usda, or the path of a shot.usda)"
            )
        kept = None
        if quarantine_corrupt_solve and _solve_unusable(root.parent):
            kept = quarantine_solve_layer(root.parent)
        for name in LAYER_NAMES:
            if not (root.parent / f"{name}.usda").is_file():
                hint = f"; `fauna-usd track --all {root.parent}` makes a new one" if name == "solve" else ""
                raise StageError(f"{root.parent}: layer {name}.usda is missing from the shot{hint}")
        check_layer_stack(root)
        with usd_errors(f"{root}: USD cannot open the shot"):
            stage = Usd.Stage.Open(str(root.resolve()))
        if stage is None:
            raise StageError(f"{root}: USD cannot open this layer")
        _check_composed(stage, root.parent.resolve())
        shot = cls(root.resolve(), stage)
        shot.quarantined_solve = kept
        if not shot.plate_prim:
            raise StageError(f"{root}: no FaunaImagePlane at {PLATE_PRIM}")
        return shot

    # --- layers ---------------------------------------------------------
    def layer_files(self) -> list:
        """Files of the root layer stack and of the layers they reference (model.usda)."""
        out = []
        for layer in self.stage.GetUsedLayers(includeClipLayers=False):
            if layer.realPath and not layer.anonymous:
                p = Path(layer.realPath)
                if p not in out:
                    out.append(p)
        return out

    def changed_on_disk(self) -> list:
        """Layer files rewritten (or removed) on disk since this shot was opened.

        :func:`fauna_usd.stage.lock.shot_lock` calls it once the lock is taken,
        so a writer never saves over what another one wrote after it read the shot.
        """
        return [p for p, st in self._stamps.items() if _stamp(p) != st]

    def mark_current(self) -> None:
        """Take the layer files as they are on disk now as read (after this shot's own saves)."""
        self._stamps = {p: _stamp(p) for p in self._stamps}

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
        """Save the sublayer ``name`` atomically (temporary file, then rename).

        Called under the shot's write lock, so the temporary files that killed
        saves of this layer left beside it are removed first.
        """
        layer = self.layer(name)
        remove_orphan_temps(layer.realPath)
        save_layer_atomically(layer)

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
            raise PlateError(
                f"{path}: frame {frame} is {img.shape[1]}x{img.shape[0]}, expected "
                f"{self.plane.width}x{self.plane.height}"
            )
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
        return sorted(
            (p for p in scope.GetChildren() if p.GetTypeName() == "FaunaSnake"), key=lambda p: p.GetName()
        )
