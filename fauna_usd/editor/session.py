"""One shot as the editor page sees it: reads, edits, undo and redo, the track job.

Every edit is a sparse opinion written through the functions the CLI verbs use
(:func:`fauna_usd.stage.keys.write_key`, :func:`fauna_usd.stage.snakes.add_snake`,
``set_user_points``, ``snap_snakes`` ...) into setup.usda or corrections.usda
("auto": setup until solve.usda holds a solved frame, corrections afterwards),
under :func:`fauna_usd.stage.lock.shot_lock` (verb ``edit``); solve.usda is never
written. The opinions an edit touches are captured before and after it
(:mod:`fauna_usd.stage.edits`) for undo and redo.

The pose being dragged on the page is a *draft* held here per frame (not on the
stage) until it is keyed. Pixels are plate pixels: x right, y down, origin at the
top-left corner.
"""

from __future__ import annotations

import re
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import pose as P

#: Layers the page may write.
EDIT_LAYERS = ("setup", "corrections")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: Snakes' prim folder on the stage.
SNAKES = "/Shot/Snakes"
#: Their anchors' prim folder.
ANCHORS = "/Shot/Anchors"


class BusyError(InputError):
    """The shot is being written by another process (the lock's message) or a track runs."""


@dataclass
class Edit:
    """One undoable edit: ``[(layer name, opinions before, opinions after)]``."""

    label: str
    layers: list = field(default_factory=list)


@dataclass
class Draft:
    """An unkeyed pose at one frame: root translation (3,), rotations (N, 4), what changed."""

    translation: np.ndarray
    rotations: np.ndarray
    turned: set = field(default_factory=set)
    moved: bool = False


def _xy(v, what: str) -> np.ndarray:
    a = np.asarray(v, float).reshape(-1) if isinstance(v, (list, tuple)) else None
    if a is None or a.shape != (2,) or not np.all(np.isfinite(a)):
        raise InputError(f"{what}: {v!r}, expected [x, y] (two finite numbers, pixels)")
    return a


def _points(v, what: str = "points") -> np.ndarray:
    try:
        a = np.asarray(v, float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
        raise InputError(f"{what}: expected [[x, y], ...] (finite pixels)")
    return a


def _name(v) -> str:
    if not isinstance(v, str) or not _NAME.match(v):
        raise InputError(
            f"snake name {v!r}: expected letters, digits and underscores, not starting with a digit"
        )
    return v


def _int(v, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or int(v) != v:
        raise InputError(f"{what}: {v!r}, expected an integer")
    return int(v)


class EditorSession:
    """The editor's state for one shot folder (thread-safe: one request at a time)."""

    def __init__(self, shot_dir):
        from ..stage.lock import shot_dir_of

        self.dir = Path(shot_dir_of(shot_dir)).resolve()
        self._mutex = threading.RLock()
        self._shot = None
        self.undo_stack: list[Edit] = []
        self.redo_stack: list[Edit] = []
        self.drafts: dict[int, Draft] = {}
        self.job = None
        self.shot()  # fail early on a bad shot

    # --- reading ----------------------------------------------------------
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
        from ..stage.model_io import segment_colors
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
            seg_index = {n: i for i, n in enumerate(h.names)}
            snakes, anchors = [], []
            for prim in S.snake_prims(shot.stage):
                name = prim.GetName()
                user = S.user_points(prim).get(f)
                tracked = S.tracked_points(prim).get(f)
                if user is not None:
                    pts, kind = user, "user"
                    vis = (
                        tracked[1]
                        if tracked is not None and len(tracked[1]) == len(user)
                        else np.ones(len(user), bool)
                    )
                elif tracked is not None:
                    (pts, vis), kind = tracked, "tracked"
                else:
                    continue
                snakes.append(
                    {
                        "name": name,
                        "kind": kind,
                        "points": np.round(pts, 3).tolist(),
                        "visible": [bool(v) for v in vis],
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
                    anchors.append(
                        {
                            "snake": name,
                            "frame": int(af),
                            "anchors": np.round(plane.world_to_pixels(world), 2).tolist(),
                            "axis": np.round(plane.world_to_pixels(near), 2).tolist(),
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

    # --- edits -------------------------------------------------------------
    def _edit(self, label: str, touches: dict, fn):
        """Run ``fn(shot)`` under the shot lock, capturing ``touches`` for undo.

        ``touches`` is ``{layer name: (prim paths, (attribute path, time) samples)}``.
        """
        from ..stage.edits import capture, restore
        from ..stage.lock import ShotBusyError, shot_lock

        with self._mutex:
            if self.job is not None and self.job.running:
                raise BusyError("a track is running from this page; wait for it or cancel it")
            shot = self.shot()
            try:
                with shot_lock(shot, "edit"):
                    layers = {n: shot.layer(n) for n in touches}
                    before = {n: capture(layers[n], *touches[n]) for n in touches}
                    try:
                        result = fn(shot)
                    except Exception:
                        for n in touches:
                            restore(layers[n], before[n])
                        raise
                    after = {n: capture(layers[n], *touches[n]) for n in touches}
                    for n in touches:
                        shot.save(n)
            except ShotBusyError as exc:
                self._shot = None  # read it again next time
                raise BusyError(str(exc)) from None
            self.undo_stack.append(Edit(label, [(n, before[n], after[n]) for n in touches]))
            self.redo_stack.clear()
            return result

    def _replay(self, edit: Edit, which: int) -> None:
        from ..stage.edits import restore
        from ..stage.lock import ShotBusyError, shot_lock

        shot = self.shot()
        try:
            with shot_lock(shot, "edit"):
                for name, *ops in edit.layers:
                    restore(shot.layer(name), ops[which])
                    shot.save(name)
        except ShotBusyError as exc:
            self._shot = None
            raise BusyError(str(exc)) from None

    def undo(self) -> str:
        """Undo the latest edit; returns its label."""
        with self._mutex:
            if not self.undo_stack:
                raise InputError("nothing to undo")
            if self.job is not None and self.job.running:
                raise BusyError("a track is running from this page; wait for it or cancel it")
            edit = self.undo_stack[-1]
            self._replay(edit, 0)
            self.redo_stack.append(self.undo_stack.pop())
            return edit.label

    def redo(self) -> str:
        """Redo the latest undone edit; returns its label."""
        with self._mutex:
            if not self.redo_stack:
                raise InputError("nothing to redo")
            if self.job is not None and self.job.running:
                raise BusyError("a track is running from this page; wait for it or cancel it")
            edit = self.redo_stack[-1]
            self._replay(edit, 1)
            self.undo_stack.append(self.redo_stack.pop())
            return edit.label

    def _plate(self, shot) -> dict:
        plane = shot.plane
        return dict(
            plate_size=(plane.width, plane.height),
            frames=list(shot.frames),
            units_per_pixel=plane.units_per_pixel,
        )

    def _snake_touch(self, layer: str, *names) -> dict:
        """The whole prim spec of each snake in ``layer`` (creation, point count, flags)."""
        return {layer: ([f"{SNAKES}/{n}" for n in names], ())}

    def _points_touch(self, layer: str, frame, *names) -> dict:
        """One ``fauna:userPoints`` sample of each snake: other frames' edits are left alone."""
        f = self.shot().check_frame(frame)
        return {layer: ((), [(f"{SNAKES}/{n}.fauna:userPoints", f) for n in names])}

    def add_snake(self, name, frame, points, *, segment=None, rigid=None, layer=None) -> dict:
        """Create snake ``name`` with ``points`` at ``frame`` (or add a user frame to it)."""
        from ..stage import snakes as S

        name, pts = _name(name), _points(points)
        ln = self.layer_name(layer)
        seg = None if segment in (None, "") else str(segment)

        def run(shot):
            f = shot.check_frame(frame)
            S.add_snake(
                shot.stage,
                shot.layer(ln),
                name,
                f,
                pts,
                segment=seg,
                rigid=None if rigid is None else bool(rigid),
                **self._plate(shot),
            )
            return {"snake": name, "frame": f, "layer": ln}

        return self._edit(f"add snake {name}", self._snake_touch(ln, name), run)

    def move_point(self, name, frame, index, to, *, layer=None) -> dict:
        """Move point ``index`` of snake ``name`` at ``frame`` to ``to``; a user point there."""
        from ..contours.propagate import move_point
        from ..stage import snakes as S

        name, to, index = _name(name), _xy(to, "to"), _int(index, "index")
        ln = self.layer_name(layer)

        def run(shot):
            f = shot.check_frame(frame)
            pts = S.current_points(S.find_snake(shot.stage, name), f)
            if pts is None:
                raise InputError(f"snake {name} has no points at frame {f}")
            S.set_user_points(
                shot.stage, shot.layer(ln), name, f, move_point(pts, index, to), **self._plate(shot)
            )
            return {"snake": name, "frame": f, "layer": ln}

        return self._edit(f"move point {index} of {name}", self._points_touch(ln, frame, name), run)

    def move_snake(self, name, frame, by, rotate=0.0, *, layer=None) -> dict:
        """Move snake ``name`` rigidly at ``frame`` by ``by`` pixels and ``rotate`` degrees."""
        from ..contours.propagate import move_rigid
        from ..stage import snakes as S

        name, by = _name(name), _xy(by, "by")
        ln = self.layer_name(layer)

        def run(shot):
            f = shot.check_frame(frame)
            pts = S.current_points(S.find_snake(shot.stage, name), f)
            if pts is None:
                raise InputError(f"snake {name} has no points at frame {f}")
            S.set_user_points(
                shot.stage,
                shot.layer(ln),
                name,
                f,
                move_rigid(pts, by, float(rotate or 0.0)),
                **self._plate(shot),
            )
            return {"snake": name, "frame": f, "layer": ln}

        return self._edit(f"move snake {name}", self._points_touch(ln, frame, name), run)

    def _resize(self, label, name, frame, change, layer) -> dict:
        from ..stage import snakes as S

        ln = self.layer_name(layer)

        def run(shot):
            f = shot.check_frame(frame)
            prim = S.find_snake(shot.stage, name)
            pts = S.user_points(prim).get(f)
            if pts is None:
                raise InputError(f"snake {name} has no user points at frame {f}")
            plate = self._plate(shot)
            S.set_point_count(
                shot.stage,
                shot.layer(ln),
                name,
                f,
                change(pts),
                plate_size=plate["plate_size"],
                frames=plate["frames"],
            )
            return {"snake": name, "frame": f, "layer": ln}

        return self._edit(label, self._snake_touch(ln, name), run)

    def append_point(self, name, frame, point, *, layer=None) -> dict:
        """Add a point at the end of snake ``name`` (a snake being drawn: one user frame)."""
        name, xy = _name(name), _xy(point, "point")
        return self._resize(f"add a point to {name}", name, frame, lambda p: np.vstack([p, xy[None]]), layer)

    def delete_point(self, name, frame, index, *, layer=None) -> dict:
        """Delete point ``index`` of snake ``name`` (a snake being drawn: one user frame)."""
        name, index = _name(name), _int(index, "index")

        def change(p):
            if not 0 <= index < len(p):
                raise InputError(f"point index {index} outside 0..{len(p) - 1}")
            if len(p) <= 2:
                raise InputError(
                    f"snake {name} has 2 points, the fewest a snake has; remove the snake instead"
                )
            return np.delete(p, index, axis=0)

        return self._resize(f"delete point {index} of {name}", name, frame, change, layer)

    def remove_snake(self, name) -> dict:
        """Remove snake ``name`` from setup.usda and corrections.usda (never solve.usda)."""
        from ..stage import snakes as S

        name = _name(name)

        def run(shot):
            layers = [shot.layer(n) for n in EDIT_LAYERS]
            touched = S.remove_snake(shot.stage, layers, name)
            return {"snake": name, "layers": len(touched)}

        touches = {n: ([f"{SNAKES}/{name}"], ()) for n in EDIT_LAYERS}
        return self._edit(f"remove snake {name}", touches, run)

    def snap(self, frame, names=None, *, layer=None) -> dict:
        """Snap snakes (``names``, or every snake with points at ``frame``) onto the edges."""
        from ..stage import snakes as S

        ln = self.layer_name(layer)
        with self._mutex:
            shot = self.shot()
            f = shot.check_frame(frame)
            if names is None:
                todo = [p.GetName() for p in S.snake_prims(shot.stage) if S.current_points(p, f) is not None]
            else:
                todo = [_name(n) for n in names]
            if not todo:
                raise InputError(f"no snake has points at frame {f}")

            def run(shot):
                out = S.snap_snakes(shot, shot.layer(ln), f, todo)
                return {
                    "frame": f,
                    "layer": ln,
                    "snakes": [
                        {
                            "name": str(p.name),
                            "moved_mean": float(np.linalg.norm(n - o, axis=1).mean()),
                            "moved_max": float(np.linalg.norm(n - o, axis=1).max()),
                        }
                        for p, o, n in out
                    ],
                }

            label = f"snap {todo[0]}" if len(todo) == 1 else f"snap {len(todo)} snakes"
            return self._edit(label, self._points_touch(ln, f, *todo), run)

    def anchor(self, frame, names=None, *, layer=None) -> dict:
        """Anchor snakes' points at ``frame`` to the model as the shot poses it there: the
        ``fauna-usd anchor`` verb itself, run in this process (key a dragged pose first)."""
        import contextlib
        import io

        from ..cli import anchor as anchor_verb
        from ..stage import snakes as S

        ln = self.layer_name(layer)
        with self._mutex:
            shot = self.shot()
            f = shot.check_frame(frame)
            if names is None:
                todo = [p.GetName() for p in S.snake_prims(shot.stage) if S.current_points(p, f) is not None]
            else:
                todo = [_name(n) for n in names]
            if not todo:
                raise InputError(f"no snake has points at frame {f}")

            def run(shot):
                out = io.StringIO()
                with contextlib.redirect_stdout(out):  # the verb's report, for the page
                    for n in todo:
                        anchor_verb.main([str(self.dir), "--frame", str(f), "--name", n, "--layer", ln])
                return {"frame": f, "layer": ln, "snakes": todo, "lines": out.getvalue().splitlines()}

            label = f"anchor {todo[0]}" if len(todo) == 1 else f"anchor {len(todo)} snakes"
            return self._edit(label, {ln: ([f"{ANCHORS}/{n}" for n in todo], ())}, run)

    def set_segment(self, name, segment, *, layer=None) -> dict:
        """Assign snake ``name`` to ``segment`` ("" nearest, "world" or a segment name)."""
        from ..stage import snakes as S

        name = _name(name)
        ln = self.layer_name(layer)

        def run(shot):
            S.set_snake_segment(
                shot.stage, shot.layer(ln), name, str(segment or ""), shot.model.hierarchy.names
            )
            return {"snake": name, "segment": str(segment or ""), "layer": ln}

        return self._edit(f"assign {name} to {segment or 'nearest'}", self._snake_touch(ln, name), run)

    # --- pose --------------------------------------------------------------
    def _draft(self, f: int) -> Draft:
        if f not in self.drafts:
            t, r, _ = self.pose(f)
            self.drafts[f] = Draft(np.array(t, float), np.array(r, float))
        return self.drafts[f]

    def _segment(self, segment) -> int:
        h = self.shot().model.hierarchy
        if isinstance(segment, str) and segment in h.names:
            return h.names.index(segment)
        raise InputError(f"segment {segment!r}: expected one of {', '.join(h.names)}")

    def turn(self, frame, segment, to) -> dict:
        """Draft: turn ``segment`` in the plate about its joint so its end points at ``to``."""
        with self._mutex:
            shot = self.shot()
            f, s, to = shot.check_frame(frame), self._segment(segment), _xy(to, "to")
            d = self._draft(f)
            d.rotations = P.turn_in_plane(shot.model.hierarchy, d.rotations, d.translation, s, to, shot.plane)
            d.turned.add(s)
            return self.frame(f)

    def move_root(self, frame, to) -> dict:
        """Draft: move the model so its root joint lies on ``to``."""
        with self._mutex:
            shot = self.shot()
            f, to = shot.check_frame(frame), _xy(to, "to")
            d = self._draft(f)
            d.translation = P.move_root(shot.model.hierarchy, d.translation, to, shot.plane)
            d.moved = True
            return self.frame(f)

    def reset_pose(self, frame) -> dict:
        """Drop the draft at ``frame``."""
        with self._mutex:
            f = self.shot().check_frame(frame)
            self.drafts.pop(f, None)
            return self.frame(f)

    def key(self, frame, *, whole: bool = False, layer=None) -> dict:
        """Key the pose shown at ``frame`` (the draft's turned segments and moved root, or
        ``whole``: every segment and the root), through :func:`fauna_usd.stage.keys.write_key`."""
        from ..stage import keys as K

        ln = self.layer_name(layer)
        with self._mutex:
            shot = self.shot()
            f = shot.check_frame(frame)
            h = shot.model.hierarchy
            t, r, _ = self.pose(f)
            d = self.drafts.get(f)
            if whole:
                segs, moved = list(range(len(h))), True
            elif d is not None and (d.turned or d.moved):
                segs, moved = sorted(d.turned), d.moved
            else:
                raise InputError(
                    f"nothing to key at frame {f}: drag a segment's end or the root "
                    "first, or key the whole pose"
                )
            paths = [str(p) for p in shot.segment_paths]
            samples = [(f"{paths[i]}.{K.KEY_ROTATION}", f) for i in segs]
            if moved:
                samples.append((f"{paths[0]}.{K.KEY_TRANSLATION}", f))

            def run(shot):
                n = K.write_key(
                    shot.layer(ln),
                    shot.segment_paths,
                    f,
                    rotations={i: r[i] for i in segs},
                    root_translate=t + h.rest_offsets[0] if moved else None,
                )
                return {
                    "frame": f,
                    "layer": ln,
                    "samples": n,
                    "segments": [h.names[i] for i in segs],
                    "root": moved,
                }

            out = self._edit(f"key frame {f}", {ln: ((), samples)}, run)
            self.drafts.pop(f, None)
            return out

    # --- track --------------------------------------------------------------
    def start_track(self, first=None, last=None, occlusion=None) -> dict:
        """Start ``fauna-usd track`` on ``first..last`` (None: the CLI's own choice)."""
        from .tracking import OCCLUSION, TrackJob

        with self._mutex:
            if self.job is not None and self.job.running:
                raise BusyError("a track is already running from this page")
            shot = self.shot()
            frames = None
            if first is not None:
                a = shot.check_frame(first)
                b = shot.check_frame(shot.frames.stop - 1 if last is None else last)
                if b < a:
                    raise InputError(f"frames {a}:{b}: the last frame comes before the first")
                frames = (a, b)
            if occlusion is not None and occlusion not in OCCLUSION:
                raise InputError(f"occlusion {occlusion!r}: expected one of {', '.join(OCCLUSION)}")
            self.job = TrackJob(self.dir, frames, occlusion).start()
            return self.job.status()

    def track_status(self) -> dict:
        return {"state": "idle"} if self.job is None else self.job.status()

    def cancel_track(self) -> dict:
        if self.job is None or not self.job.running:
            raise InputError("no track is running")
        self.job.cancel()
        self.job.wait(10)
        return self.job.status()
