"""Property-based fuzz of the CLI's value parsers and of the stage readers (hypothesis).

(a) Every option value type of every verb, called on random text (numbers with nan,
    inf, huge and negative values, words, empty strings): each ends in a value or an
    argparse error, never another exception. A checked float is finite.
(b) Random values of every attribute type authored into corrections.usda of a copied
    small shot (strings where arrays are expected, NaN, huge and empty arrays, wrong
    tuple sizes, time samples or defaults), then ``validate``, ``info`` and ``track
    --frames`` of two frames run in-process through the CLI's main, each with a time
    bound: every run ends in exit 0 or exit 1 with at most one error line on stderr
    (exactly one unless validate listed its findings), never a traceback or a hang.

Seeded (``derandomize``) and small (``max_examples``) so the file runs in well under a
minute; raise FAUNA_FUZZ_EXAMPLES for a longer hunt.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import math
import os
import shutil
import signal

import pytest

hypothesis = pytest.importorskip("hypothesis")
from conftest import REPO  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

SAMPLE = REPO / "sample_stages" / "quadruped"
EXAMPLES = int(os.environ.get("FAUNA_FUZZ_EXAMPLES", "0")) or None


# --- (a) the option value types ------------------------------------------------------------------


class _Captured(Exception):
    def __init__(self, parser):
        self.parser = parser


def _verb_parsers() -> dict:
    """``{verb: ArgumentParser}`` of every verb (snake's sub-parsers included), as main builds them."""
    from fauna_usd.cli import _common, verbs
    from fauna_usd.cli import snake as snake_verb

    out = {}
    real = _common.ArgumentParser.parse_known_args

    def capture(self, args=None, namespace=None):
        raise _Captured(self)

    _common.ArgumentParser.parse_known_args = capture
    try:
        for verb, modname in verbs().items():
            if verb == "snake":
                continue
            try:
                importlib.import_module(modname).main(["x"])
            except _Captured as c:
                out[verb] = c.parser
    finally:
        _common.ArgumentParser.parse_known_args = real
    top = snake_verb.build_parser()
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    for action, p in sub.choices.items():
        out[f"snake {action}"] = p
    return out


PARSERS = _verb_parsers()
#: Options that take free text on purpose, checked by the verb where it is used.
FREE_TEXT = {("snake add", "--points"), ("snake add", "--segment")}


def _valued_options():
    for verb, p in sorted(PARSERS.items()):
        for a in p._actions:
            if a.nargs == 0 or isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            yield verb, (a.option_strings[0] if a.option_strings else a.dest), a


OPTIONS = list(_valued_options())


def test_every_verb_is_seen():
    from fauna_usd.cli import verbs

    assert set(verbs()) - {"snake"} <= set(PARSERS)
    assert {"snake add", "snake move", "snake points"} <= set(PARSERS)
    assert len(OPTIONS) > 60


@pytest.mark.parametrize("verb, opt, action", OPTIONS, ids=[f"{v} {o}" for v, o, _ in OPTIONS])
def test_every_valued_option_has_a_checked_type(verb, opt, action):
    if action.choices is not None or (verb, opt) in FREE_TEXT:
        return
    assert action.type not in (None, int, float, str), (
        f"fauna-usd {verb} {opt}: parsed with {action.type!r}, not a checked type"
    )


NUMBERISH = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.sampled_from(
        [
            "nan",
            "inf",
            "-inf",
            "1e308",
            "-1e308",
            "1e309",
            "0",
            "-0",
            "",
            " ",
            "1:2",
            "2:1",
            "-5:-1",
            "1,2",
            "1,2,3",
            "nan,0,0",
            "0,1e308,0",
            "320x240",
            "0x0",
            "99999x99999",
            "a,b",
            "front",
            "auto",
            "1e-320",
            "0x10",
            "٣",
        ]
    ),
)
TEXT = st.one_of(NUMBERISH, st.text(max_size=30), st.lists(NUMBERISH, min_size=1, max_size=4).map(",".join))


@settings(
    max_examples=EXAMPLES or 300,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(which=st.integers(min_value=0, max_value=len(OPTIONS) - 1), text=TEXT)
def test_value_types_end_in_a_value_or_an_argparse_error(which, text):
    verb, opt, action = OPTIONS[which]
    if action.type is None:
        return
    try:
        v = action.type(text)
    except (argparse.ArgumentTypeError, TypeError, ValueError):
        return  # what argparse turns into "argument OPT: ..." and exit 1
    for x in v if isinstance(v, (tuple, list)) else [v]:
        if isinstance(x, float):
            assert math.isfinite(x), (verb, opt, text, v)


@settings(
    max_examples=EXAMPLES or 60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(which=st.integers(min_value=0, max_value=len(OPTIONS) - 1), text=TEXT)
def test_parsers_exit_1_with_one_line(which, text):
    """Through the real parser: a namespace, or SystemExit(1) with one line on stderr."""
    verb, opt, action = OPTIONS[which]
    if not action.option_strings:
        return
    p = PARSERS[verb]
    required = []
    for a in p._actions:
        if a is action or a.nargs == 0:
            continue
        if not a.option_strings:
            required.append("x")
        elif a.required:
            required += [a.option_strings[0], a.choices and next(iter(a.choices)) or "1"]
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            p.parse_args(required + [f"{opt}={text}"])
        except SystemExit as exc:
            assert exc.code == 1, (verb, opt, text, err.getvalue())
            lines = err.getvalue().splitlines()
            assert len(lines) == 1 and ": error: " in lines[0], lines


# --- (b) hostile values in corrections.usda --------------------------------------------------------


@pytest.fixture(scope="module")
def fuzz_shot(tmp_path_factory):
    """A copy of the quadruped sample, its pristine layer bytes, and its typed attributes."""
    from pxr import Usd

    import fauna_usd.stage  # noqa: F401  (schemas before any stage)

    root = tmp_path_factory.mktemp("fuzz") / "S"
    shutil.copytree(SAMPLE, root)
    pristine = {n: (root / n).read_bytes() for n in ("corrections.usda", "solve.usda", "setup.usda")}
    stage = Usd.Stage.Open(str(root / "shot.usda"))
    attrs = sorted(
        {
            (str(p.GetPath()), a.GetName(), str(a.GetTypeName()))
            for p in stage.Traverse()
            if p.GetTypeName().startswith("Fauna")
            for a in p.GetAttributes()
            if a.GetName().startswith("fauna:") or a.GetName().startswith("xformOp:")
        }
    )
    # One segment, one ellipsoid, one snake, one anchor set: the rest repeat their types.
    keep, seen = [], set()
    for path, name, tn in attrs:
        kind = (path.split("/")[2] if path.count("/") > 1 else path, path.count("/"), name)
        if kind in seen and "Plate" not in path and "spine0" not in path:
            continue
        seen.add(kind)
        keep.append((path, name, tn))
    del stage
    return root, pristine, keep


def _value_strategy():
    floats = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([0.0, -1.0, 1.0, 1e30, -1e30, 1e300, math.nan, math.inf, -math.inf, 2e9]),
    )
    return {
        "float": floats,
        "int": st.one_of(st.integers(-(2**31), 2**31 - 1), st.sampled_from([0, -1, 2_000_000_000])),
        "bool": st.booleans(),
        "str": st.text(
            alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12
        ),
    }


#: Element constructors: type name -> (kind, dimension).
ELEMENTS = {
    "float": ("float", 1),
    "double": ("float", 1),
    "half": ("float", 1),
    "int": ("int", 1),
    "bool": ("bool", 1),
    "token": ("str", 1),
    "string": ("str", 1),
    "asset": ("str", 1),
    "float2": ("float", 2),
    "float3": ("float", 3),
    "double3": ("float", 3),
    "int2": ("int", 2),
    "quatf": ("float", 4),
}


@st.composite
def hostile_edit(draw, attrs):
    path, name, tn = draw(st.sampled_from(attrs))
    base = tn[:-2] if tn.endswith("[]") else tn
    is_array = tn.endswith("[]")
    how = draw(st.sampled_from(["same", "same", "string", "wrong_size", "empty", "huge", "scalar_for_array"]))
    if how == "string":
        base, is_array = "string", False
    elif how == "wrong_size":
        dims = {1: "float2", 2: "float3", 3: "float2", 4: "float3"}
        base = dims[ELEMENTS.get(base, ("float", 1))[1]]
    elif how == "empty":
        is_array = True
    elif how == "scalar_for_array":
        is_array = not is_array
    if base not in ELEMENTS:
        base = "float3"
    kind, dim = ELEMENTS[base]
    element = _value_strategy()[kind]
    one = element if dim == 1 else st.tuples(*[element] * dim)
    if how == "empty":
        value = []
    elif how == "huge":
        value = [draw(one)] * draw(st.sampled_from([100_000, 300_000]))
        is_array = True
    elif is_array:
        value = draw(st.lists(one, max_size=12))
    else:
        value = draw(one)
    when = draw(st.sampled_from(["default", "frame 1", "frames 1 and 2"]))
    return path, name, base + ("[]" if is_array else ""), value, when


def _vt_value(tn: str, value):
    from pxr import Gf, Sdf

    base = tn[:-2] if tn.endswith("[]") else tn

    def one(v):
        if base == "asset":  # USD refuses control characters in an asset path before any layer holds it
            return Sdf.AssetPath("".join(c for c in v if c.isprintable()))
        if base == "quatf":
            return Gf.Quatf(v[0], Gf.Vec3f(v[1], v[2], v[3]))
        cls = {"float2": Gf.Vec2f, "float3": Gf.Vec3f, "double3": Gf.Vec3d, "int2": Gf.Vec2i}.get(base)
        return cls(*v) if cls else v

    if tn.endswith("[]"):
        return Sdf.ValueTypeNames.Find(tn).type.pythonClass([one(v) for v in value])
    return one(value)


def _author(root, pristine, edits) -> None:
    """Write corrections.usda = the pristine layer plus ``edits``; restore solve.usda."""
    from pxr import Sdf

    (root / "solve.usda").write_bytes(pristine["solve.usda"])
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.ImportFromString(pristine["corrections.usda"].decode())
    for path, name, tn, value, when in edits:
        spec = Sdf.CreatePrimInLayer(layer, path)
        spec.specifier = Sdf.SpecifierOver
        vtn = Sdf.ValueTypeNames.Find(tn)
        attr = spec.attributes.get(name)
        if attr is not None and attr.typeName != vtn:
            spec.RemoveProperty(attr)
            attr = None
        attr = attr or Sdf.AttributeSpec(spec, name, vtn)
        v = _vt_value(tn, value)
        if when == "default":
            attr.default = v
        else:
            for t in (1.0,) if when == "frame 1" else (1.0, 2.0):
                layer.SetTimeSample(attr.path, t, v)
    (root / "corrections.usda").write_text(layer.ExportToString())


@contextlib.contextmanager
def _time_limit(seconds: float, what: str):
    def on_alarm(signum, frame):
        raise TimeoutError(f"{what} ran longer than {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _run_in_process(argv, seconds: float):
    from fauna_usd.cli import main

    out, err = io.StringIO(), io.StringIO()
    with (
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        _time_limit(seconds, " ".join(argv)),
    ):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _check(verb, rc, out, err, edits):
    errors = [ln for ln in err.splitlines() if ln.startswith("fauna-usd")]
    assert rc in (0, 1), (verb, rc, edits, err)
    assert "Traceback" not in err, (verb, edits, err)
    assert len(errors) <= 1, (verb, edits, err)
    if rc == 1 and not (verb == "validate" and "errors" in out):
        assert len(errors) == 1 and ": error: " in errors[0], (verb, edits, out, err)


COMMANDS = {
    "validate": (["validate", "{S}", "--quiet"], 20),
    "info": (["info", "{S}"], 20),
    "track": (["track", "{S}", "--frames", "1:2", "--occlusion", "analytic", "--checkpoint-every", "1"], 40),
}


@pytest.mark.parametrize("verb", list(COMMANDS))
def test_hostile_corrections_end_in_exit_0_or_one_line(fuzz_shot, verb):
    root, pristine, attrs = fuzz_shot
    argv, seconds = COMMANDS[verb]
    argv = [a.replace("{S}", str(root)) for a in argv]

    @settings(
        max_examples=EXAMPLES or (20 if verb == "track" else 40),
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.function_scoped_fixture,
        ],
    )
    @given(edits=st.lists(hostile_edit(attrs), min_size=1, max_size=2))
    def run(edits):
        _author(root, pristine, edits)
        rc, out, err = _run_in_process(argv, seconds)
        _check(verb, rc, out, err, edits)

    try:
        run()
    finally:
        for name, data in pristine.items():
            (root / name).write_bytes(data)
