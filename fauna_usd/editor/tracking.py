"""``fauna-usd track`` run from the page: one background process, its progress, cancel.

The job is the CLI itself (``python -m fauna_usd track SHOT --frames A:B``) with
its output on a pseudo-terminal, so the CLI's progress bar reports every 0.2 s
(``track [####----] 12/32 3.1 fps``); the lines are parsed for ``done/total``.
The track takes the shot lock itself: while it runs, the page's edits are refused
with the lock's message. Cancel sends SIGTERM to the job (the CLI's checkpoints
keep what was tracked; the kernel releases the lock).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time

_PROGRESS = re.compile(r"track \[[#-]*\] (\d+)/(\d+)")
#: Occlusion modes the page may ask for (``track --occlusion``).
OCCLUSION = ("egl", "analytic", "none")


class TrackJob:
    """One ``fauna-usd track`` process.

    Parameters
    ----------
    shot_dir : Path
    frames : tuple (first, last), optional
        Inclusive range; None: the CLI's default (re-track from the earliest change).
    occlusion : str, optional
        One of :data:`OCCLUSION`.
    """

    def __init__(self, shot_dir, frames=None, occlusion: str | None = None):
        self.args = [sys.executable, "-m", "fauna_usd", "track", str(shot_dir)]
        if frames is not None:
            self.args += ["--frames", f"{int(frames[0])}:{int(frames[1])}"]
        if occlusion is not None:
            self.args += ["--occlusion", occlusion]
        self.frames = frames
        self.state = "starting"
        self.done = 0
        self.total = None
        self.lines: list[str] = []
        self.returncode = None
        self.started = time.time()
        self.ended = None
        self._cancelled = False
        self._proc = None
        self._thread = None

    def start(self) -> TrackJob:
        master, slave = os.openpty()
        try:
            self._proc = subprocess.Popen(
                self.args,
                stdin=subprocess.DEVNULL,
                stdout=slave,
                stderr=slave,
                close_fds=True,
                start_new_session=True,
            )
        finally:
            os.close(slave)
        self.state = "running"
        self._thread = threading.Thread(target=self._read, args=(master,), daemon=True)
        self._thread.start()
        return self

    def _read(self, fd: int) -> None:
        buf = ""
        while True:
            try:
                data = os.read(fd, 4096)
            except OSError:  # EIO: the child closed the terminal
                data = b""
            if not data:
                break
            buf += data.decode("utf-8", "replace")
            *parts, buf = re.split(r"[\r\n]", buf)
            for line in parts:
                self._line(line)
        if buf:
            self._line(buf)
        os.close(fd)
        self.returncode = self._proc.wait()
        self.ended = time.time()
        self.state = "cancelled" if self._cancelled else "done" if self.returncode == 0 else "failed"

    def _line(self, line: str) -> None:
        line = line.strip()
        if not line:
            return
        m = _PROGRESS.search(line)
        if m:
            self.done, self.total = int(m.group(1)), int(m.group(2))
            return
        self.lines.append(line)
        del self.lines[:-40]

    @property
    def running(self) -> bool:
        return self.state in ("starting", "running")

    def cancel(self) -> None:
        """Stop the job (SIGTERM to its process)."""
        if self._proc is not None and self._proc.poll() is None:
            self._cancelled = True
            self._proc.terminate()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def status(self) -> dict:
        """The job as JSON for the page."""
        end = self.ended or time.time()
        return {
            "state": self.state,
            "done": self.done,
            "total": self.total,
            "frames": list(self.frames) if self.frames else None,
            "log": self.lines[-12:],
            "returncode": self.returncode,
            "seconds": round(end - self.started, 2),
            "command": " ".join(["fauna-usd"] + self.args[3:]),
        }
