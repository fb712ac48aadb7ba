"""The editor's JSON API (``fauna-usd edit``): safety, reads, edits in the right layer, undo, lock.

Most tests drive the app in-process (Starlette's TestClient, Host 127.0.0.1:PORT);
the server tests start the real uvicorn server on 127.0.0.1 and talk to it over
HTTP. Every test works on its own copy of sample_stages/quadruped.
"""

from __future__ import annotations

import hashlib
import time

import numpy as np
import pytest

pytest.importorskip("starlette", reason="the editor needs the `edit` extra (starlette, uvicorn)")
pytest.importorskip("httpx", reason="the editor's API tests need httpx")

from editor_shot import (  # noqa: E402
    PORT,
    TOKEN,
    client,
    copy_sample,
    fresh_shot,
    key_frames,
    layer_user_frames,
    lock_holder,
    user_points,
)


@pytest.fixture
def shot(tmp_path):
    return copy_sample(tmp_path)


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# --- safety ---------------------------------------------------------------------
def test_requests_without_the_token_are_refused(shot):
    c = client(shot, token_header=False)
    for path in ("/", "/api/info", "/api/frame/1", "/api/plate/1", "/static/editor.js"):
        r = c.get(path)
        assert r.status_code == 401, path
        assert "token" in r.json()["error"]
    r = c.post("/api/snake/add", json={"name": "x", "frame": 1, "points": [[1, 1], [5, 5]]})
    assert r.status_code == 401
    assert c.get("/api/info", params={"token": "wrong"}).status_code == 403
    assert c.get("/api/info", headers={"X-Fauna-Token": "wrong"}).status_code == 403
    assert c.get("/api/info", params={"token": TOKEN}).status_code == 200
    assert c.get("/api/info", headers={"X-Fauna-Token": TOKEN}).status_code == 200
    assert layer_user_frames(shot, "setup", "x") == []


def test_foreign_host_or_origin_is_refused(shot):
    c = client(shot)
    for host in ("evil.example:8765", f"127.0.0.1:{PORT + 1}", "0.0.0.0:8765", ""):
        r = c.get("/api/info", headers={"Host": host})
        assert r.status_code == 403, host
        assert "Host" in r.json()["error"]
    assert c.get("/api/info", headers={"Host": f"localhost:{PORT}"}).status_code == 200
    r = c.post("/api/undo", json={}, headers={"Origin": "http://evil.example"})
    assert r.status_code == 403 and "Origin" in r.json()["error"]
    r = c.get("/api/info", headers={"Origin": f"http://127.0.0.1:{PORT}"})
    assert r.status_code == 200


def test_no_path_reaches_a_file_outside_the_shot(shot, tmp_path):
    (tmp_path / "secret.txt").write_text("TOP-SECRET-CONTENT")
    c = client(shot)
    for path in (
        "/static/../../secret.txt",
        "/static/%2e%2e%2fsecret.txt",
        "/static/index.html",
        "/static/..%2f..%2fsetup.usda",
        "/../secret.txt",
        "/api/plate/..%2f..%2fsecret.txt",
        "/api/frame/..%2fsecret.txt",
        "/shot.usda",
        "/setup.usda",
    ):
        r = c.get(path)
        assert r.status_code in (400, 404), path
        assert b"TOP-SECRET" not in r.content and b"#usda" not in r.content, path
    assert c.get("/api/plate/0").status_code == 400  # outside the frame range
    assert c.get("/api/plate/1").headers["content-type"] == "image/jpeg"


def test_a_plate_outside_the_shot_folder_is_not_served(shot, tmp_path):
    import cv2

    outside = tmp_path / "outside.png"
    cv2.imwrite(str(outside), np.zeros((240, 320, 3), np.uint8))
    setup = shot / "setup.usda"
    setup.write_text(setup.read_text().replace("1: @./plates/f.0001.png@", f"1: @{outside}@"))
    r = client(shot).get("/api/plate/1")
    assert r.status_code == 400
    assert "outside the shot folder" in r.json()["error"]


def test_the_real_server_listens_on_loopback_only(shot):
    import socket

    import httpx

    from fauna_usd.editor.server import EditorServer

    srv = EditorServer(shot).start()
    try:
        assert srv.sock.getsockname()[0] == "127.0.0.1"
        assert srv.url.startswith(f"http://127.0.0.1:{srv.port}/?token=")
        assert len(srv.token) >= 32
        r = httpx.get(f"http://127.0.0.1:{srv.port}/api/info", headers={"X-Fauna-Token": srv.token})
        assert r.status_code == 200 and r.json()["frames"] == [1, 32]
        assert httpx.get(f"http://127.0.0.1:{srv.port}/api/info").status_code == 401
        page = httpx.get(srv.url)
        assert page.status_code == 200 and f"editor.js?token={srv.token}" in page.text
        # Any address of this machine other than loopback: nothing listens there.
        try:
            others = {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
        except OSError:
            others = set()
        for addr in others - {"127.0.0.1"}:
            if addr.startswith("127."):
                continue
            with pytest.raises(OSError):
                socket.create_connection((addr, srv.port), timeout=2).close()
    finally:
        srv.stop()


# --- reads ----------------------------------------------------------------------
def test_info_and_frame_describe_the_shot(shot):
    c = client(shot)
    info = c.get("/api/info").json()
    assert info["frames"] == [1, 32] and info["plate"]["width"] == 320
    assert info["timeline"]["keys"] == [1, 17]
    assert info["timeline"]["user"] == [1, 9, 17, 25]
    assert info["layer"] == "setup"  # nothing solved yet
    assert len(info["segments"]) == 23 and info["segments"][0]["parent"] == -1
    f9 = c.get("/api/frame/9").json()
    assert f9["source"] == "keys"
    assert len(f9["outlines"]) == 27
    snakes = {s["name"]: s for s in f9["snakes"]}
    assert snakes["left_forearm"]["kind"] == "user" and len(snakes["left_forearm"]["points"]) == 5
    assert {a["snake"] for a in f9["anchors"]} >= {"left_forearm"}
    assert c.get("/api/frame/5").json()["snakes"] == []  # no user or tracked points there
    assert c.get("/api/frame/99").status_code == 400


def test_plate_proxies_are_reduced_and_cached(shot):
    import cv2

    from fauna_usd.editor.proxies import proxy_size

    assert proxy_size(1920, 1080) == (960, 540)
    assert proxy_size(320, 240) == (320, 240)
    c = client(shot)
    data = c.get("/api/plate/3").content
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (240, 320, 3)
    cached = list((shot / ".fauna_editor" / "proxies").glob("f000003.*.jpg"))
    assert len(cached) == 1 and cached[0].read_bytes() == data
    assert c.get("/api/plate/3").content == data


# --- edits ------------------------------------------------------------------------
def test_snake_edits_land_in_setup_and_solve_is_untouched(shot):
    solve = _digest(shot / "solve.usda")
    corrections = _digest(shot / "corrections.usda")
    c = client(shot)
    r = c.post("/api/snake/add", json={"name": "ear", "frame": 5, "points": [[100, 80], [110, 84]]})
    assert r.status_code == 200, r.text
    assert r.json()["layer"] == "setup"
    assert (
        c.post("/api/snake/append", json={"name": "ear", "frame": 5, "point": [120, 90]}).status_code == 200
    )
    r = c.post("/api/snake/point", json={"name": "ear", "frame": 5, "index": 0, "to": [98, 79]})
    assert r.status_code == 200
    np.testing.assert_allclose(user_points(shot, "ear")[5], [[98, 79], [110, 84], [120, 90]])
    assert layer_user_frames(shot, "setup", "ear") == [5]
    assert _digest(shot / "solve.usda") == solve
    assert _digest(shot / "corrections.usda") == corrections


def test_an_edit_goes_to_the_layer_asked_for(shot):
    setup = _digest(shot / "setup.usda")
    c = client(shot)
    r = c.post(
        "/api/snake/point",
        json={"name": "tail1", "frame": 9, "index": 2, "to": [50, 60], "layer": "corrections"},
    )
    assert r.status_code == 200, r.text
    assert layer_user_frames(shot, "corrections", "tail1") == [9]
    assert _digest(shot / "setup.usda") == setup
    r = c.post(
        "/api/snake/point", json={"name": "tail1", "frame": 9, "index": 2, "to": [50, 60], "layer": "solve"}
    )
    assert r.status_code == 400 and "setup, corrections" in r.json()["error"]


def test_auto_writes_corrections_once_the_shot_has_a_solved_frame(shot):
    from pxr import Gf, Sdf

    lay = Sdf.Layer.FindOrOpen(str(shot / "solve.usda"))
    root = str(fresh_shot(shot).segment_paths[0])
    spec = Sdf.CreatePrimInLayer(lay, root)
    attr = Sdf.AttributeSpec(spec, "xformOp:orient", Sdf.ValueTypeNames.Quatf)
    lay.SetTimeSample(attr.path, 1.0, Gf.Quatf(1, 0, 0, 0))
    lay.Save()
    solve = _digest(shot / "solve.usda")
    c = client(shot)
    assert c.get("/api/info").json()["layer"] == "corrections"
    r = c.post("/api/snake/move", json={"name": "spine0", "frame": 9, "by": [2, -1]})
    assert r.status_code == 200 and r.json()["layer"] == "corrections"
    assert layer_user_frames(shot, "corrections", "spine0") == [9]
    assert _digest(shot / "solve.usda") == solve


def test_snap_from_the_page_equals_snake_snap(shot, tmp_path):
    from fauna_usd.cli import snake

    other = copy_sample(tmp_path / "cli")
    c = client(shot)
    c.post("/api/snake/point", json={"name": "spine1", "frame": 9, "index": 1, "to": [150, 95]})
    snake.main(["move", str(other), "--name", "spine1", "--frame", "9", "--point", "1", "--to", "150,95"])
    r = c.post("/api/snake/snap", json={"frame": 9, "names": ["spine1"]})
    assert r.status_code == 200, r.text
    assert r.json()["snakes"][0]["moved_max"] > 0
    assert snake.main(["snap", str(other), "--name", "spine1", "--frame", "9"]) == 0
    np.testing.assert_allclose(user_points(shot, "spine1")[9], user_points(other, "spine1")[9])


def test_delete_point_and_segment_and_remove(shot):
    c = client(shot)
    c.post("/api/snake/add", json={"name": "ear", "frame": 5, "points": [[10, 10], [20, 20], [30, 25]]})
    assert c.post("/api/snake/delete-point", json={"name": "ear", "frame": 5, "index": 1}).status_code == 200
    np.testing.assert_allclose(user_points(shot, "ear")[5], [[10, 10], [30, 25]])
    r = c.post("/api/snake/delete-point", json={"name": "tail1", "frame": 9, "index": 1})
    assert r.status_code == 400 and "point count is fixed" in r.json()["error"]
    r = c.post("/api/snake/segment", json={"name": "ear", "segment": "no_such_segment"})
    assert r.status_code == 400 and "expected" in r.json()["error"]
    segs = [s["name"] for s in c.get("/api/info").json()["segments"]]
    assert c.post("/api/snake/segment", json={"name": "ear", "segment": segs[3]}).status_code == 200
    assert c.post("/api/snake/remove", json={"name": "ear"}).status_code == 200
    assert "ear" not in [s["name"] for s in c.get("/api/info").json()["snakes"]]


def test_anchor_from_the_page_and_undo(shot):
    c = client(shot)
    c.post("/api/snake/add", json={"name": "ear", "frame": 5, "points": [[100, 100], [104, 104]]})
    r = c.post("/api/snake/anchor", json={"frame": 5, "names": ["ear"]})
    assert r.status_code == 200, r.text
    assert r.json()["lines"][0].startswith("/Shot/Anchors/ear: 2 anchors at frame 5")
    ear = next(s for s in c.get("/api/info").json()["snakes"] if s["name"] == "ear")
    assert ear["anchor_frames"] == [5]
    a = next(a for a in c.get("/api/frame/5").json()["anchors"] if a["snake"] == "ear")
    np.testing.assert_allclose(a["anchors"], [[100, 100], [104, 104]], atol=0.01)
    assert c.post("/api/undo", json={}).json() == "anchor ear"
    ear = next(s for s in c.get("/api/info").json()["snakes"] if s["name"] == "ear")
    assert ear["anchor_frames"] == []


def test_bad_requests_get_clear_messages(shot):
    c = client(shot)
    r = c.post("/api/snake/add", json={"name": "1bad", "frame": 5, "points": [[1, 1], [2, 2]]})
    assert r.status_code == 400 and "snake name" in r.json()["error"]
    r = c.post("/api/snake/add", json={"name": "ok", "frame": 5})
    assert r.status_code == 400 and "missing points" in r.json()["error"]
    r = c.post("/api/snake/add", json={"name": "ok", "frame": 5, "points": [[1, 1], [2, 2]], "x": 1})
    assert r.status_code == 400 and "unknown field" in r.json()["error"]
    r = c.post("/api/snake/add", content=b"not json", headers={"Content-Type": "application/json"})
    assert r.status_code == 400
    r = c.post("/api/pose/key", json={"frame": 5})
    assert r.status_code == 400 and "nothing to key" in r.json()["error"]
    assert c.post("/api/undo", json={}).json()["error"] == "nothing to undo"


# --- pose ---------------------------------------------------------------------------
def test_turn_then_key_writes_the_rotation_key(shot):
    from fauna_usd.kinematics import forward_kinematics
    from fauna_usd.stage import keys as K

    c = client(shot)
    f = c.get("/api/frame/5").json()
    seg = "left_forearm"
    k = [s["name"] for s in f["segments"]].index(seg)
    joint = np.array(f["segments"][k]["joint"])
    length = np.linalg.norm(np.array(f["segments"][k]["end"]) - joint)
    target = joint + length * np.array([1.0, 0.0])  # point it to the right
    r = c.post("/api/pose/turn", json={"frame": 5, "segment": seg, "to": target.tolist()})
    assert r.status_code == 200 and r.json()["source"] == "draft"
    end = np.array(r.json()["segments"][k]["end"])
    d = end - joint
    assert abs(np.degrees(np.arctan2(d[1], d[0]))) < 0.01  # now pointing right, exactly
    shot_obj = fresh_shot(shot)
    path = str(shot_obj.segment_paths[k])
    assert key_frames(shot, "setup", path) == [1, 17]
    r = c.post("/api/pose/key", json={"frame": 5})
    assert r.status_code == 200, r.text
    assert r.json()["segments"] == [seg] and r.json()["layer"] == "setup"
    assert key_frames(shot, "setup", path) == [1, 5, 17]
    # The key reproduces the dragged pose: the segment's end lands where it was dragged.
    shot_obj = fresh_shot(shot)
    t, rots, source = K.current_pose(shot_obj, 5)
    wr, wp = forward_kinematics(shot_obj.model.hierarchy, rots, t)
    h = shot_obj.model.hierarchy
    end_world = wp[k] + wr[k] @ (h.axes[k] * h.lengths[k])
    np.testing.assert_allclose(shot_obj.plane.world_to_pixels(end_world), end, atol=0.05)
    assert c.get("/api/frame/5").json()["source"] == "keys"


def test_move_root_and_key_whole_pose_then_undo(shot):
    from fauna_usd.stage import keys as K

    def keys():
        sh = fresh_shot(shot)
        return K.read_key_poses(sh.stage, sh.segment_paths)

    c = client(shot)
    rk0, tk0 = keys()
    f = c.get("/api/frame/5").json()
    root = np.array(f["segments"][0]["joint"])
    r = c.post("/api/pose/move", json={"frame": 5, "to": (root + [10, -4]).tolist()})
    np.testing.assert_allclose(r.json()["segments"][0]["joint"], root + [10, -4], atol=0.02)
    r = c.post("/api/pose/key", json={"frame": 5, "whole": True})
    assert r.status_code == 200 and r.json()["root"] and r.json()["samples"] == 24
    root_path = str(fresh_shot(shot).segment_paths[0])
    assert key_frames(shot, "setup", root_path, "fauna:keyTranslation") == [1, 5, 17]
    assert c.get("/api/frame/5").json()["segments"][0]["joint"] == pytest.approx(root + [10, -4], abs=0.02)
    assert c.post("/api/undo", json={}).status_code == 200
    rk, tk = keys()
    assert sorted(rk) == sorted(rk0)
    for i in rk0:
        np.testing.assert_array_equal(rk[i][0], rk0[i][0])
        np.testing.assert_array_equal(rk[i][1], rk0[i][1])
    np.testing.assert_array_equal(tk[0], tk0[0])
    np.testing.assert_array_equal(tk[1], tk0[1])
    assert c.get("/api/frame/5").json()["segments"][0]["joint"] == pytest.approx(root, abs=0.02)
    assert c.post("/api/redo", json={}).status_code == 200
    assert key_frames(shot, "setup", root_path, "fauna:keyTranslation") == [1, 5, 17]


# --- undo / redo ----------------------------------------------------------------------
def test_undo_and_redo_every_kind_of_edit(shot):
    c = client(shot)
    original = {n: user_points(shot, n) for n in ("tail1", "spine0")}
    c.post("/api/snake/add", json={"name": "ear", "frame": 5, "points": [[10, 10], [20, 20]]})
    c.post("/api/snake/append", json={"name": "ear", "frame": 5, "point": [30, 30]})
    c.post("/api/snake/point", json={"name": "tail1", "frame": 9, "index": 0, "to": [40, 40]})
    c.post("/api/snake/snap", json={"frame": 9})
    c.post("/api/snake/remove", json={"name": "spine0"})
    undo = c.get("/api/info").json()["undo"]
    assert undo == [
        "add snake ear",
        "add a point to ear",
        "move point 0 of tail1",
        "snap 8 snakes",
        "remove snake spine0",
    ]
    for label in reversed(undo):
        r = c.post("/api/undo", json={})
        assert r.status_code == 200 and r.json() == label
    info = c.get("/api/info").json()
    assert "ear" not in [s["name"] for s in info["snakes"]] and info["redo"] == list(reversed(undo))
    for n, pts in original.items():
        now = user_points(shot, n)
        assert sorted(now) == sorted(pts)
        for f in pts:
            np.testing.assert_array_equal(now[f], pts[f])
    for _ in undo:
        assert c.post("/api/redo", json={}).status_code == 200
    assert "spine0" not in [s["name"] for s in c.get("/api/info").json()["snakes"]]
    np.testing.assert_allclose(user_points(shot, "ear")[5], [[10, 10], [20, 20], [30, 30]])


def test_undo_keeps_a_cli_edit_made_in_between(shot):
    from fauna_usd.cli import snake

    c = client(shot)
    original = user_points(shot, "tail1")
    c.post("/api/snake/point", json={"name": "tail1", "frame": 9, "index": 0, "to": [40, 40]})
    assert snake.main(["move", str(shot), "--name", "tail1", "--frame", "17", "--by", "1,1"]) == 0
    moved17 = user_points(shot, "tail1")[17]
    assert c.post("/api/undo", json={}).status_code == 200
    pts = user_points(shot, "tail1")
    np.testing.assert_array_equal(pts[9], original[9])  # the page's edit is undone
    np.testing.assert_array_equal(pts[17], moved17)  # the CLI's stays


# --- the lock ---------------------------------------------------------------------------
def test_an_edit_while_another_process_holds_the_lock_is_refused_clearly(shot):
    with lock_holder(shot) as holder:
        setup = _digest(shot / "setup.usda")
        c = client(shot)
        r = c.post("/api/snake/point", json={"name": "tail1", "frame": 9, "index": 0, "to": [40, 40]})
        assert r.status_code == 409
        msg = r.json()["error"]
        assert "being written by `fauna-usd track`" in msg and f"pid {holder.pid}" in msg
        assert _digest(shot / "setup.usda") == setup
        assert c.get("/api/frame/9").status_code == 200  # reading never waits for the lock
    r = c.post("/api/snake/point", json={"name": "tail1", "frame": 9, "index": 0, "to": [40, 40]})
    assert r.status_code == 200


def test_the_page_reads_again_what_a_cli_command_wrote(shot):
    from fauna_usd.cli import snake

    c = client(shot)
    assert c.get("/api/frame/5").json()["snakes"] == []
    time.sleep(0.01)
    assert snake.main(["add", str(shot), "--name", "ear", "--frame", "5", "--points", "10,10 20,20"]) == 0
    assert [s["name"] for s in c.get("/api/frame/5").json()["snakes"]] == ["ear"]
    r = c.post("/api/snake/point", json={"name": "ear", "frame": 5, "index": 0, "to": [12, 12]})
    assert r.status_code == 200, r.text


# --- track --------------------------------------------------------------------------------
def _wait_track(c, timeout=90):
    t0 = time.time()
    seen = []
    while time.time() - t0 < timeout:
        st = c.get("/api/track").json()
        seen.append(st)
        if st["state"] not in ("starting", "running"):
            return st, seen
        time.sleep(0.2)
    raise AssertionError(f"track did not end in {timeout} s: {seen[-1]}")


def test_track_a_range_from_the_page(shot):
    c = client(shot)
    assert c.get("/api/track").json() == {"state": "idle"}
    r = c.post("/api/track", json={"first": 1, "last": 3, "occlusion": "analytic"})
    assert r.status_code == 200 and r.json()["state"] == "running", r.text
    assert "--frames 1:3" in r.json()["command"]
    r = c.post("/api/snake/point", json={"name": "tail1", "frame": 9, "index": 0, "to": [40, 40]})
    assert r.status_code == 409 and "track is running" in r.json()["error"]
    st, seen = _wait_track(c)
    assert st["state"] == "done", st
    assert st["done"] == st["total"] == 3
    from fauna_usd.stage.filter_io import solved_frames

    assert solved_frames(fresh_shot(shot)) == [1, 2, 3]
    f2 = c.get("/api/frame/2").json()
    assert f2["source"].startswith("solve")
    assert {s["kind"] for s in f2["snakes"]} == {"tracked"}
    assert c.get("/api/info").json()["timeline"]["solved"] == [1, 2, 3]


def test_cancel_a_track(shot):
    c = client(shot)
    r = c.post("/api/track", json={"first": 1, "occlusion": "analytic"})
    assert r.status_code == 200 and r.json()["frames"] == [1, 32]
    time.sleep(0.5)
    r = c.post("/api/track/cancel", json={})
    assert r.status_code == 200
    assert r.json()["state"] == "cancelled"
    assert c.post("/api/track/cancel", json={}).status_code == 400
    r = c.post("/api/snake/point", json={"name": "tail1", "frame": 9, "index": 0, "to": [40, 40]})
    assert r.status_code == 200, r.text  # the lock went with the process


# --- out of the plate, proportions, layers, re-anchoring ----------------------------------
def _segment(frame_json, name):
    k = [s["name"] for s in frame_json["segments"]].index(name)
    s = frame_json["segments"][k]
    return k, np.array(s["joint"]), np.array(s["end"]), s["tilt"]


def test_tilt_out_of_the_plate_flip_its_side_and_key_it(shot):
    from fauna_usd.kinematics import forward_kinematics
    from fauna_usd.stage import keys as K

    c = client(shot)
    seg = "left_forearm"
    k, joint, end, tilt0 = _segment(c.get("/api/frame/5").json(), seg)
    target = joint + 0.5 * (end - joint)  # half its projected length: tilted further out
    r = c.post("/api/pose/tilt", json={"frame": 5, "segment": seg, "to": target.tolist()})
    assert r.status_code == 200 and r.json()["source"] == "draft", r.text
    _, j1, e1, tilt1 = _segment(r.json(), seg)
    np.testing.assert_allclose(j1, joint, atol=0.02)
    np.testing.assert_allclose(e1, target, atol=0.05)  # the far end follows the pointer exactly
    # Same length: the projection shrinks by cos(tilt); the side it was on is kept.
    want = np.degrees(np.arccos(0.5 * np.cos(np.radians(tilt0))))
    assert np.sign(tilt1) == np.sign(tilt0) and abs(abs(tilt1) - want) < 0.05, (tilt0, tilt1, want)
    r = c.post("/api/pose/flip", json={"frame": 5, "segment": seg})
    assert r.status_code == 200, r.text
    _, _, e2, tilt2 = _segment(r.json(), seg)
    np.testing.assert_allclose(e2, target, atol=0.05)  # the same pixel, the other side in depth
    assert abs(tilt2 + tilt1) < 0.01
    path = str(fresh_shot(shot).segment_paths[k])
    assert c.post("/api/pose/key", json={"frame": 5}).json()["segments"] == [seg]
    assert key_frames(shot, "setup", path) == [1, 5, 17]
    # The key holds the out-of-plane pose: the far end is where it was put, in depth too.
    sh = fresh_shot(shot)
    h = sh.model.hierarchy
    t, rots, source = K.current_pose(sh, 5)
    assert source == "keys"
    wr, wp = forward_kinematics(h, rots, t)
    axis = wr[k] @ h.axes[k]
    np.testing.assert_allclose(sh.plane.world_to_pixels(wp[k] + axis * h.lengths[k]), target, atol=0.05)
    assert abs(np.degrees(np.arcsin(axis[2])) - tilt2) < 0.01
    assert c.post("/api/undo", json={}).json() == "key frame 5"
    assert key_frames(shot, "setup", path) == [1, 17]
    assert c.post("/api/redo", json={}).status_code == 200
    assert key_frames(shot, "setup", path) == [1, 5, 17]


def test_tilt_sides_and_a_segment_in_the_plate_has_no_side_to_flip(shot):
    c = client(shot)
    seg = "right_forearm"
    _, joint, end, _ = _segment(c.get("/api/frame/5").json(), seg)
    far = joint + 3.0 * (end - joint)  # beyond its length: it lies in the plate
    _, _, e, tilt = _segment(
        c.post("/api/pose/tilt", json={"frame": 5, "segment": seg, "to": far.tolist()}).json(), seg
    )
    assert abs(tilt) < 1e-6
    d = (far - joint) / np.linalg.norm(far - joint)
    np.testing.assert_allclose((e - joint) / np.linalg.norm(e - joint), d, atol=2e-3)  # pixels rounded
    r = c.post("/api/pose/flip", json={"frame": 5, "segment": seg})
    assert r.status_code == 400 and "lies in the plate" in r.json()["error"]
    # Keyed in the plate: a flip is refused there too, and leaves no draft behind.
    assert c.post("/api/pose/key", json={"frame": 5}).status_code == 200
    assert abs(_segment(c.get("/api/frame/5").json(), seg)[3]) < 0.01
    r = c.post("/api/pose/flip", json={"frame": 5, "segment": seg})
    assert r.status_code == 400 and "lies in the plate" in r.json()["error"]
    assert c.get("/api/frame/5").json()["source"] == "keys" and c.get("/api/info").json()["drafts"] == []
    near = joint + 0.3 * (end - joint)
    for side in (1, -1):
        r = c.post("/api/pose/tilt", json={"frame": 5, "segment": seg, "to": near.tolist(), "side": side})
        assert np.sign(_segment(r.json(), seg)[3]) == side
    r = c.post("/api/pose/tilt", json={"frame": 5, "segment": seg, "to": near.tolist(), "side": 2})
    assert r.status_code == 400 and "side" in r.json()["error"]


def test_scale_from_the_page_equals_the_model_verb_and_undoes(shot, tmp_path):
    from fauna_usd.cli import model as model_verb
    from fauna_usd.stage.model_io import segment_prims
    from fauna_usd.stage.proportions_io import read_scales

    def scales(d):
        sh = fresh_shot(d)  # keep the stage alive while its prims are read
        return np.stack(read_scales(segment_prims(sh.model_prim)))

    other = copy_sample(tmp_path / "cli")
    c = client(shot)
    seg = "left_upper_leg"
    f0 = c.get("/api/frame/5").json()
    k, joint, end, _ = _segment(f0, seg)
    child = [s["parent"] for s in c.get("/api/info").json()["segments"]].index(k)
    r = c.post("/api/model/scale", json={"segment": seg, "length": 1.5, "width": 0.8})
    assert r.status_code == 200, r.text
    assert r.json()["layer"] == "setup" and r.json()["anchor_frames"] == [1, 17]
    assert model_verb.main([str(other), "--segment", seg, "--scale", "1.5,0.8"]) == 0
    np.testing.assert_array_equal(scales(shot), scales(other))
    assert scales(shot)[:, k].tolist() == [1.5, pytest.approx(0.8)]
    info = c.get("/api/info").json()["segments"][k]
    assert info["length_scale"] == 1.5 and info["width_scale"] == pytest.approx(0.8)
    # The page draws the scaled creature: the axis 1.5 times longer, its child's joint at its end.
    f1 = c.get("/api/frame/5").json()
    _, j1, e1, _ = _segment(f1, seg)
    np.testing.assert_allclose(j1, joint, atol=0.02)
    np.testing.assert_allclose(e1 - joint, 1.5 * (end - joint), atol=0.05)
    np.testing.assert_allclose(f1["segments"][child]["joint"], e1, atol=0.05)
    before = [o["points"] for o in f0["outlines"] if o["segment"] == k]
    after = [o["points"] for o in f1["outlines"] if o["segment"] == k]
    assert before and len(before) == len(after) and before != after
    assert c.post("/api/undo", json={}).json() == f"scale {seg}"
    assert np.all(scales(shot) == 1.0)
    assert "lengthScale" not in (shot / "setup.usda").read_text()  # no opinion left behind
    np.testing.assert_allclose(_segment(c.get("/api/frame/5").json(), seg)[2], end, atol=0.02)
    assert c.post("/api/redo", json={}).status_code == 200
    np.testing.assert_array_equal(scales(shot), scales(other))
    r = c.post("/api/model/scale", json={"segment": seg, "length": 20})
    assert r.status_code == 400 and "outside 0.1..10" in r.json()["error"]
    r = c.post("/api/model/scale", json={"segment": seg})
    assert r.status_code == 400 and "length, width" in r.json()["error"]


def test_anchor_from_a_draft_pose_equals_keying_it_then_the_anchor_verb(shot, tmp_path, monkeypatch):
    from fauna_usd.cli import anchor as anchor_verb
    from fauna_usd.stage.anchors import read_anchor_frames

    def anchors_at_9(d):
        sh = fresh_shot(d)
        idx = {n: i for i, n in enumerate(sh.model.hierarchy.names)}
        return read_anchor_frames(sh.stage, "left_forearm", idx)[9]

    # The page calls the verb's function, not the verb.
    monkeypatch.setattr(anchor_verb, "main", lambda *a, **k: pytest.fail("anchor.main called"))
    other = copy_sample(tmp_path / "cli")
    seg = "left_forearm"
    c, c2 = client(shot), client(other)
    _, joint, end, _ = _segment(c.get("/api/frame/9").json(), seg)
    d = end - joint
    turn = np.array([[np.cos(0.6), -np.sin(0.6)], [np.sin(0.6), np.cos(0.6)]])
    to = (joint + turn @ d).tolist()
    for cl in (c, c2):
        assert cl.post("/api/pose/turn", json={"frame": 9, "segment": seg, "to": to}).status_code == 200
    r = c.post("/api/snake/anchor", json={"frame": 9, "names": [seg]})
    assert r.status_code == 200 and r.json()["pose"] == "draft", r.text
    assert r.json()["lines"][0].endswith("pose from draft")
    a = next(a for a in c.get("/api/frame/9").json()["anchors"] if a["snake"] == seg)
    pts = next(s for s in c.get("/api/frame/9").json()["snakes"] if s["name"] == seg)["points"]
    np.testing.assert_allclose(a["anchors"], pts, atol=0.01)  # anchored to the posed model
    assert c2.post("/api/pose/key", json={"frame": 9}).status_code == 200
    monkeypatch.undo()
    assert anchor_verb.main([str(other), "--frame", "9", "--name", seg]) == 0
    (s1, p1), (s2, p2) = anchors_at_9(shot), anchors_at_9(other)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_allclose(p1, p2, atol=1e-6)
    # Dropping the draft shows the keyed pose, which the anchors no longer fit.
    c.post("/api/pose/reset", json={"frame": 9})
    a = next(a for a in c.get("/api/frame/9").json()["anchors"] if a["snake"] == seg)
    assert np.abs(np.array(a["anchors"]) - pts).max() > 1.0
    assert c.post("/api/undo", json={}).json() == f"anchor {seg}"


def test_frame_reports_lost_and_hidden_points_and_residuals(shot):
    from editor_helpers import tracked_tail

    pts, visible, lost = tracked_tail(shot, 10)
    c = client(shot)
    f = c.get("/api/frame/10").json()
    tail = next(s for s in f["snakes"] if s["name"] == "tail1")
    assert tail["kind"] == "tracked"
    assert tail["visible"] == visible.tolist() and tail["lost"] == lost.tolist()
    np.testing.assert_allclose(tail["points"], pts, atol=1e-3)
    a = next(a for a in f["anchors"] if a["snake"] == "tail1")
    used = [0, 2, 4]  # seen and not lost: the points that pull
    assert len(a["residuals"]) == len(used)
    for (anchor, point), k in zip(a["residuals"], used):
        np.testing.assert_allclose(anchor, a["anchors"][k], atol=0.01)
        np.testing.assert_allclose(point, pts[k], atol=0.01)
    user = next(s for s in c.get("/api/frame/9").json()["snakes"] if s["name"] == "tail1")
    assert user["kind"] == "user" and not any(user["lost"])


def test_every_json_route_is_in_the_readme(shot):
    from conftest import REPO

    from fauna_usd.editor.server import create_app
    from fauna_usd.editor.session import EditorSession

    app = create_app(EditorSession(shot), token=TOKEN, port=PORT).app
    routes = {r.path.replace("{f}", "F") for r in app.routes if r.path.startswith("/api/")}
    readme = (REPO / "README.md").read_text()
    assert {"/api/pose/tilt", "/api/pose/flip", "/api/model/scale"} <= routes
    for path in sorted(routes):
        assert f"`{path}`" in readme or f"`POST {path}`" in readme or f"`GET {path}`" in readme, path


def test_out_of_plane_turns_move_only_the_segment_and_its_children(shot):
    from fauna_usd.editor import pose as P
    from fauna_usd.kinematics import forward_kinematics
    from fauna_usd.stage import keys as K

    sh = fresh_shot(shot)
    h, plane = sh.model.hierarchy, sh.plane
    t, r, _ = K.current_pose(sh, 5)
    wr0, wp0 = forward_kinematics(h, r, t)
    rng = np.random.default_rng(0)
    for s in rng.choice(np.flatnonzero(h.lengths > 0), 6, replace=False):
        joint, end = (v[s] for v in P.segment_handles(h, wr0, wp0, plane))
        kids = {int(s)} | {i for i in range(len(h)) if any(a == s for a in _ancestors(h, i))}
        for frac in (0.2, 0.7):
            to = joint + frac * (end - joint) + rng.normal(0, 1.0, 2)
            r1 = P.turn_out_of_plane(h, r, t, s, to, plane)
            wr1, wp1 = forward_kinematics(h, r1, t)
            np.testing.assert_allclose(P.segment_handles(h, wr1, wp1, plane)[1][s], to, atol=1e-6)
            others = [i for i in range(len(h)) if i not in kids]
            np.testing.assert_allclose(wr1[others], wr0[others], atol=1e-9)  # nothing else moves
            np.testing.assert_allclose(wp1[s], wp0[s], atol=1e-9)  # about its joint
            r2 = P.flip_side(h, r1, t, s)
            wr2, wp2 = forward_kinematics(h, r2, t)
            np.testing.assert_allclose(P.segment_handles(h, wr2, wp2, plane)[1][s], to, atol=1e-6)
            tilt1, tilt2 = P.segment_tilts(h, wr1)[s], P.segment_tilts(h, wr2)[s]
            assert abs(tilt1 + tilt2) < 1e-6 and abs(tilt1) > 1.0
            r3 = P.flip_side(h, r2, t, s)  # twice: the same pose
            np.testing.assert_allclose(forward_kinematics(h, r3, t)[0], wr1, atol=1e-9)


def _ancestors(h, i):
    out, p = [], h.parents[i]
    while p >= 0:
        out.append(p)
        p = h.parents[p]
    return out
