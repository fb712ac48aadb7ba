"""The snake edits of :class:`fauna_usd.editor.session.EditorSession`: add, move,
resize, remove, snap, anchor and assign snakes, each through :meth:`HistoryMixin._edit`."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .values import ANCHORS, EDIT_LAYERS, SNAKES, _int, _name, _points, _xy


class SnakeEditsMixin:
    """Edits of snakes and their anchors, written into setup.usda or corrections.usda."""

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

    def _snakes_at(self, shot, f: int, names) -> list:
        """``names`` checked, or every snake with points (user or tracked) at frame ``f``."""
        from ..stage import snakes as S

        if names is None:
            todo = [p.GetName() for p in S.snake_prims(shot.stage) if S.current_points(p, f) is not None]
        else:
            todo = [_name(n) for n in names]
        if not todo:
            raise InputError(f"no snake has points at frame {f}")
        return todo

    def snap(self, frame, names=None, *, layer=None) -> dict:
        """Snap snakes (``names``, or every snake with points at ``frame``) onto the edges."""
        from ..stage import snakes as S

        ln = self.layer_name(layer)
        with self._mutex:
            shot = self.shot()
            f = shot.check_frame(frame)
            todo = self._snakes_at(shot, f, names)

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

            return self._edit(self._label("snap", todo), self._points_touch(ln, f, *todo), run)

    def anchor(self, frame, names=None, *, layer=None) -> dict:
        """Anchor snakes' points at ``frame`` to the model as the page shows it there: the
        unkeyed draft pose when there is one, else the shot's pose (keys or solve), through
        :func:`fauna_usd.cli.anchor.anchor_frame`, the ``fauna-usd anchor`` verb's function."""
        from ..cli.anchor import anchor_frame

        ln = self.layer_name(layer)
        with self._mutex:
            shot = self.shot()
            f = shot.check_frame(frame)
            todo = self._snakes_at(shot, f, names)
            d = self.drafts.get(f)
            pose = None if d is None else (d.translation.copy(), d.rotations.copy(), "draft")

            def run(shot):
                lines = [line for n in todo for line in anchor_frame(shot, f, ln, n, pose=pose)]
                return {
                    "frame": f,
                    "layer": ln,
                    "snakes": todo,
                    "pose": "draft" if pose else "shot",
                    "lines": lines,
                }

            return self._edit(self._label("anchor", todo), {ln: ([f"{ANCHORS}/{n}" for n in todo], ())}, run)

    @staticmethod
    def _label(verb: str, names: list) -> str:
        return f"{verb} {names[0]}" if len(names) == 1 else f"{verb} {len(names)} snakes"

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
