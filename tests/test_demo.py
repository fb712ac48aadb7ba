"""The README's main job, `fauna-usd demo`, runs end to end on the bundled dancer sample."""

import json

from conftest import REPO, run_cli


def test_demo_runs_every_step_and_writes_what_it_says(tmp_path):
    proc = run_cli("demo", "--out", tmp_path, "--frames", "1:4", check=True)
    for step in ("validate", "track", "filter", "export", "preview", "eval"):
        assert f"== {step}" in proc.stdout
    assert (tmp_path / "dancer" / "shot.usda").is_file()
    assert (tmp_path / "dancer_skel.usda").stat().st_size > 0
    assert (tmp_path / "dancer.bvh").read_text().startswith("HIERARCHY")
    assert len(list((tmp_path / "preview").glob("overlay.*.png"))) == 4
    report = json.loads((tmp_path / "eval.json").read_text())
    assert [int(f) for f in report["track"]["frames"]] == [1, 2, 3, 4]
    assert (tmp_path / "eval.png").stat().st_size > 0
    assert "demo done" in proc.stdout
    # The bundled sample is untouched: the demo tracks a copy.
    assert "timeSamples" not in (REPO / "sample_stages" / "dancer" / "solve.usda").read_text()
