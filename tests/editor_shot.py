"""Helpers of the editor tests: a copy of the quadruped sample shot, a client, layer reads."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import textwrap
from pathlib import Path

from conftest import QUADRUPED, copy_shot

SAMPLE = QUADRUPED
PORT = 8765
TOKEN = "test-token-not-secret"


def copy_sample(tmp_path: Path) -> Path:
    """The quadruped sample shot copied to ``tmp_path/shot`` (without its truth.usda)."""
    return copy_shot(SAMPLE, tmp_path / "shot", ignore=("truth.usda", ".fauna*"))


@contextlib.contextmanager
def lock_holder(shot_dir: Path):
    """Another process holding the shot's lock as `fauna-usd track` does, for the duration of
    the ``with`` block; yields its :class:`subprocess.Popen` (its ``pid`` is in the lock)."""
    code = textwrap.dedent(f"""
        import time
        from fauna_usd.stage.lock import shot_lock
        with shot_lock({str(shot_dir)!r}, "track"):
            print("held", flush=True)
            time.sleep(60)
        """)
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        yield holder
    finally:
        holder.kill()
        holder.wait()


def client(shot_dir: Path, *, token_header: bool = True):
    """A Starlette TestClient on the editor app of ``shot_dir``, as if on 127.0.0.1:PORT."""
    import warnings

    with warnings.catch_warnings():  # starlette 1.x would like httpx2 in its TestClient
        warnings.simplefilter("ignore", DeprecationWarning)
        from starlette.testclient import TestClient

    from fauna_usd.editor.server import create_app
    from fauna_usd.editor.session import EditorSession

    app = create_app(EditorSession(shot_dir), token=TOKEN, port=PORT)
    headers = {"X-Fauna-Token": TOKEN} if token_header else {}
    return TestClient(app, base_url=f"http://127.0.0.1:{PORT}", headers=headers)


def fresh_shot(shot_dir: Path):
    """The shot as a new command would read it from disk."""
    from fauna_usd.stage.shot import Shot

    return Shot.open(shot_dir)


def user_points(shot_dir: Path, name: str) -> dict:
    """``{frame: (K, 2)}`` user points of snake ``name``, read afresh."""
    from fauna_usd.stage import snakes as S

    shot = fresh_shot(shot_dir)
    return S.user_points(S.find_snake(shot.stage, name))


def layer_user_frames(shot_dir: Path, layer: str, name: str) -> list:
    """Frames with a ``fauna:userPoints`` sample of snake ``name`` in one layer file."""
    from pxr import Sdf

    lay = Sdf.Layer.OpenAsAnonymous(str(shot_dir / f"{layer}.usda"))
    path = Sdf.Path(f"/Shot/Snakes/{name}.fauna:userPoints")
    return sorted(int(t) for t in lay.ListTimeSamplesForPath(path)) if lay.GetAttributeAtPath(path) else []


def key_frames(shot_dir: Path, layer: str, segment_path: str, attr: str = "fauna:keyRotation") -> list:
    """Frames keyed for one attribute of one segment in one layer file."""
    from pxr import Sdf

    lay = Sdf.Layer.OpenAsAnonymous(str(shot_dir / f"{layer}.usda"))
    path = Sdf.Path(f"{segment_path}.{attr}")
    return sorted(int(t) for t in lay.ListTimeSamplesForPath(path)) if lay.GetAttributeAtPath(path) else []
