"""Reading the next plate while the current frame is tracked (a one-frame read-ahead).

OpenImageIO and OpenCV decode with Python's lock released, so a reader
thread decodes frame ``f + 1`` while the tracker prepares, carries, snaps
and solves frame ``f``. Streaming: at most one frame is read ahead, so the
memory does not grow with the shot. The file of a frame is looked up on the
calling thread (``path_of`` may read a USD stage, which is not shared with
the reader thread); only ``load(path, frame)`` runs on the reader. An error
of a frame (missing, truncated, wrong size: the loader's message names the
file and the frame) is raised when that frame is read, as without the
read-ahead. Pure Python.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor

__all__ = ["Prefetch"]


class Prefetch:
    """Frames read in a planned order, each next one decoded ahead on a thread.

    Parameters
    ----------
    path_of : callable
        ``path_of(frame) -> path``, called on the caller's thread.
    load : callable
        ``load(path, frame) -> image``, called on the reader thread.
    enabled : bool, keyword-only
        False: every frame is read when asked for, on the caller's thread.

    Examples
    --------
    >>> pf = Prefetch(lambda f: f"f.{f:04d}.png", lambda p, f: (p, f))
    >>> pf.plan([1, 2, 3])
    >>> pf.read(1), pf.read(2)
    (('f.0001.png', 1), ('f.0002.png', 2))
    >>> pf.close()
    """

    def __init__(self, path_of, load, *, enabled: bool = True):
        self._path_of = path_of
        self._load = load
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="fauna-prefetch") if enabled else None
        self._next: dict = {}
        self._pending: tuple | None = None  # (frame, Future)

    def plan(self, frames) -> None:
        """The order frames will be read in (each is read ahead of its turn)."""
        frames = [int(f) for f in frames]
        self._next = dict(zip(frames, frames[1:]))

    def _submit(self, frame: int) -> Future:
        try:
            path = self._path_of(frame)
        except Exception as exc:  # raised when the frame's turn comes
            fut = Future()
            fut.set_exception(exc)
            return fut
        return self._pool.submit(self._load, path, frame)

    def read(self, frame: int):
        """The image of ``frame`` (read ahead if it was planned next)."""
        frame = int(frame)
        fut = None
        if self._pending is not None and self._pending[0] == frame:
            fut = self._pending[1]
        elif self._pending is not None:
            self._pending[1].cancel()
        self._pending = None
        nxt = self._next.get(frame)
        if self._pool is not None and fut is None:
            fut = self._submit(frame)
        if self._pool is not None and nxt is not None:
            self._pending = (nxt, self._submit(nxt))
        if fut is None:
            return self._load(self._path_of(frame), frame)
        return fut.result()

    def close(self) -> None:
        """Drop the frame read ahead and stop the reader thread (idempotent)."""
        if self._pending is not None:
            self._pending[1].cancel()
            self._pending = None
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
