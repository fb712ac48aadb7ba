"""The codeless schemas: shipped files match the source, types register, docs exist."""

import subprocess
import sys

import pytest
from conftest import REPO
from pxr import Sdf, Usd, UsdGeom

from fauna_usd.schema import TYPE_NAMES, plugin_path


def test_shipped_schema_files_match_source():
    proc = subprocess.run(
        [sys.executable, str(REPO / "tools" / "generate_schema.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr


def test_stale_schema_is_detected(tmp_path, monkeypatch):
    """The check above can fail: a changed doc makes the shipped file stale."""
    sys.path.insert(0, str(REPO / "tools"))
    import generate_schema as gs

    src = tmp_path / "schema.usda"
    src.write_text(gs.SOURCE.read_text().replace("A creature: the root", "A beast: the root"))
    monkeypatch.setattr(gs, "SOURCE", src)
    assert gs.main(["--check"]) == 1


@pytest.mark.parametrize("type_name", TYPE_NAMES)
def test_types_register_with_fallbacks(type_name):
    stage = Usd.Stage.CreateInMemory()
    prim = stage.DefinePrim("/p", type_name)
    assert prim.IsA(Usd.Typed) and prim.GetTypeName() == type_name
    defn = Usd.SchemaRegistry().FindConcretePrimDefinition(type_name)
    fauna = [n for n in defn.GetPropertyNames() if n.startswith("fauna:")]
    assert fauna, f"{type_name} has no fauna: properties"


def test_fallbacks_read_back():
    stage = Usd.Stage.CreateInMemory()
    seg = stage.DefinePrim("/s", "FaunaSegment")
    assert tuple(seg.GetAttribute("fauna:axis").Get()) == (0, 1, 0)
    assert seg.GetAttribute("fauna:influence").Get() == "own"
    snake = stage.DefinePrim("/k", "FaunaSnake")
    assert snake.GetAttribute("fauna:propagation").Get() == "dense"
    assert snake.IsA(UsdGeom.BasisCurves)
    assert stage.DefinePrim("/e", "FaunaEllipsoid").IsA(UsdGeom.Sphere)
    assert stage.DefinePrim("/i", "FaunaImagePlane").IsA(UsdGeom.Mesh)
    assert stage.DefinePrim("/a", "FaunaAnchors").IsA(UsdGeom.Points)


def test_every_attribute_has_a_doc_with_substance():
    layer = Sdf.Layer.FindOrOpen(str(REPO / "schemas" / "schema.usda"))
    classes = [p for p in layer.rootPrims if p.specifier == Sdf.SpecifierClass]
    assert {c.name for c in classes} == set(TYPE_NAMES)
    for c in classes:
        assert len(c.documentation) > 40, c.name
        for prop in c.properties:
            assert len(prop.documentation) > 20, f"{c.name}.{prop.name} has no doc"


def test_plugin_folder_is_package_data():
    assert (plugin_path() / "plugInfo.json").is_file()
    assert (plugin_path() / "generatedSchema.usda").is_file()
