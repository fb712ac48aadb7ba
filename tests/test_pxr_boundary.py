"""The pxr boundary: only ``fauna_usd.stage``, ``fauna_usd.schema`` and ``fauna_usd.export``
import ``pxr``.

The rule, precisely:

* No source file outside ``fauna_usd/stage/``, ``fauna_usd/schema/`` and
  ``fauna_usd/export/`` contains ``import pxr`` or ``from pxr import ...``,
  at module level or inside a function (static check of the syntax tree).
* Importing any other module of the package (the numerical core, ``cli`` and
  every verb module, ``synth``, ``ingest``, ``preview``, ``evaluate``,
  ``render``, ``occlusion``, ``mocap``, ``autosnakes`` ...; discovered with
  pkgutil, so modules added later are covered) does not load ``pxr``: such
  modules reach the stage layer only through imports inside the functions
  that need it (a CLI verb's ``main`` imports ``fauna_usd.stage`` when it
  runs, which is allowed; importing the verb module is not allowed to).
* The schema is registered when the stage layer is first imported. A stage
  whose prims have types opened before that freezes USD's schema registry
  (measured with usd-core 26.11: plugins registered afterwards get their
  TfTypes but no prim definitions); importing ``fauna_usd.stage`` then raises
  :class:`fauna_usd.errors.SchemaError` saying what to do.
"""

from __future__ import annotations

import ast
import pkgutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import fauna_usd

PACKAGE = Path(fauna_usd.__file__).resolve().parent
REPO = PACKAGE.parent
#: Sub-packages allowed to import pxr.
PXR_ROOMS = ("stage", "schema", "export")


def _outside_rooms() -> list:
    """Every importable module of fauna_usd outside the pxr rooms (``__main__`` aside:
    importing it runs the command)."""
    names = ["fauna_usd"]
    for info in pkgutil.walk_packages([str(PACKAGE)], prefix="fauna_usd."):
        parts = info.name.split(".")
        if parts[1] in PXR_ROOMS or parts[-1] == "__main__":
            continue
        names.append(info.name)
    return names


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, cwd=REPO
    )


def test_discovery_sees_the_core_and_the_cli():
    names = set(_outside_rooms())
    for must in (
        "fauna_usd.kinematics",
        "fauna_usd.anchoring",
        "fauna_usd.filters",
        "fauna_usd.contours",
        "fauna_usd.cli",
        "fauna_usd.cli.track",
        "fauna_usd.cli.export",
        "fauna_usd.cli.key",
        "fauna_usd.synth",
        "fauna_usd.occlusion",
        "fauna_usd.autosnakes",
    ):
        assert must in names
    assert any(n == "fauna_usd.solve" or n.startswith("fauna_usd.solve.") for n in names)
    assert not any(n.startswith(("fauna_usd.stage", "fauna_usd.schema", "fauna_usd.export")) for n in names)


def test_importing_modules_outside_the_rooms_does_not_load_pxr():
    names = _outside_rooms()
    proc = _run(f"""
        import importlib, sys
        for name in {names!r}:
            importlib.import_module(name)
            if "pxr" in sys.modules:
                raise SystemExit(f"importing {{name}} loaded pxr")
        print(len({names!r}))
        """)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert int(proc.stdout.split()[-1]) == len(names)


def _pxr_imports(path: Path) -> list:
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [
                (node.lineno, a.name) for a in node.names if a.name == "pxr" or a.name.startswith("pxr.")
            ]
        elif (
            isinstance(node, ast.ImportFrom)
            and node.level == 0
            and node.module
            and (node.module == "pxr" or node.module.startswith("pxr."))
        ):
            found.append((node.lineno, f"from {node.module}"))
    return found


def test_no_source_file_outside_the_rooms_imports_pxr():
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] in PXR_ROOMS:
            continue
        offenders += [f"fauna_usd/{rel.as_posix()}:{line}: {what}" for line, what in _pxr_imports(path)]
    assert not offenders, "pxr imported outside stage/, schema/, export/:\n" + "\n".join(offenders)


def test_the_static_check_sees_imports_inside_functions(tmp_path):
    p = tmp_path / "m.py"
    p.write_text("def f():\n    from pxr import Usd\n    import pxr.Sdf\n")
    assert [line for line, _ in _pxr_imports(p)] == [2, 3]


def test_a_typed_stage_opened_first_gets_a_clear_schema_error():
    model = PACKAGE / "models" / "human.usda"
    proc = _run(f"""
        from pxr import Usd
        stage = Usd.Stage.Open({str(model)!r})    # typed prims: USD builds its schema registry
        import fauna_usd.solve, fauna_usd.kinematics      # the core does not care
        from fauna_usd.errors import SchemaError
        try:
            import fauna_usd.stage
        except SchemaError as exc:
            print("SchemaError:", exc)
        else:
            print("no error")
        """)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert out.startswith("SchemaError:"), out + proc.stderr
    assert "import fauna_usd.stage" in out and "PXR_PLUGINPATH_NAME=" in out
    assert str(PACKAGE / "schema" / "resources") in out


def test_an_untyped_stage_opened_first_still_registers():
    """An empty or untyped stage does not build USD's schema registry: registering then works."""
    proc = _run("""
        from pxr import Usd
        s = Usd.Stage.CreateInMemory()
        s.DefinePrim("/untyped")
        import fauna_usd.stage
        from pxr import Usd
        assert Usd.SchemaRegistry().FindConcretePrimDefinition("FaunaModel") is not None
        print("ok")
        """)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stdout + proc.stderr


def test_plugin_path_in_the_environment_needs_no_import_order(tmp_path):
    """With PXR_PLUGINPATH_NAME set (usdview, a DCC) any order works."""
    import os

    from fauna_usd.schema import plugin_path

    model = PACKAGE / "models" / "human.usda"
    env = dict(os.environ, PXR_PLUGINPATH_NAME=str(plugin_path()))
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            textwrap.dedent(f"""
        from pxr import Usd
        stage = Usd.Stage.Open({str(model)!r})
        import fauna_usd.stage
        print(stage.GetDefaultPrim().GetPrimTypeInfo().GetSchemaTypeName())
        """),
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip() == "FaunaModel"


@pytest.mark.parametrize("verb", ["export", "key", "snake-auto", "track"])
def test_verbs_that_need_the_stage_still_run_help(verb):
    from fauna_usd.cli import main

    with pytest.raises(SystemExit) as exc:
        main([verb, "--help"])
    assert exc.value.code == 0
