"""CameraModel, the one camera type: cached read-only arrays, the point maps through the lens,
and camera files (ROS camera_info, and the plain form a robot file embeds, by one parser)."""

from __future__ import annotations

import pickle
import re
from pathlib import Path

import numpy as np
import pytest

from vitagloc.camera_model import CameraModel
from vitagloc.config.camera_file import load_camera, save_camera
from vitagloc.config.robot import load_robot
from vitagloc.config.yamlio import ConfigError

LENS = CameraModel(600.0, 598.0, 322.5, 236.0, (-0.32, 0.12, 0.001, -0.001, -0.02), 640, 480)
PLAIN = "fx: 600\nfy: 600\ncx: 320\ncy: 240\ndist: [0, 0, 0, 0, 0]\nwidth: 640\nheight: 480\n"


def test_K_and_dist_are_read_only_arrays_built_once() -> None:
    for name in ("K", "dist_coeffs"):
        first = getattr(LENS, name)
        assert getattr(LENS, name) is first and not first.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            first[0] = 1.0
    np.testing.assert_array_equal(LENS.K, [[600.0, 0, 322.5], [0, 598.0, 236.0], [0, 0, 1]])
    assert LENS.dist_coeffs.tolist() == list(LENS.dist)
    copied = pickle.loads(pickle.dumps(LENS))  # the cache is not pickled, it is rebuilt
    assert copied == LENS and not copied.K.flags.writeable


def test_dist_is_normalised_to_5_or_8_coefficients() -> None:
    assert CameraModel(1, 1, 0, 0, (0.1, 0.2, 0.0, 0.0)).dist == (0.1, 0.2, 0.0, 0.0, 0.0)
    assert CameraModel(1, 1, 0, 0, ()).distortion_model == "plumb_bob"
    assert CameraModel(1, 1, 0, 0, (0.0,) * 8).distortion_model == "rational_polynomial"
    with pytest.raises(ValueError, match="distortion coefficients"):
        CameraModel(1, 1, 0, 0, (0.1, 0.2))


def test_undistort_inverts_distort_to_a_micro_pixel() -> None:
    ideal = np.stack(np.meshgrid(np.linspace(0, 639, 17), np.linspace(0, 479, 13)), -1)
    distorted = LENS.distort_points(ideal)
    assert distorted.shape == ideal.shape
    assert np.abs(distorted - ideal).max() > 20.0  # the lens moves the corners a lot
    np.testing.assert_allclose(LENS.undistort_points(distorted), ideal, atol=1e-6, rtol=0)
    normalised = LENS.undistort_points(distorted, normalized=True)
    np.testing.assert_allclose(normalised * (600.0, 598.0) + (322.5, 236.0), ideal, atol=1e-6)


def test_pinhole_puts_the_principal_point_at_the_pixel_centre_of_the_image() -> None:
    cam = CameraModel.pinhole(640, 480, 500.0)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (500.0, 500.0, 319.5, 239.5)
    assert (cam.width, cam.height, cam.dist, cam.distorted) == (640, 480, (0.0,) * 5, False)
    assert LENS.distorted


@pytest.mark.parametrize("dist", [LENS.dist, (0.1, -0.05, 0.001, 0.002, 0.01, 0.3, -0.1, 0.02)])
def test_ros_camera_info_round_trip(tmp_path: Path, dist: tuple[float, ...]) -> None:
    cam = CameraModel(610.5, 605.25, 322.0, 236.5, dist, 800, 600, "front")
    save_camera(cam, tmp_path / "cam.yaml")
    assert load_camera(tmp_path / "cam.yaml") == cam


def test_robot_intrinsics_and_a_camera_file_share_one_parser(tmp_path: Path) -> None:
    robot, camera = tmp_path / "robot.yaml", tmp_path / "cam.yaml"
    robot.write_text("camera:\n  intrinsics: {" + PLAIN.strip().replace("\n", ", ") + "}\n")
    camera.write_text(PLAIN)
    assert load_robot(robot).camera.intrinsics == load_camera(camera)
    for key, bad in [("cy", "x"), ("fx", "-1"), ("dist", "[1, 2]"), ("width", "0")]:
        text = PLAIN.replace(f"{key}: ", f"{key}: {bad}  # ", 1)
        robot.write_text(
            "camera:\n  intrinsics:\n" + "".join(f"    {ln}\n" for ln in text.split("\n"))
        )
        camera.write_text(text)
        with pytest.raises(ConfigError) as in_robot:
            load_robot(robot)
        with pytest.raises(ConfigError) as in_file:
            load_camera(camera)
        robot_prefix, file_prefix = f"{robot}: camera.intrinsics.", f"camera file {camera}: "
        # each names the line in its own file; past that, the same message
        in_robot_text = re.sub(r"line \d+: ", "", str(in_robot.value))
        in_file_text = re.sub(r"line \d+: ", "", str(in_file.value))
        assert re.search(r": line \d+: ", str(in_robot.value))
        assert in_robot_text.startswith(robot_prefix)
        assert in_file_text.startswith(file_prefix)
        assert in_robot_text[len(robot_prefix) :] == in_file_text[len(file_prefix) :]
        assert in_file_text[len(file_prefix) :].startswith(f"{key}: expected")


def test_robot_intrinsics_defaults(tmp_path: Path) -> None:
    (tmp_path / "robot.yaml").write_text("camera: {intrinsics: {cx: 300}}\n")
    cam = load_robot(tmp_path / "robot.yaml").camera.intrinsics
    assert cam == CameraModel(600.0, 600.0, 300.0, 240.0, (0.0,) * 5, 640, 480)
