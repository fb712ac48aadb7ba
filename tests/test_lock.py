"""One writer per shot (fauna_usd.stage.lock): refused second writers, stale locks, readers.

The CLI runs as a subprocess like a user would, on copies of the bundled samples.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO, run_cli

from fauna_usd.stage.lock import LOCK_NAME, ShotBusyError, shot_lock

SAMPLES = REPO / "sample_stages"


def copy_sample(tmp_path: Path, name: str) -> Path:
    dst = tmp_path / name
    shutil.copytree(SAMPLES / name, dst)
    return dst


def start_cli(*args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "fauna_usd", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_holder(shot: Path, proc: subprocess.Popen, timeout: float = 120.0) -> dict:
    """Wait until ``proc`` holds the shot's lock (its metadata is in the lock file)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the holder ended before taking the lock:\n{out}\n{err}")
        try:
            info = json.loads((shot / LOCK_NAME).read_text() or "null")
        except (OSError, ValueError):
            info = None
        if info and info.get("pid") == proc.pid:
            return info
        time.sleep(0.05)
    raise AssertionError("the holder never took the lock")


def solved_frames(shot: Path) -> int:
    out = run_cli("info", shot, check=True).stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("solved"))
    return int(line.split()[1])


def assert_refused(proc: subprocess.CompletedProcess, verb: str, holder_pid: int) -> None:
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"is being written by `fauna-usd {verb}` (pid {holder_pid}, since " in lines[0]
    assert lines[0].endswith("wait for it or stop it"), lines[0]


def _interrupt(proc: subprocess.Popen) -> tuple:
    """Stop a holder as a user's Ctrl-C does (SIGINT) once a test has what it needs; its output."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=600)


#: What the holder tracks in the tests below: enough of the dancer's 150 frames that it still
#: holds the lock while another command starts, reads the shot and is refused (or reads).
HOLDER = ("--occlusion", "analytic", "--frames", "1:40")


def test_second_track_is_refused_and_nothing_is_lost(tmp_path):
    shot = copy_sample(tmp_path, "dancer")
    first = start_cli("track", shot, *HOLDER)
    try:
        info = wait_for_holder(shot, first)
        assert info["verb"] == "track"
        second = run_cli("track", shot, "--frames", "100:120")
        assert first.poll() is None, "the first track ended before the second tried"
        assert_refused(second, "track", first.pid)
        assert second.stdout == ""
    finally:
        out, err = first.communicate(timeout=600)
    assert first.returncode == 0, out + err
    assert solved_frames(shot) == 40  # the first track's result is whole
    assert (shot / LOCK_NAME).read_text() == ""  # released


def test_filter_during_track_is_refused(tmp_path):
    shot = copy_sample(tmp_path, "dancer")
    assert run_cli("track", shot, "--occlusion", "none", "--frames", "1:5").returncode == 0
    track = start_cli("track", shot, *HOLDER)
    try:
        wait_for_holder(shot, track)
        filt = run_cli("filter", shot, "--gaussian", "1.5")
        assert track.poll() is None, "the track ended before filter tried"
        assert_refused(filt, "track", track.pid)
    finally:
        out, err = _interrupt(track)
    assert track.returncode in (0, 130), out + err  # stopped by Ctrl-C (or already done)
    assert (shot / LOCK_NAME).read_text() == ""  # released
    # Once the track is stopped, filter runs.
    assert run_cli("filter", shot, "--gaussian", "1.5").returncode == 0


def test_readers_do_not_block_during_track(tmp_path):
    shot = copy_sample(tmp_path, "dancer")
    track = start_cli("track", shot, *HOLDER)
    try:
        wait_for_holder(shot, track)
        for args in (("info", shot), ("snake", "list", shot), ("key", shot, "--list")):
            r = run_cli(*args)
            assert r.returncode == 0, r.stderr
        assert track.poll() is None, "the track ended before the readers were done"
    finally:
        _interrupt(track)


def test_stale_lock_of_a_killed_track_is_reclaimed(tmp_path):
    shot = copy_sample(tmp_path, "quadruped")
    track = start_cli("track", shot, "--occlusion", "analytic")
    wait_for_holder(shot, track)
    track.send_signal(signal.SIGKILL)
    track.communicate()
    stale = json.loads((shot / LOCK_NAME).read_text())
    assert stale["pid"] == track.pid  # the metadata stays behind, the lock does not
    r = run_cli("track", shot, "--occlusion", "analytic")
    assert r.returncode == 0, r.stderr
    assert f"`fauna-usd track` (pid {track.pid}" in r.stderr
    assert "ended without releasing the lock" in r.stderr
    assert solved_frames(shot) == 32
    assert (shot / LOCK_NAME).read_text() == ""


@pytest.mark.parametrize(
    "argv",
    [
        ("key", "{shot}", "--frame", "5"),
        ("snake", "remove", "{shot}", "--name", "spine0"),
        ("snake", "add", "{shot}", "--name", "extra", "--frame", "1", "--points", "10,10 20,20"),
        ("anchor", "{shot}", "--frame", "1"),
        ("ingest", "{shot}/plates", "--out", "{shot}", "--force"),
    ],
    ids=lambda a: " ".join(a[:2]).replace("{shot}", "").strip(),
)
def test_every_writer_is_refused_while_another_holds_the_lock(tmp_path, argv):
    shot = copy_sample(tmp_path, "quadruped")
    before = {p.name: p.read_bytes() for p in shot.glob("*.usda")}
    code = (
        "import sys, time\n"
        "from fauna_usd.stage.lock import shot_lock\n"
        "with shot_lock(sys.argv[1], 'track'):\n"
        "    print('held', flush=True)\n"
        "    time.sleep(120)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code, str(shot)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        r = run_cli(*(a.replace("{shot}", str(shot)) for a in argv))
        assert_refused(r, "track", holder.pid)
    finally:
        holder.kill()
        holder.communicate()
    assert {p.name: p.read_bytes() for p in shot.glob("*.usda")} == before  # nothing written


def test_lock_is_reentrant_and_released(tmp_path):
    shot = copy_sample(tmp_path, "quadruped")
    with shot_lock(shot, "track"):
        with shot_lock(shot / "shot.usda", "filter"):  # same process: re-entrant
            assert json.loads((shot / LOCK_NAME).read_text())["verb"] == "track"
        assert json.loads((shot / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert (shot / LOCK_NAME).read_text() == ""


def test_lock_refuses_a_writer_that_read_a_shot_changed_meanwhile(tmp_path):
    from fauna_usd.stage.shot import Shot

    shot_dir = copy_sample(tmp_path, "quadruped")
    shot = Shot.open(shot_dir)
    other = Shot.open(shot_dir)
    with shot_lock(other, "key"):
        other.save("setup")
    with (
        pytest.raises(
            ShotBusyError,
            match=r"changed on disk after this command read it "
            r"\(setup.usda",
        ),
        shot_lock(shot, "key"),
    ):
        pass


def test_a_shot_locked_twice_in_turn_is_not_refused_for_its_own_saves(tmp_path):
    from fauna_usd.stage.shot import Shot

    shot = Shot.open(copy_sample(tmp_path, "quadruped"))
    for _ in range(2):
        with shot_lock(shot, "key"):
            shot.save("setup")


def test_missing_shot(tmp_path):
    with shot_lock(tmp_path / "new", "ingest", missing_ok=True) as held:
        assert held is None
    with pytest.raises(Exception, match="no shot here"), shot_lock(tmp_path, "track"):
        pass


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_shot_is_one_line(tmp_path):
    shot = copy_sample(tmp_path, "quadruped")
    shot.chmod(0o555)
    try:
        r = run_cli("filter", shot, "--gaussian", "1.0")
    finally:
        shot.chmod(0o755)
    assert r.returncode == 1 and "Traceback" not in r.stderr
