"""`fauna-usd batch`: shots' steps as Dask tasks, results equal to one `fauna-usd track` at a time.

Small shots cut from sample_stages/quadruped (keys at frames 1 and 17, user
points every 8 frames); the CLI as a subprocess like a user would run it, a
two-worker local cluster, and a scheduler and workers started apart as a
studio would run them.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from conftest import QUADRUPED, REPO, cut_sample, run_cli

from fauna_usd.batch.plan import (
    BatchOptions,
    ClusterError,
    ShotResult,
    choose_intervals,
    clean_split_frames,
    one_line,
    parse_steps,
)

pytest.importorskip("distributed")

SAMPLE = QUADRUPED


def batch(*args, cwd=None) -> subprocess.CompletedProcess:
    return run_cli("batch", *args, cwd=cwd)


def table(out: str) -> dict:
    """The summary table: ``{shot: (frames, fps, result)}``."""
    rows = {}
    lines = out.splitlines()
    start = next(k for k, ln in enumerate(lines) if ln.split()[:4] == ["shot", "frames", "fps", "result"])
    for ln in lines[start + 1 :]:
        m = re.match(r"(\S+)\s+(\d+)\s+(\S+)\s+(.*)$", ln)
        if m:
            rows[m.group(1)] = (int(m.group(2)), m.group(3), m.group(4))
    return rows


def same_layer(a: Path, b: Path) -> None:
    """solve.usda of two shots hold the same bytes (every value, the progress record)."""
    ta, tb = (a / "solve.usda").read_text(), (b / "solve.usda").read_text()
    assert "timeSamples" in ta
    assert ta == tb


@pytest.fixture(scope="module")
def first_batch(tmp_path_factory):
    """Two good shots, one with bad plates, one with a corrupt layer; batched on two workers
    (egl occlusion) while the good ones are tracked one at a time by `fauna-usd track`."""
    root = tmp_path_factory.mktemp("batch")
    shots, ref = root / "shots", root / "ref"
    cut_sample(shots / "sh_a", 12)
    cut_sample(shots / "sh_b", 10)
    cut_sample(shots / "sh_bad", 10)
    (shots / "sh_bad" / "plates" / "f.0004.png").write_bytes(b"not a png")
    cut_sample(shots / "sh_corrupt", 10)
    (shots / "sh_corrupt" / "corrections.usda").write_text('#usda 1.0\ndef Xform "Shot" {\n')
    for name in ("sh_a", "sh_b"):
        shutil.copytree(shots / name, ref / name)
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fauna_usd",
            "batch",
            "sh_a",
            "sh_b",
            "sh_bad",
            "sh_corrupt",
            "--workers",
            "2",
        ],
        cwd=shots,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    for name in ("sh_a", "sh_b"):
        run_cli("track", ref / name, check=True)
    out, err = proc.communicate(timeout=600)
    return SimpleNamespace(
        shots=shots, ref=ref, rc=proc.returncode, out=out, err=err, seconds=time.perf_counter() - t0
    )


def test_batch_equals_track_one_shot_at_a_time(first_batch):
    rows = table(first_batch.out)
    for name, n in (("sh_a", 12), ("sh_b", 10)):
        assert rows[name][0] == n and rows[name][2] == "ok: track", first_batch.out
        same_layer(first_batch.shots / name, first_batch.ref / name)


def test_a_broken_shot_fails_alone(first_batch):
    assert first_batch.rc == 1, first_batch.out + first_batch.err
    rows = table(first_batch.out)
    assert set(rows) == {"sh_a", "sh_b", "sh_bad", "sh_corrupt"}
    assert rows["sh_bad"][2].startswith("failed: ") and "f.0004.png" in rows["sh_bad"][2]
    assert rows["sh_corrupt"][2].startswith("failed: ") and "corrections.usda" in rows["sh_corrupt"][2]
    assert len(first_batch.out.strip().splitlines()) == 5  # the header and one line a shot
    assert "2 of 4 shots failed" in first_batch.err
    assert "Traceback" not in first_batch.err


def test_a_rerun_skips_unchanged_shots(first_batch):
    shots = first_batch.shots
    with open(shots / "sh_b" / "corrections.usda", "a") as fh:
        fh.write("\n")  # the user saved the layer again: sh_b runs
    proc = batch("sh_a", "sh_b", "sh_bad", "--workers", "2", cwd=shots)
    rows = table(proc.stdout)
    assert rows["sh_a"][2].startswith("skipped: unchanged since its last batch"), proc.stdout
    assert rows["sh_b"][2] == "ok: track (nothing to re-track)", proc.stdout
    assert rows["sh_bad"][2].startswith("failed: ")
    assert proc.returncode == 1
    same_layer(shots / "sh_a", first_batch.ref / "sh_a")
    same_layer(shots / "sh_b", first_batch.ref / "sh_b")


@pytest.mark.parametrize(
    "sample, frames, way",
    [("quadruped", 20, ["--one-way"]), ("playground", 45, [])],
    ids=["one-way", "two-way"],
)
def test_split_shot_equals_a_whole_track(tmp_path, sample, frames, way):
    """Split at a clean frame (every segment and the root keyed, every snake has user points):
    the intervals tracked apart and joined give the whole track's solve.usda, byte for byte.
    One-way: the quadruped's first 20 frames, cut at 17. Two-way (the default): the
    playground's first 45 frames (clean frames 22 and 43), cut at 22, where the whole track's
    backward pass, coming down from 43, starts afresh."""
    src = REPO / "sample_stages" / sample
    split, whole = cut_sample(tmp_path / "split", frames, src), cut_sample(tmp_path / "whole", frames, src)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fauna_usd",
            "batch",
            str(split),
            "--split",
            *way,
            "--workers",
            "2",
            "--occlusion",
            "analytic",
        ],
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    tracked = run_cli("track", whole, "--occlusion", "analytic", *way, check=True).stdout
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, out + err
    assert table(out)["split"][2] == "ok: track (2 intervals joined)", out
    if not way:
        assert "two-way (40 frames tracked backward)" in tracked, (
            tracked
        )  # not the chunks' lowest frames (resets)
    same_layer(split, whole)
    assert not list(tmp_path.glob(".split.batch-*"))  # scratch copies removed
    again = run_cli("track", split, "--occlusion", "analytic", *way, check=True).stdout
    assert "nothing to re-track" in again


def test_ctrl_c_stops_cleanly(tmp_path):
    """Ctrl-C (SIGINT to the batch's process group, as a terminal sends it) once one shot is
    done and the other has a checkpoint: exit 130, the finished shot intact, no worker left,
    the stopped shot resumable."""
    from fauna_usd.stage.shot import Shot
    from fauna_usd.stage.solve_io import read_progress

    short, long_ = cut_sample(tmp_path / "short", 4), tmp_path / "long"
    shutil.copytree(SAMPLE, long_)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fauna_usd",
            "batch",
            "short",
            "long",
            "--workers",
            "2",
            "--checkpoint-every",
            "2",
        ],
        cwd=tmp_path,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        t0 = time.monotonic()
        while not (
            (short / ".fauna-batch.json").exists() and "lastFrame" in (long_ / "solve.usda").read_text()
        ):
            assert proc.poll() is None and time.monotonic() - t0 < 300, proc.communicate()
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, out + err
    rows = table(out)
    assert rows["short"][2] in ("ok: track", "ok: finished (reported by its record after Ctrl-C)")
    assert rows["long"][2].startswith("interrupted"), out
    assert "Traceback" not in err, err
    for _ in range(50):  # the workers end with the cluster
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
    else:
        raise AssertionError("worker processes outlived the batch")
    prog = read_progress(Shot.open(long_))
    assert prog is not None and not prog["complete"] and prog["lastFrame"] < 32


def _start(args: list) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "dask", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def _stop(proc: subprocess.Popen | None) -> None:
    if proc is None or proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _scheduler_address(proc: subprocess.Popen, timeout: float = 120.0) -> str:
    t0 = time.monotonic()
    for line in proc.stdout:
        m = re.search(r"Scheduler at:\s+(tcp://127\.0\.0\.1:\d+)", line)
        if m:
            return m.group(1)
        if time.monotonic() - t0 > timeout:
            break
    raise AssertionError("the scheduler never said its address")


def test_a_scheduler_and_workers_started_apart(tmp_path):
    """`dask scheduler` and `dask worker` as separate processes on 127.0.0.1, as a studio
    runs them; the workers import this tree's fauna_usd and see the shots at their paths."""
    from fauna_usd.batch import run_batch

    shot, ref = cut_sample(tmp_path / "sh_ext", 10), cut_sample(tmp_path / "ref", 10)
    sched = workers = None
    try:
        sched = _start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"])
        addr = _scheduler_address(sched)
        workers = _start(
            ["worker", addr, "--nworkers", "2", "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"]
        )
        run_cli("track", ref, "--occlusion", "analytic", check=True)
        seen = {}

        def look(client):
            client.wait_for_workers(2, timeout=120)
            seen.update(client.run(lambda: __import__("fauna_usd").__file__))

        results, interrupted = run_batch(
            [shot, tmp_path / "nowhere"], BatchOptions(occlusion="analytic"), scheduler=addr, on_cluster=look
        )
    finally:
        _stop(workers)
        _stop(sched)
    assert not interrupted
    assert len(seen) == 2 and all(Path(f).is_relative_to(REPO) for f in seen.values()), seen
    ok, missing = results
    assert (ok.status, ok.frames) == ("ok", 10), ok
    assert missing.status == "failed" and "no shot here" in missing.message
    same_layer(shot, ref)


# -- the parts without a cluster -----------------------------------------------------------
def test_steps_are_checked():
    assert parse_steps("export,track") == ("track", "export")
    with pytest.raises(ValueError, match="track, filter, export, preview"):
        parse_steps("track,render")


def test_intervals_cut_at_allowed_frames_nearest_even_parts():
    assert choose_intervals(range(1, 33), [17], 2) == [range(1, 17), range(17, 33)]
    assert choose_intervals(range(1, 33), [5, 9, 17, 25], 4) == [
        range(1, 9),
        range(9, 17),
        range(17, 25),
        range(25, 33),
    ]
    assert choose_intervals(range(1, 33), [], 4) == [range(1, 33)]
    assert choose_intervals(range(1, 33), [32], 2) == [range(1, 33)]  # too short an interval


def test_clean_split_frames_of_the_quadruped():
    from fauna_usd.stage.shot import Shot
    from fauna_usd.stage.track_inputs import read_track_inputs

    shot = Shot.open(SAMPLE)
    inputs = read_track_inputs(shot)
    assert clean_split_frames(inputs, shot.frames).tolist() == [17]  # keys 1, 17; users 1, 9, 17, 25
    assert clean_split_frames(inputs, shot.frames, velocity=1.0).tolist() == []
    del inputs.snakes[0].input.user[17]  # a snake carries over 17
    assert clean_split_frames(inputs, shot.frames).tolist() == []


def test_one_line_errors():
    from fauna_usd.errors import StageError

    assert one_line(StageError("shot x: bad\nmore")) == "shot x: bad"
    assert one_line(RuntimeError("GL error\n  detail")) == "RuntimeError: GL error"
    assert ShotResult("s", "ok", frames=10, seconds=2.0).fps == 5.0


def test_without_dask_the_verb_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    from fauna_usd.cli import main

    monkeypatch.setitem(sys.modules, "distributed", None)
    assert main(["batch", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install fauna_usd[batch]" in err, err


class _FakeClient:
    def __init__(self, found):
        self.found = found

    def run(self, fn, shots):
        return self.found


def test_the_probe_names_the_worker_that_lacks_the_package_or_a_shot():
    from fauna_usd import __version__
    from fauna_usd.batch.run import _probe_function, check_workers

    here = _probe_function()(["/no/such/shot", str(SAMPLE)])
    assert here["version"] == __version__ and here["missing"] == ["/no/such/shot"]
    good = {"host": "h1", "python": "py", "version": __version__, "package": "p", "missing": []}
    lacks = {
        "host": "h2",
        "python": "py",
        "error": "ModuleNotFoundError: No module named 'fauna_usd'",
        "missing": [],
    }
    with pytest.raises(ClusterError, match=r"worker tcp://b .*host h2.* cannot import fauna_usd"):
        check_workers(_FakeClient({"tcp://a": good, "tcp://b": lacks}), [], same_package=False)
    blind = dict(good, host="h3", missing=["/shots/sh010"])
    with pytest.raises(
        ClusterError,
        match=r"worker tcp://c \(host h3\) does not see shot "
        r"/shots/sh010.*same path",
    ):
        check_workers(_FakeClient({"tcp://a": good, "tcp://c": blind}), ["/shots/sh010"], same_package=False)
    nowhere = check_workers(
        _FakeClient({"tcp://a": blind, "tcp://c": blind}), ["/shots/sh010"], same_package=False
    )
    assert nowhere == {"/shots/sh010"}


class _GLError(Exception):
    """Like pyrender's GLError: its constructor takes arguments pickle does not pass back."""

    def __init__(self, err, description):
        super().__init__(f"GLError(err={err}, description={description!r})")


def test_an_error_that_does_not_pickle_travels_as_one_line(tmp_path, monkeypatch):
    import pickle

    import fauna_usd.track
    from fauna_usd.batch.tasks import Prepared, finish_shot

    with pytest.raises(TypeError):
        pickle.loads(pickle.dumps(_GLError(1282, "invalid operation")))

    def broken(*args, **kwargs):
        raise _GLError(1282, "invalid operation")

    shot = cut_sample(tmp_path / "sh", 4)
    monkeypatch.setattr(fauna_usd.track, "track", broken)
    result = finish_shot(str(shot), BatchOptions(), Prepared(str(shot), "run"))
    assert pickle.loads(pickle.dumps(result)) == result
    assert (result.status, result.message) == (
        "failed",
        "_GLError: GLError(err=1282, description='invalid operation')",
    )


def test_options_are_checked():
    with pytest.raises(ValueError, match="mean, gaussian, savgol"):
        BatchOptions(filter="median:3")
    assert BatchOptions(steps=("track", "filter")).record() == {
        "steps": ["track", "filter"],
        "occlusion": "egl",
        "bothWays": True,
        "filter": "mean:3",
    }


def test_local_workers_get_their_share_of_the_cores():
    from fauna_usd.batch.run import worker_environment

    env = worker_environment(2, cores=8)
    assert env["OPENCV_FOR_THREADS_NUM"] == 4 and env["LP_NUM_THREADS"] == 4
    assert env["OMP_NUM_THREADS"] == 1  # Dask's own default is kept
    assert worker_environment(4, cores=2)["OPENCV_FOR_THREADS_NUM"] == 1


def test_local_workers_start_with_one_opencv_thread_each_here(tmp_path):
    """Two workers on this machine: OpenCV in each runs cores // 2 threads (not one a core)."""
    from fauna_usd.batch import run_batch

    seen = {}

    def look(client):
        def threads():
            import os

            import cv2

            return cv2.getNumThreads(), os.environ.get("LP_NUM_THREADS")

        seen.update(client.run(threads))

    run_batch(
        [tmp_path / "a", tmp_path / "b"], BatchOptions(occlusion="analytic"), workers=2, on_cluster=look
    )
    share = max(1, (os.cpu_count() or 1) // 2)
    assert len(seen) == 2 and set(seen.values()) == {(share, str(share))}, seen
