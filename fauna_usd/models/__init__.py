"""Built-in creature models: a human and a quadruped, made of ellipsoids.

The Python definitions here are the source of the shipped USD assets
``human.usda`` and ``quadruped.usda`` (regenerate them with
``python tools/build_models.py``; a test fails when they are stale). Shots
reference the assets; the tracker reads models back from the stage.
Lengths are metres (the assets say ``metersPerUnit = 1``); at rest every
segment frame is aligned with world (Y up, Z toward the viewer).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import rotations as rot
from ..errors import InputError
from ..kinematics import Anatomy, Hierarchy, Model

ASSET_DIR = Path(__file__).resolve().parent
BUILTIN = ("human", "quadruped")

# (name, parent, rest offset in parent frame, axis, length, chain, influence,
#  ellipsoid radii (across, along, across))
_HUMAN = [
    ("pelvis", None, (0, 0.95, 0), (0, 1, 0), 0.10, "", "own", (0.15, 0.08, 0.10)),
    ("abdomen", "pelvis", (0, 0.10, 0), (0, 1, 0), 0.20, "spine", "chain", (0.13, 0.11, 0.09)),
    ("chest", "abdomen", (0, 0.20, 0), (0, 1, 0), 0.25, "spine", "chain", (0.16, 0.14, 0.10)),
    ("neck", "chest", (0, 0.25, 0), (0, 1, 0), 0.10, "", "own", (0.05, 0.06, 0.05)),
    ("head", "neck", (0, 0.10, 0), (0, 1, 0), 0.22, "", "own", (0.085, 0.115, 0.10)),
    ("clavicleL", "chest", (0.03, 0.20, 0), (1, 0, 0), 0.14, "armL", "own", (0.04, 0.08, 0.04)),
    ("upperArmL", "clavicleL", (0.14, 0, 0), (1, 0, 0), 0.28, "armL", "own", (0.05, 0.15, 0.05)),
    ("lowerArmL", "upperArmL", (0.28, 0, 0), (1, 0, 0), 0.26, "armL", "own", (0.04, 0.14, 0.04)),
    ("handL", "lowerArmL", (0.26, 0, 0), (1, 0, 0), 0.18, "armL", "own", (0.03, 0.09, 0.045)),
    ("clavicleR", "chest", (-0.03, 0.20, 0), (-1, 0, 0), 0.14, "armR", "own", (0.04, 0.08, 0.04)),
    ("upperArmR", "clavicleR", (-0.14, 0, 0), (-1, 0, 0), 0.28, "armR", "own", (0.05, 0.15, 0.05)),
    ("lowerArmR", "upperArmR", (-0.28, 0, 0), (-1, 0, 0), 0.26, "armR", "own", (0.04, 0.14, 0.04)),
    ("handR", "lowerArmR", (-0.26, 0, 0), (-1, 0, 0), 0.18, "armR", "own", (0.03, 0.09, 0.045)),
    ("thighL", "pelvis", (0.10, 0, 0), (0, -1, 0), 0.45, "legL", "own", (0.075, 0.235, 0.075)),
    ("shinL", "thighL", (0, -0.45, 0), (0, -1, 0), 0.43, "legL", "own", (0.055, 0.22, 0.055)),
    ("footL", "shinL", (0, -0.43, 0), (0, 0, 1), 0.20, "legL", "own", (0.045, 0.11, 0.035)),
    ("thighR", "pelvis", (-0.10, 0, 0), (0, -1, 0), 0.45, "legR", "own", (0.075, 0.235, 0.075)),
    ("shinR", "thighR", (0, -0.45, 0), (0, -1, 0), 0.43, "legR", "own", (0.055, 0.22, 0.055)),
    ("footR", "shinR", (0, -0.43, 0), (0, 0, 1), 0.20, "legR", "own", (0.045, 0.11, 0.035)),
]

_S2 = 0.7071067811865476
# A medium dog in side view: facing +X, its left side toward the viewer (+Z).
_QUADRUPED = [
    ("pelvis", None, (-0.25, 0.55, 0), (1, 0, 0), 0.12, "", "own", (0.09, 0.08, 0.09)),
    ("spine", "pelvis", (0.12, 0.01, 0), (1, 0, 0), 0.28, "spine", "chain", (0.10, 0.16, 0.10)),
    ("chest", "spine", (0.28, 0, 0), (1, 0, 0), 0.16, "spine", "chain", (0.12, 0.10, 0.10)),
    ("neck", "chest", (0.14, 0.04, 0), (_S2, _S2, 0), 0.18, "", "own", (0.05, 0.10, 0.05)),
    ("head", "neck", (0.127, 0.127, 0), (1, 0, 0), 0.20, "", "own", (0.06, 0.11, 0.06)),
    ("upperLegFL", "chest", (0.06, -0.06, 0.07), (0, -1, 0), 0.20, "legFL", "own", (0.04, 0.11, 0.04)),
    ("lowerLegFL", "upperLegFL", (0, -0.20, 0), (0, -1, 0), 0.18, "legFL", "own", (0.03, 0.10, 0.03)),
    ("pawFL", "lowerLegFL", (0, -0.18, 0), (1, 0, 0), 0.07, "legFL", "own", (0.025, 0.045, 0.03)),
    ("upperLegFR", "chest", (0.06, -0.06, -0.07), (0, -1, 0), 0.20, "legFR", "own", (0.04, 0.11, 0.04)),
    ("lowerLegFR", "upperLegFR", (0, -0.20, 0), (0, -1, 0), 0.18, "legFR", "own", (0.03, 0.10, 0.03)),
    ("pawFR", "lowerLegFR", (0, -0.18, 0), (1, 0, 0), 0.07, "legFR", "own", (0.025, 0.045, 0.03)),
    ("upperLegHL", "pelvis", (0.02, -0.05, 0.07), (0, -1, 0), 0.22, "legHL", "own", (0.05, 0.12, 0.045)),
    ("lowerLegHL", "upperLegHL", (0, -0.22, 0), (0, -1, 0), 0.20, "legHL", "own", (0.03, 0.11, 0.03)),
    ("pawHL", "lowerLegHL", (0, -0.20, 0), (1, 0, 0), 0.07, "legHL", "own", (0.025, 0.045, 0.03)),
    ("upperLegHR", "pelvis", (0.02, -0.05, -0.07), (0, -1, 0), 0.22, "legHR", "own", (0.05, 0.12, 0.045)),
    ("lowerLegHR", "upperLegHR", (0, -0.22, 0), (0, -1, 0), 0.20, "legHR", "own", (0.03, 0.11, 0.03)),
    ("pawHR", "lowerLegHR", (0, -0.20, 0), (1, 0, 0), 0.07, "legHR", "own", (0.025, 0.045, 0.03)),
    ("tail1", "pelvis", (-0.02, 0.04, 0), (-0.95, 0.31, 0), 0.16, "tail", "chain", (0.025, 0.085, 0.025)),
    ("tail2", "tail1", (-0.152, 0.05, 0), (-0.95, 0.31, 0), 0.16, "tail", "chain", (0.02, 0.085, 0.02)),
]


def _axis_quat(axis: np.ndarray) -> np.ndarray:
    """Quaternion turning +Y onto ``axis`` (the ellipsoid's long axis)."""
    y = np.array([0.0, 1.0, 0.0])
    a = rot.normalize(axis)
    c = np.cross(y, a)
    s = np.linalg.norm(c)
    if s < 1e-9:
        return rot.IDENTITY.copy() if a[1] > 0 else np.array([1.0, 0.0, 0.0, 0.0])
    return rot.from_axis_angle(c / s, np.arctan2(s, float(np.dot(y, a))))


def model_from_table(name: str, table: list) -> Model:
    """Build a :class:`Model` from rows ``(name, parent, offset, axis, length,
    chain, influence, radii)``; one ellipsoid per segment centred mid-axis."""
    names = [r[0] for r in table]
    parents = [-1 if r[1] is None else names.index(r[1]) for r in table]
    axes = np.array([r[3] for r in table], float)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    lengths = np.array([r[4] for r in table], float)
    hier = Hierarchy(
        names=names,
        parents=parents,
        rest_offsets=[r[2] for r in table],
        axes=axes,
        lengths=lengths,
        chains=[r[5] for r in table],
        influence=[r[6] for r in table],
    )
    anatomy = Anatomy(
        segments=np.arange(len(table)),
        centers=axes * lengths[:, None] * 0.5,
        radii=[r[7] for r in table],
        orientations=np.array([_axis_quat(a) for a in axes]),
        names=[f"{n}_geo" for n in names],
    )
    return Model(name=name, hierarchy=hier, anatomy=anatomy)


def builtin_model(name: str) -> Model:
    """The built-in model ``name`` (one of :data:`BUILTIN`) as arrays."""
    if name == "human":
        return model_from_table("human", _HUMAN)
    if name == "quadruped":
        return model_from_table("quadruped", _QUADRUPED)
    raise InputError(
        f"unknown model {name!r}; expected one of {', '.join(BUILTIN)} or the path of a .usda model asset"
    )


def asset_path(name_or_path: str) -> Path:
    """Path of a model asset given a built-in name or a file path.

    Raises
    ------
    InputError
        When the name is not built in and no such file exists.
    """
    if name_or_path in BUILTIN:
        return ASSET_DIR / f"{name_or_path}.usda"
    p = Path(name_or_path)
    if p.suffix in (".usda", ".usdc", ".usd") and p.is_file():
        return p.resolve()
    raise InputError(
        f"unknown model {name_or_path!r}; expected one of {', '.join(BUILTIN)} "
        "or the path of an existing .usda/.usdc/.usd model asset"
    )
