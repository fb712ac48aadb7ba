"""Undo and redo for :class:`fauna_usd.editor.session.EditorSession`.

Every edit runs under :func:`fauna_usd.stage.lock.shot_lock` (verb ``edit``) with the
opinions it touches captured before and after it (:mod:`fauna_usd.stage.edits`); undo
restores the "before" opinions, redo the "after" ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import InputError
from .values import BusyError


@dataclass
class Edit:
    """One undoable edit: ``[(layer name, opinions before, opinions after)]``."""

    label: str
    layers: list = field(default_factory=list)
    #: The edit changes the model (proportions): the shot is read again after it and its undo.
    reload: bool = False


class HistoryMixin:
    """Edits under the shot lock and the undo and redo stacks (``undo_stack``, ``redo_stack``)."""

    def _edit(self, label: str, touches: dict, fn, *, reload: bool = False):
        """Run ``fn(shot)`` under the shot lock, capturing ``touches`` for undo.

        ``touches`` is ``{layer name: (prim paths, (attribute path, time) samples[,
        attribute paths of uniform values])}``; ``reload``: the edit changes the model, so
        the shot is opened again after it (and after its undo and redo).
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
            finally:
                if reload:
                    self._shot = None
            self.undo_stack.append(Edit(label, [(n, before[n], after[n]) for n in touches], reload))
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
        finally:
            if edit.reload:
                self._shot = None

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
