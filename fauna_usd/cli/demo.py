"""Run the main job end to end on a bundled sample and print what it wrote.

  fauna-usd demo --sample quadruped --out fauna_demo --frames 1:4

Without options: the dancer, every frame, into ./fauna_demo (about 35 s).
Copies the sample shot (sample_stages/<sample>) to --out, then: validate,
track (every frame, results to solve.usda), filter (Gaussian on the rotation
group), export (UsdSkel + BVH for DCC tools), preview (overlays, an mp4,
motion-curve plots) and eval (errors against the sample's ground truth,
with key-pose interpolation alone as the baseline). Prints a summary and
the paths of everything it wrote.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from ..errors import InputError
from ._common import frame_range, name_arg, parser, path_text
from ._outputs import check_output_dir

SAMPLES = Path(__file__).resolve().parents[2] / "sample_stages"


def main(argv=None) -> int:
    from . import eval as eval_verb
    from . import export, filter, info, preview, track, validate

    p = parser(__name__, __doc__)
    p.add_argument(
        "--sample", type=name_arg, default="dancer", help="sample under sample_stages/ (default dancer)"
    )
    p.add_argument("--out", type=path_text, default="fauna_demo", help="output folder (default ./fauna_demo)")
    p.add_argument("--frames", type=frame_range, metavar="A:B", help="track only these frames")
    a = p.parse_args(argv)
    frames = f"{a.frames[0]}:{a.frames[1]}" if a.frames else None
    sample = SAMPLES / a.sample
    if not (sample / "shot.usda").is_file():
        have = (
            sorted(d.name for d in SAMPLES.iterdir() if (d / "shot.usda").is_file())
            if SAMPLES.is_dir()
            else []
        )
        raise InputError(f"no sample shot {a.sample!r} under {SAMPLES}; samples: {have}")
    out = check_output_dir(a.out, option="--out", create=True)
    shot = out / a.sample
    if shot.exists():
        shutil.rmtree(shot)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copytree(sample, shot)
    t0 = time.perf_counter()
    steps = [
        ("validate", validate.main, [str(shot), "--quiet"]),
        ("info", info.main, [str(shot)]),
        ("track", track.main, [str(shot)] + (["--frames", frames] if frames else [])),
        ("filter", filter.main, [str(shot), "--gaussian", "1.5"]),
        (
            "export",
            export.main,
            [
                str(shot),
                "--skel",
                str(out / f"{a.sample}_skel.usda"),
                "--bvh",
                str(out / f"{a.sample}.bvh"),
                "--filtered",
            ],
        ),
        (
            "preview",
            preview.main,
            [str(shot), "--out", str(out / "preview")] + (["--frames", frames] if frames else []),
        ),
    ]
    if (shot / "truth.usda").is_file():
        steps.append(
            (
                "eval",
                eval_verb.main,
                [
                    str(shot),
                    "--truth",
                    str(shot / "truth.usda"),
                    "--json",
                    str(out / "eval.json"),
                    "--plot",
                    str(out / "eval.png"),
                ],
            )
        )
    for name, fn, args in steps:
        print(f"\n== {name}")
        rc = fn(args)
        if rc:
            print(f"demo: {name} failed (exit {rc})")
            return rc
    print(
        f"\ndemo done in {time.perf_counter() - t0:.0f} s. Wrote:\n"
        f"  {shot}/shot.usda   (open in usdview; solve.usda holds the track)\n"
        f"  {out / (a.sample + '_skel.usda')}   (UsdSkel for Blender, Maya, Houdini)\n"
        f"  {out / (a.sample + '.bvh')}\n"
        f"  {out / 'preview'}/   (overlay.####.png, overlay.mp4, curves_*.png)\n"
        + (
            f"  {out / 'eval.json'}, {out / 'eval.png'}   (accuracy against the truth)\n"
            if (shot / "truth.usda").is_file()
            else ""
        )
    )
    return 0
