"""The record of a shot's last successful batch, and whether a rerun can skip the shot.

After every step of a shot succeeded, ``SHOT/.fauna-batch.json`` records a
digest of what the steps read (:func:`inputs_digest`: the bytes of every
layer of the shot but solve.usda, the name, size and modification time of
every plate, the steps and their options, the fauna_usd version), a digest
of the solve.usda they left, and the files they wrote. A rerun with the same
steps skips the shot when all three are unchanged (:func:`unchanged`): the
user edited no layer, no plate changed, nobody re-tracked the shot since,
and the outputs are still there. Otherwise the steps run again (the track
itself re-tracks only from the earliest frame whose inputs changed).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from pathlib import Path

from .. import __version__

__all__ = ["RECORD_NAME", "clear_record", "inputs_digest", "read_record", "unchanged", "write_record"]

#: Name of the record file, in the shot folder.
RECORD_NAME = ".fauna-batch.json"


def file_digest(path: Path) -> str:
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def inputs_digest(shot, options: dict) -> str:
    """Digest of what a batch's steps read from ``shot`` (a :class:`~fauna_usd.stage.shot.Shot`).

    Layers by content (solve.usda aside: the track writes it), plates by name,
    size and modification time (reading every plate would cost a decode's I/O),
    and ``options`` (:meth:`~fauna_usd.batch.plan.BatchOptions.record`).
    """
    h = hashlib.blake2b(digest_size=16)
    h.update(f"fauna_usd {__version__}\n{json.dumps(options, sort_keys=True)}\n".encode())
    solve = (Path(shot.dir) / "solve.usda").resolve()
    for p in sorted(Path(p).resolve() for p in shot.layer_files()):
        if p != solve:
            h.update(f"layer {p} {file_digest(p)}\n".encode())
    for f in shot.frames:
        p = shot.frame_path(f)
        try:
            st = os.stat(p)
            h.update(f"plate {f} {p} {st.st_size} {st.st_mtime_ns}\n".encode())
        except OSError:
            h.update(f"plate {f} {p} missing\n".encode())
    return h.hexdigest()


def read_record(shot_dir) -> dict | None:
    """The shot's record, or None (none, or unreadable: the steps run again)."""
    try:
        rec = json.loads((Path(shot_dir) / RECORD_NAME).read_text())
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def unchanged(shot_dir, record: dict | None, inputs: str, options: dict) -> bool:
    """Whether a rerun of the steps ``options`` can skip the shot (see the module doc)."""
    if not record or record.get("inputs") != inputs or record.get("options") != options:
        return False
    solve = Path(shot_dir) / "solve.usda"
    if not solve.is_file() or record.get("solve") != file_digest(solve):
        return False
    return all(Path(shot_dir, p).exists() for p in record.get("outputs", []))


def write_record(shot_dir, *, inputs: str, options: dict, frames: int, outputs: list) -> dict:
    """Record a successful batch of the shot (atomically: temporary file, then rename)."""
    shot_dir = Path(shot_dir)
    rec = {
        "inputs": inputs,
        "options": options,
        "solve": file_digest(shot_dir / "solve.usda"),
        "frames": int(frames),
        "outputs": [str(p) for p in outputs],
        "finished": time.time(),
        "version": __version__,
    }
    tmp = shot_dir / f"{RECORD_NAME}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, shot_dir / RECORD_NAME)
    return rec


def clear_record(shot_dir) -> None:
    """Forget the last successful batch (a run that starts, or fails, leaves none)."""
    with contextlib.suppress(FileNotFoundError):
        (Path(shot_dir) / RECORD_NAME).unlink()
