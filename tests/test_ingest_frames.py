"""ingest --frames A:B and the one frame-numbering rule, on generated sequences and videos."""

import cv2
import numpy as np
import pytest
from conftest import run_cli, write_plates

from fauna_usd.errors import InputError
from fauna_usd.images import read_image
from fauna_usd.ingest import ingest
from fauna_usd.stage.shot import Shot


def _video(path, count):
    """An mp4 whose frame k (0-based) is a flat grey of 10 * k."""
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 24.0, (64, 48))
    assert vw.isOpened()
    for k in range(count):
        vw.write(np.full((48, 64, 3), 10 * k, np.uint8))
    vw.release()
    return path


def _frames(shot_dir):
    shot = Shot.open(shot_dir)
    return list(shot.frames), shot


def test_help_states_the_numbering_rule():
    text = run_cli("ingest", "--help", check=True).stdout
    assert "keeps its file numbers" in text and "a video starts at frame 1" in text
    assert "--frames A:B" in text and "inclusive" in text


def test_sequence_keeps_its_numbers_and_range_is_inclusive(tmp_path, plates12):
    run_cli("ingest", plates12 / "f.####.png", "--out", tmp_path / "shot", "--frames", "3:7", check=True)
    frames, shot = _frames(tmp_path / "shot")
    assert frames == [3, 4, 5, 6, 7]
    assert shot.frame_path(3).name == "f.0003.png"
    np.testing.assert_array_equal(shot.read_frame(3), read_image(plates12 / "f.0003.png"))
    assert len(list((tmp_path / "shot" / "plates").iterdir())) == 5


def test_folder_numbered_from_zero_starts_at_zero(tmp_path):
    write_plates(tmp_path / "jpg", 6, pattern="img{:05d}.png", first=0)
    ingest(tmp_path / "jpg", tmp_path / "all")
    assert _frames(tmp_path / "all")[0] == list(range(6))
    ingest(tmp_path / "jpg", tmp_path / "cut", frames=(0, 2))
    assert _frames(tmp_path / "cut")[0] == [0, 1, 2]


def test_video_starts_at_one_and_range_keeps_its_numbers(tmp_path):
    clip = _video(tmp_path / "clip.mp4", 20)
    run_cli("ingest", clip, "--out", tmp_path / "shot", "--frames", "5:12", check=True)
    frames, shot = _frames(tmp_path / "shot")
    assert frames == list(range(5, 13))
    run_cli("ingest", clip, "--out", tmp_path / "whole", check=True)
    whole_frames, whole = _frames(tmp_path / "whole")
    assert whole_frames == list(range(1, 21))
    for f in (5, 12):  # the same picture as frame f of the whole video, not its neighbour's
        np.testing.assert_array_equal(shot.read_frame(f), whole.read_frame(f))
        assert np.abs(shot.read_frame(f) - whole.read_frame(f - 1)).mean() > 0.02


def test_video_is_not_read_past_the_range(tmp_path, monkeypatch):
    clip = _video(tmp_path / "clip.mp4", 20)
    counts = {"grab": 0, "read": 0}
    real = cv2.VideoCapture

    class Counting:
        def __init__(self, *a):
            self.cap = real(*a)

        def grab(self):
            counts["grab"] += 1
            return self.cap.grab()

        def read(self):
            counts["read"] += 1
            return self.cap.read()

        def __getattr__(self, name):
            return getattr(self.cap, name)

    monkeypatch.setattr(cv2, "VideoCapture", Counting)
    ingest(clip, tmp_path / "shot", frames=(5, 12))
    assert counts == {"grab": 4, "read": 8}  # frames 1-4 grabbed, not converted; nothing after 12


@pytest.mark.parametrize(
    "plate, frames, expect",
    [
        ("seq", "0:3", "the plate has frames 1..12"),
        ("seq", "10:13", "the plate has frames 1..12"),
        ("seq", "7:3", "the last frame comes before the first"),
        ("seq", "3-7", "expected A:B"),
        ("video", "15:30", "ends at frame 20"),
        ("video", "25:30", "fewer than 25 frames"),
        ("video", "0:4", "a video's frames start at 1"),
    ],
)
def test_ranges_outside_the_plate_fail_cleanly(tmp_path, plates12, plate, frames, expect):
    src = plates12 / "f.####.png" if plate == "seq" else _video(tmp_path / "clip.mp4", 20)
    proc = run_cli("ingest", src, "--out", tmp_path / "shot", "--frames", frames)
    assert proc.returncode == 1 and expect in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "shot").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_single_image_is_frame_one(tmp_path, plates12):
    ingest(plates12 / "f.0007.png", tmp_path / "one")
    assert _frames(tmp_path / "one")[0] == [1]
    with pytest.raises(InputError, match="the plate has frames 1..1"):
        ingest(plates12 / "f.0007.png", tmp_path / "two", frames=(7, 7))
