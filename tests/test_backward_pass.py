"""The backward pass of a two-way track as independent chunks (fauna_usd.backward_pass).

A chunk starts from the forward result at a restart frame and reads nothing
from another chunk, so it may run on a second process while the forward pass
goes on: the result must not depend on where, or in which order, chunks ran.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, copy_shot

from fauna_usd.backward_pass import Chunk, backward_chunks, pool_wanted
from fauna_usd.track_options import TrackOptions

DANCER = REPO / "sample_stages" / "dancer"


def test_chunks_start_after_each_restart_and_cover_the_pass_once():
    back = range(40, 0, -1)  # below the last reset, 41
    chunks = backward_chunks(back, restarts={11, 21, 31}, keyed_clean={21}, last=60)
    assert chunks == [
        Chunk(40, 31, 41, 60),  # the pass's own start: the forward result at 41 and 42
        Chunk(30, 21, 31, 60),  # a user-point restart reads the frame after it too
        Chunk(20, 11, 21, 21),  # a clean frame: as a split interval's end, nothing after it
        Chunk(10, 1, 11, 60),
    ]
    frames = [f for c in chunks for f in c.frames]
    assert frames == list(back)
    assert chunks[0].needs == (41, 42) and chunks[2].needs == (21,)


def test_a_chunk_does_not_step_its_lowest_frames_where_the_forward_pass_has_the_whole_weight():
    back = range(40, 0, -1)
    full = {1, 2, 11, 21, 31, 41, 35}  # the reset frames (35: a frame inside a chunk)
    chunks = backward_chunks(back, restarts={11, 21, 31}, keyed_clean={21}, last=60, full=full)
    assert chunks == [
        Chunk(40, 32, 41, 60),
        Chunk(30, 22, 31, 60),
        Chunk(20, 12, 21, 21),
        Chunk(10, 3, 11, 60),
    ]
    # Every frame the blend takes from the backward pass (weight below 1) is still stepped.
    from fauna_usd.two_way import forward_weights

    stepped = {f for c in chunks for f in c.frames}
    w = dict(zip(back, forward_weights(np.array(list(back)), np.array(sorted(full | {41})))))
    assert {f for f in back if w[f] < 1.0} <= stepped
    # A chunk with nothing left is left out.
    assert backward_chunks(range(12, 10, -1), {12}, set(), 20, full={11, 12}) == []


def test_no_restart_is_one_chunk():
    assert backward_chunks(range(9, 0, -1), set(), set(), 20) == [Chunk(9, 1, 10, 20)]
    assert backward_chunks(range(0), {3}, set(), 20) == []


@pytest.mark.parametrize(
    "jobs, env, frames, expected",
    [
        (1, "", 60, False),  # asked for one process
        (2, "", 60, True),
        (0, "1", 60, False),  # the environment's default
        (0, "2", 60, True),
        (2, "", 10, False),  # too few frames behind the topmost chunk to pay for a process
    ],
)
def test_pool_wanted(monkeypatch, jobs, env, frames, expected):
    monkeypatch.setenv("FAUNA_USD_TRACK_JOBS", env)
    chunks = [Chunk(100, 91, 101, 120), Chunk(90, 91 - frames, 91, 120)]
    assert pool_wanted(TrackOptions(jobs=jobs), chunks) is expected


def test_two_processes_give_the_one_process_result(tmp_path):
    """The dancer sample's first 41 frames (user points every 10 frames, one key): the chunks
    below the topmost tracked on a second process give solve.usda exactly as all in one."""
    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import track

    out = {}
    for jobs in (1, 2):
        d = copy_shot(DANCER, tmp_path / f"jobs{jobs}")
        summary = track(Shot.open(d), TrackOptions(frames=range(1, 42), occlusion="analytic", jobs=jobs))
        out[jobs] = ((d / "solve.usda").read_text(), summary)
    # Frames 40..32, 30..22, 20..12 and 10..2: not the reset frames 31, 21, 11 and 1 at the
    # chunks' ends (the blend takes the forward result there).
    assert out[1][1].backward_frames == out[2][1].backward_frames == 36
    assert out[1][1].backward_frames_elsewhere == 0
    assert out[2][1].backward_frames_elsewhere == 27  # all but the topmost chunk (frames 40..32)
    assert out[1][0] == out[2][0]


def test_the_restart_mode_is_recorded_and_old_records_read_as_clean():
    rec = TrackOptions().record()
    assert rec["backwardRestarts"] == "user"
    assert "backwardRestarts" not in TrackOptions(backward_restarts="clean").record()
    old = {k: v for k, v in rec.items() if k != "backwardRestarts"}
    assert TrackOptions().with_record(old).backward_restarts == "clean"


def _track_on(shot_dir: str) -> tuple:
    """A Dask task: the dancer's first 31 frames tracked inside a worker (as fauna-usd batch does)."""
    from distributed import get_worker

    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import track

    summary = track(Shot.open(shot_dir), TrackOptions(frames=range(1, 32), occlusion="analytic"))
    tasks = [(t.kind, t.part, t.worker, t.wall, t.cpu) for t in summary.tasks_elsewhere]
    return (
        summary.backward_frames_elsewhere,
        (Path(shot_dir) / "solve.usda").read_text(),
        tasks,
        get_worker().address,
    )


def test_inside_a_dask_worker_the_chunks_are_cluster_tasks(tmp_path):
    """A worker process may not start one of its own: the chunks behind the forward pass go to
    the cluster as tasks instead (here a two-worker LocalCluster), with the one-process result."""
    from distributed import Client, LocalCluster

    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import track

    one = copy_shot(DANCER, tmp_path / "one")
    track(Shot.open(one), TrackOptions(frames=range(1, 32), occlusion="analytic", jobs=1))
    d = copy_shot(DANCER, tmp_path / "dask")
    (d / ".backward-0123").mkdir()  # a killed track's claims: removed by the next one
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        elsewhere, text, tasks, here = client.submit(_track_on, str(d)).result()
    assert elsewhere == 18  # both chunks below the topmost (20..12, 10..2), on the other worker
    # Their tasks as the other worker timed them (fauna-usd batch --timings lists them).
    assert sorted(t[:2] for t in tasks) == [("backward", "10-2"), ("backward", "20-12")]
    assert all(t[2] != here and t[3] > 0 and t[4] >= 0 for t in tasks)
    assert text == (one / "solve.usda").read_text()
    assert not list(d.glob(".backward-*"))  # its own claims removed too


def test_a_chunk_whose_process_died_is_handed_back(tmp_path):
    """The second process killed (out of memory, say): its chunks come back as None, for the
    track to run them itself, and the pool still closes."""
    import os
    import signal

    from fauna_usd.backward_pass import BackwardPool
    from fauna_usd.stage.shot import Shot
    from fauna_usd.stage.track_inputs import read_track_inputs

    shot = Shot.open(DANCER)
    pool = BackwardPool(DANCER, read_track_inputs(shot), TrackOptions(occlusion="analytic"))
    try:
        chunk = Chunk(10, 1, 11, 150)
        pool.submit(chunk, {11: None, 12: None})
        for pid in list(pool.executor._processes):
            os.kill(pid, signal.SIGKILL)
        assert pool.results() == {chunk: None}
    finally:
        pool.close()
