"""Guarded outputs: every path a verb writes is checked before any work starts.

A verb's output may not replace a file of the shot it reads (a layer of the
stack, the model asset, a plate frame) unless writing it is the verb's job
(``key`` writes setup.usda, ``track`` solve.usda ...); its folder must exist
(or be creatable, where the verb creates it) and be writable; a file is not
given where a folder is expected, nor the reverse. Paths are compared after
resolving ``~``, ``..``, relative paths and symlinks. Every refusal is an
:class:`~fauna_usd.errors.InputError` naming the option, the path and why.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError


def _resolved(path) -> Path:
    return Path(path).expanduser().resolve()


def _protected(shot) -> dict:
    if shot is None:
        return {}
    from ..stage.files import shot_files

    return shot_files(shot)


def _existing_ancestor(p: Path) -> Path:
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_folder(folder: Path, option: str, path, *, create: bool) -> None:
    """``folder`` exists as a writable folder, or (``create``) can be made under one."""
    if folder.exists():
        if not folder.is_dir():
            raise InputError(f"{option} {path}: {folder} is a file, not a folder")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise InputError(f"{option} {path}: folder {folder} is not writable")
        return
    if not create:
        raise InputError(f"{option} {path}: folder {folder} does not exist")
    base = _existing_ancestor(folder)
    if not base.is_dir():
        raise InputError(f"{option} {path}: {base} is a file, not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: folder {base} is not writable")


def check_output_file(path, *, option: str, shot=None, create_parent: bool = False) -> Path:
    """Check an output file before any work; return its resolved path.

    Parameters
    ----------
    path : str or Path
        The file the verb will write (replacing it when it exists).
    option : str
        The option that named it (``"--skel"``), for the message.
    shot : Shot, optional
        The shot the verb reads: none of its files may be the output.
    create_parent : bool
        The verb creates a missing parent folder (else it must exist).

    Raises
    ------
    InputError
        The path is a file of the shot, a folder, in a missing or read-only
        folder, or a read-only file.
    """
    real = _resolved(path)
    role = _protected(shot).get(real)
    if role:
        raise InputError(f"{option} {path} is {role}; choose another file")
    if real.is_dir():
        raise InputError(f"{option} {path} is a folder; expected a file")
    _check_folder(real.parent, option, path, create=create_parent)
    if real.exists() and not os.access(real, os.W_OK):
        raise InputError(f"{option} {path} is read-only")
    return real


def check_output_dir(path, *, option: str, shot=None, create: bool = True) -> Path:
    """Check an output folder before any work; return its resolved path.

    The folder may not be a file, a file of ``shot`` or the folder holding its
    plate frames; it exists and is writable, or (``create``) can be made.
    """
    real = _resolved(path)
    files = _protected(shot)
    role = files.get(real)
    if role:
        raise InputError(f"{option} {path} is {role}; expected a folder")
    if shot is not None:
        from ..stage.files import plate_files

        if real in {p.parent for p in plate_files(shot).values()}:
            raise InputError(f"{option} {path} is the shot's plate folder; choose another folder")
    if real.exists() and not real.is_dir():
        raise InputError(f"{option} {path} is a file; expected a folder")
    _check_folder(real, option, path, create=create)
    return real


def check_new_shot_dir(path, *, option: str = "--out", force: bool = False) -> Path:
    """Check the folder a new shot goes to (``ingest``, ``synth``) before any work.

    It must not exist, or (``force``) be a shot folder (holding shot.usda) to
    rebuild: --force never replaces a file or a folder that is not a shot.
    """
    real = _resolved(path)
    if real.exists():
        if not real.is_dir():
            raise InputError(f"{option} {path} is a file; expected a shot folder to create")
        if not force:
            raise InputError(
                f"{path}: shot folder already exists (use --force to rebuild it; "
                "its corrections.usda is kept)"
            )
        if not (real / "shot.usda").is_file() and any(real.iterdir()):
            raise InputError(
                f"{option} {path} exists and is not a shot folder (no shot.usda); "
                "--force rebuilds shots only, choose another folder"
            )
    _check_folder(real.parent, option, path, create=True)
    return real
