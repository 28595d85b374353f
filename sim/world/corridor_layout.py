"""The corridor test worlds: a straight corridor with markers on both walls, driven out and back.

`corridor`: 22 m × 2 m, walls as thin boxes (they hide the far markers and carry the
magnetometer's disturbance like racks do), markers every 2 m on each wall, staggered, and one on
each end wall. `long_corridor_*`: the 167 m corridor of the reference robot's log, markers on
both walls every 2.5, 5, 10 or 20 m, none on the end walls.
"""

from __future__ import annotations

import math
from typing import Any

from vitagloc.planar_pose import PlanarPose

LENGTH = 22.0
HALF_WIDTH = 1.0
WALL = 0.1
SPACING = 2.0
MARKER_Z = 0.40
MARKER_SIZE = 0.15
LONG_LENGTH = 167.0
LONG_SPACINGS = {"2_5m": 2.5, "5m": 5.0, "10m": 10.0, "20m": 20.0}


def corridor_markers(
    length: float = LENGTH, spacing: float = SPACING, ends: bool = True
) -> list[PlanarPose]:
    """Every marker (yaw: its face normal): north wall facing -y, south wall facing +y, each
    every `spacing` m and staggered by half of it, and (with `ends`) the end walls."""
    n = round(length / spacing)
    north = [PlanarPose(spacing * (i + 0.5), HALF_WIDTH, -math.pi / 2) for i in range(n)]
    south = [PlanarPose(spacing * (i + 1.0), -HALF_WIDTH, math.pi / 2) for i in range(n - 1)]
    end_walls = [PlanarPose(0.0, 0.0, 0.0), PlanarPose(length, 0.0, math.pi)] if ends else []
    return north + south + end_walls


def corridor_map(
    length: float = LENGTH, spacing: float = SPACING, name: str = "corridor", ends: bool = True
) -> dict[str, Any]:
    """A corridor's marker map as a YAML-ready dict."""
    markers = {
        100 + i: {"x": round(x, 4), "y": round(y, 4), "yaw": round(yaw, 6)}
        for i, (x, y, yaw) in enumerate(corridor_markers(length, spacing, ends))
    }
    walls = [
        {"x": [0.0, length], "y": [HALF_WIDTH, HALF_WIDTH + WALL]},
        {"x": [0.0, length], "y": [-HALF_WIDTH - WALL, -HALF_WIDTH]},
    ]
    on_ends = " and one on each end wall" if ends else ""
    return {
        "name": name,
        "description": (
            f"Simulated corridor {length:g} m long and {2 * HALF_WIDTH:g} m wide, markers every "
            f"{spacing:g} m on each wall (staggered){on_ends}."
        ),
        "units": "m",
        "defaults": {"size": MARKER_SIZE, "z": MARKER_Z, "family": "vitag"},
        "markers": markers,
        "shelves": walls,
    }


def long_corridor_map(tag: str) -> dict[str, Any]:
    """The 167 m corridor with markers every LONG_SPACINGS[tag] m on each wall."""
    return corridor_map(LONG_LENGTH, LONG_SPACINGS[tag], f"long_corridor_{tag}", ends=False)
