"""Saving a shot's files safely: atomic writes and saves, and the temporary files killed saves leave."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from pxr import Sdf, Tf

from ..errors import StageError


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


def _usd_detail(exc: Exception) -> str:
    """The useful part of a Tf error: its last ``file : 'message'`` clause, on one line."""
    text = " ".join(str(exc).split())
    tail = text.rsplit(" : ", 1)[-1].strip().strip("'\"")
    return (tail or text)[:300]
