"""A snake seeded in the first frame of a generated sequence (a bright ellipse
that translates, rotates and deforms over a textured, noisy background) stays
on the analytic edge, for every way of carrying it across frames."""

import contours_synth as S
import numpy as np
import pytest

from fauna_usd.contours import Reference, SnakeParams, initial_points, snap_frame
from fauna_usd.prep import PrepSettings, prepare

N = 30


@pytest.fixture(scope="module")
def prepared():
    return [prepare(S.frame(f, n_frames=N), PrepSettings(blur_sigma=1.5)) for f in range(N)]


def track(prepared, mode, *, rigid=False, snap=True, samples_per_edge=0):
    user = {0: S.seed_points(0, n_frames=N)}
    if mode == "interpolate":  # interpolation needs a second user frame
        user[N - 1] = S.seed_points(N - 1, n_frames=N)
    params = SnakeParams(propagation=mode, rigid=rigid)
    ref = Reference.from_points(user[0], prepared[0], frame=0)
    tracked, errors = {}, []
    for f in range(N):
        p, source = initial_points(
            f,
            mode,
            tracked=tracked,
            user=user,
            rigid=rigid,
            prev_grey=prepared[f - 1].grey if f else None,
            cur_grey=prepared[f].grey,
        )
        if source != "user" and snap:
            p = snap_frame([p], prepared[f], [params], [ref], samples_per_edge=samples_per_edge)[0]
        tracked[f] = p
        errors.append(S.edge_distance(S.ellipse_at(f, N), p).mean())
    return np.array(errors)


@pytest.mark.parametrize(
    "mode,rigid,samples",
    [
        ("copy", False, 0),
        ("interpolate", False, 0),
        ("extrapolate", False, 0),
        ("flow", False, 0),
        ("interpolate", True, 0),
        ("extrapolate", True, 0),
        ("flow", True, 0),
        ("copy", False, 3),
    ],
)
def test_snake_stays_on_the_true_edge(prepared, mode, rigid, samples):
    err = track(prepared, mode, rigid=rigid, samples_per_edge=samples)
    print(
        f"\n{mode:12s} rigid={rigid!s:5s} samples={samples}: mean {err.mean():.3f} px, "
        f"worst frame {err.max():.3f} px"
    )
    assert err.mean() < 1.5
    assert err.max() < 2.5


def test_without_snapping_the_snake_leaves_the_edge(prepared):
    """Control: the sequence really moves, so the test above can fail."""
    err = track(prepared, "copy", snap=False)
    print(f"\ncopy, no snapping: mean {err.mean():.3f} px, worst {err.max():.3f} px")
    assert err.mean() > 5.0


def test_true_edge_is_where_the_image_says():
    """The analytic edge matches the drawn ellipse: energy peaks on it."""
    prep = prepare(S.frame(10, n_frames=N), PrepSettings(blur_sigma=1.0))
    e = S.ellipse_at(10, N)
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    on = S.ellipse_points(e, t)
    cx, cy = e[0], e[1]
    outward = (on - [cx, cy]) / np.linalg.norm(on - [cx, cy], axis=1, keepdims=True)
    from fauna_usd.contours.forces import bilinear_gradient

    v_on, _ = bilinear_gradient(prep.energy, on)
    v_in, _ = bilinear_gradient(prep.energy, on - 3 * outward)
    v_out, _ = bilinear_gradient(prep.energy, on + 3 * outward)
    assert np.mean(v_on > v_in) > 0.9 and np.mean(v_on > v_out) > 0.9
