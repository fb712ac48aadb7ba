"""The pose drafts of :class:`fauna_usd.editor.session.EditorSession`: the pose being
dragged on the page, held per frame (not on the stage) until it is keyed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from . import pose as P
from .values import _xy


@dataclass
class Draft:
    """An unkeyed pose at one frame: root translation (3,), rotations (N, 4), what changed."""

    translation: np.ndarray
    rotations: np.ndarray
    turned: set = field(default_factory=set)
    moved: bool = False


class PoseMixin:
    """Turn segments (in the plate, out of it, flip their side) and move the root in a draft,
    then key it (``drafts``: frame to draft); scale segments (``fauna-usd model``'s opinions)."""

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

    def tilt(self, frame, segment, to, side=0) -> dict:
        """Draft: turn ``segment`` about its joint, out of the plate too, so its far end
        projects on ``to`` (:func:`.pose.turn_out_of_plane`; ``side`` +1 toward the viewer,
        -1 away, 0 the side it is on)."""
        if side not in (0, 1, -1) or isinstance(side, bool):
            raise InputError(f"side: {side!r}, expected 1 (toward the viewer), -1 (away) or 0 (keep)")
        with self._mutex:
            shot = self.shot()
            f, s, to = shot.check_frame(frame), self._segment(segment), _xy(to, "to")
            t, r, _ = self.pose(f)  # no draft is made when the turn is refused
            r = P.turn_out_of_plane(shot.model.hierarchy, r, t, s, to, shot.plane, side=int(side))
            d = self._draft(f)
            d.rotations = r
            d.turned.add(s)
            return self.frame(f)

    def flip(self, frame, segment) -> dict:
        """Draft: mirror ``segment``'s out-of-plane turn through the plate (:func:`.pose.flip_side`)."""
        with self._mutex:
            shot = self.shot()
            f, s = shot.check_frame(frame), self._segment(segment)
            t, r, _ = self.pose(f)  # no draft is made when the flip is refused
            r = P.flip_side(shot.model.hierarchy, r, t, s)
            d = self._draft(f)
            d.rotations = r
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

    def scale(self, segment, length=None, width=None, *, layer=None) -> dict:
        """Set ``segment``'s length and/or width scale (dimensionless, 0.1..10; None keeps it),
        as ``fauna-usd model SHOT --segment S --scale L[,W]`` does
        (:func:`fauna_usd.proportions.check_scales`,
        :func:`fauna_usd.stage.proportions_io.write_scales`)."""
        from ..cli.model import anchor_frames
        from ..proportions import check_scales
        from ..stage.proportions_io import LENGTH_SCALE, WIDTH_SCALE, write_scales

        values = {}
        for what, v in (("length", length), ("width", width)):
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise InputError(f"{what}: {v!r}, expected a number (a scale factor, 1 as modelled)")
            values[what] = float(v)
        if not values:
            raise InputError("scale: give length, width or both (scale factors, 1 as modelled)")
        check_scales(values.get("length", 1.0), values.get("width", 1.0), 1)
        ln = self.layer_name(layer)
        with self._mutex:
            shot = self.shot()
            s = self._segment(segment)
            path = str(shot.segment_paths[s])
            names = {"length": LENGTH_SCALE, "width": WIDTH_SCALE}
            defaults = [f"{path}.{names[w]}" for w in values]

            def run(shot):
                n = write_scales(
                    shot.layer(ln), shot.segment_paths, {s: (values.get("length"), values.get("width"))}
                )
                return {"segment": shot.model.hierarchy.names[s], "layer": ln, "opinions": n, **values}

            out = self._edit(f"scale {segment}", {ln: ((), (), defaults)}, run, reload=True)
            out["anchor_frames"] = anchor_frames(self.shot())  # made before the change: re-anchor
            return out
