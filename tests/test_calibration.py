"""Chessboard calibration on views rendered with a known, distorted camera."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from vitagloc.camera_model import CameraModel
from vitagloc.cli import main
from vitagloc.config.camera_file import load_camera, parse_camera, save_camera
from vitagloc.config.paths import CONFIG_DIR
from vitagloc.config.robot import load_robot
from vitagloc.config.yamlio import ConfigError
from vitagloc.errors import UserError
from vitagloc.frontends.calibration import Board, calibrate, parse_board
from vitagloc.sim.render.synthetic_images import add_noise, render_plane

TRUE_K = np.array([[610.0, 0.0, 322.0], [0.0, 605.0, 236.0], [0.0, 0.0, 1.0]])
TRUE_DIST = np.array([-0.12, 0.05, 0.0005, -0.0003, 0.0])
MARGIN = 80
"""Extra pixels on each side of the pinhole render that lens distortion pulls into view."""
PINHOLE = CameraModel(610.0, 605.0, 322.0 + MARGIN, 236.0 + MARGIN, (), 800, 640)
BOARD = Board(9, 6, 0.025)
PX_PER_SQUARE = 40


def board_texture() -> tuple[np.ndarray, tuple[float, float]]:
    """A 10×7-square chessboard (9×6 inner corners) with a one-square white margin."""
    cols, rows = BOARD.cols + 1, BOARD.rows + 1
    squares = (np.add.outer(np.arange(rows), np.arange(cols)) % 2 == 0).astype(np.uint8)
    board = np.kron(1 - squares, np.ones((PX_PER_SQUARE, PX_PER_SQUARE), np.uint8)) * 255
    texture = np.pad(board, PX_PER_SQUARE, constant_values=255)
    height, width = np.array(texture.shape) / PX_PER_SQUARE * BOARD.square
    return texture, (width, height)


def distort(pinhole: np.ndarray) -> np.ndarray:
    """The 640×480 view of the distorted camera, resampled from a wider pinhole render."""
    grid = np.stack(np.meshgrid(np.arange(640.0), np.arange(480.0)), axis=-1).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(grid, TRUE_K, TRUE_DIST, None, TRUE_K).reshape(480, 640, 2)
    maps = (ideal + MARGIN).astype(np.float32)
    return cv2.remap(pinhole, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR)


def view_pose(distance: float, tilt_x: float, tilt_y: float, roll: float, offset=(0.0, 0.0)):
    """(R, t) of the board facing the camera, tilted about its X and Y axes (degrees)."""
    tilt = cv2.Rodrigues(np.radians([tilt_x, tilt_y, 0.0]))[0]
    turn = cv2.Rodrigues(np.radians([0.0, 0.0, roll]))[0]
    return np.diag([1.0, -1.0, -1.0]) @ tilt @ turn, np.array([offset[0], offset[1], distance])


VIEWS = [
    (0.45, 0, 0, 0, (0.0, 0.0)),
    (0.50, 30, 0, 5, (0.02, 0.0)),
    (0.50, -30, 0, -5, (-0.02, 0.01)),
    (0.50, 0, 30, 10, (0.0, 0.02)),
    (0.50, 0, -30, -10, (0.01, -0.02)),
    (0.55, 20, 20, 30, (0.05, 0.03)),
    (0.55, -20, 25, -25, (-0.05, -0.03)),
    (0.40, 15, -20, 90, (0.0, 0.0)),
    (0.60, -25, -15, 0, (0.08, 0.05)),
    (0.60, 10, 30, 180, (-0.08, -0.05)),
]


@pytest.fixture(scope="module")
def views() -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(5)
    texture, size = board_texture()
    out = []
    for k, (d, tx, ty, roll, offset) in enumerate(VIEWS):
        R, t = view_pose(d, tx, ty, roll, offset)
        image = distort(render_plane(texture, size, R, t, PINHOLE, 90.0))
        out.append((f"view{k}.png", add_noise(image, 2.0, rng)))
    return out


@pytest.mark.slow
def test_recovers_the_rendering_camera(views):
    result = calibrate(views, BOARD)
    i = result.intrinsics
    assert (i.width, i.height) == (640, 480)
    assert i.fx == pytest.approx(610.0, rel=0.005)
    assert i.fy == pytest.approx(605.0, rel=0.005)
    assert (i.cx, i.cy) == pytest.approx((322.0, 236.0), abs=2.0)
    assert i.dist[0] == pytest.approx(-0.12, abs=0.02)
    assert result.rms_px < 0.2
    assert len(result.used) == len(VIEWS) and result.rejected == ()


def test_views_without_a_board_are_listed(views):
    blank = np.full((480, 640), 128, np.uint8)
    result = calibrate([*views[:5], ("blank.png", blank)], BOARD)
    assert result.rejected == ("blank.png",)
    assert result.skipped[0].reason == "no 9x6 board found"
    assert len(result.used) == 5 == len(result.per_view_px)


def test_photos_of_another_size_or_unreadable_are_skipped_with_the_reason(views):
    other = np.full((459, 612), 128, np.uint8)  # OpenCV's left.jpg: another size, no board
    result = calibrate([("left.jpg", other), ("broken.jpg", "cannot read it"), *views[:6]], BOARD)
    assert [s.name for s in result.skipped] == ["left.jpg", "broken.jpg"]
    assert result.skipped[0].reason == "612×459 px, not the 640×480 px of 6 other photos"
    assert result.skipped[1].reason == "cannot read it"
    assert (result.intrinsics.width, result.intrinsics.height) == (640, 480)
    assert len(result.used) == 6


def test_too_few_views_is_a_user_error_that_says_why(views):
    blank = np.full((480, 640), 128, np.uint8)
    given = [*views[:4], ("blank", blank), ("gone.png", "no such file")]
    with pytest.raises(UserError, match=r"usable in 4 of 6 photos; a calibration needs at least 5"):
        calibrate(given, BOARD)
    with pytest.raises(UserError, match=r"blank: no 9x6 board found; gone.png: no such file"):
        calibrate(given, BOARD)


def test_a_view_of_another_camera_is_dropped_as_an_outlier(views):
    zoomed = CameraModel(900.0, 900.0, 400.0 + MARGIN, 240.0 + MARGIN, (), 800, 640)
    R, t = view_pose(0.7, 20, -20, 45, (0.0, 0.0))
    stray = distort(render_plane(*board_texture(), R, t, zoomed, 90.0))
    result = calibrate([*views, ("zoomed.png", stray)], BOARD)
    assert result.rejected == ("zoomed.png",)
    assert "an outlier: reprojection error" in result.skipped[0].reason
    assert len(result.used) == len(VIEWS) and max(result.per_view_px) < 0.5
    assert result.intrinsics.fx == pytest.approx(610.0, rel=0.01)


@pytest.mark.parametrize("text", ["9", "9x", "axb", "1x6", "9-6"])
def test_bad_board_spec(text):
    with pytest.raises(UserError, match="board"):
        parse_board(text, 0.025)


def test_board_object_points_row_by_row():
    pts = parse_board("4x3", 0.03).object_points()
    assert pts.shape == (12, 3)
    np.testing.assert_allclose(pts[1], [0.03, 0.0, 0.0])
    np.testing.assert_allclose(pts[4], [0.0, 0.03, 0.0])


def test_cli_writes_a_loadable_camera_file(views, tmp_path, capsys):
    paths = []
    for name, image in views[:6]:
        cv2.imwrite(str(tmp_path / name), image)
        paths.append(str(tmp_path / name))
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((480, 640), 200, np.uint8))
    out = tmp_path / "cam.yaml"
    argv = ["calibrate", "camera", *paths, str(tmp_path / "blank.png"), "--board", "9x6"]
    assert main([*argv, "--square", "0.025", "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["views_rejected"] == [str(tmp_path / "blank.png")]
    assert len(report["views_used"]) == 6
    cam = load_camera(out)
    assert cam.fx == pytest.approx(report["fx"]) and cam.fx == pytest.approx(610.0, rel=0.01)
    assert main([*argv, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "RMS reprojection error" in text
    assert f"skipped {tmp_path / 'blank.png'}: no 9x6 board found" in text
    assert f"{paths[0]}: " in text  # the error of each view
    assert math.isfinite(cam.dist[0])


def test_cli_writes_the_robot_file_keeping_its_comments(views, tmp_path, capsys):
    robot = tmp_path / "robot.yaml"
    original = (CONFIG_DIR / "robots" / "default.yaml").read_text()
    robot.write_text(original)
    paths = []
    for name, image in views[:6]:
        cv2.imwrite(str(tmp_path / name), image)
        paths.append(str(tmp_path / name))
    argv = ["calibrate", "camera", *paths, "--out", str(tmp_path / "cam.yaml")]
    assert main([*argv, "--robot-config", str(robot)]) == 0
    assert f"{robot} (camera.intrinsics)" in capsys.readouterr().out
    text = robot.read_text()
    comments = [line.strip() for line in original.splitlines() if line.strip().startswith("#")]
    assert all(c in text for c in comments)  # every comment of the hand-written file stays
    edited, before = load_robot(robot), load_robot("default")
    assert edited.camera.intrinsics.fx == pytest.approx(610.0, rel=0.01)
    assert edited.odom_noise == before.odom_noise and edited.kinematics == before.kinematics
    np.testing.assert_allclose(edited.camera.T_base_camera, before.camera.T_base_camera)
    assert load_camera(tmp_path / "cam.yaml").fx == edited.camera.intrinsics.fx


def test_writing_into_a_broken_robot_file_is_one_line_and_keeps_it(tmp_path):
    robot = tmp_path / "robot.yaml"
    robot.write_text("kinematics:\n  wheel_radius: 0.05\n  wheel_radius: 0.06\n")
    from vitagloc.config.robot_file_edit import update_robot_file

    with pytest.raises(ConfigError, match="duplicate key"):
        update_robot_file(robot, "camera.intrinsics", {"fx": 500.0})
    assert robot.read_text().count("wheel_radius") == 2
    robot.write_text("# a new robot\nname: r7\n")
    with pytest.raises(ConfigError, match=r"camera\.intrinsics\.fx"):
        update_robot_file(robot, "camera.intrinsics", {"fx": -1.0})
    assert robot.read_text() == "# a new robot\nname: r7\n"  # nothing half-written
    robot.chmod(0o640)
    update_robot_file(robot, "camera.intrinsics", {"fx": 500.0})
    assert robot.stat().st_mode & 0o777 == 0o640  # the file keeps who may read it
    with pytest.raises(ConfigError, match="not a robot name"):
        update_robot_file("default", "camera.intrinsics", {"fx": 500.0})
    with pytest.raises(ConfigError, match="no such directory"):
        update_robot_file(tmp_path / "nowhere" / "r.yaml", "camera.intrinsics", {"fx": 500.0})


def test_cli_unreadable_image_is_one_line_error(tmp_path, capsys):
    argv = ["calibrate", "camera", str(tmp_path / "missing.png"), "--out", str(tmp_path / "c.yaml")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "missing.png: no such file" in err
    assert not (tmp_path / "c.yaml").exists()


def test_a_robot_file_reads_the_camera_file_as_it_is(views, tmp_path, capsys):
    cams, robots = tmp_path / "cams", tmp_path / "robots"
    cams.mkdir()
    robots.mkdir()
    paths = []
    for name, image in views[:6]:
        cv2.imwrite(str(tmp_path / name), image)
        paths.append(str(tmp_path / name))
    assert main(["calibrate", "camera", *paths, "--out", str(cams / "front.yaml")]) == 0
    assert "camera: {intrinsics: " in capsys.readouterr().out
    robot = robots / "r7.yaml"
    robot.write_text("name: r7\ncamera:\n  intrinsics: ../cams/front.yaml\n")
    loaded = load_robot(robot)
    assert loaded.camera.intrinsics == load_camera(cams / "front.yaml")
    robot.write_text("name: r7\ncamera:\n  intrinsics: nowhere.yaml\n")
    with pytest.raises(ConfigError, match=r"robots/nowhere\.yaml: file not found"):
        load_robot(robot)


OPENCV_SAMPLES = Path("/usr/share/doc/opencv-doc/examples/data")


@pytest.mark.slow
@pytest.mark.skipif(
    not (OPENCV_SAMPLES / "left.jpg").is_file(), reason="Debian's opencv-doc is not installed"
)
def test_opencv_sample_glob_with_its_odd_photo(tmp_path, capsys):
    """`vitagloc calibrate camera left*.jpg` on OpenCV's own samples (apt install opencv-doc):
    left.jpg, another size and no board, is skipped; the other 13 calibrate."""
    photos = sorted(str(p) for p in OPENCV_SAMPLES.glob("left*.jpg"))
    assert main(["calibrate", "camera", *photos, "--out", str(tmp_path / "cam.yaml")]) == 0
    text = capsys.readouterr().out
    assert f"skipped {OPENCV_SAMPLES / 'left.jpg'}: 612×459 px" in text
    assert "views used: 13 of 14" in text
    cam = load_camera(tmp_path / "cam.yaml")
    assert cam.fx == pytest.approx(532.8, abs=2.0) and (cam.width, cam.height) == (640, 480)


def test_camera_file_round_trips_in_ros_camera_info_form(tmp_path):
    cam = CameraModel(610.5, 605.25, 322.0, 236.5, tuple(TRUE_DIST), 640, 480, "front")
    save_camera(cam, tmp_path / "cam.yaml")
    raw = yaml.safe_load((tmp_path / "cam.yaml").read_text())
    assert raw["camera_matrix"] == {
        "rows": 3,
        "cols": 3,
        "data": [610.5, 0.0, 322.0, 0.0, 605.25, 236.5, 0.0, 0.0, 1.0],
    }
    assert raw["distortion_model"] == "plumb_bob"
    assert raw["projection_matrix"]["data"][:4] == [610.5, 0.0, 322.0, 0.0]
    assert (raw["image_width"], raw["image_height"], raw["camera_name"]) == (640, 480, "front")
    back = load_camera(tmp_path / "cam.yaml")
    np.testing.assert_allclose(back.K, cam.K)
    np.testing.assert_allclose(back.dist, TRUE_DIST)
    assert (back.width, back.height, back.name) == (640, 480, "front")


def test_plain_dict_form_as_robot_configs_embed_it():
    plain = {
        "fx": 600,
        "fy": 601,
        "cx": 320,
        "cy": 240,
        "dist": [0.1, 0, 0, 0],
        "width": 640,
        "height": 480,
    }
    cam = parse_camera(plain, "cam.yaml")
    assert cam.K[1, 1] == 601.0 and cam.dist == (0.1, 0, 0, 0, 0)
    assert cam == CameraModel(600, 601, 320, 240, (0.1, 0, 0, 0, 0), 640, 480)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (
            "camera_matrix: [1, 2]\nimage_width: 640\nimage_height: 480",
            "camera_matrix: expected a mapping",
        ),
        (
            "camera_matrix: {rows: 3, cols: 3, data: [600, 0, 320, 0, 600, 240, 0, 0, 1]}\n"
            "image_height: 480",
            "image_width: missing",
        ),
        (
            "camera_matrix: {rows: 3, cols: 3, data: [600, 0, 320, 0, 600, 240, 0, 0, 1]}\n"
            "image_width: 640\nimage_height: 480\ndistortion_model: equidistant",
            "distortion_model: expected one of plumb_bob, rational_polynomial",
        ),
        (
            "fx: 600\nfy: 600\ncx: 320\ncy: x\nwidth: 640\nheight: 480",
            "cy: expected a finite number",
        ),
        (
            "fx: 600\nfy: 600\ncx: 320\ncy: 240\nwidth: 640\nheight: 480\ndist: [1, 2]",
            "dist: expected a list of 4, 5",
        ),
        ("just text", "expected a mapping"),
        ("a: [", "invalid YAML"),
    ],
)
def test_bad_camera_file_names_file_and_key(tmp_path, content, message):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    with pytest.raises(UserError, match=r"camera file .*bad\.yaml") as err:
        load_camera(path)
    assert message in str(err.value)
