"""Guarded outputs, range-checked option values and the one error boundary, run as a user would.

Every case runs ``python -m fauna_usd ...`` on a copy of sample_stages/quadruped and
must end in exit 1 with exactly one line on stderr, ``fauna-usd VERB: error: ...``
naming the problem, and leave every file of the shot byte-identical.
"""

from __future__ import annotations

import hashlib
import os
import shutil

import pytest
from conftest import REPO, run_cli

SAMPLE = REPO / "sample_stages" / "quadruped"


def _digest(root) -> dict:
    """Hashes of every file the user or the tracker authored (the shot lock's own file aside)."""
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".fauna.lock"
    }


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """A copy of the quadruped sample (shared by the module: no case may change it)."""
    root = tmp_path_factory.mktemp("guards") / "S"
    shutil.copytree(SAMPLE, root)
    (root.parent / "nan.bvh").write_text(
        "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n"
        "End Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.04\nnan 0 0\n"
    )
    return root


def _one_error_line(proc, verb: str, *expect: str) -> str:
    lines = proc.stderr.splitlines()
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"fauna-usd {verb}: error: "), lines[0]
    for e in expect:
        assert e in lines[0], (e, lines[0])
    return lines[0]


def _run_refused(shot, args: list, verb: str, *expect: str):
    before = _digest(shot)
    args = [str(a).replace("{S}", str(shot)).replace("{D}", str(shot.parent)) for a in args]
    line = _one_error_line(run_cli(*args, cwd=shot.parent), verb, *expect)
    assert _digest(shot) == before, f"the shot changed: {line}"


# --- every class of bad option value: refused where it is parsed -------------------------------
VALUES = [
    (["filter", "{S}", "--gaussian", "inf"], "filter", "--gaussian", "'inf'"),
    (["filter", "{S}", "--gaussian", "nan"], "filter", "--gaussian"),
    (["filter", "{S}", "--gaussian", "0"], "filter", "--gaussian"),
    (["filter", "{S}", "--gaussian", "1e9"], "filter", "--gaussian", "<= 1000"),
    (["filter", "{S}", "--mean", "-3"], "filter", "--mean"),
    (["filter", "{S}", "--mean", "99999999"], "filter", "--mean"),
    (["filter", "{S}", "--savgol", "5,9"], "filter", "--savgol"),
    (["filter", "{S}", "--savgol", "x"], "filter", "--savgol"),
    (["export", "{S}", "--bvh", "{D}/o.bvh", "--bvh-scale", "nan"], "export", "--bvh-scale"),
    (["export", "{S}", "--bvh", "{D}/o.bvh", "--bvh-scale", "inf"], "export", "--bvh-scale"),
    (["export", "{S}", "--bvh", "{D}/o.bvh", "--bvh-scale", "0"], "export", "--bvh-scale"),
    (["export", "{S}", "--bvh", "{D}/o.bvh", "--bvh-scale", "-1"], "export", "--bvh-scale"),
    (["key", "{S}", "--frame", "1", "--translate", "0,1e308,0"], "key", "--translate"),
    (["key", "{S}", "--frame", "1", "--translate", "0,nan,0"], "key", "--translate"),
    (["key", "{S}", "--frame", "1", "--segment", "spine0", "--rotate", "1,2"], "key", "--rotate"),
    (["key", "{S}", "--frame", "1", "--from-bvh", "{D}/nan.bvh"], "key", "nan.bvh", "finite"),
    (["key", "{S}", "--frame", "1", "--from-bvh", "{D}/o.bvh", "--bvh-frame", "-1"], "key", "--bvh-frame"),
    (["key", "{S}", "--frame", "99999999999"], "key", "--frame"),
    (["key", "{S}", "--frame", "999"], "key", "outside"),
    (
        ["snake", "move", "{S}", "--name", "spine0", "--frame", "1", "--point", "-1", "--to", "1,1"],
        "snake move",
        "--point",
    ),
    (
        ["snake", "move", "{S}", "--name", "spine0", "--frame", "1", "--point", "5", "--to", "1,1"],
        "snake",
        "--point 5",
        "0..4",
    ),
    (["snake", "move", "{S}", "--name", "spine0", "--frame", "1", "--by", "inf,0"], "snake move", "--by"),
    (
        ["snake", "move", "{S}", "--name", "spine0", "--frame", "1", "--by", "1,1", "--rotate", "nan"],
        "snake move",
        "--rotate",
    ),
    (
        ["snake", "add", "{S}", "--name", "q", "--frame", "1", "--points", "1,1 2,2", "--segment", "noSuch"],
        "snake",
        "'noSuch'",
        "not a segment",
    ),
    (["snake", "add", "{S}", "--name", "q", "--frame", "1", "--points", "1,1 1e300,2"], "snake", "--points"),
    (["ingest", "{S}/plates", "--out", "{D}/N1", "--units-per-pixel", "0"], "ingest", "--units-per-pixel"),
    (["ingest", "{S}/plates", "--out", "{D}/N1", "--units-per-pixel", "inf"], "ingest", "--units-per-pixel"),
    (["ingest", "{S}/plates", "--out", "{D}/N1", "--fps", "inf"], "ingest", "--fps"),
    (["ingest", "{S}/plates", "--out", "{D}/N1", "--fps", "0"], "ingest", "--fps"),
    (["ingest", "{S}/plates", "--out", "{D}/N1", "--frames", "5:2"], "ingest", "--frames"),
    (["track", "{S}", "--frames", "1:x"], "track", "--frames"),
    (["track", "{S}", "--checkpoint-every", "0"], "track", "--checkpoint-every"),
    (["track", "{S}", "--solve-tolerance", "nan"], "track", "--solve-tolerance"),
    (["track", "{S}", "--velocity", "inf"], "track", "--velocity"),
    (["anchor", "{S}", "--frame", "1.5"], "anchor", "--frame"),
    (["snake-auto", "{S}", "--frame", "1", "--max-snakes", "0"], "snake-auto", "--max-snakes"),
    (["synth", "--motion", "{D}/nan.bvh", "--out", "{D}/N2", "--size", "1x1"], "synth", "--size"),
    (["synth", "--motion", "{D}/nan.bvh", "--out", "{D}/N2", "--seed", "-1"], "synth", "--seed"),
    (["synth", "--motion", "{D}/nan.bvh", "--out", "{D}/N2", "--margin", "0.5"], "synth", "--margin"),
    (["synth", "--motion", "{D}/nan.bvh", "--out", "{D}/N2", "--view", "inf"], "synth", "--view"),
    (["synth", "--motion", "{D}/nan.bvh", "--out", "{D}/N2", "--noise", "-1"], "synth", "--noise"),
    (["synth", "--motion", "{D}/nan.bvh", "--out", "{D}/N2"], "synth", "nan.bvh", "finite"),
    (["preview", "{S}", "--out", "{D}/pv", "--frames", "2:1"], "preview", "--frames"),
    (["demo", "--frames", "a:b"], "demo", "--frames"),
    (["eval", "{S}", "--truth", "{S}/shot.usda"], "eval", "layer of the shot itself"),
    (["eval", "{S}", "--truth", "{D}/missing.usda"], "eval", "missing.usda", "no such file"),
]


@pytest.mark.parametrize(
    "args, verb, expect",
    [(a, v, tuple(e)) for a, v, *e in VALUES],
    ids=[" ".join(v[0]).replace("{S}", "S").replace("{D}/", "") for v in VALUES],
)
def test_bad_value_is_one_line_and_exit_1(shot, args, verb, expect):
    _run_refused(shot, args, verb, *expect)


# --- outputs that would overwrite the shot's own files ------------------------------------------
OUTPUTS = [
    (["export", "{S}", "--skel", "{S}/corrections.usda"], "export", "corrections layer"),
    (["export", "{S}", "--bvh", "{S}/shot.usda"], "export", "root layer"),
    (["export", "{S}", "--skel", "{S}/setup.usda"], "export", "setup layer"),
    (["export", "{S}", "--bvh", "{S}/model.usda"], "export", "model asset"),
    (["export", "{S}", "--bvh", "{S}/plates/f.0003.png"], "export", "plate frame 3"),
    (["export", "{S}", "--bvh", "{S}/plates/../solve.usda"], "export", "solve layer"),
    (["export", "{S}", "--bvh", "S/solve.usda"], "export", "solve layer"),  # relative
    (["export", "{S}", "--skel", "{D}/link.usda"], "export", "corrections layer"),  # symlink
    (["export", "{S}", "--bvh", "{S}"], "export", "is a folder"),
    (["export", "{S}", "--bvh", "{D}/no/such/o.bvh"], "export", "does not exist"),
    (["export", "{S}", "--bvh", "{S}/shot.usda/o.bvh"], "export", "not a folder"),
    (["snake", "points", "{S}", "--json", "{S}/setup.usda"], "snake", "setup layer"),
    (["snake", "points", "{S}", "--json", "/nonexistent/d/o.json"], "snake", "does not exist"),
    (["eval", "{S}", "--truth", "{S}/truth.usda", "--json", "{S}/solve.usda"], "eval", "solve layer"),
    (["eval", "{S}", "--truth", "{S}/truth.usda", "--plot", "{S}/truth.usda"], "eval", "--truth layer"),
    (["preview", "{S}", "--out", "{S}/plates"], "preview", "plate folder"),
    (["preview", "{S}", "--out", "{S}/shot.usda"], "preview", "root layer"),
    (["ingest", "{S}/plates", "--out", "{S}"], "ingest", "already exists"),
    (["ingest", "{S}/plates", "--out", "{S}/shot.usda", "--force"], "ingest", "is a file"),
    (["ingest", "{S}/plates", "--out", "{S}/plates", "--force"], "ingest", "not a shot folder"),
    (["synth", "--motion", "{D}/nan.bvh", "--out", "{S}"], "synth", "already exists"),
    (["synth", "--motion", "{D}/nan.bvh", "--out", "{S}/corrections.usda", "--force"], "synth", "is a file"),
]


@pytest.mark.parametrize(
    "args, verb, expect",
    [(a, v, tuple(e)) for a, v, *e in OUTPUTS],
    ids=[" ".join(v[0]).replace("{S}", "S").replace("{D}/", "") for v in OUTPUTS],
)
def test_output_onto_the_shot_is_refused(shot, args, verb, expect):
    link = shot.parent / "link.usda"
    if not link.is_symlink():
        link.symlink_to(shot / "corrections.usda")
    _run_refused(shot, args, verb, *expect)


def test_export_to_a_free_file_still_works(shot, tmp_path):
    before = _digest(shot)
    proc = run_cli("export", shot, "--bvh", tmp_path / "o.bvh", "--skel", tmp_path / "new" / "o.usda")
    assert proc.returncode in (0, 1), proc.stderr
    if proc.returncode == 0:
        assert (tmp_path / "o.bvh").is_file() and (tmp_path / "new" / "o.usda").is_file()
    else:  # the sample has no solve yet: one line saying so
        _one_error_line(proc, "export", "no solved frames")
    assert _digest(shot) == before


# --- the boundary: I/O and USD failures as one line ---------------------------------------------
def test_truncated_shot_usda_is_one_line(tmp_path):
    s = tmp_path / "T"
    shutil.copytree(SAMPLE, s)
    text = (s / "shot.usda").read_bytes()
    (s / "shot.usda").write_bytes(text[: len(text) // 2])
    for verb in ("info", "validate", "track"):
        _one_error_line(run_cli(verb, s), verb, "shot.usda")


def test_disk_full_is_one_line(shot):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    _one_error_line(
        run_cli("snake", "points", shot, "--json", "/dev/full"), "snake", "No space left on device"
    )


def test_read_only_shot_is_one_line(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes read-only folders")
    s = tmp_path / "R"
    shutil.copytree(SAMPLE, s)
    for p in [s, *s.glob("*.usda")]:
        p.chmod(0o555 if p.is_dir() else 0o444)
    try:
        _one_error_line(run_cli("key", s, "--frame", "1"), "key")
    finally:
        for p in [s, *s.glob("*.usda")]:
            p.chmod(0o755 if p.is_dir() else 0o644)


def test_bvh_with_3000_nested_joints_is_one_line(tmp_path):
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Xrotation Yrotation Zrotation"]
    for i in range(3000):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Xrotation Yrotation Zrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * 3001
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.04", " ".join(["0"] * (3 * 3001))]
    bvh = tmp_path / "deep.bvh"
    bvh.write_text("\n".join(lines) + "\n")
    _one_error_line(run_cli("synth", "--motion", bvh, "--out", tmp_path / "D"), "synth", "nested", "deep")


def test_argparse_errors_are_one_line_and_exit_1(shot):
    _one_error_line(run_cli("filter", shot), "filter", "required")
    _one_error_line(run_cli("snake", "move", shot, "--name", "x"), "snake move", "required")


def test_atomic_save_never_replaces_a_device(tmp_path):
    """A layer saved onto /dev/null is refused and the device stays a device."""
    import stat

    from pxr import Sdf

    from fauna_usd.errors import StageError
    from fauna_usd.stage.shot import save_layer_atomically

    layer = Sdf.Layer.CreateAnonymous(".usda")
    before = os.stat("/dev/null")
    with pytest.raises(StageError, match="not a regular file"):
        save_layer_atomically(layer, "/dev/null")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode) and os.stat("/dev/null").st_rdev == before.st_rdev
