"""fauna-usd ingest / info / validate on generated plates, and every bad input."""

import json

import cv2
import numpy as np
import pytest
from conftest import run_cli, write_plates
from pxr import Usd, UsdGeom

from fauna_usd.errors import InputError, PlateError
from fauna_usd.ingest import ingest
from fauna_usd.stage.shot import Shot


def _assert_shot(shot_dir, frames, size, fps):
    stage = Usd.Stage.Open(str(shot_dir / "shot.usda"))
    assert stage.GetStartTimeCode() == frames[0] and stage.GetEndTimeCode() == frames[-1]
    assert stage.GetTimeCodesPerSecond() == fps == stage.GetFramesPerSecond()
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and stage.HasAuthoredMetadata("metersPerUnit")
    assert stage.GetDefaultPrim().GetPath() == "/Shot"
    plate = stage.GetPrimAtPath("/Shot/Plate")
    assert [int(t) for t in plate.GetAttribute("fauna:frame").GetTimeSamples()] == list(frames)
    assert tuple(plate.GetAttribute("fauna:resolution").Get()) == size
    shot = Shot.open(shot_dir)
    for f in (frames[0], frames[-1]):
        assert shot.frame_path(f).is_file()
        assert shot.read_frame(f).shape == (size[1], size[0], 3)
    assert len(shot.model.hierarchy) == 19
    assert [p.name for p in shot.segment_paths][:3] == ["pelvis", "abdomen", "chest"]
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/Shot/Camera"))
    assert cam.GetProjectionAttr().Get() == "orthographic"
    # The camera aperture covers the plate exactly (tenths of a scene unit).
    assert cam.GetHorizontalApertureAttr().Get() == pytest.approx(size[0] * shot.plane.units_per_pixel * 10)


def test_png_sequence_ingests_and_validates(tmp_path, plates12):
    shot_dir = tmp_path / "shot"
    run_cli("ingest", plates12 / "f.####.png", "--out", shot_dir, check=True)
    assert run_cli("validate", shot_dir, check=True).returncode == 0
    _assert_shot(shot_dir, range(1, 13), (64, 48), 24.0)
    info = json.loads(run_cli("info", shot_dir / "shot.usda", "--json", check=True).stdout)
    assert info["frame_count"] == 12 and info["segments"] == 19 and info["model"] == "human"


def test_printf_pattern_folder_and_start_number(tmp_path):
    write_plates(tmp_path / "p", 5, pattern="plate_{:03d}.png", first=101)
    ingest(str(tmp_path / "p" / "plate_%03d.png"), tmp_path / "a", fps=25)
    _assert_shot(tmp_path / "a", range(101, 106), (64, 48), 25.0)
    ingest(tmp_path / "p", tmp_path / "b", model="quadruped")
    assert Shot.open(tmp_path / "b").model.name == "quadruped"


def test_mp4_ingests_and_validates(tmp_path):
    path = tmp_path / "clip.mp4"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (64, 48))
    assert vw.isOpened()
    for k in range(10):
        img = np.full((48, 64, 3), 40, np.uint8)
        cv2.circle(img, (10 + 3 * k, 24), 8, (0, 200, 255), -1)
        vw.write(img)
    vw.release()
    run_cli("ingest", path, "--out", tmp_path / "shot", check=True)
    assert run_cli("validate", tmp_path / "shot").returncode == 0
    _assert_shot(tmp_path / "shot", range(1, 11), (64, 48), 30.0)


def _no_leftovers(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("case", ["missing", "empty", "gap", "truncated", "sizes", "video", "suffix"])
def test_bad_plates_fail_cleanly(tmp_path, case):
    plates = tmp_path / "plates"
    arg = plates / "f.####.png"
    if case == "missing":
        arg = tmp_path / "nowhere" / "f.####.png"
    elif case == "empty":
        plates.mkdir()
        arg = plates
    elif case == "gap":
        write_plates(plates, 6)
        (plates / "f.0004.png").unlink()
    elif case == "truncated":
        files = write_plates(plates, 4)
        data = files[2].read_bytes()
        files[2].write_bytes(data[: len(data) // 2])
    elif case == "sizes":
        write_plates(plates, 3)
        write_plates(plates, 1, size=(32, 48), first=4)
    elif case == "video":
        arg = tmp_path / "broken.mp4"
        arg.write_bytes(b"this is not a video at all" * 10)
    elif case == "suffix":
        arg = tmp_path / "notes.txt"
        arg.write_text("x")
    proc = run_cli("ingest", arg, "--out", tmp_path / "shot")
    assert proc.returncode == 1, proc.stderr
    # One line from fauna-usd (image libraries may print their own diagnostics too).
    err = [ln for ln in proc.stderr.splitlines() if ln.startswith("fauna-usd")]
    assert len(err) == 1 and "error:" in err[0] and "Traceback" not in proc.stderr
    expect = {
        "missing": "does not exist",
        "empty": "no image frames",
        "gap": "frame 4 is missing",
        "truncated": "f.0003.png",
        "sizes": "f.0004.png",
        "video": "broken.mp4",
        "suffix": "notes.txt",
    }[case]
    assert expect in err[0]
    assert not (tmp_path / "shot").exists() and _no_leftovers(tmp_path)


def test_unknown_model(tmp_path, plates12):
    with pytest.raises(InputError, match="unknown model 'dragon'"):
        ingest(plates12, tmp_path / "shot", model="dragon")
    assert not (tmp_path / "shot").exists()


def test_existing_shot_is_refused_and_force_keeps_corrections(tmp_path, plates12):
    shot_dir = tmp_path / "shot"
    ingest(plates12, shot_dir)
    corr = shot_dir / "corrections.usda"
    corr.write_text(corr.read_text() + "\n# hand edit\n")
    before = corr.read_text()
    with pytest.raises(InputError, match="already exists"):
        ingest(plates12, shot_dir)
    proc = run_cli("ingest", plates12, "--out", shot_dir)
    assert proc.returncode == 1 and "--force" in proc.stderr
    ingest(plates12, shot_dir, force=True, fps=12)
    assert corr.read_text() == before
    assert Shot.open(shot_dir).fps == 12
    assert _no_leftovers(tmp_path)


def test_plate_frame_out_of_range(tmp_path, plates12):
    shot = Shot.open(ingest(plates12, tmp_path / "shot"))
    with pytest.raises(InputError, match=r"outside the plate's range 1\.\.12"):
        shot.check_frame(13)


def test_missing_frame_after_ingest_is_a_validation_error(tmp_path, plates12):
    ingest(plates12, tmp_path / "shot")
    (tmp_path / "shot" / "plates" / "f.0005.png").unlink()
    proc = run_cli("validate", tmp_path / "shot")
    assert proc.returncode == 1 and "frame files do not exist" in proc.stdout
    with pytest.raises(PlateError, match="f.0005.png"):
        Shot.open(tmp_path / "shot").read_frame(5)
