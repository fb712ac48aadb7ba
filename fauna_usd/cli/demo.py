"""Run the main job end to end on a bundled sample and print what it wrote.

  fauna-usd demo [--sample figure1] [--out fauna_demo]

Ingests the sample's plates into a fresh shot under --out, validates it and
prints its summary. (The tracker steps join this verb as they land.)
"""
from __future__ import annotations

import shutil
from pathlib import Path

from ..errors import InputError
from ._common import parser

SAMPLES = Path(__file__).resolve().parents[2] / "sample_stages"


def main(argv=None) -> int:
    from . import info, validate
    from ..ingest import ingest

    p = parser(__name__, __doc__)
    p.add_argument("--sample", default="figure1", help="sample under sample_stages/ (default figure1)")
    p.add_argument("--out", default="fauna_demo", help="output folder (default ./fauna_demo)")
    a = p.parse_args(argv)
    sample = SAMPLES / a.sample
    if not (sample / "plates").is_dir():
        have = sorted(d.name for d in SAMPLES.iterdir() if (d / "plates").is_dir()) if SAMPLES.is_dir() else []
        raise InputError(f"no sample {a.sample!r} with plates/ under {SAMPLES}; samples: {have}")
    out = Path(a.out)
    shot_dir = out / a.sample
    if shot_dir.exists():
        shutil.rmtree(shot_dir)
    print(f"== ingest {sample / 'plates'}")
    ingest(sample / "plates", shot_dir, model="human")
    print("== validate")
    rc = validate.main([str(shot_dir), "--quiet"])
    print("== info")
    info.main([str(shot_dir)])
    print(f"\nwrote {shot_dir}/shot.usda (open it in usdview with "
          f"PXR_PLUGINPATH_NAME set to the output of: python -c "
          f"\"import fauna_usd.schema as s; print(s.plugin_path())\")")
    return rc
