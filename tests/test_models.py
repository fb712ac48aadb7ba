"""Built-in models: shipped assets are current and have the expected anatomy."""

import subprocess
import sys

import numpy as np
from conftest import REPO
from pxr import Usd

from fauna_usd.models import asset_path, builtin_model
from fauna_usd.stage.model_io import find_model_prim, read_model


def test_assets_are_current():
    proc = subprocess.run(
        [sys.executable, str(REPO / "tools" / "build_models.py"), "--check"], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr


def test_human_hierarchy():
    m = builtin_model("human")
    h = m.hierarchy
    assert len(h) >= 18 and h.names[0] == "pelvis" and h.parents[0] == -1
    for n in (
        "abdomen",
        "chest",
        "neck",
        "head",
        "clavicleL",
        "upperArmL",
        "lowerArmL",
        "handL",
        "thighR",
        "shinR",
        "footR",
    ):
        h.index(n)
    assert set(h.chains) >= {"spine", "armL", "armR", "legL", "legR"}
    assert h.names[h.parents[h.index("handL")]] == "lowerArmL"
    assert len(m.anatomy) == len(h)


def test_quadruped_hierarchy():
    h = builtin_model("quadruped").hierarchy
    legs = [c for c in set(h.chains) if c.startswith("leg")]
    assert len(legs) == 4
    for c in legs:
        assert len([x for x in h.chains if x == c]) == 3
    for n in ("spine", "neck", "head", "tail1"):
        h.index(n)


def test_asset_round_trip_matches_definition():
    for name in ("human", "quadruped"):
        stage = Usd.Stage.Open(str(asset_path(name)))
        model, paths = read_model(find_model_prim(stage))
        ref = builtin_model(name)
        assert model.hierarchy.names == ref.hierarchy.names
        np.testing.assert_array_equal(model.hierarchy.parents, ref.hierarchy.parents)
        np.testing.assert_allclose(model.hierarchy.rest_offsets, ref.hierarchy.rest_offsets, atol=1e-6)
        np.testing.assert_allclose(model.anatomy.radii, ref.anatomy.radii, atol=1e-6)
        assert [p.name for p in paths] == list(ref.hierarchy.names)
