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

import threading
from pathlib import Path

from ..errors import InputError
from .edits import SnakeEditsMixin
from .history import Edit, HistoryMixin
from .posing import Draft, PoseMixin
from .reads import ReadMixin
from .values import _NAME as _NAME
from .values import ANCHORS, EDIT_LAYERS, SNAKES, BusyError
from .values import _int as _int
from .values import _name as _name
from .values import _points as _points
from .values import _xy as _xy

__all__ = ["ANCHORS", "EDIT_LAYERS", "SNAKES", "BusyError", "Draft", "Edit", "EditorSession"]


class EditorSession(ReadMixin, HistoryMixin, SnakeEditsMixin, PoseMixin):
    """The editor's state for one shot folder (thread-safe: one request at a time).

    Reads come from :class:`.reads.ReadMixin`, undo and redo from :class:`.history.HistoryMixin`,
    snake edits from :class:`.edits.SnakeEditsMixin`, pose drafts from :class:`.posing.PoseMixin`.
    """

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
