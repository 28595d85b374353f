"""The camera node's map: the robot file's `map` (a path relative to that file), or --map; with
neither it refuses to start, since a wrong map gives confident wrong poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vitagloc.cli import main
from vitagloc.config.robot import load_robot

SITE = "markers:\n  3: {x: 1.0, y: 0.0, yaw: 3.14}\n  4: {x: 2.0, y: 0.0, yaw: 3.14}\n"


def site(tmp_path: Path) -> Path:
    """maps/site.yaml with two markers, and robots/r9.yaml that names it."""
    (tmp_path / "maps").mkdir()
    (tmp_path / "robots").mkdir()
    (tmp_path / "maps" / "site.yaml").write_text(SITE)
    robot = tmp_path / "robots" / "r9.yaml"
    robot.write_text("name: r9\nmap: ../maps/site.yaml\n")
    Image.fromarray(np.full((480, 640), 128, np.uint8)).save(tmp_path / "frame.png")
    return robot


def test_the_robot_file_names_its_map_relative_to_itself(tmp_path: Path) -> None:
    robot = load_robot(site(tmp_path))
    assert robot.map == str(tmp_path / "robots" / ".." / "maps" / "site.yaml")


def test_the_camera_node_takes_the_robot_files_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = site(tmp_path)
    frames = str(tmp_path / "frame*.png")
    argv = ["camera", "--robot-config", str(robot), "--images", frames]
    assert main([*argv, "--listen", "tcp/127.0.0.1:0"]) == 0
    assert "ready: robot 'r9', 2 markers of vitag" in capsys.readouterr().out
    robot.write_text("name: r9\n")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "no marker map: give --map NAME|FILE, or set `map:` in the robot file" in err
