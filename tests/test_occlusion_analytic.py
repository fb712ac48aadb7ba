"""Analytic ray/ellipsoid visibility against hand-derived answers (section 3.6)."""

from __future__ import annotations

import numpy as np

from fauna_usd import occlusion as occ
from fauna_usd import rotations as rot
from fauna_usd.kinematics import Anatomy, Hierarchy, Model, forward_kinematics
from fauna_usd.projection import ImagePlane


def two_segment_model():
    """Segment 0: sphere r=1 at the origin. Segment 1: ellipsoid radii (0.5, 2, 0.25)
    centred at (1, 0, 1), rotated 90 degrees about Z: world semi-axes X 2, Y 0.5, Z 0.25."""
    hier = Hierarchy(
        names=["a", "b"],
        parents=[-1, 0],
        rest_offsets=[[0, 0, 0], [0, 0, 0]],
        axes=[[0, 1, 0], [0, 1, 0]],
        lengths=[1.0, 1.0],
    )
    quarter = rot.from_axis_angle(np.array([0.0, 0, 1]), np.pi / 2)
    anatomy = Anatomy(
        segments=[0, 1],
        centers=[[0, 0, 0], [1, 0, 1]],
        radii=[[1, 1, 1], [0.5, 2, 0.25]],
        orientations=[[0, 0, 0, 1], quarter],
    )
    return Model("pair", hier, anatomy)


def test_front_surface_known_answers():
    model = two_segment_model()
    wr, wp = forward_kinematics(model.hierarchy, np.tile(rot.IDENTITY, (2, 1)), np.zeros(3))
    xy = np.array(
        [
            [0.0, 0.0],  # both: sphere z=1, ellipsoid 1 + 0.25 sqrt(0.75) -> b
            [-0.6, 0.35],  # sphere only: sqrt(1 - 0.36 - 0.1225)
            [2.5, 0.2],  # ellipsoid only: 1 + 0.25 sqrt(1 - 0.5625 - 0.16)
            [0.0, 0.9],  # sphere only (ellipsoid half-width in Y is 0.5)
            [3.5, 0.0],
        ]
    )  # nothing
    seg, z = occ.front_surface(model, wr, wp, xy)
    assert seg.tolist() == [1, 0, 1, 0, -1]
    expected = [
        1 + 0.25 * np.sqrt(0.75),
        np.sqrt(1 - 0.36 - 0.1225),
        1 + 0.25 * np.sqrt(1 - (1.5 / 2) ** 2 - (0.2 / 0.5) ** 2),
        np.sqrt(1 - 0.81),
        -np.inf,
    ]
    np.testing.assert_allclose(z, expected, rtol=0, atol=1e-12)


def test_hidden_rule_and_pixel_sampling():
    """A 10x10 plate of 1 unit a pixel: the ray goes through the pixel centre."""
    model = two_segment_model()
    wr, wp = forward_kinematics(model.hierarchy, np.tile(rot.IDENTITY, (2, 1)), np.zeros(3))
    plane = ImagePlane(10, 10, 1.0)
    # Pixel (5, 4) has its centre at world (0.5, 0.5): sphere z = sqrt(0.5), the
    # ellipsoid misses it (|y| = 0.5 is its edge, 1 - 0.0625 - 1 < 0).
    seg = np.array([0, 1, 1, -1, -1, 0])
    pts = np.array(
        [
            [0.01, 0.99, 0.0],  # own segment in front: visible
            [0.99, 0.01, 0.5],  # sphere (other) in front of z=0.5: hidden
            [0.5, 0.5, 0.8],  # sphere behind the anchor: visible
            [0.2, 0.7, -5.0],  # world anchor behind the sphere: hidden
            [0.2, 0.7, 5.0],  # world anchor in front: visible
            [5.0, 0.5, -5.0],
        ]
    )  # x = 5 is the plate's right border: off the plate
    px, inside = occ.anchor_pixels(plane, pts)
    assert px[:5].tolist() == [[5, 4]] * 5 and inside.tolist() == [True] * 5 + [False]
    vis = occ.analytic_visibility(model, wr, wp, plane, seg, pts)
    assert vis.tolist() == [True, False, True, False, True, True]
    with occ.VisibilityRenderer(model, plane) as r:  # the render answers the same question
        assert r.visibility(wr, wp, seg, pts).tolist() == vis.tolist()


def test_adjacent_segments_do_not_hide_when_asked():
    """adjacent_occlude=False: a parent's (or child's) surface no longer hides an anchor,
    a sibling's still does, and so does the anatomy in front of a world anchor."""
    model = two_segment_model()  # the sphere's segment a is b's parent
    wr, wp = forward_kinematics(model.hierarchy, np.tile(rot.IDENTITY, (2, 1)), np.zeros(3))
    cases = [  # plate, anchor segment, anchor
        (ImagePlane(10, 10, 1.0), 1, [0.99, 0.01, 0.5]),  # b's anchor under a's sphere
        (ImagePlane(20, 20, 0.5), 0, [1.6, 0.1, -0.5]),  # a's anchor under b (pixel centre
        # (1.75, 0.25): inside b only)
        (ImagePlane(10, 10, 1.0), -1, [0.2, 0.7, -5.0]),  # world anchor behind the sphere
    ]
    for plane, s, p in cases:
        seg, pts = np.array([s]), np.array([p])
        assert occ.analytic_visibility(model, wr, wp, plane, seg, pts).tolist() == [False]
        vis = occ.analytic_visibility(model, wr, wp, plane, seg, pts, adjacent_occlude=False)
        assert vis.tolist() == [s != -1]  # only the world anchor stays hidden
        with occ.VisibilityRenderer(model, plane, adjacent_occlude=False) as r:
            assert r.visibility(wr, wp, seg, pts).tolist() == vis.tolist()
    # The same geometry with the sphere on a sibling of b: it hides b's anchor again.
    hier = Hierarchy(
        names=["root", "b", "c"],
        parents=[-1, 0, 0],
        rest_offsets=[[0, 0, 0]] * 3,
        axes=[[0, 1, 0]] * 3,
        lengths=[1.0] * 3,
    )
    siblings = Model(
        "siblings",
        hier,
        Anatomy(
            segments=[2, 1],
            centers=model.anatomy.centers,
            radii=model.anatomy.radii,
            orientations=model.anatomy.orientations,
        ),
    )
    wr3, wp3 = forward_kinematics(hier, np.tile(rot.IDENTITY, (3, 1)), np.zeros(3))
    got = occ.analytic_visibility(
        siblings, wr3, wp3, cases[0][0], np.array([1]), np.array([cases[0][2]]), adjacent_occlude=False
    )
    assert got.tolist() == [False]
