"""Occlusion speed: rendered visibility (pyrender SEG through EGL) against the analytic check.

The built-in human on a 640x480 plate (0.005 m a pixel), 100 anchors on its
ellipsoids, 60 animated frames (the right arm swings across the chest, so
node poses change every frame). Prints milliseconds per frame for

* render + readback of the anchors' pixels (``VisibilityRenderer.visibility``),
* render + full-frame readback and decode (``surface_image``, for previews),
* the analytic ray/ellipsoid check (``analytic_visibility``),

and their ratio, all measured in this run. Usage::

    PYTHONPATH=. python benchmarks/occlusion_speed.py [--frames 60] [--anchors 100]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fauna_usd import occlusion as occ
from fauna_usd import rotations as rot
from fauna_usd.kinematics import forward_kinematics, to_world
from fauna_usd.models import builtin_model
from fauna_usd.projection import ImagePlane


def poses(model, frames):
    h = model.hierarchy
    _, q = h.rest_pose()
    q = np.repeat(q[None], frames, axis=0)
    theta = np.radians(np.linspace(0.0, 150.0, frames))
    q[:, h.index("upperArmR")] = rot.multiply(
        rot.from_axis_angle(np.array([0.0, 1, 0]), theta),
        rot.from_axis_angle(np.array([0.0, 0, 1]), np.radians(30.0)),
    )
    return forward_kinematics(h, q, np.tile([0.0, -0.9, 0.0], (frames, 1)))


def anchors(model, count, rng):
    a = model.anatomy
    e = rng.integers(0, len(a), count)
    u = rng.normal(size=(count, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u[:, 2] = np.abs(u[:, 2])
    local = rot.rotate(a.orientations[e], u * a.radii[e]) + a.centers[e]
    return a.segments[e], local


def per_frame_ms(fn, frames, repeat=3):
    """Best of ``repeat`` passes over all frames, milliseconds per frame."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for f in range(frames):
            fn(f)
        best = min(best, (time.perf_counter() - t0) / frames * 1e3)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--anchors", type=int, default=100)
    args = ap.parse_args(argv)
    model = builtin_model("human")
    plane = ImagePlane(640, 480, 0.005)
    wr, wp = poses(model, args.frames)
    segs, local = anchors(model, args.anchors, np.random.default_rng(0))
    pts = np.stack([to_world(wr[f], wp[f], segs, local) for f in range(args.frames)])

    t0 = time.perf_counter()
    renderer = occ.VisibilityRenderer(model, plane)
    setup_ms = (time.perf_counter() - t0) * 1e3
    with renderer:
        renderer.visibility(wr[0], wp[0], segs, pts[0])  # warm-up: shaders, buffers
        ms_render = per_frame_ms(lambda f: renderer.visibility(wr[f], wp[f], segs, pts[f]), args.frames)
        ms_full = per_frame_ms(lambda f: renderer.surface_image(wr[f], wp[f]), args.frames)
        agree = np.mean(
            [
                np.mean(
                    renderer.visibility(wr[f], wp[f], segs, pts[f])
                    == occ.analytic_visibility(model, wr[f], wp[f], plane, segs, pts[f])
                )
                for f in range(args.frames)
            ]
        )
    ms_analytic = per_frame_ms(
        lambda f: occ.analytic_visibility(model, wr[f], wp[f], plane, segs, pts[f]), args.frames
    )
    print(
        f"human, {len(model.anatomy)} ellipsoids, {plane.width}x{plane.height} plate, "
        f"{args.anchors} anchors, {args.frames} frames; icosphere subdivisions "
        f"{renderer.subdivisions} (tessellation error {renderer.error_pixels:.2f} px); "
        f"renderer setup {setup_ms:.0f} ms"
    )
    print(f"rendered visibility (render + anchor readback): {ms_render:7.2f} ms/frame")
    print(f"rendered full ID + depth image (preview):       {ms_full:7.2f} ms/frame")
    print(f"analytic ray/ellipsoid visibility:              {ms_analytic:7.2f} ms/frame")
    print(f"ratio rendered / analytic:                      {ms_render / ms_analytic:7.1f}x")
    print(f"rendered and analytic agree on {100 * agree:.2f}% of point-frames")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
