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
from pxr import Sdf, Usd

from ..errors import InputError, StageError
from ..projection import ImagePlane
from .layer_check import (
    LayerError,
    _check_composed,
    _solve_unusable,
    check_layer_stack,
    quarantine_solve_layer,
)
from .layer_files import remove_orphan_temps, save_layer_atomically, temp_path, write_atomically
from .layout import (
    ANCHORS_PRIM,
    CAMERA_PRIM,
    CREATURE_PRIM,
    LAYER_DOCS,
    LAYER_NAMES,
    PLATE_PRIM,
    SHOT_PRIM,
    SNAKES_PRIM,
    anchors_path,
)
from .model_io import find_model_prim, read_model
from .shot_create import create_shot
from .usd_errors import usd_errors

# Re-exported: code and tests import these from here.
__all__ = [
    "ANCHORS_PRIM",
    "CAMERA_PRIM",
    "CREATURE_PRIM",
    "LAYER_DOCS",
    "LAYER_NAMES",
    "PLATE_PRIM",
    "SHOT_PRIM",
    "SNAKES_PRIM",
    "LayerError",
    "Shot",
    "anchors_path",
    "check_layer_stack",
    "create_shot",
    "quarantine_solve_layer",
    "remove_orphan_temps",
    "save_layer_atomically",
    "temp_path",
    "write_atomically",
]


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
        return self.read_plate(self.frame_path(frame), frame)

    def read_plate(self, path, frame: int) -> np.ndarray:
        """The plate file ``path`` of ``frame`` (:meth:`frame_path`), checked against the
        plate size; reads no USD once :attr:`plane` was read (safe on a reader thread)."""
        from ..errors import PlateError
        from ..images import read_image

        try:
            img = read_image(path)
        except PlateError as exc:
            raise PlateError(f"{exc} (frame {frame})") from None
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
