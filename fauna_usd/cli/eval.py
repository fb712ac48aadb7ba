"""Measure a shot's solved motion against its ground truth (synthetic shots).

  fauna-usd eval shots/syn01 --truth shots/syn01/truth.usda
  fauna-usd eval shots/syn01 --truth shots/syn01/truth.usda --json report.json --plot errors.png

Prints the mean per-joint position error (mm, from metersPerUnit), angle error
(degrees, world orientation of each segment) and 2D joint error (pixels, on the
plate), over the frames solve.usda holds, and the same for the poses
interpolated from the key poses alone (the baseline); after fauna-usd filter,
also for the filtered curves (what export --filtered hands off). --json writes every
figure (overall, maxima, per frame, per joint); --plot a PNG of the per-frame
errors, track against keys.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputError
from ._common import add_shot, parser, path_text
from ._outputs import check_output_file


def main(argv=None) -> int:
    from ..evaluate import METRICS, plot_errors
    from ..stage.eval_io import evaluate_shot
    from ..stage.shot import Shot

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--truth", type=path_text, required=True, help="truth.usda written by fauna-usd synth")
    p.add_argument("--json", type=path_text, metavar="OUT", help="write all figures as JSON")
    p.add_argument("--plot", type=path_text, metavar="OUT.png", help="write a PNG of per-frame errors")
    a = p.parse_args(argv)
    shot = Shot.open(a.shot)
    truth = Path(a.truth).expanduser().resolve()
    outs = []
    for opt, path in (("--json", a.json), ("--plot", a.plot)):
        if path:
            real = check_output_file(path, option=opt, shot=shot)
            if real == truth:
                raise InputError(f"{opt} {path} is the --truth layer; choose another file")
            if real in outs:
                raise InputError(f"--json {a.json} and --plot {a.plot} are the same file")
            outs.append(real)
    report = evaluate_shot(a.shot, a.truth)
    for label in ("track", "filtered", "keys"):
        part = report[label]
        if part is None:
            if label == "filtered" and report.get("filter") == "stale":
                print(
                    "filtered stale: frames were tracked again after fauna-usd filter; "
                    "run it again to measure the filtered curves"
                )
            elif label != "filtered":
                print(
                    f"{label:8s} no "
                    f"{'solved frames (run fauna-usd track)' if label == 'track' else 'key poses'}"
                )
            continue
        figs = "  ".join(
            f"{k.split('_')[0]} {part['overall'][k]:8.3f} {u} (max {part['max'][k]:.3g})"
            for k, u in METRICS.items()
        )
        extra = f"  ({report['filter']})" if label == "filtered" else ""
        print(f"{label:8s} {len(part['frames']):4d} frames  {figs}{extra}")
    if a.json:
        Path(a.json).write_text(json.dumps(report, indent=1))
        print(f"wrote {a.json}")
    if a.plot:
        plot_errors(report, a.plot)
        print(f"wrote {a.plot}")
    return 0
