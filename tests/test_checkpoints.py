"""Checkpoints that cost what they add (the journal of stage/solve_io.py), run as a user would:
SIGKILL at random moments and during saves, then --resume, equals an uninterrupted run exactly;
no orphan file survives the next run; a full disk is one line; chunk bytes are flat in the frame
index."""

import errno
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import figure_shot
import numpy as np
import pytest
from conftest import copy_shot, cut_sample, run_cli
from pxr import Sdf

from fauna_usd.errors import StageError
from fauna_usd.stage import shot as shot_mod
from fauna_usd.stage.shot import Shot, save_layer_atomically
from fauna_usd.stage.solve_io import JOURNAL_DIR, journal_progress
from fauna_usd.track import TrackOptions, track

#: The shot of these tests: the quadruped sample cut to frames 1..17 (keys at 1 and 17, user
#: points at 1, 9 and 17); a checkpoint every 2 frames: 8 checkpoints, then the final save.
FRAMES = 17
EVERY = "2"


def _track_cmd(shot_dir, *extra):
    return [sys.executable, "-m", "fauna_usd", "track", str(shot_dir), "--checkpoint-every", EVERY, *extra]


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    """The cut quadruped, untracked (read-only: each test tracks its own copy)."""
    return cut_sample(tmp_path_factory.mktemp("sample") / "quadruped", FRAMES)


@pytest.fixture(scope="module")
def reference(sample, tmp_path_factory):
    """The cut quadruped tracked once, uninterrupted; and how long that took."""
    d = copy_shot(sample, tmp_path_factory.mktemp("ref") / "shot")
    t0 = time.perf_counter()
    subprocess.run(_track_cmd(d), check=True, capture_output=True)
    return d, time.perf_counter() - t0


def _own_files(d: Path) -> list:
    """What a run may leave behind that is not a layer: temp files and the journal."""
    return sorted(p.name for p in d.iterdir() if ".tmp" in p.name or p.name == JOURNAL_DIR)


def _assert_same_solve(a: Path, b: Path) -> None:
    """Exactly equal: every spec, every time sample, the progress record (the layers' text)."""
    la, lb = (Sdf.Layer.OpenAsAnonymous(str(p / "solve.usda")) for p in (a, b))
    assert la.ExportToString() == lb.ExportToString()


def _finish(d: Path) -> subprocess.CompletedProcess:
    """What a user does after a kill: --resume, or a plain track when nothing was checkpointed."""
    rec, _ = journal_progress(d)
    args = ("--resume",) if rec and not rec["complete"] else ()
    return subprocess.run(_track_cmd(d, *args), capture_output=True, text=True)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sigkill_at_a_random_moment_then_resume_equals_an_uninterrupted_run(
    reference, sample, tmp_path, seed
):
    ref, wall = reference
    d = tmp_path / "shot"
    copy_shot(sample, d)
    delay = np.random.default_rng(seed).uniform(0.35, 0.95) * wall
    proc = subprocess.Popen(_track_cmd(d), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    out = _finish(d)
    assert out.returncode == 0, out.stderr
    _assert_same_solve(d, ref)
    assert _own_files(d) == []


def test_sigkill_during_a_save_then_resume_equals_an_uninterrupted_run(reference, sample, tmp_path):
    """Killed while a temporary file (of solve.usda or of a journal chunk) is being written."""
    ref, _ = reference
    caught = 0
    for attempt in range(6):
        if caught >= 2 and attempt >= 3:
            break  # a kill inside a chunk and a whole save each tried, two landed in a save
        d = tmp_path / f"shot{attempt}"
        copy_shot(sample, d)
        proc = subprocess.Popen(_track_cmd(d), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # Skip the first saves now and then, so kills land in chunks and whole saves alike.
        skip = attempt % 3
        temps = []
        while proc.poll() is None:
            temps = [p for p in (list(d.glob(".solve.usda.tmp*")) + list((d / JOURNAL_DIR).glob(".*.tmp*")))]
            if temps:
                if skip == 0:
                    proc.send_signal(signal.SIGKILL)
                    break
                skip -= 1
                while any(p.exists() for p in temps) and proc.poll() is None:
                    pass
        proc.wait()
        if proc.returncode != -signal.SIGKILL:
            continue  # it finished first
        left = [p for p in temps if p.exists()]
        caught += bool(left)
        out = _finish(d)
        assert out.returncode == 0, out.stderr
        _assert_same_solve(d, ref)
        assert _own_files(d) == [], "a temp file or journal chunk survived the next run"
    assert caught >= 2, f"only {caught} kills landed inside a save"


def test_orphans_of_killed_saves_and_stale_chunks_are_cleaned_by_the_next_run(reference, sample, tmp_path):
    ref, _ = reference
    d = tmp_path / "shot"
    copy_shot(sample, d)
    (d / ".solve.usda.tmp99999.usda").write_text("#usda 1.0\n(")  # a killed save's half file
    (d / ".solve.usda.tmp12345.usda").write_bytes(b"")  # a full disk's empty one
    (d / JOURNAL_DIR).mkdir()
    (d / JOURNAL_DIR / "0123456789abcdef.000001_000002.npz").write_bytes(b"PK")  # another run's
    (d / JOURNAL_DIR / ".x.npz.tmp4242.npz").write_bytes(b"")
    before = sorted(p.name for p in d.iterdir() if ".tmp" not in p.name and p.name != JOURNAL_DIR)
    run_cli("track", d, check=True)
    assert _own_files(d) == []
    _assert_same_solve(d, ref)
    # The tracker wrote only its own files: solve.usda (and the lock beside shot.usda).
    after = sorted(p.name for p in d.iterdir())
    assert set(after) - set(before) <= {".fauna.lock"}
    for name in ("shot.usda", "setup.usda", "corrections.usda", "model.usda"):
        assert (d / name).read_bytes() == (sample / name).read_bytes()


def test_a_full_disk_is_one_line_and_leaves_no_temp_file(sample, tmp_path):
    """The file-size limit of the process stands in for a full disk (EFBIG where ENOSPC)."""
    d = tmp_path / "shot"
    copy_shot(sample, d)
    before = (d / "solve.usda").read_bytes()

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    out = subprocess.run(_track_cmd(d), capture_output=True, text=True, preexec_fn=limit)
    assert out.returncode == 1
    assert "Traceback" not in out.stderr
    lines = [ln for ln in out.stderr.strip().splitlines() if not ln.startswith("track [")]
    assert len(lines) == 1 and "solve.usda: could not write it (File too large)" in lines[0], lines
    assert _own_files(d) == []
    assert (d / "solve.usda").read_bytes() == before


@pytest.fixture
def small_disk(tmp_path):
    """An 8 MB tmpfs (root only; skipped where mounting is not allowed)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if (
        os.geteuid() != 0
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(mnt)], capture_output=True
        ).returncode
        != 0
    ):
        pytest.skip("a real full disk needs a tmpfs mount (root)")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_real_full_disk_is_one_line_and_resumes_once_freed(reference, sample, small_disk):
    ref, _ = reference
    d = small_disk / "shot"
    copy_shot(sample, d)
    st = os.statvfs(small_disk)
    filler = small_disk / "filler"
    filler.write_bytes(b"\0" * (st.f_bavail * st.f_frsize - 150_000))  # ~150 KB left
    out = subprocess.run(_track_cmd(d), capture_output=True, text=True)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    lines = [ln for ln in out.stderr.strip().splitlines() if not ln.startswith("track [")]
    assert len(lines) == 1 and "could not write it (No space left on device)" in lines[0], lines
    assert [p for p in _own_files(d) if p != JOURNAL_DIR] == []
    assert not list((d / JOURNAL_DIR).glob(".*")) if (d / JOURNAL_DIR).is_dir() else True
    filler.unlink()
    out = _finish(d)
    assert out.returncode == 0, out.stderr
    _assert_same_solve(d, ref)
    assert _own_files(d) == []


def test_enospc_during_a_layer_save_removes_the_temp_file(tmp_path, monkeypatch):
    layer = Sdf.Layer.CreateNew(str(tmp_path / "a.usda"))
    layer.documentation = "first"
    layer.Save()
    layer.documentation = "second"

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(shot_mod.os, "fsync", full)
    with pytest.raises(StageError) as e:
        save_layer_atomically(layer)
    assert str(e.value) == (
        f"{tmp_path / 'a.usda'}: could not write it (No space left on device); nothing was changed"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.usda"]
    assert "first" in (tmp_path / "a.usda").read_text()


def test_checkpoint_bytes_do_not_grow_with_the_frame_index(tmp_path):
    """A 60-frame generated shot, a checkpoint every 5 frames: each journal chunk holds five
    frames, however many came before (a whole save of solve.usda would grow with each one)."""
    n, every = 60, 5
    figure_shot.build(tmp_path, n=n)
    d = tmp_path / "shot"
    sizes = {}

    def watch(done, total, extra=""):
        j = d / JOURNAL_DIR
        for p in j.glob("*.npz") if j.is_dir() else ():
            sizes.setdefault(p.name, p.stat().st_size)

    track(Shot.open(d), TrackOptions(checkpoint_every=every, occlusion="analytic"), progress=watch)
    assert _own_files(d) == []
    chunks = [sizes[k] for k in sorted(sizes)]
    assert len(chunks) == n // every - 2  # the first and last checkpoints save solve.usda whole
    assert max(chunks) <= 1.05 * min(chunks), chunks
    assert chunks[-1] <= 1.05 * chunks[0], chunks
    whole = (d / "solve.usda").stat().st_size
    assert chunks[-1] < 0.2 * whole  # five of 60 frames, not the whole layer
