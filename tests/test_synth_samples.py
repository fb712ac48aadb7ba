"""The committed sample stages: valid, small, set up as documented, truth beside them."""

from __future__ import annotations

from pathlib import Path

import pytest
from pxr import Usd

from fauna_usd.stage.shot import Shot
from fauna_usd.stage.sparse import sparse_samples
from fauna_usd.stage.validate import validate_stage

SAMPLES = Path(__file__).resolve().parents[1] / "sample_stages"
# name: (frames, key frames, snakes, frames with user points)
EXPECTED = {
    "dancer": (150, [1], 11, 15),
    "playground": (64, [1, 22, 43, 64], 5, 4),
    "quadruped": (32, [1, 17], 8, 4),
}


def test_samples_are_small():
    total = sum(p.stat().st_size for name in EXPECTED for p in (SAMPLES / name).rglob("*") if p.is_file())
    print(f"sample stages: {total / 2**20:.1f} MiB")
    assert total < 20 * 2**20


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_sample_setup(name):
    frames, keys, n_snakes, n_user = EXPECTED[name]
    shot = Shot.open(SAMPLES / name)
    errors = [f for f in validate_stage(shot.stage) if f.severity == "error"]
    assert errors == []
    assert len(shot.frames) == frames
    root = shot.stage.GetPrimAtPath(shot.segment_paths[0])
    assert sorted(sparse_samples(root.GetAttribute("fauna:keyTranslation"))) == keys
    snakes = shot.snake_prims()
    assert len(snakes) == n_snakes
    for s in snakes:
        assert len(sparse_samples(s.GetAttribute("fauna:userPoints"))) == n_user
    assert all(shot.frame_path(f).is_file() for f in (shot.frames[0], shot.frames[-1]))
    truth = Usd.Stage.Open(str(SAMPLES / name / "truth.usda"))
    assert (truth.GetStartTimeCode(), truth.GetEndTimeCode()) == (1, frames)
    assert truth.GetRootLayer().identifier not in [layer.identifier for layer in shot.stage.GetLayerStack()]
    if name == "dancer":  # only the neck chain does inverse kinematics
        h = shot.model.hierarchy
        ik = sorted(n for n, m in zip(h.names, h.influence) if m != "own")
        assert ik == ["lowerneck", "upperneck"]
        assert "lowerneck" in [s.GetName() for s in snakes]
