"""Root depth from foot contacts (fauna_usd/contact_depth.py), on generated motion."""

from __future__ import annotations

import numpy as np
from conftest import FIGURE_OPTIONS, copy_shot

import fauna_usd.contact_depth as cd
from fauna_usd import rotations as rot
from fauna_usd.contact_depth import contact_depth, depth_correction, detect_contacts, model_size
from fauna_usd.kinematics import Hierarchy, forward_kinematics, interpolate_translation
from fauna_usd.stage.keys import read_key_poses
from fauna_usd.stage.model_io import read_poses
from fauna_usd.stage.shot import Shot
from fauna_usd.stage.solve_io import read_progress
from fauna_usd.track import track
from fauna_usd.track_options import TrackOptions

UPP = 0.01  # units per pixel
FPS = 30.0
T = 30


def leg() -> Hierarchy:
    """Pelvis (root), a torso up to a head tip, a straight leg down to a foot tip."""
    return Hierarchy(
        names=("pelvis", "torso", "thigh", "shin"),
        parents=(-1, 0, 0, 2),
        rest_offsets=((0, 0, 0), (0, 0, 0), (0, 0, 0), (0, -0.45, 0)),
        axes=((0, 1, 0), (0, 1, 0), (0, -1, 0), (0, -1, 0)),
        lengths=(0.1, 0.6, 0.45, 0.45),
    )


def motion(planted, swing_step=0.05):
    """Rotations and true root translations: the thigh swings out of the plate (about X) while
    the foot tip stays at one world point in the ``planted`` frames and slides along X by
    ``swing_step`` a frame in the others."""
    h = leg()
    t = np.arange(T)
    # Out and back, drifting: the keys at both ends say little of the depth between them.
    angle = 0.4 * np.sin(2 * np.pi * t / (T - 1)) + 0.3 * t / (T - 1)
    rots = np.tile(rot.IDENTITY, (T, len(h), 1))
    rots[:, 2] = rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), angle)
    rots[:, 1] = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.2 * angle)
    wr, wp = forward_kinematics(h, rots, np.zeros((T, 3)))
    tip = wp[:, 3] + np.einsum("tab,b->ta", wr[:, 3], h.axes[3] * h.lengths[3])
    foot = np.tile([0.2, -0.9, 0.3], (T, 1))
    slide = np.cumsum(~np.asarray(planted, bool)) * swing_step
    foot[:, 0] += slide
    return h, rots, foot - tip  # root translation (rest offset 0) that puts the tip at ``foot``


def keyed_depth(root, keys):
    """The keys' interpolated root translations (true root translation at ``keys``)."""
    keys = np.asarray(keys)
    return interpolate_translation(keys, root[keys], np.arange(T))


def run(h, rots, root, keys, **kw):
    k = keyed_depth(root, keys)
    solved = root.copy()
    solved[:, 2] = k[:, 2]  # the track: the plate's X and Y, the keys' depth
    return contact_depth(h, rots, solved, k[:, 2], np.isin(np.arange(T), keys), UPP, FPS, **kw), k


def test_planted_foot_recovers_root_depth():
    h, rots, root = motion(np.ones(T, bool))
    (new, contacts), k = run(h, rots, root, [0, T - 1])
    assert np.abs(k[:, 2] - root[:, 2]).mean() > 0.15  # the keys' depth is far off
    assert contacts[:, 1].all() and not contacts[:, 0].any()  # the foot, not the head
    np.testing.assert_allclose(new[:, 2], root[:, 2], atol=1e-9)
    np.testing.assert_array_equal(new[:, :2], root[:, :2])  # the plate's X and Y as solved


def test_run_without_key_recovers_shape_and_key_frames_keep_keys():
    planted = np.zeros(T, bool)
    planted[5:25] = True
    h, rots, root = motion(planted)
    (new, contacts), k = run(h, rots, root, [0, 15, T - 1])
    run_frames = np.flatnonzero(contacts[:, 1])
    assert run_frames.min() >= 4 and run_frames.max() <= 25 and len(run_frames) >= 18
    inner = np.arange(6, 24)
    # The run holds key 15: the depth is the truth through it.
    np.testing.assert_allclose(new[inner, 2], root[inner, 2], atol=1e-9)
    for f in (0, 15, T - 1):  # the keys are the truth on their frames
        assert new[f, 2] == k[f, 2]
    before = np.abs(k[inner, 2] - root[inner, 2]).mean()
    assert before > 0.05


def test_run_between_keys_recovers_depth_up_to_a_constant():
    planted = np.zeros(T, bool)
    planted[5:25] = True
    h, rots, root = motion(planted)
    (new, contacts), k = run(h, rots, root, [0, T - 1])
    inner = np.arange(6, 24)
    err = new[inner, 2] - root[inner, 2]
    assert np.std(err) < 1e-9  # the shape of the depth through the run is the truth
    assert np.std(k[inner, 2] - root[inner, 2]) > 0.05  # the keys' is not
    assert new[0, 2] == k[0, 2] and new[T - 1, 2] == k[T - 1, 2]
    assert np.all(np.abs(np.diff(new[:, 2])) < 0.1)  # blended, no jump


def test_no_contact_changes_nothing():
    h, rots, root = motion(np.zeros(T, bool))  # the foot slides every frame
    (new, contacts), k = run(h, rots, root, [0, T - 1])
    assert not contacts.any()
    np.testing.assert_array_equal(new[:, 2], k[:, 2])


def test_a_second_pass_gives_the_same_depths():
    h, rots, root = motion(np.ones(T, bool))
    (new, _), k = run(h, rots, root, [0, T - 1])
    again, _ = contact_depth(h, rots, new, k[:, 2], np.isin(np.arange(T), [0, T - 1]), UPP, FPS)
    np.testing.assert_allclose(again, new, rtol=0, atol=1e-12)  # rounding only


def test_detection_still_low_and_long_enough():
    size = 100.0
    p = np.zeros((10, 3, 2))
    p[:, 0] = [50, 200]  # still and lowest: a contact
    p[:, 1] = [80, 100]  # still but high: not
    p[:, 2] = [120, 199]  # low, still for two frames only, then moving
    p[:, 2, 0] += np.where(np.arange(10) < 2, 0.0, 3.0 * np.arange(10))
    c = detect_contacts(p, size, FPS)
    assert c[:, 0].all() and not c[:, 1].any() and not c[:, 2].any()


def test_depth_correction_zero_on_keys_and_without_contacts():
    off = np.linspace(0, 1, T)[:, None]
    z = np.zeros(T)
    keyed = np.isin(np.arange(T), [0, 10, 29])
    np.testing.assert_array_equal(depth_correction(np.zeros((T, 1), bool), off, z, keyed), 0.0)
    c = np.ones((T, 1), bool)
    d = depth_correction(c, off, z, keyed)
    assert np.all(d[keyed] == 0.0) and np.abs(d).max() > 0.1


def test_model_size_and_option_record():
    assert abs(model_size(leg()) - 1.5) < 1e-9  # head tip at 0.6, foot tip at -0.9
    assert "contactDepth" not in TrackOptions().record()
    rec = TrackOptions(contact_depth=True).record()
    assert rec["contactDepth"] is True
    assert TrackOptions().with_record(rec).contact_depth
    assert not TrackOptions(contact_depth=True).with_record(TrackOptions().record()).contact_depth


def test_track_option_writes_depths_only_and_is_recorded(figure24, figure24_tracked, tmp_path, monkeypatch):
    """On the figure shot: the pass moves the root's depth alone, by its correction at the
    right frames, never on key frames; it is recorded with the track's options, and an
    unchanged re-track leaves it as it is. The figure moves in the plate (no depth to
    correct), so here the correction is a known ramp."""

    def ramp(contacts, offsets, root_z, keyed):
        return np.where(keyed, 0.0, 0.01 * np.arange(len(root_z)))

    monkeypatch.setattr(cd, "depth_correction", ramp)
    plain_dir, _ = figure24_tracked
    shot_dir = copy_shot(figure24 / "shot", tmp_path / "shot")
    opts = TrackOptions(**FIGURE_OPTIONS, contact_depth=True)
    track(Shot.open(shot_dir), opts)
    shot, plain = Shot.open(shot_dir), Shot.open(plain_dir)
    frames = list(shot.frames)
    tr, q = read_poses(shot.stage, shot.segment_paths, frames)
    tr0, q0 = read_poses(plain.stage, plain.segment_paths, frames)
    np.testing.assert_array_equal(q, q0)
    np.testing.assert_array_equal(tr[:, :2], tr0[:, :2])
    _, tk = read_key_poses(shot.stage, shot.segment_paths)
    keyed = np.isin(frames, tk[0])
    np.testing.assert_array_equal(tr[keyed, 2], tr0[keyed, 2])
    key_z = interpolate_translation(tk[0], tk[1], frames)[:, 2]
    np.testing.assert_allclose(tr[:, 2], key_z + ramp(None, None, key_z, keyed), rtol=0, atol=1e-12)
    assert read_progress(shot)["options"]["contactDepth"] is True
    summary = track(Shot.open(shot_dir), TrackOptions(**FIGURE_OPTIONS, contact_depth=True, incremental=True))
    assert summary.plan is not None and summary.plan.start is None  # nothing changed: nothing done
    np.testing.assert_array_equal(read_poses(Shot.open(shot_dir).stage, shot.segment_paths, frames)[0], tr)
