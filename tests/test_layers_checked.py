"""Layers checked before use (Shot.open): every layer loads and lies inside the shot folder.

The CLI runs as a subprocess on copies of sample_stages/quadruped, like a user would.
"""

from __future__ import annotations

import shutil

import pytest
from conftest import REPO, run_cli
from pxr import Sdf

from fauna_usd.stage.shot import LayerError, Shot, quarantine_solve_layer

SAMPLE = REPO / "sample_stages" / "quadruped"


@pytest.fixture
def shot(tmp_path):
    dst = tmp_path / "shot"
    shutil.copytree(SAMPLE, dst)
    return dst


def one_line_error(proc) -> str:
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


def add_sublayer(layer_file, sub: str) -> None:
    layer = Sdf.Layer.FindOrOpen(str(layer_file))
    layer.subLayerPaths.append(sub)
    layer.Save()


@pytest.mark.parametrize(
    "content", ["garbage {{{\n", '#usda 1.0\n( doc = "unterminated\n'], ids=["not-usda", "truncated"]
)
@pytest.mark.parametrize(
    "verb",
    [("info",), ("validate",), ("track", "--occlusion", "none"), ("export", "--bvh", "{tmp}/out.bvh")],
    ids=lambda v: v[0],
)
def test_corrupt_corrections_is_an_error_naming_it(shot, tmp_path, content, verb):
    (shot / "corrections.usda").write_text(content)
    before = (shot / "solve.usda").read_bytes()
    args = [a.replace("{tmp}", str(tmp_path)) for a in verb]
    line = one_line_error(run_cli(args[0], shot, *args[1:]))
    assert f"{shot / 'corrections.usda'}: USD cannot read this layer" in line
    assert "corrections" in line and "Could not load sublayer" not in line
    assert (shot / "solve.usda").read_bytes() == before


def test_outside_sublayer_is_an_error(shot, tmp_path):
    evil = tmp_path / "outside" / "evil.usda"
    evil.parent.mkdir()
    Sdf.Layer.CreateNew(str(evil)).Save()
    add_sublayer(shot / "shot.usda", "../outside/evil.usda")
    for verb in (("info",), ("track", "--occlusion", "none"), ("validate",)):
        line = one_line_error(run_cli(verb[0], shot, *verb[1:]))
        assert "sublayer @../outside/evil.usda@" in line and "outside the shot folder" in line


def test_outside_sublayer_of_a_sublayer_is_an_error(shot, tmp_path):
    evil = tmp_path / "evil.usda"
    Sdf.Layer.CreateNew(str(evil)).Save()
    add_sublayer(shot / "corrections.usda", str(evil))
    line = one_line_error(run_cli("info", shot))
    assert str(shot / "corrections.usda") in line and "outside the shot folder" in line


def test_missing_extra_sublayer_is_an_error(shot):
    add_sublayer(shot / "shot.usda", "./extra.usda")
    line = one_line_error(run_cli("info", shot))
    assert "sublayer @./extra.usda@ does not exist" in line


def test_inside_extra_sublayer_is_fine(shot):
    Sdf.Layer.CreateNew(str(shot / "extra.usda")).Save()
    add_sublayer(shot / "shot.usda", "./extra.usda")
    assert run_cli("info", shot).returncode == 0


def test_model_asset_outside_the_folder_is_allowed(shot, tmp_path):
    """A shot may reference a studio's model asset elsewhere: the one /Shot/Creature declares."""
    lib = tmp_path / "library"
    lib.mkdir()
    shutil.move(shot / "model.usda", lib / "dog.usda")
    setup = Sdf.Layer.FindOrOpen(str(shot / "setup.usda"))
    refs = setup.GetPrimAtPath("/Shot/Creature").referenceList
    ref = refs.prependedItems[0]
    refs.prependedItems = [Sdf.Reference(str(lib / "dog.usda"), ref.primPath)]
    setup.Save()
    assert run_cli("info", shot).returncode == 0
    assert run_cli("validate", shot).returncode == 0


def test_other_reference_outside_the_folder_is_an_error(shot, tmp_path):
    other = tmp_path / "prop.usda"
    layer = Sdf.Layer.CreateNew(str(other))
    Sdf.CreatePrimInLayer(layer, "/Prop").specifier = Sdf.SpecifierDef
    layer.defaultPrim = "Prop"
    layer.Save()
    setup = Sdf.Layer.FindOrOpen(str(shot / "setup.usda"))
    spec = Sdf.CreatePrimInLayer(setup, "/Shot/Prop")
    spec.specifier = Sdf.SpecifierDef
    spec.referenceList.prependedItems = [Sdf.Reference(str(other))]
    setup.Save()
    line = one_line_error(run_cli("info", shot))
    assert str(other) in line and "outside the shot folder" in line


def test_unreadable_model_asset_is_an_error(shot):
    (shot / "model.usda").write_text("not usd\n")
    line = one_line_error(run_cli("info", shot))
    assert "model.usda" in line


def test_corrupt_solve_names_track_all(shot):
    (shot / "solve.usda").write_bytes((shot / "solve.usda").read_bytes()[:40])
    for verb in ("info", "track"):
        line = one_line_error(run_cli(verb, shot))
        assert f"{shot / 'solve.usda'}: USD cannot read this layer" in line
        assert f"`fauna-usd track --all {shot}` regenerates it" in line


def test_quarantine_keeps_the_bad_solve_aside(shot):
    bad = b"#usda 1.0\n( garbage"
    (shot / "solve.usda").write_bytes(bad)
    with pytest.raises(LayerError) as err:
        Shot.open(shot)
    assert err.value.name == "solve"
    s = Shot.open(shot, quarantine_corrupt_solve=True)  # what `track --all` does
    kept = s.quarantined_solve
    assert kept.name.startswith("solve.usda.corrupt-") and kept.read_bytes() == bad
    fresh = Sdf.Layer.FindOrOpen(str(shot / "solve.usda"))
    assert fresh.timeCodesPerSecond == 60 and not fresh.rootPrims
    assert (shot / "solve.usda").read_text() == (SAMPLE / "solve.usda").read_text()
    # A readable solve.usda is left alone.
    assert Shot.open(shot, quarantine_corrupt_solve=True).quarantined_solve is None
    # The next quarantine does not overwrite the first kept file.
    (shot / "solve.usda").write_bytes(bad + b"2")
    second = quarantine_solve_layer(shot)
    assert second != kept and kept.read_bytes() == bad and second.read_bytes() == bad + b"2"
    assert run_cli("track", shot, "--occlusion", "none").returncode == 0


def test_missing_solve_is_recreated_by_quarantine(shot):
    (shot / "solve.usda").unlink()
    s = Shot.open(shot, quarantine_corrupt_solve=True)
    assert s.quarantined_solve is None and (shot / "solve.usda").is_file()


def test_layer_rewritten_corrupt_in_this_process_is_caught(shot):
    """A layer cached in this process (USD's registry) is read again, not used stale."""
    Shot.open(shot)
    (shot / "corrections.usda").write_text("#usda 1.0\n( broken")
    with pytest.raises(LayerError, match="corrections.usda: USD cannot read this layer"):
        Shot.open(shot)
