"""Config files: the shipped ones load, units and overrides apply, bad files say where and what."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.paths import CONFIG_DIR, available
from vitagloc.config.robot import load_robot
from vitagloc.config.yamlio import ConfigError
from vitagloc.config.zenoh_profile import load_zenoh
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.world.warehouse_layout import warehouse_map


def write(tmp_path: Path, text: str, name: str = "f.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_every_shipped_file_loads() -> None:
    for name in available("maps"):
        assert len(load_marker_map(name)) > 0
    for name in available("robots"):
        load_robot(name)
    for name in available("scenarios"):
        load_scenario(name)
    z = load_zenoh()
    assert (z.mode, z.multicast_scouting) == ("peer", False)
    assert "127.0.0.1" in z.endpoint


def test_warehouse_yaml_matches_its_generator() -> None:
    on_disk = yaml.safe_load((CONFIG_DIR / "maps" / "warehouse.yaml").read_text())
    assert on_disk == warehouse_map()


def test_reference_shape_units_defaults_and_overrides(tmp_path: Path) -> None:
    p = write(
        tmp_path,
        """
units: cm
defaults: {size: 20, z: 50, family: vitag}
markers:
  7: {x: 80, y: 70, yaw: 0.785}
  8: {x: 100, y: 0, yaw: 0, size: 10, family: "aruco:DICT_4X4_50"}
""",
    )
    m = load_marker_map(p)
    a = m.get(7)
    assert (a.x, a.y, a.z, a.size, a.family) == pytest.approx((0.8, 0.7, 0.5, 0.2, "vitag"))
    b = m.get(8, "aruco:DICT_4X4_50")
    assert b is not None and b.size == pytest.approx(0.1)
    assert m.get(8) is None


def test_default_units_are_metres(tmp_path: Path) -> None:
    m = load_marker_map(write(tmp_path, "markers: {7: {x: 0.80, y: 0.70, yaw: 0.785}}\n"))
    assert m.get(7).x == 0.8 and m.get(7).size == pytest.approx(0.15)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (
            "markers: {7: {x: 0.8, y: abc, yaw: 0}}\n",
            "markers.7.y: expected a finite number, got 'abc'",
        ),
        ("markers: {7: {x: 0.8, yaw: 0}}\n", "markers.7.y: missing"),
        ("units: inch\nmarkers: {7: {x: 0, y: 0, yaw: 0}}\n", "units: expected one of m, cm, mm"),
        ("markers: {7: {x: 0, y: 0, yaw: 0, colour: red}}\n", "markers.7.colour: unknown key"),
        ("markers: {seven: {x: 0, y: 0, yaw: 0}}\n", "markers.seven: expected an integer"),
        ("markers:\n  7: {x: 0, y: 0, yaw: 0}\n  7: {x: 1, y: 0, yaw: 0}\n", "duplicate key 7"),
        ("markers: {7: {x: 0, y: 0, yaw: 0}\n", "invalid YAML"),
        ("markers: {7: {x: 0, y: 0, yaw: 0, family: qr}}\n", "markers.7.family"),
        ("markers: []\n", "markers: expected a mapping"),
        (
            "markers:\n  7: {x: 0, y: 0, yaw: 0}\n  99999: {x: 1, y: 0, yaw: 0}\n",
            "line 3: markers.99999: id 99999 does not exist in family vitag (its ids are 0..2186)",
        ),
        (
            "defaults: {family: 'aruco:DICT_4X4_50'}\nmarkers:\n  50: {x: 0, y: 0, yaw: 0}\n",
            "line 3: markers.50: id 50 does not exist in family aruco:DICT_4X4_50 (its ids are "
            "0..49)",
        ),
        ("markers: {7: {x: 0, y: 0, yaw: 0, family: 'aruco:DICT_FOO'}}\n", "markers.7.family"),
        ("markers:\n  [1, 2]: {x: 0, y: 0, yaw: 0}\n", "line 2, column 3: invalid YAML: a key"),
        ("markers:\n  7: {x: 0, y: 0, yaw: 0, colour: red}\n", "line 2: markers.7.colour"),
    ],
)
def test_bad_map_is_one_line_naming_file_and_key(tmp_path: Path, text: str, fragment: str) -> None:
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_marker_map(p)
    msg = str(info.value)
    assert str(p) in msg and fragment in msg and "\n" not in msg


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_marker_map(tmp_path / "nope.yaml")


def test_robot_extrinsic_maps_camera_axes() -> None:
    r = load_robot("default")
    T = r.camera.T_base_camera
    # Optical z (forward) points 45° left of the robot's x; optical y points down.
    np.testing.assert_allclose(
        T[:3, 2], [math.cos(math.pi / 4), math.sin(math.pi / 4), 0], atol=1e-6
    )
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-9)
    np.testing.assert_allclose(T[:3, 3], [0.15, 0.10, 0.30])
    assert r.camera.intrinsics.K[0, 0] == 600.0


def test_robot_bad_value(tmp_path: Path) -> None:
    p = write(tmp_path, "kinematics: {wheel_radius: -1}\n")
    with pytest.raises(ConfigError, match=r"kinematics.wheel_radius: expected a positive number"):
        load_robot(p)
    p = write(tmp_path, "noise: {odom: {heading_jump: -0.1}}\n")
    with pytest.raises(ConfigError, match=r"noise.odom.heading_jump: expected a number ≥ 0"):
        load_robot(p)
    p = write(tmp_path, "camera: {T_base_camera: {matrix: [[1, 0], [0, 1]]}}\n")
    with pytest.raises(ConfigError, match="matrix: expected a 4×4"):
        load_robot(p)


def test_the_imu_sigma_grows_with_the_turn(tmp_path: Path) -> None:
    """noise.imu_yaw.per_sqrt_rad: a random walk in the turn beside the one in time."""
    r = load_robot(write(tmp_path, "noise: {imu_yaw: {white: 0.001, random_walk: 0.002, "
                                   "per_sqrt_rad: 0.01}}\n"))  # fmt: skip
    n = r.imu_noise
    assert n.sigma(0.5) == pytest.approx(math.sqrt(1e-6 + 4e-6 * 0.5))
    assert n.sigma(0.5, -math.pi) == pytest.approx(math.sqrt(1e-6 + 4e-6 * 0.5 + 1e-4 * math.pi))
    assert n.sigma(0.5, 2.0) == n.sigma(0.5, -2.0)
    p = write(tmp_path, "noise: {imu_yaw: {per_sqrt_rad: -0.01}}\n")
    with pytest.raises(ConfigError, match=r"noise.imu_yaw.per_sqrt_rad: expected a number ≥ 0"):
        load_robot(p)


def test_the_gyro_bias_walk_is_the_robot_files(tmp_path: Path) -> None:
    """noise.imu_yaw.bias_walk: how fast the survey lets the gyro's bias wander."""
    assert load_robot("default").imu_noise.bias_walk == 1e-4
    r = load_robot(write(tmp_path, "noise: {imu_yaw: {bias_walk: 2.0e-5}}\n"))
    assert r.imu_noise.bias_walk == 2e-5
    for bad in ("0", "-0.00001", "fast"):
        p = write(tmp_path, f"noise: {{imu_yaw: {{bias_walk: {bad}}}}}\n")
        says = r"noise.imu_yaw.bias_walk: expected a (positive|finite) number"
        with pytest.raises(ConfigError, match=says):
            load_robot(p)


def test_a_robot_name_is_one_key_chunk(tmp_path: Path) -> None:
    for name in ("a/b", "r 1", "''", "'*'"):
        with pytest.raises(ConfigError, match=r"line 1: name: expected 1–64 letters"):
            load_robot(write(tmp_path, f"name: {name}\n"))


def test_unknown_scenario_lists_shipped_ones() -> None:
    with pytest.raises(ConfigError, match="warehouse_loop"):
        load_scenario("no_such_scenario")


def test_scenario_render_section_overrides_and_rejects(tmp_path: Path) -> None:
    p = write(tmp_path, "base: warehouse_loop\nrender: {jpeg_quality: 0, supersample: 2}\n")
    render = load_scenario(p).render
    assert (render.jpeg_quality, render.supersample, render.drop_rate) == (0, 2, 0.01)
    for text, message in [
        ("render: {jpeg: 80}", "render.jpeg: unknown key"),
        ("render: {drop_rate: 1.5}", r"render.drop_rate: expected a number ≤ 1.0"),
        ("render: {supersample: 0}", r"render.supersample: expected an integer ≥ 1"),
        ("render: {motion_blur: 1}", "render.motion_blur: expected true or false"),
        ("render: {read_noise: -1}", r"render.read_noise: expected a number ≥ 0.0"),
    ]:
        with pytest.raises(ConfigError, match=message):
            load_scenario(write(tmp_path, f"base: warehouse_loop\n{text}\n"))


def test_the_default_robot_file_spells_out_the_defaults() -> None:
    # Defaults are written once, in config/robot.py; config/robots/default.yaml lists every key
    # with its value as documentation, and this keeps the two the same.
    from vitagloc.config.robot import parse_robot

    shipped, empty = load_robot("default"), parse_robot({}, "empty.yaml")
    for part in ("name", "kinematics", "odom_noise", "imu_noise", "fix_sigma"):
        assert getattr(shipped, part) == getattr(empty, part), part
    assert shipped.camera.intrinsics == empty.camera.intrinsics
    assert shipped.camera.rate == empty.camera.rate
    np.testing.assert_allclose(shipped.camera.T_base_camera, empty.camera.T_base_camera, atol=1e-12)
