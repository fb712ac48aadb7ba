"""One writer per shot: an OS file lock beside shot.usda.

Every verb that writes a layer of a shot (track, filter, key, anchor, snake
add|move|snap|remove|auto, ingest/synth --force onto an existing shot) holds
:func:`shot_lock` for the time it reads and writes the shot; readers (info,
validate, export, preview, eval, ``snake list``) take no lock and never block.

The lock is ``fcntl.flock`` on ``SHOT/.fauna.lock``. The kernel releases it
when its process ends, however it ends (SIGKILL included), so a lock left by
a killed writer is simply taken by the next one: nothing to clean by hand.
The file holds the holder's pid, host, verb and start time as JSON, only to
name the holder in the refusal message; it is emptied when the lock is
released, so metadata found by a new holder marks a writer that died (the
new holder says so on stderr and overwrites it).

flock is advisory and per open file: every fauna_usd writer uses it; other
programs editing the layers are not stopped. Within one process the lock is
re-entrant (a verb calling another verb's code on the same shot).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path

from ..errors import StageError

#: Name of the lock file, in the shot folder beside shot.usda.
LOCK_NAME = ".fauna.lock"

# Locks this process holds: resolved lock path -> [fd, depth].
_HELD: dict = {}


class ShotBusyError(StageError):
    """Another process is writing the shot; the message names it (pid, verb, start)."""


def shot_dir_of(shot) -> Path:
    """The folder of a shot given as a :class:`~fauna_usd.stage.shot.Shot`, folder or shot.usda."""
    d = getattr(shot, "dir", None)
    if d is not None:
        return Path(d)
    p = Path(shot)
    return p.parent if p.suffix == ".usda" else p


def lock_path(shot) -> Path:
    """Path of the lock file of ``shot`` (folder, shot.usda or Shot)."""
    return shot_dir_of(shot) / LOCK_NAME


def _read_holder(fd: int) -> dict | None:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        data = os.read(fd, 4096)
        info = json.loads(data.decode("utf-8")) if data.strip() else None
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) else None


def _since(t) -> str:
    try:
        when = _dt.datetime.fromtimestamp(float(t))
    except (TypeError, ValueError, OverflowError, OSError):
        return "an unknown time"
    if when.date() == _dt.date.today():
        return when.strftime("%H:%M:%S")
    return when.strftime("%Y-%m-%d %H:%M:%S")


def describe_holder(info: dict | None) -> str:
    """``"`fauna-usd track` (pid 1234, since 18:20:03)"`` from lock metadata."""
    if not info:
        return "another fauna-usd command (it has not said which yet)"
    where = f"pid {info.get('pid', '?')}"
    host = info.get("host")
    if host and host != socket.gethostname():
        where += f" on {host}"
    return f"`fauna-usd {info.get('verb', '?')}` ({where}, since {_since(info.get('started'))})"


@contextlib.contextmanager
def shot_lock(shot, verb: str, *, missing_ok: bool = False):
    """Hold the write lock of ``shot`` for the duration of the block.

    Parameters
    ----------
    shot : Shot, str or Path
        The shot: an opened :class:`~fauna_usd.stage.shot.Shot`, its folder or its shot.usda.
    verb : str
        The command taking the lock, as the user typed it after ``fauna-usd``
        (``"track"``, ``"snake add"``); shown to a second writer.
    missing_ok : bool
        When the folder holds no shot.usda (a shot about to be created), lock
        nothing instead of raising.

    Raises
    ------
    ShotBusyError
        When another process holds the lock: one line naming it, e.g. "shot S is
        being written by `fauna-usd track` (pid 1234, since 18:20:03); wait for
        it or stop it". Never waits.
        Also when ``shot`` is a Shot whose layer files changed on disk since it
        was opened (another writer finished in between): the command must read
        the shot again.
    StageError
        When the shot folder does not exist or the lock file cannot be created.
    """
    folder = shot_dir_of(shot)
    if not (folder / "shot.usda").is_file():
        if missing_ok:
            yield None
            return
        raise StageError(f"{folder}: no shot here (expected a folder with shot.usda)")
    path = (folder / LOCK_NAME).resolve()
    key = str(path)
    if key in _HELD:  # re-entrant within this process
        _HELD[key][1] += 1
        try:
            yield path
        finally:
            _HELD[key][1] -= 1
        return
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise StageError(
            f"{path}: cannot create the shot's lock file ({exc.strerror}); is the shot folder writable?"
        ) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            info = _read_holder(fd)
            raise ShotBusyError(
                f"shot {folder} is being written by {describe_holder(info)}; wait for it or stop it"
            ) from None
        changed = shot.changed_on_disk() if hasattr(shot, "changed_on_disk") else []
        if changed:
            raise ShotBusyError(
                f"shot {folder} changed on disk after this command read it "
                f"({', '.join(p.name for p in changed)}, written meanwhile by "
                "another command); run it again"
            ) from None
        stale = _read_holder(fd)
        if stale:
            print(
                f"fauna-usd {verb}: note: {describe_holder(stale)} ended without releasing "
                f"the lock of shot {folder}; taking it over",
                file=sys.stderr,
            )
        me = {"pid": os.getpid(), "host": socket.gethostname(), "verb": verb, "started": time.time()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode("utf-8"), 0)
        _HELD[key] = [fd, 1]
        try:
            yield path
        finally:
            del _HELD[key]
            if hasattr(shot, "mark_current"):  # its own saves are not another writer's
                shot.mark_current()
            # Empty first, then unlock: a file with metadata and no lock means a dead writer.
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
