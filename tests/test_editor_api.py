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
