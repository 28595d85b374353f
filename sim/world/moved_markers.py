"""The simulated world's markers: the map the robot was given, with the scenario's moves applied.

A marker moved after the map was made is where the camera really sees it; the estimator still
gets the old map. This keeps the two apart in one place.
"""

from __future__ import annotations

from dataclasses import replace

from vitagloc.config.marker_map import MarkerMap
from vitagloc.config.yamlio import ConfigError
from vitagloc.planar_pose import PlanarPose


def world_markers(
    markers: MarkerMap,
    moved: dict[tuple[str, int], PlanarPose],
    source: str = "",
    moved_at: dict[tuple[str, int], float] | None = None,
    t: float = 0.0,
) -> MarkerMap:
    """`markers` with each marker that has moved by time `t` (`moved_at`, absent: before the
    run) at its new (x, y, yaw); other markers as mapped."""
    if not moved:
        return markers
    out = dict(markers.markers)
    for key, (x, y, yaw) in moved.items():
        if moved_at is not None and moved_at.get(key, 0.0) > t:
            if key not in out:
                raise ConfigError(
                    f"{source}: moved_markers.{key[1]}: no marker {key[1]} in the map"
                )
            continue
        if key not in out:
            raise ConfigError(
                f"{source}: moved_markers.{key[1]}: no marker {key[1]} ({key[0]}) in "
                f"{markers.source or 'the map'}"
            )
        out[key] = replace(out[key], x=x, y=y, yaw=yaw)
    return MarkerMap(out, markers.shelves, markers.source)


def move_times(moved_at: dict[tuple[str, int], float]) -> list[float]:
    """The times (s, after the start) at which the world's markers change, in order."""
    return sorted({t for t in moved_at.values() if t > 0.0})
