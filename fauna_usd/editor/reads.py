"""The read side of :class:`fauna_usd.editor.session.EditorSession`: the opened shot,
the overview (``info``), what the page draws at one frame (``frame``) and plate proxies."""

from __future__ import annotations

import threading

import numpy as np

from ..errors import InputError
from . import pose as P
from .values import EDIT_LAYERS


class ReadMixin:
    """The shot as the page reads it (pixels: x right, y down, origin top-left)."""

    def shot(self):
        """The opened shot, opened again when a layer changed on disk (another writer)."""
        from ..stage.shot import Shot

        if self._shot is None or self._shot.changed_on_disk():
            self._shot = Shot.open(self.dir)
        return self._shot

    def layer_name(self, requested=None) -> str:
        """``"setup"`` or ``"corrections"`` for a request's ``layer`` (None or "auto": by the solve)."""
        from ..stage.filter_io import solved_frames

        if requested in (None, "", "auto"):
            shot = self.shot()
            return "corrections" if shot.segment_paths and solved_frames(shot) else "setup"
        if requested not in EDIT_LAYERS:
            raise InputError(
                f"layer {requested!r}: the editor writes only {', '.join(EDIT_LAYERS)} (or auto)"
            )
        return requested

    def info(self) -> dict:
        """The shot's overview: frames, plate, model, snakes and the timeline's marks."""
        from ..stage import anchors as A
        from ..stage import keys as K
        from ..stage import snakes as S
        from ..stage.filter_io import solved_frames
        from ..stage.model_io import segment_colors, segment_prims
        from ..stage.proportions_io import read_scales
        from .proxies import proxy_size

        with self._mutex:
            shot = self.shot()
            plane = shot.plane
            h = shot.model.hierarchy
            rk, tk = K.read_key_poses(shot.stage, shot.segment_paths)
            keys = sorted(
                {int(f) for t, _ in rk.values() for f in t}
                | ({int(f) for f in tk[0]} if tk is not None else set())
            )
            user, anchor, snakes = set(), set(), []
            seg_index = {n: i for i, n in enumerate(h.names)}
            for prim in S.snake_prims(shot.stage):
                uf = sorted(S.user_points(prim))
                user |= set(uf)
                af = sorted(A.read_anchor_frames(shot.stage, prim.GetName(), seg_index))
                anchor |= set(af)
                p = S.snake_params(prim)
                snakes.append(
                    {
                        "name": prim.GetName(),
                        "points": S.point_count(prim),
                        "segment": str(prim.GetAttribute("fauna:segment").Get() or ""),
                        "rigid": bool(p.rigid),
                        "user_frames": uf,
                        "anchor_frames": af,
                    }
                )
            pw, ph = proxy_size(plane.width, plane.height)
            colors = segment_colors(len(h))
            length, width = read_scales(segment_prims(shot.model_prim))
            return {
                "shot": str(self.dir),
                "name": self.dir.name,
                "frames": [shot.frames.start, shot.frames.stop - 1],
                "fps": shot.fps,
                "plate": {
                    "width": plane.width,
                    "height": plane.height,
                    "units_per_pixel": plane.units_per_pixel,
                },
                "proxy": {"width": pw, "height": ph},
                "segments": [
                    {
                        "name": n,
                        "parent": int(p),
                        "color": "#" + "".join(f"{int(255 * c):02x}" for c in colors[i]),
                        "length_scale": float(length[i]),
                        "width_scale": float(width[i]),
                    }
                    for i, (n, p) in enumerate(zip(h.names, h.parents))
                ],
                "snakes": snakes,
                "timeline": {
                    "keys": keys,
                    "user": sorted(user),
                    "anchors": sorted(anchor),
                    "solved": sorted(solved_frames(shot)),
                },
                "layer": self.layer_name(None),
                "layers": list(EDIT_LAYERS),
                "undo": [e.label for e in self.undo_stack],
                "redo": [e.label for e in self.redo_stack],
                "drafts": sorted(self.drafts),
            }

    def pose(self, frame: int):
        """``(root translation, rotations, source)`` at ``frame``: the draft, else the shot's."""
        from ..stage import keys as K

        shot = self.shot()
        f = shot.check_frame(frame)
        if f in self.drafts:
            d = self.drafts[f]
            return d.translation.copy(), d.rotations.copy(), "draft"
        return K.current_pose(shot, f)

    def frame(self, frame: int) -> dict:
        """Everything the page draws at ``frame``, in plate pixels."""
        from ..kinematics import forward_kinematics, to_world
        from ..preview import ellipse_outlines, nearest_axis_points
        from ..stage import anchors as A
        from ..stage import snakes as S

        with self._mutex:
            shot = self.shot()
            f = shot.check_frame(frame)
            model, plane = shot.model, shot.plane
            h = model.hierarchy
            t, r, source = self.pose(f)
            wr, wp = forward_kinematics(h, r, t)
            outlines = ellipse_outlines(model, wr, wp, plane, samples=32)
            joints, ends = P.segment_handles(h, wr, wp, plane)
            tilts = P.segment_tilts(h, wr)
            seg_index = {n: i for i, n in enumerate(h.names)}
            snakes, anchors = [], []
            for prim in S.snake_prims(shot.stage):
                name = prim.GetName()
                got = _snake_points(S, prim, f)
                if got is None:
                    continue
                pts, vis, lost, kind = got
                snakes.append(
                    {
                        "name": name,
                        "kind": kind,
                        "points": np.round(pts, 3).tolist(),
                        "visible": [bool(v) for v in vis],
                        "lost": [bool(v) for v in lost],
                        "segment": str(prim.GetAttribute("fauna:segment").Get() or ""),
                    }
                )
                held = A.held_anchors(A.read_anchor_frames(shot.stage, name, seg_index), f)
                if held is not None:
                    af, segs, pos = held
                    body = segs >= 0
                    world = pos.copy()
                    if np.any(body):
                        world[body] = to_world(wr, wp, segs[body], pos[body])
                    near = nearest_axis_points(wr, wp, h, segs, world)
                    apx = plane.world_to_pixels(world)
                    # Residuals: anchor to contour point, for the points that pull (seen, not lost).
                    used = vis & ~lost if len(pts) == len(apx) else np.zeros(0, bool)
                    anchors.append(
                        {
                            "snake": name,
                            "frame": int(af),
                            "anchors": np.round(apx, 2).tolist(),
                            "axis": np.round(plane.world_to_pixels(near), 2).tolist(),
                            "residuals": [
                                [np.round(apx[k], 2).tolist(), np.round(pts[k], 2).tolist()]
                                for k in np.flatnonzero(used)
                            ],
                        }
                    )
            return {
                "frame": f,
                "source": source,
                "outlines": [
                    {"segment": int(s), "points": np.round(o, 2).tolist()}
                    for s, o in zip(model.anatomy.segments, outlines)
                ],
                "segments": [
                    {
                        "name": n,
                        "joint": np.round(joints[i], 2).tolist(),
                        "end": np.round(ends[i], 2).tolist(),
                        "tilt": round(float(tilts[i]), 3),
                    }
                    for i, n in enumerate(h.names)
                ],
                "snakes": snakes,
                "anchors": anchors,
            }

    def plate(self, frame: int) -> bytes:
        """JPEG proxy of the plate at ``frame`` (:mod:`.proxies`), decoded outside the mutex."""
        from .proxies import cached_proxy, make_proxy, plate_source

        with self._mutex:
            shot = self.shot()
            f = shot.check_frame(frame)
            src = plate_source(shot, f)
            out, width = cached_proxy(self.dir, f, src), shot.plane.width
        if out.is_file():
            return out.read_bytes()

        def read(fr):
            with self._mutex:
                return self.shot().read_frame(fr)

        return make_proxy(f, src, out, read, plate_width=width)

    def warm_proxies(self, stop: threading.Event) -> None:
        """Make the proxy of every frame not cached yet (a background thread), until ``stop``."""
        frames = self.shot().frames
        for f in frames:
            if stop.is_set():
                return
            try:
                self.plate(f)
            except Exception:  # a bad frame shows as an error when the page asks for it
                continue
            stop.wait(0.01)


def _snake_points(S, prim, f: int):
    """``(points (K, 2), visible (K,), lost (K,), kind)`` of a snake at frame ``f``, or None.

    ``kind`` is "user" where the user placed points at ``f`` (the tracker's visibility of
    them kept, when it recorded one), else "tracked"; ``lost`` is solve.usda's
    ``fauna:lost`` for tracked points (a point whose confidence fell below its snake's
    ``fauna:lostThreshold``; it pulled nothing), False for user points.
    """
    user = S.user_points(prim).get(f)
    tracked = S.tracked_points(prim).get(f)
    if user is not None:
        ok = tracked is not None and len(tracked[1]) == len(user)
        return user, tracked[1] if ok else np.ones(len(user), bool), np.zeros(len(user), bool), "user"
    if tracked is None:
        return None
    pts, vis = tracked
    conf = S.tracked_confidence(prim).get(f)
    lost = conf[1] if conf is not None and len(conf[1]) == len(pts) else np.zeros(len(pts), bool)
    return pts, vis, lost, "tracked"
