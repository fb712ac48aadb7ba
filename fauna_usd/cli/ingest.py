"""Create a shot from a plate: an image sequence, a folder of frames or a video.

  fauna-usd ingest plates/f.####.png --out shots/sh010 --model human --fps 24
  fauna-usd ingest plates/ --out shots/sh010_cut --frames 3:10
  fauna-usd ingest clip.mp4 --out shots/clip --frames 5:12
  fauna-usd ingest plates/f.####.png --out shots/sh010_roto --mattes roto/m.####.png

PLATES is a pattern (plates/f.####.png, f.%04d.exr), a folder of numbered
frames, or a video file (decoded with OpenCV, frames written as PNG with
OpenImageIO). The shot is the layer stack shot.usda > corrections.usda,
solve.usda, setup.usda, with the frames under plates/.

Frame numbers: an image sequence (pattern or folder) keeps its file numbers
(f.1001.exr is frame 1001, f.0000.jpg frame 0); a video starts at frame 1
(its first decoded frame), and so does a single image. --frames A:B is
inclusive in these numbers, like track --frames, and the shot keeps them
(a video's --frames 5:12 gives shot frames 5..12). Frames after B are
never read; a video's frames before A are decoded but not converted or written.

--mattes PATTERN (optional): the subject's mattes (a roto or keyer output,
1 subject, 0 background: the file's alpha channel if it has one, else its
first channel), numbered like the plate's frames (a video's from 1), one
for every frame of the shot and of the plate's size; without --frames the
counts must match. They are copied to SHOT/mattes/ and recorded as the
plate's fauna:matte; the snakes' edge term then prefers their outline
(fauna:prep:matteWeight). `fauna-usd matte` adds or makes mattes later.
"""

from __future__ import annotations

from ..ingest import ingest
from ._common import Progress, bounded_float, frame_range, parser, path_text, positive_float
from ._outputs import check_new_shot_dir

#: Highest --fps accepted.
MAX_FPS = 1000.0


def main(argv=None) -> int:
    p = parser(__name__, __doc__)
    p.add_argument(
        "plates", type=path_text, metavar="PLATES", help="image-sequence pattern, folder or video file"
    )
    p.add_argument("--out", type=path_text, required=True, metavar="SHOT_DIR", help="shot folder to create")
    p.add_argument(
        "--model",
        type=path_text,
        default="human",
        help="built-in model (human, quadruped) or path of a model asset (default human)",
    )
    p.add_argument("--fps", type=positive_float(max=MAX_FPS), help="frame rate (default: the video's, or 24)")
    p.add_argument(
        "--units-per-pixel",
        type=bounded_float(min=1e-6, max=100.0),
        help="world units (metres) per pixel (default: plate 2.4 m tall)",
    )
    p.add_argument(
        "--frames",
        type=frame_range,
        metavar="A:B",
        help="only frames A..B, inclusive, in the plate's numbering (default: all)",
    )
    p.add_argument(
        "--force", action="store_true", help="rebuild an existing shot folder (its corrections.usda is kept)"
    )
    p.add_argument(
        "--mattes",
        type=path_text,
        metavar="PATTERN",
        help="matte sequence of the subject, numbered like the plates (optional)",
    )
    a = p.parse_args(argv)
    check_new_shot_dir(a.out, option="--out", force=a.force)
    root = ingest(
        a.plates,
        a.out,
        model=a.model,
        fps=a.fps,
        units_per_pixel=a.units_per_pixel,
        frames=a.frames,
        force=a.force,
        progress=Progress("ingest"),
        mattes=a.mattes,
    )
    print(f"wrote {root}")
    return 0
