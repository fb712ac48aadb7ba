"""The files a shot is made of, for the CLI's output guard (:mod:`fauna_usd.cli._outputs`)."""

from __future__ import annotations

from pathlib import Path

from .shot import LAYER_NAMES, PLATE_PRIM


def _real(path) -> Path:
    return Path(path).expanduser().resolve()


def shot_files(shot) -> dict:
    """``{resolved path: what it is}`` for every file of ``shot`` no output may replace.

    The layers of its stack (shot.usda, corrections, solve, setup and any other
    sublayer), every other layer it uses (the model asset), and its plate
    frames (``fauna:frame`` of /Shot/Plate, each time sample resolved).
    """
    out = {}
    for layer in shot.stage.GetUsedLayers(includeClipLayers=True):
        if layer.realPath:
            out[_real(layer.realPath)] = "a layer the shot uses (the model asset)"
    for layer in shot.stage.GetLayerStack(includeSessionLayers=False):
        if layer.realPath:
            out[_real(layer.realPath)] = "a sublayer of the shot"
    for name in LAYER_NAMES:
        out[_real(shot.dir / f"{name}.usda")] = f"the shot's {name} layer"
    out[_real(shot.root_path)] = "the shot's root layer"
    for frame, path in plate_files(shot).items():
        out.setdefault(path, f"plate frame {frame} of the shot")
    return out


def plate_files(shot) -> dict:
    """``{frame: resolved path}`` of the plate frames ``fauna:frame`` names."""
    attr = shot.stage.GetPrimAtPath(PLATE_PRIM).GetAttribute("fauna:frame")
    out = {}
    if not attr:
        return out
    for t in attr.GetTimeSamples():
        asset = attr.Get(t)
        path = getattr(asset, "resolvedPath", "") or ""
        if not path and getattr(asset, "path", ""):
            layer = attr.GetPropertyStack(t)[0].layer
            path = layer.ComputeAbsolutePath(asset.path)
        if path:
            out[int(t)] = _real(path)
    return out
