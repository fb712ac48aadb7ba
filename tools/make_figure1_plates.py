#!/usr/bin/env python3
"""Write the bundled plate sequence ``sample_stages/figure1/plates``.

A two-segment figure like the paper's Figure 1 (a root ellipse and a child
ellipse hinged at its end) translating and bending over a textured
background, drawn with OpenCV and written with OpenImageIO. Deterministic.
Its true motion is recorded in ``sample_stages/figure1/truth.json``.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "sample_stages" / "figure1"
W, H, N = 160, 120, 24


def main() -> int:
    from fauna_usd.images import write_image

    rng = np.random.default_rng(11)
    (OUT / "plates").mkdir(parents=True, exist_ok=True)
    yy, xx = np.mgrid[0:H, 0:W]
    background = (0.25 + 0.08 * np.sin(xx / 5.0)[..., None] * np.cos(yy / 7.0)[..., None]
                  + 0.05 * rng.random((H, W, 3))).astype(np.float32)
    truth = []
    for k in range(N):
        t = k / (N - 1)
        root = np.array([50.0 + 30.0 * t, 60.0 + 6.0 * np.sin(2 * np.pi * t)])
        a0 = np.radians(10.0 + 20.0 * t)          # root segment angle (image, x right y down)
        a1 = a0 + np.radians(40.0 * np.sin(np.pi * t))  # child angle
        L0, L1 = 40.0, 34.0
        d0 = np.array([np.cos(a0), np.sin(a0)])
        joint = root + L0 * d0
        d1 = np.array([np.cos(a1), np.sin(a1)])
        img = background.copy()
        c0 = root + 0.5 * L0 * d0
        c1 = joint + 0.5 * L1 * d1
        cv2.ellipse(img, (tuple(np.round(c0 * 16).astype(int))), (int(L0 / 2 * 16), int(9 * 16)),
                    np.degrees(a0), 0, 360, (0.9, 0.75, 0.4), -1, cv2.LINE_AA, 4)
        cv2.ellipse(img, (tuple(np.round(c1 * 16).astype(int))), (int(L1 / 2 * 16), int(7 * 16)),
                    np.degrees(a1), 0, 360, (0.85, 0.45, 0.35), -1, cv2.LINE_AA, 4)
        img = np.clip(img + 0.02 * rng.standard_normal(img.shape), 0, 1).astype(np.float32)
        write_image(OUT / "plates" / f"figure1.{k + 1:04d}.png", img)
        truth.append({"frame": k + 1, "root_px": root.tolist(), "angle0_deg": float(np.degrees(a0)),
                      "angle1_deg": float(np.degrees(a1))})
    (OUT / "truth.json").write_text(json.dumps(truth, indent=1) + "\n")
    print(f"wrote {N} frames to {OUT / 'plates'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
