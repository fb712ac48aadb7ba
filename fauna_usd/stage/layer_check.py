"""Checking a shot's layer stack before and after it is composed; quarantine of a corrupt solve layer."""

from __future__ import annotations

import os
import time
from pathlib import Path

from pxr import Sdf, Tf, Usd

from ..errors import StageError
from .layer_files import _usd_detail, save_layer_atomically
from .layout import CREATURE_PRIM, LAYER_DOCS, LAYER_NAMES


class LayerError(StageError):
    """A layer of a shot's stack cannot be used: unreadable, or outside the shot folder.

    ``path`` is the offending layer file; ``name`` its layer name (``"solve"``,
    ``"corrections"`` ...) when it is one of the shot's own layers, else "".
    """

    def __init__(self, message: str, path: Path, name: str = ""):
        super().__init__(message)
        self.path = Path(path)
        self.name = name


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
