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
    """Turn segments and move the root in a draft, then key it (``drafts``: frame to draft)."""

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
