"""Sparse inputs merged across layers.

USD resolves an attribute's time samples from the strongest layer that has
any: a correction layer that keys one frame would hide every sample of the
weaker layers. fauna_usd's sparse inputs (key poses, user-placed points,
enable flags, anchors) are therefore read by merging the samples of every
spec in the attribute's property stack, the stronger spec winning at equal
time codes. Layer offsets of sublayers and references are applied.
"""

from __future__ import annotations

from pxr import Usd


def sparse_samples(attr: Usd.Attribute) -> dict:
    """``{time code: value}`` of every time sample of ``attr`` in any layer.

    Parameters
    ----------
    attr : Usd.Attribute
        A sparse input attribute (may be invalid or unauthored: empty dict).

    Returns
    -------
    dict
        Stage time codes (float) to values, stronger layers winning.
    """
    if not attr or not attr.IsValid():
        return {}
    merged: dict = {}
    stack = attr.GetPropertyStackWithLayerOffsets(Usd.TimeCode.Default())
    for spec, offset in stack:  # strongest first
        layer = spec.layer
        for t in layer.ListTimeSamplesForPath(spec.path):
            stage_t = offset * t
            if stage_t not in merged:
                merged[stage_t] = layer.QueryTimeSample(spec.path, t)
    return dict(sorted(merged.items()))


def held_value(samples: dict, time: float, default=None):
    """The value of the latest sample at or before ``time`` (held, not interpolated).

    Before the first sample, ``default``.
    """
    best = default
    for t, v in samples.items():
        if t <= time:
            best = v
        else:
            break
    return best
