"""The write-ahead journal of solve.usda's checkpoints (docs/DESIGN.md, "Checkpoints").

Each checkpoint after a run's first appends the frames since the previous one
as a chunk file in ``.solve.journal/`` beside solve.usda
(:class:`fauna_usd.results.FrameResult` records in an ``.npz``, written
atomically); the checkpoint that finishes the frame range saves solve.usda
whole again and removes the chunks (:func:`clear_journal`).
:func:`recover_journal` replays the chunks into the in-memory layer, and
:func:`journal_progress` reads the progress they record without opening the
shot. :class:`fauna_usd.stage.solve_io.SolveWriter` writes the chunks
(:func:`write_chunk`); :mod:`fauna_usd.stage.solve_io` re-exports this
module's names.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
from pxr import Sdf

from ..results import FrameResult, SnakeResult, WorldMotion
from .shot import Shot, remove_orphan_temps, write_atomically

#: customLayerData key of the tracker's progress record.
PROGRESS_KEY = "fauna"
#: The journal's folder, beside solve.usda.
JOURNAL_DIR = ".solve.journal"
#: Version of the chunk layout (a chunk of another version is not replayed).
CHUNK_VERSION = 1


def write_chunk(shot, journal_id: str, pending: dict, rec: dict) -> None:
    """The frames ``pending`` (``{frame: FrameResult}``, written since the last
    checkpoint) as one chunk of journal ``journal_id``, atomically; ``rec``: the
    checkpoint's progress record."""
    frames = sorted(pending)
    index, blob = _pack(encode_frames({f: pending[f] for f in frames}))
    meta = {
        "version": CHUNK_VERSION,
        "journal": journal_id,
        "frames": frames,
        "lastFrame": rec["lastFrame"],
        "complete": rec["complete"],
        "index": index,
    }
    folder = journal_dir(shot)
    folder.mkdir(exist_ok=True)
    lo, hi = (frames[0], frames[-1]) if frames else (rec["lastFrame"], rec["lastFrame"])
    name = folder / f"{journal_id}.{lo:06d}_{hi:06d}.npz"
    buf = io.BytesIO()
    np.savez(buf, meta=np.array(json.dumps(meta)), data=blob)
    write_atomically(name, lambda f: f.write(buf.getbuffer()))


def journal_dir(shot) -> Path:
    """The journal folder of ``shot`` (a Shot or its folder)."""
    return Path(getattr(shot, "dir", shot)) / JOURNAL_DIR


def encode_frames(frames: dict) -> dict:
    """``{frame: FrameResult}`` as flat numpy arrays (keys ``"<frame>/<field>..."``), exactly."""
    out = {}
    for f, r in frames.items():
        k = f"{int(f)}/"
        out[k + "frame"] = np.array(int(f))
        if r.rotations is not None:
            out[k + "rotations"] = np.asarray(r.rotations)
        if r.root_translate is not None:
            out[k + "rootTranslate"] = np.asarray(r.root_translate)
        if r.world is not None:
            out[k + "worldTranslation"] = np.asarray(r.world.translation)
            out[k + "worldRotation"] = np.array(r.world.rotation)
        if r.mean_residual is not None:
            out[k + "meanResidual"] = np.array(r.mean_residual)
        for name, sr in r.snakes.items():
            out[f"{k}snake/{name}/points"] = np.asarray(sr.points)
            if sr.visible is not None:
                out[f"{k}snake/{name}/visible"] = np.asarray(sr.visible)
            if sr.residual is not None:
                out[f"{k}snake/{name}/residual"] = np.asarray(sr.residual)
            if sr.confidence is not None:
                out[f"{k}snake/{name}/confidence"] = np.asarray(sr.confidence)
            if sr.lost is not None:
                out[f"{k}snake/{name}/lost"] = np.asarray(sr.lost, bool)
        for name, aw in r.anchors_world.items():
            out[f"{k}anchors/{name}"] = np.asarray(aw)
    return out


def _pack(arrays: dict) -> tuple:
    """Arrays as one byte blob and its index ``[key, dtype, shape, offset]`` (one zip entry,
    not hundreds: numpy's savez costs about 0.3 ms an entry)."""
    index, parts, offset = [], [], 0
    for key, a in arrays.items():
        a = np.asarray(a)  # tobytes() is C order; ascontiguousarray would make 0-d 1-d
        index.append([key, a.dtype.str, list(a.shape), offset])
        parts.append(a.tobytes())
        offset += a.nbytes
    return index, np.frombuffer(b"".join(parts), np.uint8)


def _unpack(index: list, blob: np.ndarray) -> dict:
    out = {}
    for key, dtype, shape, offset in index:
        dt = np.dtype(dtype)
        if dt.hasobject:
            raise ValueError(f"journal chunk: field {key} has dtype {dtype}")
        count = int(np.prod(shape, dtype=np.int64))
        out[key] = np.frombuffer(blob, dt, count, int(offset)).reshape(shape).copy()
    return out


def decode_frames(arrays) -> dict:
    """The inverse of :func:`encode_frames`: ``{frame: FrameResult}``."""
    out: dict = {}
    for key in arrays:
        if "/" not in key:
            continue
        f, field = key.split("/", 1)
        r = out.setdefault(int(f), FrameResult())
        v = arrays[key]
        if field == "rotations":
            r.rotations = v
        elif field == "rootTranslate":
            r.root_translate = v
        elif field == "worldTranslation":
            r.world = WorldMotion(v, float(arrays[f"{f}/worldRotation"]))
        elif field == "meanResidual":
            r.mean_residual = v[()]
        elif field.startswith("snake/"):
            _, name, what = field.split("/")
            sr = r.snakes.setdefault(name, SnakeResult(None))
            setattr(sr, what, v)
        elif field.startswith("anchors/"):
            r.anchors_world[field.split("/", 1)[1]] = v
    return dict(sorted(out.items()))


def _chunks(shot, journal_id: str | None) -> tuple:
    """``(usable, stale)`` chunk paths: those of ``journal_id`` in frame order, and the rest."""
    folder = journal_dir(shot)
    if not folder.is_dir():
        return [], []
    usable, stale = [], []
    for p in sorted(folder.iterdir()):
        if p.name.startswith(".") or p.suffix != ".npz":
            stale.append(p)
        elif journal_id and p.name.startswith(journal_id + "."):
            usable.append(p)
        else:
            stale.append(p)
    try:
        usable.sort(key=lambda p: int(p.name.split(".")[1].split("_")[0]))
    except ValueError:  # a name this writer did not make: the journal is not usable
        return [], stale + usable
    return usable, stale


def _read_chunk(path: Path):
    """``(meta, {frame: FrameResult})`` of a chunk, or None when it cannot be used."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("version") != CHUNK_VERSION:
                return None
            return meta, decode_frames(_unpack(meta["index"], z["data"]))
    except (OSError, ValueError, KeyError, TypeError, EOFError):
        return None


def clear_journal(shot) -> None:
    """Remove the journal folder of ``shot`` and everything in it."""
    folder = journal_dir(shot)
    if not folder.is_dir():
        return
    for p in folder.iterdir():
        with contextlib.suppress(FileNotFoundError):
            p.unlink()
    with contextlib.suppress(OSError):
        folder.rmdir()


def recover_journal(shot: Shot) -> int:
    """Replay the journal of an interrupted track into the in-memory solve layer.

    Run by the tracker under the shot's write lock, before it reads its
    progress: afterwards the layer (samples and progress record) is the one
    an uninterrupted track would have saved at its last checkpoint. Chunks
    that are not the recorded run's, or do not continue its frames, and the
    temporary files of killed saves are removed.

    Returns
    -------
    int
        The number of frames replayed.
    """
    from .solve_io import SolveWriter  # here: solve_io imports this module

    layer = shot.layer("solve")
    remove_orphan_temps(layer.realPath)
    rec = layer.customLayerData.get(PROGRESS_KEY)
    rec = dict(rec) if rec else {}
    usable, stale = _chunks(shot, rec.get("journal"))
    writer = None
    replayed, done = 0, rec.get("lastFrame")
    for k, path in enumerate(usable):
        got = _read_chunk(path)
        if got is None or (got[1] and min(got[1]) != int(done) + 1):
            stale += usable[k:]  # a gap or a damaged chunk: nothing after it counts
            break
        meta, frames = got
        if writer is None:
            names = sorted({n for r in frames.values() for n in r.snakes})
            writer = SolveWriter(shot, names, snakes_only=bool(rec["options"].get("snakesOnly")))
            writer._specs_made = True  # solve.usda has every spec since the run's first save
            writer._record_pending = False
        for f, r in frames.items():
            writer.write_frame(f, r)
        replayed += len(frames)
        done = meta["lastFrame"]
        rec.update(lastFrame=int(done), complete=bool(meta["complete"]))
    for p in stale:
        with contextlib.suppress(FileNotFoundError):
            p.unlink()
    if replayed:
        data = dict(layer.customLayerData)
        data[PROGRESS_KEY] = rec
        layer.customLayerData = data
    return replayed


def journal_progress(shot_dir) -> tuple:
    """``(record, frames)`` of the last track as on disk, without opening the shot.

    ``record`` is solve.usda's progress record with the journal's checkpoints
    applied (``lastFrame``, ``complete``), or None; ``frames`` the frames the
    journal holds. What a resume would start from; for tools and tests
    watching a running track.
    """
    shot_dir = Path(shot_dir)
    layer = Sdf.Layer.OpenAsAnonymous(str(shot_dir / "solve.usda"))
    rec = layer.customLayerData.get(PROGRESS_KEY) if layer else None
    if not rec:
        return None, []
    rec = dict(rec)
    usable, _ = _chunks(shot_dir, rec.get("journal"))
    frames = []
    for path in usable:
        got = _read_chunk(path)
        if got is None or (got[1] and min(got[1]) != int(rec["lastFrame"]) + 1):
            break
        frames += list(got[1])
        rec.update(lastFrame=int(got[0]["lastFrame"]), complete=bool(got[0]["complete"]))
    return rec, frames
