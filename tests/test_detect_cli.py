"""`vitagloc detect` end to end on rendered frames written to disk."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from vitagloc.camera_model import CameraModel
from vitagloc.cli import main
from vitagloc.config.camera_file import save_camera
from vitagloc.frontends.marker_pose import marker_object_points
from vitagloc.sim.render.synthetic_images import render_plane

CAMERA = CameraModel.pinhole(640, 480, 600.0)
SIZE = 0.1
R_TRUE = np.diag([1.0, -1.0, -1.0]) @ cv2.Rodrigues(np.array([0.3, 0.4, 0.2]))[0]
T_TRUE = np.array([0.05, -0.03, 0.8])


def truth_corners() -> np.ndarray:
    rvec = cv2.Rodrigues(R_TRUE)[0]
    px, _ = cv2.projectPoints(marker_object_points(SIZE), rvec, T_TRUE, CAMERA.K, None)
    return px.reshape(4, 2)


def aruco_frame(marker_id: int) -> np.ndarray:
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250)
    n, q = 384, 96
    texture = np.full((n + 2 * q, n + 2 * q), 255, np.uint8)
    texture[q : q + n, q : q + n] = cv2.aruco.generateImageMarker(dictionary, marker_id, n)
    extent = SIZE * (n + 2 * q) / n
    return render_plane(texture, (extent, extent), R_TRUE, T_TRUE, CAMERA, 120.0)


@pytest.fixture
def frame(tmp_path) -> str:
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), aruco_frame(42))
    return str(path)


@pytest.fixture
def camera_file(tmp_path) -> str:
    path = tmp_path / "cam.yaml"
    save_camera(CAMERA, path)
    return str(path)


def run_json(capsys, *argv: str) -> tuple[int, list]:
    code = main(["detect", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_json_lists_corners_in_spec_order_without_pose(frame, capsys):
    code, out = run_json(capsys, frame, "--family", "aruco:DICT_6X6_250")
    assert code == 0
    (det,) = out[0]["detections"]
    assert out[0]["image"] == frame
    assert (det["id"], det["family"]) == (42, "aruco:DICT_6X6_250")
    np.testing.assert_allclose(det["corners"], truth_corners(), atol=0.5)
    assert "pose" not in det


def test_pose_with_camera_file(frame, camera_file, capsys):
    argv = [frame, "--family", "aruco:6x6_250", "--camera", camera_file, "--size", str(SIZE)]
    code, out = run_json(capsys, *argv)
    assert code == 0
    pose = out[0]["detections"][0]["pose"]
    np.testing.assert_allclose(pose["tvec"], T_TRUE, atol=0.005)
    assert pose["reproj_px"] < 0.5 and pose["alt"]["reproj_px"] >= pose["reproj_px"]
    assert set(pose["alt"]) == {"rvec", "tvec", "reproj_px"}


def test_unreadable_image_is_reported_and_the_rest_still_run(frame, tmp_path, capsys):
    missing = str(tmp_path / "missing.png")
    code = main(["detect", missing, frame, "--family", "aruco:DICT_6X6_250"])
    captured = capsys.readouterr()
    assert code == 1
    assert captured.err.strip() == f"vitagloc detect: error: cannot read image '{missing}'"
    assert "id   42" in captured.out and "frame.png: 1 marker(s)" in captured.out


def test_apriltag_and_empty_image(tmp_path, capsys):
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    image = np.full((480, 640), 255, np.uint8)
    image[140:340, 220:420] = cv2.aruco.generateImageMarker(dictionary, 17, 200)
    tag, blank = tmp_path / "tag.png", tmp_path / "blank.png"
    cv2.imwrite(str(tag), image)
    cv2.imwrite(str(blank), np.full((480, 640), 255, np.uint8))
    code, out = run_json(capsys, str(tag), str(blank), "--family", "apriltag:36h11")
    assert code == 0
    assert [d["id"] for d in out[0]["detections"]] == [17]
    np.testing.assert_allclose(out[0]["detections"][0]["corners"][0], [219.5, 139.5], atol=0.5)
    assert out[1]["detections"] == []
    assert out[0]["reader"] == out[1]["reader"] == "pupil-apriltags"


def test_apriltag_falls_back_to_cv2_aruco_without_the_library(tmp_path, capsys, monkeypatch):
    from vitagloc.frontends import apriltag

    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    image = np.full((480, 640), 255, np.uint8)
    image[140:340, 220:420] = cv2.aruco.generateImageMarker(dictionary, 17, 200)
    tag = tmp_path / "tag.png"
    cv2.imwrite(str(tag), image)
    monkeypatch.setattr(apriltag, "pupil_apriltags", None)
    code, out = run_json(capsys, str(tag), "--family", "apriltag:36h11")
    assert code == 0 and out[0]["reader"] == "cv2.aruco"
    assert [d["id"] for d in out[0]["detections"]] == [17]
    np.testing.assert_allclose(out[0]["detections"][0]["corners"][0], [219.5, 139.5], atol=0.5)
    monkeypatch.undo()
    # 36h10 is not among the library's families: cv2.aruco reads it either way
    code, out = run_json(capsys, str(tag), "--family", "apriltag:36h10")
    assert code == 0 and out[0]["reader"] == "cv2.aruco"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--family", "aruco:DICT_NOPE"], "argument --family: expected vitag, aruco:DICT_<NAME>"),
        (["--family", "apriltag:36h11", "--size", "0.1"], "--camera and --size go together"),
    ],
)
def test_user_errors_exit_2(frame, capsys, argv, message):
    try:
        code = main(["detect", frame, *argv])
    except SystemExit as stop:  # a bad value stops the parser
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_vitag_family_uses_the_vitag_detector(tmp_path, capsys):
    from vitagloc.frontends.vitag.generator import tag_image

    extent = SIZE * 16 / 12  # the texture covers the quiet zone, [-2, 14] u of a 12 u tag
    image = render_plane(tag_image(7), (extent, extent), R_TRUE, T_TRUE, CAMERA, 120.0)
    path = tmp_path / "vitag.png"
    cv2.imwrite(str(path), image)
    code, out = run_json(capsys, str(path), "--family", "vitag")
    assert code == 0 and out[0]["reader"] == "vitagloc"
    (det,) = out[0]["detections"]
    assert (det["id"], det["family"]) == (7, "vitag")
    np.testing.assert_allclose(det["corners"], truth_corners(), atol=0.5)
