"""Regenerate sample_stages/ (dancer, playground, quadruped) from ../shared/data.

  python tools/make_samples.py [--data ../shared/data] [--out sample_stages] [--only dancer]

The samples are synthetic shots (fauna-usd synth) set up like the paper's two
results (section 4) plus a quadruped; setup only: run `fauna-usd track` on
them, then `fauna-usd eval SHOT --truth SHOT/truth.usda`. Needs the shared
motion files only here; the samples themselves are committed files.

Choices (from the paper's text, not tuned to any accuracy figure):

* dancer: CMU 05_02 (modern dance), motion frames 0..596 every 4th (30 fps,
  the rate of the paper's video), 150 frames before the pirouette (which
  starts about motion frame 600: the hips turn by less than 20 degrees up to
  there, then by 360); front view (the dancer faces the camera, her arms move
  in the image plane: the "largely planar" dance). One key pose (frame 1),
  eleven snakes, user points in 15 of the 150 frames (every 10th), only the
  neck snake with inverse kinematics (the neck segments form a chain of
  influence "chain"; every other segment "own").
* playground: CMU 01_01 (forward jumps, turn around), 64 frames taken every
  other frame of a 30 fps video of the take (every 8th motion frame,
  15 fps) from motion frame 700: a jump, then the turn; seen three-quarters
  from the side (view -60 degrees: the jumps run mostly across the image,
  right to left, the child's left side toward the camera, as the paper tracks
  the left limbs; from -90 the right leg and the thin trunk are hidden in frame 1). Four key poses (frames 1, 22, 43, 64), five snakes:
  one translates and orients the trunk, two on the left leg, one on the right
  leg, one on the left forearm moving the left arm by inverse kinematics
  (chain armL, influence "chain"); the right arm is left to the keys.
* quadruped: DeepMimic dog3d_trot (32 frames at 60 fps, one loop), front view
  (the dog trots along the image's X axis), keys at frames 1 and 17, the
  automatic snake choice (at most eight), user points every 8 frames.

Plates: JPEG (quality 92, like compressed footage) with mild noise for the
dancer; PNG without added noise for the others; blur 1 px, so all samples
stay well under 20 MB. The dancer's trunk, neck and head get adult widths
(:data:`ADULT_WIDTHS`), as a user sizes the model to the image (paper 3.3).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fauna_usd.mocap import load_motion, model_from_motion  # noqa: E402
from fauna_usd.synth import synth  # noqa: E402


def with_influence(model, chains: dict, chain_influence: set):
    """``model`` with segment chains renamed per ``chains`` and influence "chain"
    only on the chains in ``chain_influence`` ("own" elsewhere)."""
    h = model.hierarchy
    new_chains = tuple(chains.get(n, c) for n, c in zip(h.names, h.chains))
    infl = tuple("chain" if c in chain_influence and c else "own" for c in new_chains)
    return dataclasses.replace(
        model, hierarchy=dataclasses.replace(h, chains=new_chains, influence=infl, _index=None)
    )


def with_widths(model, widths: dict):
    """``model`` with the cross radii (metres) of the named segments' ellipsoids set, as a
    user sizes the model to the figure in the image (paper 3.3): mocap skeletons give
    bone lengths, not body widths, and a trunk sized from its short spine bones is a rod."""
    import numpy as np

    a, h = model.anatomy, model.hierarchy
    radii = a.radii.copy()
    for e, s in enumerate(a.segments):
        name = h.names[s]
        if name in widths:
            radii[e, 0], radii[e, 2] = widths[name]
    return dataclasses.replace(model, anatomy=dataclasses.replace(a, radii=np.asarray(radii)))


#: Trunk, neck and head widths of an adult (cross radii, metres: across, depth).
ADULT_WIDTHS = {
    "lowerback": (0.13, 0.10),
    "upperback": (0.14, 0.10),
    "thorax": (0.15, 0.11),
    "lowerneck": (0.05, 0.05),
    "upperneck": (0.05, 0.05),
    "head": (0.085, 0.10),
}


def dancer(data: Path, out: Path) -> Path:
    m = load_motion(data / "mocap/cmu/05_02.amc", data / "mocap/cmu/05.asf")
    model = with_influence(
        with_widths(model_from_motion(m, name="dancer"), ADULT_WIDTHS),
        {"lowerneck": "neck", "upperneck": "neck"},
        {"neck"},
    )
    segs = [
        "lowerback",
        "lowerneck",
        "head",
        "lhumerus",
        "lradius",
        "rhumerus",
        "rradius",
        "lfemur",
        "ltibia",
        "rfemur",
        "rtibia",
        # spares in case one of the above shows no visible edge at frame 1
        "upperback",
        "thorax",
        "upperneck",
        "lfoot",
        "rfoot",
    ]
    return synth(
        m,
        out / "dancer",
        start=0,
        count=150,
        step=4,
        size=(384, 288),
        keys_every=None,
        snake_segments=segs,
        max_snakes=11,
        snake_every=10,
        view="front",
        noise=0.01,
        blur=1.0,
        name="dancer",
        model=model,
        force=True,
        plate_format="jpg",
    )


def playground(data: Path, out: Path) -> Path:
    m = load_motion(data / "mocap/cmu/01_01.bvh")
    model = with_influence(model_from_motion(m, name="child"), {}, {"armL"})
    segs = ["Spine", "LeftUpLeg", "LeftLeg", "RightUpLeg", "LeftForeArm"]
    settings = {"Spine": {"translate": True}}
    return synth(
        m,
        out / "playground",
        start=700,
        count=64,
        step=8,
        size=(320, 240),
        keys_every=21,
        snake_segments=segs,
        max_snakes=5,
        snake_settings=settings,
        view="-60",
        noise=0.0,
        blur=1.0,
        name="child",
        model=model,
        force=True,
    )


def quadruped(data: Path, out: Path) -> Path:
    m = load_motion(data / "mocap/deepmimic/motions/dog3d_trot.txt")
    return synth(
        m,
        out / "quadruped",
        start=0,
        step=1,
        size=(320, 240),
        keys_every=16,
        max_snakes=8,
        snake_every=8,
        view="front",
        noise=0.0,
        blur=1.0,
        name="dog",
        force=True,
    )


def _shared_data() -> Path:
    for up in REPO.parents:
        if (up / "shared" / "data").is_dir():
            return up / "shared" / "data"
    return REPO.parent / "shared" / "data"


SAMPLES = {"dancer": dancer, "playground": playground, "quadruped": quadruped}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=_shared_data())
    p.add_argument("--out", type=Path, default=REPO / "sample_stages")
    p.add_argument("--only", choices=sorted(SAMPLES))
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    for name, make in SAMPLES.items():
        if a.only and name != a.only:
            continue
        (a.out / name / "corrections.usda").unlink(missing_ok=True)  # samples ship clean
        root = make(a.data, a.out)
        shutil.rmtree(root.parent / "__pycache__", ignore_errors=True)
        print(f"wrote {root}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
