"""Ingest: turn a plate (image sequence, folder of frames or video) into a shot.

Frame numbers, one rule (stated also in ``ingest --help`` and the README):
an image sequence, given as a pattern or a folder, keeps its file numbers
(``f.1001.exr`` is frame 1001, ``f.0000.jpg`` frame 0); a video starts at
frame 1 (its first decoded frame), and so does a single image. A frame
range ``A:B`` is inclusive and read in these numbers, and the shot keeps them.

The shot is built in a temporary folder beside ``SHOT_DIR`` and moved into
place only when complete, so a failure leaves nothing half-written. An
existing ``corrections.usda`` is always carried over, never replaced.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .errors import InputError, PlateError
from .images import IMAGE_SUFFIXES, VIDEO_SUFFIXES, iter_video, read_image, write_image

#: Default plate height in world units when --units-per-pixel is not given.
DEFAULT_PLATE_HEIGHT = 2.4

_HASHES = re.compile(r"#+")
_PRINTF = re.compile(r"%0?(\d*)d")


@dataclass
class PlateSequence:
    """Frames found for a plate: ``files[k]`` is frame ``first + k``.

    For a video ``files`` is empty and its frames are ``first`` .. ``last``
    (``last`` None: to the end of the file), frame 1 being the first decoded.
    """

    files: list
    first: int
    video: Path | None = None
    last: int | None = None


def parse_frame_range(text: str) -> tuple[int, int]:
    """``"A:B"`` -> ``(A, B)``, inclusive, ``A <= B``; InputError on anything else."""
    try:
        a, b = (int(v) for v in str(text).split(":"))
    except ValueError:
        raise InputError(f"--frames {text!r}: expected A:B with integer frames") from None
    if b < a:
        raise InputError(f"--frames {text!r}: the last frame comes before the first")
    return a, b


def select_frames(seq: PlateSequence, frames: tuple[int, int]) -> PlateSequence:
    """The frames ``A..B`` (inclusive, in the plate's own numbering) of ``seq``.

    Raises
    ------
    InputError
        When the range is not inside the plate's frames (a video's end is
        checked while it is decoded).
    """
    a, b = frames
    if seq.video is not None:
        if a < 1:
            raise InputError(f"--frames {a}:{b}: a video's frames start at 1 ({seq.video})")
        return PlateSequence(files=[], first=a, video=seq.video, last=b)
    last = seq.first + len(seq.files) - 1
    if a < seq.first or b > last:
        raise InputError(f"--frames {a}:{b}: the plate has frames {seq.first}..{last}")
    return PlateSequence(files=seq.files[a - seq.first : b - seq.first + 1], first=a)


def _pattern_regex(name: str) -> re.Pattern:
    """Regex for one file-name pattern with ``####`` or ``%04d``."""
    if _HASHES.search(name):
        parts = _HASHES.split(name, maxsplit=1)
        width = len(_HASHES.search(name).group(0))
    else:
        m = _PRINTF.search(name)
        parts = [name[: m.start()], name[m.end() :]]
        width = int(m.group(1) or 1)
    digits = rf"(\d{{{width},}})" if width > 1 else r"(\d+)"
    return re.compile(re.escape(parts[0]) + digits + re.escape(parts[1]) + r"$")


def _numbered(files: list, regex: re.Pattern) -> dict:
    out = {}
    for f in files:
        m = regex.match(f.name)
        if m:
            out[int(m.group(1))] = f
    return out


def find_plates(plates: str | Path) -> PlateSequence:
    """Locate the frames of ``plates``: a pattern, a folder or a video file.

    Raises
    ------
    PlateError
        For a missing or empty path, no matching frame, or a gap in the numbering.
    """
    text = str(plates)
    p = Path(text)
    if _HASHES.search(p.name) or _PRINTF.search(p.name):
        folder = p.parent
        if not folder.is_dir():
            raise PlateError(f"{folder}: plate folder does not exist")
        numbered = _numbered(sorted(folder.iterdir()), _pattern_regex(p.name))
        if not numbered:
            raise PlateError(f"{text}: no frame matches this pattern")
    elif p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise PlateError(f"{p}: the folder holds no image frames ({', '.join(IMAGE_SUFFIXES)})")
        # The most common "<prefix><number><suffix>" shape in the folder.
        shapes: dict = {}
        for f in files:
            m = re.match(r"^(.*?)(\d+)(\D*)$", f.name)
            if m:
                shapes.setdefault((m.group(1), m.group(3)), {})[int(m.group(2))] = f
        if not shapes:
            raise PlateError(f"{p}: no numbered frames (expected names like f.0001.png)")
        numbered = max(shapes.values(), key=len)
        if sum(len(v) for v in shapes.values()) != len(numbered):
            other = [f.name for v in shapes.values() if v is not numbered for f in v.values()]
            raise PlateError(
                f"{p}: frames of more than one sequence in the folder "
                f"(for example {other[0]}); pass a pattern like f.####.png"
            )
    elif p.is_file():
        if p.suffix.lower() in VIDEO_SUFFIXES:
            if p.stat().st_size == 0:
                raise PlateError(f"{p}: the video file is empty")
            return PlateSequence(files=[], first=1, video=p)
        if p.suffix.lower() in IMAGE_SUFFIXES:
            return PlateSequence(files=[p], first=1)
        raise PlateError(
            f"{p}: not an image sequence or a video "
            f"(suffix {p.suffix!r}; expected one of {', '.join(VIDEO_SUFFIXES + IMAGE_SUFFIXES)})"
        )
    elif not text:
        raise PlateError("no plate path given")
    else:
        raise PlateError(f"{p}: plate path does not exist")
    nums = sorted(numbered)
    missing = sorted(set(range(nums[0], nums[-1] + 1)) - set(nums))
    if missing:
        raise PlateError(
            f"{text}: gap in the frame sequence: frame {missing[0]} is missing "
            f"(found {nums[0]}..{nums[-1]}, {len(missing)} missing)"
        )
    return PlateSequence(files=[numbered[n] for n in nums], first=nums[0])


@contextlib.contextmanager
def building_shot(out: Path, label: str):
    """A temporary folder beside ``out`` to build a shot in, moved into place on success.

    An existing ``out`` is replaced, its ``corrections.usda`` carried over; on
    any failure the temporary folder is removed and ``out`` is left as it was.
    An existing shot is write-locked (:func:`fauna_usd.stage.lock.shot_lock`,
    verb ``label``) for the whole build: no other writer can be working on it.
    """
    from .stage.lock import shot_lock

    with shot_lock(out, label, missing_ok=True):
        yield from _build_beside(Path(out), label)


def _build_beside(out: Path, label: str):
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.{label}-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    try:
        yield tmp
        if out.exists():
            old_corr = out / "corrections.usda"
            if old_corr.is_file():
                shutil.copyfile(old_corr, tmp / "corrections.usda")
            trash = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, trash)
            os.replace(tmp, out)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _check_frames(seq: PlateSequence) -> tuple[int, int]:
    """Read every frame fully once; return the common size."""
    size = None
    for k, f in enumerate(seq.files):
        img = read_image(f)  # raises PlateError naming the file if truncated
        s = (img.shape[1], img.shape[0])
        if size is None:
            size = s
        elif s != size:
            raise PlateError(
                f"{f}: frame {seq.first + k} is {s[0]}x{s[1]}, expected "
                f"{size[0]}x{size[1]} like the first frame {seq.files[0].name}"
            )
    return size


def ingest(
    plates: str | Path,
    out: str | Path,
    *,
    model: str = "human",
    fps: float | None = None,
    units_per_pixel: float | None = None,
    frames: tuple[int, int] | None = None,
    force: bool = False,
    progress=None,
    mattes: str | Path | None = None,
) -> Path:
    """Create the shot ``out`` from ``plates``.

    Frame numbers follow the module's rule: a sequence keeps its file
    numbers, a video (or a single image) starts at 1.

    Parameters
    ----------
    plates : str or Path
        ``plates/f.####.png``, ``f.%04d.exr``, a folder of frames, or a video file.
    out : str or Path
        The shot folder to create.
    model : str
        Built-in model name (``human``, ``quadruped``) or the path of a model asset.
    fps : float, optional
        Frame rate; default the video's own rate, or 24 for image sequences.
    units_per_pixel : float, optional
        World units per pixel; default makes the plate :data:`DEFAULT_PLATE_HEIGHT` tall.
    frames : (int, int), optional
        Only the frames ``A..B`` (inclusive, in the plate's numbering); a video
        is decoded up to ``B`` and no further.
    force : bool
        Replace an existing shot folder (its corrections.usda is kept).
    progress : callable, optional
        Called as ``progress(done, total)`` while frames are copied.
    mattes : str or Path, optional
        A matte sequence (roto or keyer output; a pattern or folder like the
        plates, numbered like them) for every frame of the shot
        (:func:`fauna_usd.mattes.files.find_mattes`): copied to ``SHOT/mattes/``
        and recorded as the plate's ``fauna:matte``. Without ``frames`` the
        matte and plate frame counts must match.

    Returns
    -------
    Path
        The shot's ``shot.usda``.
    """
    from .models import asset_path
    from .stage.shot import create_shot

    out = Path(out)
    asset = asset_path(model)  # unknown model -> InputError before any work
    if out.exists() and not force:
        raise InputError(
            f"{out}: shot folder already exists (use --force to rebuild it; its corrections.usda is kept)"
        )
    if fps is not None and not 0 < fps < float("inf"):
        raise InputError(f"--fps must be positive and finite, got {fps}")
    seq = find_plates(plates)
    if frames is not None:
        seq = select_frames(seq, frames)
    with building_shot(out, "ingest") as tmp:
        plates_dir = tmp / "plates"
        plates_dir.mkdir()
        names = []
        if seq.video is not None:
            from .images import video_fps

            vfps = video_fps(seq.video)
            fps = fps or (vfps if vfps > 0 else 24.0)
            size = None
            total = None if seq.last is None else seq.last - seq.first + 1
            for k, frame in enumerate(iter_video(seq.video, start=seq.first - 1, stop=seq.last)):
                s = (frame.shape[1], frame.shape[0])
                size = size or s
                name = f"plates/{seq.video.stem}.{seq.first + k:04d}.png"
                write_image(tmp / name, frame)
                names.append(name)
                if progress:
                    progress(k + 1, total)
            if total is not None and len(names) < total:
                end = seq.first + len(names) - 1
                raise InputError(
                    f"--frames {seq.first}:{seq.last}: {seq.video} ends at frame {end}"
                    if names
                    else f"--frames {seq.first}:{seq.last}: {seq.video} has fewer than {seq.first} frames"
                )
        else:
            fps = fps or 24.0
            size = _check_frames(seq)
            pad = max(4, len(str(seq.first + len(seq.files) - 1)))
            for k, f in enumerate(seq.files):
                stem = re.sub(r"[._-]?\d+$", "", f.stem) or "frame"
                name = f"plates/{stem}.{seq.first + k:0{pad}d}{f.suffix.lower()}"
                try:
                    os.link(f, tmp / name)
                except OSError:
                    shutil.copyfile(f, tmp / name)
                names.append(name)
                if progress:
                    progress(k + 1, len(seq.files))
        w, h = size
        upp = DEFAULT_PLATE_HEIGHT / h if units_per_pixel is None else float(units_per_pixel)
        if not 0 < upp < float("inf"):
            raise InputError(f"--units-per-pixel must be positive, got {upp}")
        create_shot(
            tmp,
            names,
            width=w,
            height=h,
            fps=fps,
            model_asset=asset,
            units_per_pixel=upp,
            first_frame=seq.first,
        )
        if mattes is not None:
            from .mattes.files import find_mattes
            from .stage.mattes_io import copy_matte_files, write_setup_mattes

            span = range(seq.first, seq.first + len(names))
            files = find_mattes(mattes, span, (w, h), exact=frames is None)
            write_setup_mattes(tmp, dict(zip(span, copy_matte_files(tmp, files, span))))
    return out / "shot.usda"
