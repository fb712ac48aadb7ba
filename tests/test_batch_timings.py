"""`fauna-usd batch --timings` and the order of the tracks: the longest shot first.

Small shots cut from sample_stages/quadruped, a two-worker local cluster
through the CLI as a subprocess (as a user runs it), and the timeline's
arithmetic on hand-made task times.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from types import SimpleNamespace

import pytest
from conftest import cut_sample, run_cli

from fauna_usd.batch.timings import TaskTime, Timeline, task_clock

pytest.importorskip("distributed")

#: A task line of the breakdown: "  12.30 ..  20.10    7.80 (cpu   7.20)  finish sh_long".
TASK_LINE = re.compile(r"^\s+(-?[\d.]+) \.\.\s+([\d.]+)\s+([\d.]+) \(cpu\s+([\d.]+)\)\s+(\w+) (\S+)")


@pytest.fixture(scope="module")
def ordered_batch(tmp_path_factory):
    """Two 4-frame shots, then a 16-frame one, given in that order to a two-worker batch with
    --timings, while a copy of the long one is tracked by `fauna-usd track`."""
    root = tmp_path_factory.mktemp("order")
    shots = root / "shots"
    cut_sample(shots / "sh_a", 4)
    cut_sample(shots / "sh_b", 4)
    cut_sample(shots / "sh_long", 16)
    shutil.copytree(shots / "sh_long", root / "ref")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fauna_usd",
            "batch",
            "sh_a",
            "sh_b",
            "sh_long",
            "--workers",
            "2",
            "--occlusion",
            "analytic",
            "--timings",
        ],
        cwd=shots,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    run_cli("track", root / "ref", "--occlusion", "analytic", check=True)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, out + err
    tasks = []
    worker = None
    for line in out.splitlines():
        m = re.match(r"^  worker (\S+): busy", line)
        if m:
            worker = m.group(1)
        m = TASK_LINE.match(line)
        if m:
            a, b, wall, cpu = map(float, m.groups()[:4])
            tasks.append(
                SimpleNamespace(
                    start=a, end=b, wall=wall, cpu=cpu, kind=m.group(5), shot=m.group(6), worker=worker
                )
            )
    return SimpleNamespace(root=root, shots=shots, out=out, tasks=tasks)


def test_timings_list_every_task_on_its_worker(ordered_batch):
    tasks, out = ordered_batch.tasks, ordered_batch.out
    assert sorted((t.kind, t.shot) for t in tasks) == sorted(
        [(k, s) for k in ("prepare", "finish") for s in ("sh_a", "sh_b", "sh_long")]
    ), out
    assert len({t.worker for t in tasks}) == 2, out  # both workers took tasks
    long_track = next(t for t in tasks if (t.kind, t.shot) == ("finish", "sh_long"))
    assert long_track.cpu > 0.0 and long_track.wall > 0.0
    for w in {t.worker for t in tasks}:  # a worker runs one task at a time
        mine = sorted((t for t in tasks if t.worker == w), key=lambda t: t.start)
        assert all(a.end <= b.start + 0.011 for a, b in zip(mine, mine[1:])), out
    for label in (
        "cluster started",
        "workers probed",
        "last result",
        "shutdown",
        "total",
        "client process cpu",
    ):
        assert label in out, out
    for w in {t.worker for t in tasks}:  # the worker's whole process: at least its tasks
        m = re.search(rf"worker {re.escape(w)}: busy [\d.]+ \(cpu ([\d.]+); process cpu ([\d.]+)\)", out)
        assert m and float(m.group(2)) >= float(m.group(1)) - 0.011, out
    total = float(re.search(r"total\s+([\d.]+)", out).group(1))
    assert max(t.end for t in tasks) <= total


def test_the_longest_shot_starts_first_wherever_it_is_given(ordered_batch):
    """sh_long is given last: it still takes one of the two workers first, and it is tracked
    exactly as `fauna-usd track` tracks it alone."""
    tracks = sorted((t for t in ordered_batch.tasks if t.kind == "finish"), key=lambda t: t.start)
    assert "sh_long" in {t.shot for t in tracks[:2]}, ordered_batch.out
    prepares = [t for t in ordered_batch.tasks if t.kind == "prepare"]
    assert max(p.end for p in prepares) <= min(t.start for t in tracks) + 0.011  # planned first
    got = (ordered_batch.shots / "sh_long" / "solve.usda").read_text()
    assert "timeSamples" in got and got == (ordered_batch.root / "ref" / "solve.usda").read_text()


def test_worker_spans_count_idle_time_after_the_last_task():
    tl = Timeline()
    tl.mark("start", 100.0)
    tl.mark("cluster", 102.0)
    tl.workers.extend(["w1", "w2", "w3"])
    tl.add(
        [
            TaskTime("prepare", "a", worker="w1", started=102.5, ended=103.0, cpu=0.4),
            TaskTime("finish", "a", worker="w1", started=103.5, ended=120.0, cpu=16.0),
            TaskTime("finish", "b", worker="w2", started=103.0, ended=110.0, cpu=6.5),
            None,
        ]
    )
    tl.mark("results", 120.5)
    spans = tl.worker_spans()
    assert spans["w1"] == pytest.approx((17.0, 16.4, 0.5, 0.5, 0.5))
    assert spans["w2"] == pytest.approx((7.0, 6.5, 1.0, 0.0, 10.5))
    assert spans["w3"] == pytest.approx((0.0, 0.0, 18.5, 0.0, 0.0))  # never had a task
    text = "\n".join(tl.lines())
    assert "idle 1.00 before its first task, 0.00 between tasks, 10.50 after its last" in text


def test_task_clock_measures_cpu_of_the_process():
    with task_clock("finish", "/shots/sh010", "1-16") as t:
        x = 0
        for k in range(2_000_000):
            x += k
    assert (t.kind, t.shot, t.part) == ("finish", "sh010", "1-16")
    assert t.worker.startswith("pid ")  # not on a Dask worker
    assert t.wall > 0 and 0 < t.cpu <= t.wall + 0.05


def test_local_workers_run_without_dasks_profiler(tmp_path):
    """The local cluster's workers sample no task stacks (no dashboard shows them) and check
    their event loop every 0.5 s; shots that are not there fail alone, as before."""
    from fauna_usd.batch import BatchOptions, run_batch

    seen = {}

    def look(client):
        def settings(dask_worker):
            import dask

            return (
                "profile" in dask_worker.periodic_callbacks,
                dask.config.get("distributed.admin.tick.interval"),
            )

        seen.update(client.run(settings))

    results, _ = run_batch(
        [tmp_path / "a", tmp_path / "b"], BatchOptions(occlusion="analytic"), workers=2, on_cluster=look
    )
    assert len(seen) == 2 and set(seen.values()) == {(False, "500ms")}, seen
    assert [r.status for r in results] == ["failed", "failed"]
