"""Synthetic shots with known truth, from motion-capture clips (evaluation of sections 3-4).

:func:`synth` renders the ellipsoid model of a motion (one segment per
joint, :func:`fauna_usd.mocap.model_from_motion`) moving with the motion
into a plate sequence (pyrender, shaded coloured ellipsoids over a
cluttered, textured background, with a mild blur and noise), and sets the
shot up the way a user would: key poses every ``keys_every`` frames taken
from the motion, fsnakes placed automatically on visible segment edges
(:func:`fauna_usd.autosnakes.place_snakes`) in the "snake frames", anchored in
the anchor frames (the key frames among them). The ground truth goes to
``SHOT_DIR/truth.usda`` (:func:`fauna_usd.stage.synth_io.write_truth`), a stage
of its own outside the shot's layer stack; the shot holds no trace of the
motion file. Rendering goes through :mod:`fauna_usd.render`, every USD write
through :mod:`fauna_usd.stage`; this module imports no ``pxr``.

Placement rule (documented, not tuned)
--------------------------------------
The camera looks down world -Z; world Y is up, as the motion's own Y. The
motion is first turned about Y by the view angle (``front`` 0 deg: motion
+X right, motion +Z toward the camera; ``side`` 90 deg: motion +Z right; any other angle
in degrees;
``auto``: of the two, the one with the smaller spread of the clip's joints
along the viewing axis, i.e. the view in which the motion is most planar).
The plate is then scaled so the clip's XY bounding box of all joints over
all frames, padded by the largest ellipsoid radius, fills the plate less a
``margin`` fraction on every side, and centred; world Z is shifted so the
clip's mean root depth is 0. So, in metres::

    truth_world = R_y(view) @ (motion_positions * scale) + offset

with ``scale`` the motion's metres per file unit and ``offset`` recorded in
``truth.usda``'s customLayerData (with the source file name, first motion
frame, step, view angle).

Honest variants (documented, not tuned)
---------------------------------------
``proportions = P`` renders a **body** whose segments differ from the
tracker's model: seeded per-segment length and width scales uniform in
``[1 - P, 1 + P]`` (:func:`fauna_usd.proportions.random_proportions`, left/right
pairs equal, applied by :func:`fauna_usd.proportions.scale_model`). The shot
gets the unscaled model; the user points are drawn on the body's edges and
anchored with the shot's model; ``truth.usda`` holds the body (its factors in
the customLayerData ``lengthScales`` / ``widthScales``), so ``fauna-usd eval``
compares true joint positions. The plate is placed from the body's joints.

``perspective = MM`` renders through a pinhole lens of that 35 mm-equivalent
focal length (:class:`fauna_usd.render.PerspectiveLens`, same scale as the
orthographic plate at world ``Z = 0``) while the shot, its camera and the
tracker stay orthographic. The user points are the body's orthographic edge
points lifted to the depth of their segment's axis and projected through the
lens (where a user would see those edges). The truth stays the 3D joints.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from . import rotations as rot
from .errors import InputError
from .kinematics import Model, forward_kinematics

#: View angles (degrees about world Y) by name; any angle in degrees is accepted too.
VIEWS = {"front": 0.0, "side": 90.0}
#: Default plate margin, fraction of the plate size on every side.
DEFAULT_MARGIN = 0.08
#: Default Gaussian blur of the plates, pixels (softens aliasing; keeps PNGs small).
DEFAULT_BLUR = 0.7
#: Default standard deviation of the added Gaussian noise, 0..1 intensity.
DEFAULT_NOISE = 0.01


def view_quaternion(angle_deg: float) -> np.ndarray:
    """Rotation about world +Y by ``angle_deg`` degrees, (x, y, z, w)."""
    return rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.radians(angle_deg))


def choose_view(positions_m: np.ndarray) -> str:
    """``front`` or ``side``: the view whose depth axis has the smaller spread of
    the joints ``(F, J, 3)`` (motion frame) over the clip."""
    p = positions_m.reshape(-1, 3)
    spread = {name: np.std(rot.rotate(view_quaternion(a), p)[:, 2]) for name, a in VIEWS.items()}
    return min(spread, key=spread.get)


def placement(
    positions_m: np.ndarray, width: int, height: int, *, pad: float = 0.0, margin: float = DEFAULT_MARGIN
) -> tuple[float, np.ndarray]:
    """Units per pixel and world offset that fit joints ``(F, J, 3)`` (viewed frame) in the plate.

    See the module notes. Returns ``(units_per_pixel, offset (3,))``.
    """
    if not 0.0 <= margin < 0.5:
        raise InputError(f"margin must be a fraction in [0, 0.5), got {margin}")
    p = positions_m.reshape(-1, 3)
    lo, hi = p[:, :2].min(axis=0) - pad, p[:, :2].max(axis=0) + pad
    span = np.maximum(hi - lo, 1e-6)
    upp = float(max(span[0] / (width * (1 - 2 * margin)), span[1] / (height * (1 - 2 * margin))))
    offset = np.zeros(3)
    offset[:2] = -(lo + hi) / 2
    offset[2] = -float(positions_m[:, 0, 2].mean())
    return upp, offset


def motion_poses(
    motion, model: Model, frames: np.ndarray, view_deg: float, offset: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """True poses of ``model`` at motion ``frames``, placed in the shot's world.

    Returns ``(root xformOp:translate (T, 3), rotations (T, N, 4))``: the root's
    world position (rest offset included) and local rotations, world units (metres).
    """
    from .mocap import pose_from_motion

    tr, r = pose_from_motion(motion, np.asarray(frames, int))
    q = view_quaternion(view_deg)
    root = model.hierarchy.rest_offsets[0] + tr
    root = rot.rotate(q, root) + offset
    r = r.copy()
    r[:, 0] = rot.multiply(np.broadcast_to(q, r[:, 0].shape), r[:, 0])
    return root, r


def fk_root(model: Model, root_xform: np.ndarray, rotations: np.ndarray):
    """Forward kinematics from root xformOp:translate values (rest offset included)."""
    return forward_kinematics(
        model.hierarchy, rotations, np.asarray(root_xform) - model.hierarchy.rest_offsets[0]
    )


def _source_names(source: str) -> str:
    return " + ".join(Path(s.strip()).name for s in source.split(" + "))


def synth(
    motion,
    out,
    *,
    start: int = 0,
    count: int | None = None,
    step: int = 1,
    size: tuple = (320, 240),
    keys_every: int | None = None,
    snakes: str = "auto",
    snake_segments=None,
    max_snakes: int | None = None,
    snake_every: int | None = None,
    snake_settings: dict | None = None,
    view: str = "front",
    margin: float = DEFAULT_MARGIN,
    blur: float = DEFAULT_BLUR,
    noise: float = DEFAULT_NOISE,
    seed: int = 0,
    name: str = "creature",
    model: Model | None = None,
    force: bool = False,
    progress=None,
    plate_format: str = "png",
    proportions: float = 0.0,
    perspective: float | None = None,
) -> Path:
    """Write a synthetic shot ``out`` from ``motion`` (a :class:`fauna_usd.mocap.Motion`).

    Parameters
    ----------
    motion : Motion
    out : path
        Shot folder to create (refused if it exists, unless ``force``; an
        existing ``corrections.usda`` is kept).
    start, count, step : int
        Motion frames ``start + k * step`` for ``k < count`` become shot frames
        ``1 + k`` (default: every ``step``-th frame from ``start`` to the end).
        The shot's rate is ``motion.fps / step``.
    size : (int, int)
        Plate width and height, pixels.
    keys_every : int, optional
        Key poses (all segments and the root) at frames ``1, 1 + M, 1 + 2M, ...``
        (default: only frame 1).
    snakes : "auto" or "none"
        Place fsnakes automatically (:func:`fauna_usd.autosnakes.plan_snakes`).
    snake_segments : sequence of str, optional
        Segments that get a snake, in priority order (default: the automatic choice).
    max_snakes : int, optional
    snake_every : int, optional
        Snake frames (user points) ``1, 1 + P, ...`` besides the key frames
        (default: the key frames only). Points there come from the true pose
        (the user draws on the visible edges); anchors are set in the key frames.
    snake_settings : dict, optional
        ``{segment name: {"translate": bool, "in_plane": bool, "out_of_plane": bool}}``.
        Default: the snake on the most proximal segment translates, all rotate
        in the image plane, none out of it.
    view : "front", "side", "auto" or an angle (degrees, str or float)
        See the module notes; an angle turns the motion about world Y by that
        much (``-90``: motion +Z to the left, the other side of a subject seen).
    plate_format : {"png", "jpg", "exr"}
        File format of the plates (jpg: quality :data:`fauna_usd.images.JPEG_QUALITY`,
        like compressed footage; png and exr are lossless).
    margin, blur, noise, seed
        Placement margin (fraction), plate blur (pixels, 0: none), noise standard
        deviation (0..1), random seed of background and noise.
    name : str
        Model name in the shot.
    model : Model, optional
        Use this model (its segments must be the motion's) instead of
        ``model_from_motion(motion)``, e.g. with other influence settings.
    progress : callable, optional
        ``progress(done, total)`` while frames render.
    proportions : float
        ``P`` in [0, 1): the rendered body's segment lengths and widths differ
        from the shot's model by factors in ``[1 - P, 1 + P]`` (module notes;
        drawn with ``seed``). 0: the body is the model.
    perspective : float, optional
        Render through a perspective lens of this 35 mm-equivalent focal
        length, millimetres (module notes); None: orthographic.

    Returns
    -------
    Path
        The shot's ``shot.usda``.
    """
    from .mocap import joint_positions, model_from_motion

    if plate_format not in ("png", "jpg", "exr"):
        raise InputError(f"plate format {plate_format!r}: expected png, jpg or exr")
    out = Path(out)
    width, height = (int(v) for v in size)
    if width < 16 or height < 16:
        raise InputError(f"--size must be at least 16x16 pixels, got {width}x{height}")
    if step < 1:
        raise InputError(f"--step must be at least 1, got {step}")
    if not 0 <= start < motion.n_frames:
        raise InputError(f"--start {start} is outside the motion's frames 0..{motion.n_frames - 1}")
    avail = (motion.n_frames - 1 - start) // step + 1
    count = avail if count is None else int(count)
    if not 1 <= count <= avail:
        raise InputError(f"--count {count}: from frame {start} every {step} the motion has {avail} frames")
    if keys_every is not None and keys_every < 1:
        raise InputError(f"--keys-every must be at least 1, got {keys_every}")
    if snake_every is not None and snake_every < 1:
        raise InputError(f"--snake-every must be at least 1, got {snake_every}")
    if snakes not in ("auto", "none"):
        raise InputError(f"--snakes must be 'auto' or 'none', got {snakes!r}")
    if view not in ("auto",) + tuple(VIEWS):
        try:
            float(view)
        except (TypeError, ValueError):
            raise InputError(
                f"--view must be front, side, auto or an angle in degrees; got {view!r}"
            ) from None
    if blur < 0 or noise < 0:
        raise InputError(f"blur and noise must not be negative, got {blur}, {noise}")
    if not 0.0 <= proportions < 1.0:
        raise InputError(f"--proportions must be a fraction in [0, 1), got {proportions}")
    if perspective is not None and not perspective > 0:
        raise InputError(f"--perspective must be a focal length in millimetres > 0, got {perspective}")
    if out.exists() and not force:
        raise InputError(
            f"{out}: shot folder already exists (use --force to rebuild it; its corrections.usda is kept)"
        )

    model = model or model_from_motion(motion, name=name)
    if len(model.hierarchy) != len(motion):
        raise InputError(
            f"model {model.name!r} has {len(model.hierarchy)} segments, the motion {len(motion)} joints"
        )
    mframes = start + step * np.arange(count)
    shot_frames = 1 + np.arange(count)
    pos_m = joint_positions(motion, mframes, metres=True)
    view_name = choose_view(pos_m) if view == "auto" else str(view)
    view_deg = VIEWS[view_name] if view_name in VIEWS else float(view_name)
    body, scales = model, None
    if proportions > 0:
        from .proportions import random_proportions, scale_model

        scales = random_proportions(model.hierarchy.names, proportions, seed=seed)
        body = scale_model(model, *scales)
        root0, rots0 = motion_poses(motion, body, mframes, view_deg, np.zeros(3))
        viewed = fk_root(body, root0, rots0)[1]
    else:
        viewed = rot.rotate(view_quaternion(view_deg), pos_m)
    pad = float(body.anatomy.radii.max()) if len(body.anatomy) else 0.0
    upp, offset = placement(viewed, width, height, pad=pad, margin=margin)
    root_x, rots = motion_poses(motion, model, mframes, view_deg, offset)

    key_frames = shot_frames[::keys_every] if keys_every else shot_frames[:1]
    snake_frames = sorted(
        set(key_frames.tolist()) | (set(shot_frames[::snake_every].tolist()) if snake_every else set())
    )

    from .ingest import building_shot
    from .stage.synth_io import write_truth

    with building_shot(out, "synth") as tmp:
        (tmp / "plates").mkdir()
        names = _render_plates(
            body,
            root_x,
            rots,
            tmp,
            width,
            height,
            upp,
            blur=blur,
            noise=noise,
            seed=seed,
            progress=progress,
            ext=plate_format,
            focal_mm=perspective,
        )
        _write_shot(tmp, names, model, width=width, height=height, fps=motion.fps / step, upp=upp)
        info = {
            "sourceFile": _source_names(motion.source),
            "start": int(start),
            "step": int(step),
            "count": int(count),
            "offset": [float(v) for v in offset],
            "scale": float(motion.unit_scale),
            "view": view_name,
            "viewAngleDegrees": float(view_deg),
        }
        if scales is not None:
            info.update(
                proportions=float(proportions),
                lengthScales=[float(v) for v in scales[0]],
                widthScales=[float(v) for v in scales[1]],
            )
        if perspective is not None:
            info["perspectiveMm"] = float(perspective)
        write_truth(tmp / "truth.usda", body, shot_frames, root_x, rots, fps=motion.fps / step, info=info)
        _setup_shot(
            tmp,
            model,
            shot_frames,
            root_x,
            rots,
            key_frames,
            snake_frames,
            snakes=snakes,
            snake_segments=snake_segments,
            max_snakes=max_snakes,
            snake_settings=snake_settings or {},
            body=body,
            focal_mm=perspective,
        )
    return out / "shot.usda"


def _render_plates(
    model,
    root_x,
    rots,
    folder,
    width,
    height,
    upp,
    *,
    blur,
    noise,
    seed,
    progress,
    ext: str = "png",
    focal_mm: float | None = None,
) -> list:
    import cv2

    from .images import write_image
    from .projection import ImagePlane
    from .render import PerspectiveLens, ShadedRenderer, cluttered_background

    plane = ImagePlane(width, height, upp)
    lens = None if focal_mm is None else PerspectiveLens(plane, float(focal_mm))
    bg = cluttered_background(width, height, seed=seed)
    rng = np.random.default_rng(seed + 1)
    wr, wp = fk_root(model, root_x, rots)
    names = []
    with ShadedRenderer(model, plane, lens=lens) as renderer:
        for k in range(len(root_x)):
            rgb, mask = renderer.render(wr[k], wp[k])
            img = np.where(mask[..., None], rgb, bg)
            if blur > 0:
                img = cv2.GaussianBlur(img, (0, 0), blur)
            if noise > 0:
                img = img + rng.normal(0.0, noise, img.shape).astype(np.float32)
            name = f"plates/f.{k + 1:04d}.{ext}"
            write_image(folder / name, np.clip(img, 0.0, 1.0))
            names.append(name)
            if progress:
                progress(k + 1, len(root_x))
    return names


def _write_shot(folder: Path, names, model, *, width, height, fps, upp) -> None:
    from .stage.model_io import write_model_asset
    from .stage.shot import create_shot

    with tempfile.TemporaryDirectory() as td:
        asset = Path(td) / "model.usda"
        write_model_asset(model, asset)
        create_shot(
            folder,
            names,
            width=width,
            height=height,
            fps=fps,
            model_asset=asset,
            units_per_pixel=upp,
            first_frame=1,
            meters_per_unit=1.0,
        )


def _perspective_points(body, plane, focal_mm):
    """``to_plate`` of :func:`fauna_usd.autosnakes.place_snakes` for a perspective plate:
    orthographic edge points lifted to their segment axis's depth, seen through the lens."""
    from .autosnakes import designated_anchors
    from .kinematics import to_world
    from .render import PerspectiveLens

    lens = PerspectiveLens(plane, float(focal_mm))

    def to_plate(pts, wr, wp, seg):
        local = designated_anchors(body, wr, wp, plane, pts, seg)
        world = to_world(wr, wp, np.full(len(pts), seg), local)
        return lens.world_to_pixels(world)

    return to_plate


def _setup_shot(
    folder,
    model,
    frames,
    root_x,
    rots,
    key_frames,
    snake_frames,
    *,
    snakes,
    snake_segments,
    max_snakes,
    snake_settings,
    body=None,
    focal_mm=None,
) -> None:
    from .autosnakes import place_snakes
    from .stage.shot import Shot
    from .stage.synth_io import write_key_poses

    shot = Shot.open(folder)
    paths = shot.segment_paths
    kidx = np.searchsorted(frames, key_frames)
    write_key_poses(shot.layer("setup"), paths, key_frames, root_x[kidx], rots[kidx])
    if snakes == "auto":
        fidx = {int(f): k for k, f in enumerate(frames)}
        wr, wp = fk_root(model, root_x, rots)
        extra = {}
        if body is not None and body is not model:
            bwr, bwp = fk_root(body, root_x, rots)
            extra["body"] = (body, {f: (bwr[fidx[f]], bwp[fidx[f]]) for f in snake_frames})
        if focal_mm is not None:
            extra["to_plate"] = _perspective_points(body or model, shot.plane, focal_mm)
        place_snakes(
            shot,
            "setup",
            {f: (wr[fidx[f]], wp[fidx[f]]) for f in snake_frames},
            anchor_frames=[int(f) for f in key_frames if int(f) in snake_frames],
            segments=snake_segments,
            max_snakes=max_snakes,
            settings=snake_settings,
            **extra,
        )
    shot.save("setup")
