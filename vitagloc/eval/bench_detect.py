"""`vitagloc bench detect`: the VITag detector against cv2.aruco on the same rendered frames.

Reading range: 15 cm markers (a VITag and an ArUco DICT_4X4_50 side by side in every frame) at
1.5 to 6 m and closer, read rate, corner and pose error by size class, and where the VITags that
were not read were lost. Safety: misreads and false positives on clutter frames, partly occluded
tags, steep views and mirror images. Speed: frames per second of both on the same frames, one
thread each, as a ratio (absolute times drift on shared machines).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from vitagloc.camera_model import CameraModel
from vitagloc.eval import range_frames as rf
from vitagloc.eval.detect_tally import (
    MISREAD,
    READ,
    SIZE_CLASSES,
    Tally,
    size_class,
    vitag_outcome,
)
from vitagloc.frontends import apriltag
from vitagloc.frontends.aruco import OPENCV, detect_with_opencv, make_detector
from vitagloc.frontends.detection import Detection
from vitagloc.frontends.marker_pose import estimate_marker_pose
from vitagloc.frontends.vitag import spec
from vitagloc.frontends.vitag.detector import VitagDetector

DISTANCES = (0.6, 0.8, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0)
VITAG, ARUCO, ARUCO_SUBPIX = "vitag", "aruco:DICT_4X4_50", "aruco subpix"
READERS = {VITAG: "vitag", ARUCO: "aruco 4x4", ARUCO_SUBPIX: "aruco subpix"}
APRILTAG = "apriltag:36h11"
CAMERA = CameraModel.pinhole(rf.WIDTH, rf.HEIGHT, rf.FOCAL)
_MIRROR = (2, 5, 0, 3, 6, 1, 4, 7)  # t1<->t3, t2<->t6, t5<->t7 (docs/vitag-spec.md)


def mirror_id(tag_id: int) -> int | None:
    """The id a mirror image of tag `tag_id` reads as (the spec's transposed grid)."""
    trits = spec.id_to_trits(tag_id)
    return spec.trits_to_id([trits[i] for i in _MIRROR])


def _aruco_detector() -> cv2.aruco.ArucoDetector:
    return cv2.aruco.ArucoDetector(
        rf.dictionary(cv2.aruco.DICT_4X4_50), cv2.aruco.DetectorParameters()
    )


def _aruco_found(aruco: cv2.aruco.ArucoDetector, image: np.ndarray) -> list[tuple[int, np.ndarray]]:
    corners, ids, _ = aruco.detectMarkers(image)
    if ids is None or len(ids) == 0:  # OpenCV returns None when it finds nothing
        return []
    return [
        (int(i), np.asarray(c, float).reshape(4, 2))
        for c, i in zip(corners, ids.ravel(), strict=True)
    ]


def _match(found: list[tuple[int, np.ndarray]], marker: rf.Marker) -> tuple[str, np.ndarray | None]:
    """READ with the corners of the detection on `marker`, MISREAD if one there has another id."""
    tol = max(2.0, 0.1 * marker.side_px)
    outcome, corners = "missed", None
    for tag_id, c in found:
        if np.abs(c - marker.corners).max() <= tol:
            if tag_id == marker.id:
                return READ, c
            outcome = MISREAD
    return outcome, corners


def _errors(
    tally: Tally, cls: str, corners: np.ndarray, marker: rf.Marker, t_true: np.ndarray
) -> None:
    tally.corner_sq[cls].extend(((corners - marker.corners) ** 2).sum(axis=1).tolist())
    pose = estimate_marker_pose(corners, rf.SIZE, CAMERA)
    err = float(np.linalg.norm(pose.best.tvec - t_true) / np.linalg.norm(t_true))
    tally.pose_pct[cls].append(100.0 * err)


def sweep(
    frames_per_distance: int, seed: int, vitag: VitagDetector
) -> tuple[list[np.ndarray], dict[str, Tally], dict[str, dict[float, float]]]:
    """The range sweep: frames, per-reader tallies by size class and read rates by distance.

    Readers: the VITag detector on the VITags; cv2.aruco with its defaults, and with the
    sub-pixel corner refinement vitagloc uses (frontends/aruco.py), on the ArUco markers.
    """
    rng = np.random.default_rng(seed)
    arucos = {ARUCO: _aruco_detector(), ARUCO_SUBPIX: make_detector(ARUCO)}
    tallies = {name: Tally() for name in READERS}
    by_distance: dict[str, dict[float, float]] = {name: {} for name in READERS}
    frames = []
    for distance in DISTANCES:
        hits: Counter[str] = Counter()
        for _ in range(frames_per_distance):
            frame = rf.pair_frame(rng, distance)
            frames.append(frame.image)
            candidates = vitag.inspect(frame.image)
            found = {
                VITAG: [(c.detection.id, c.detection.corners) for c in candidates if c.detection]
            }
            found |= {name: _aruco_found(det, frame.image) for name, det in arucos.items()}
            for name in READERS:
                family = VITAG if name == VITAG else ARUCO
                own = [m for m in frame.markers if m.family == family]
                for marker in own:
                    outcome, corners = _match(found[name], marker)
                    if name == VITAG and outcome == "missed":
                        outcome = vitag_outcome(candidates, marker.corners, marker.id)
                        outcome = MISREAD if outcome == READ else outcome  # read, corners far off
                    cls = tallies[name].add(
                        marker.side_px, "not read" if outcome == "missed" else outcome
                    )
                    if outcome == READ and corners is not None:
                        hits[name] += 1
                        _errors(tallies[name], cls, corners, marker, marker.centre)
                for tag_id, c in found[name]:
                    if not any(_match([(tag_id, c)], m)[0] == READ for m in own):
                        tallies[name].misreads += 1
        for name in READERS:
            by_distance[name][distance] = hits[name] / frames_per_distance
    return frames, tallies, by_distance


def safety(
    clutter: int, hard: int, mirrors: int, seed: int, vitag: VitagDetector
) -> dict[str, Any]:
    """Misreads and false positives: clutter frames, occluded or steep tags, mirror images."""
    rng = np.random.default_rng(seed + 1)
    aruco = _aruco_detector()
    false_v = false_a = 0
    for _ in range(clutter):
        frame = rf.clutter_frame(rng)
        false_v += len(vitag.detect(frame.image))
        for seen in _aruco_found(aruco, frame.image):
            false_a += not any(_match([seen], m)[0] == READ for m in frame.markers)
    hard_counts: Counter[str] = Counter()
    for k in range(hard):
        frame = rf.hard_frame(rng, occluded=k % 2 == 0)
        (marker,) = frame.markers
        kind = "occluded" if k % 2 == 0 else "steep"
        found = [(d.id, d.corners) for d in vitag.detect(frame.image)]
        outcome, _ = _match(found, marker)
        hard_counts[f"{kind} {outcome}"] += 1
        stray = sum(1 for tag_id, c in found if _match([(tag_id, c)], marker)[0] != READ)
        hard_counts[f"{kind} misread"] += stray - (outcome == MISREAD)
    mirror_counts: Counter[str] = Counter()
    for _ in range(mirrors):
        frame = rf.mirror_frame(rng)
        (marker,) = frame.markers
        ids = [d.id for d in vitag.detect(frame.image)]
        expected = mirror_id(marker.id)
        for tag_id in ids:
            mirror_counts[
                "read as its mirror id" if tag_id == expected else "read as another id"
            ] += 1
        if not ids:
            mirror_counts["not read"] += 1
    return {
        "clutter_frames": clutter,
        "vitag_false_positives": false_v,
        "aruco_false_positives": false_a,
        "hard": dict(hard_counts),
        "mirrors": dict(mirror_counts),
    }


def apriltag_readers(frames_per_distance: int, seed: int) -> dict[str, Tally]:
    """tag36h11 frames (15 cm border side, the sweep's distances and effects) read by the
    AprilTag library and by cv2.aruco with vitagloc's settings, by size class; misreads count
    every detection that matches no drawn tag."""
    rng = np.random.default_rng(seed + 2)
    readers: dict[str, Callable[[np.ndarray], list[Detection]]] = {
        OPENCV: lambda image: detect_with_opencv(image, APRILTAG)
    }
    if apriltag.available("36h11"):
        readers[apriltag.LIBRARY] = lambda image: apriltag.detect_apriltags(image, APRILTAG)
    tallies = {name: Tally() for name in readers}
    for distance in DISTANCES:
        for _ in range(frames_per_distance):
            frame = rf.apriltag_frame(rng, distance)
            (marker,) = frame.markers
            for name, read in readers.items():
                found = [(d.id, d.corners) for d in read(frame.image)]
                outcome, corners = _match(found, marker)
                cls = tallies[name].add(
                    marker.side_px, "not read" if outcome == "missed" else outcome
                )
                if outcome == READ and corners is not None:
                    _errors(tallies[name], cls, corners, marker, marker.centre)
                tallies[name].misreads += sum(_match([f], marker)[0] != READ for f in found)
    return tallies


def apriltag_report(tallies: dict[str, Tally]) -> list[str]:
    """The AprilTag readers' table by size class."""
    lines = ["apriltag:36h11 on the same kind of frames, by size class (px)"]
    lines.append("  " + " " * 42 + "".join(f"{c:>8}" for c in SIZE_CLASSES))
    for name, tally in tallies.items():
        for row, cell in _ROWS:
            lines.append(
                f"  {name:<16}{row:<26}" + "".join(f"{cell(tally, c):>8}" for c in SIZE_CLASSES)
            )
        lines.append(f"  {name:<16}{'misreads / extra':<26}{tally.misreads:>8}")
    return lines


def _time(detect: Callable[[np.ndarray], object], frames: list[np.ndarray], budget: float) -> float:
    """Frames per second of `detect` over the frames, in this process's CPU time (what other
    processes on a shared machine take is not counted), repeated to fill the budget."""
    for f in frames[:3]:
        detect(f)
    count, start = 0, time.process_time()
    while True:
        for f in frames:
            detect(f)
            count += 1
            elapsed = time.process_time() - start
            if elapsed >= budget:
                return count / elapsed


def speed(
    frames: list[np.ndarray], seconds: float, vitag: VitagDetector, rounds: int = 4
) -> dict[str, Any]:
    """Frames per second of both detectors on the same frames, one thread, alternated in
    `rounds` rounds; the ratio over all rounds and its spread from round to round."""
    aruco = _aruco_detector()
    budget = seconds / rounds
    pairs = [
        (_time(vitag.detect, frames, budget), _time(aruco.detectMarkers, frames, budget))
        for _ in range(rounds)
    ]
    vitag_fps = sum(v for v, _ in pairs) / rounds
    aruco_fps = sum(a for _, a in pairs) / rounds
    ratios = [v / a for v, a in pairs]
    return {
        "vitag_fps": round(vitag_fps, 1),
        "aruco_fps": round(aruco_fps, 1),
        "ratio": round(vitag_fps / aruco_fps, 3),
        "ratio_min": round(min(ratios), 3),
        "ratio_max": round(max(ratios), 3),
    }


def _pct(v: float | None) -> str:
    return "   —" if v is None else f"{100 * v:4.0f}%"


def _num(v: float | None, fmt: str) -> str:
    return "—" if v is None else format(v, fmt)


_ROWS: list[tuple[str, Callable[[Tally, str], str]]] = [
    ("drawn", lambda t, c: str(t.drawn[c])),
    ("read", lambda t, c: _pct(t.rate(c))),
    ("corner RMS px", lambda t, c: _num(t.corner_rms(c), ".3f")),
    ("pose err % range", lambda t, c: _num(t.pose_median(c), ".3f")),
]


def report(tallies: dict[str, Tally], by_distance: dict[str, dict[float, float]]) -> list[str]:
    """The printed tables: read rate by distance, then by size class with errors and losses."""
    lines = ["read rate by distance (15 cm markers, f = 600 px)"]
    lines.append("  distance m     " + "".join(f"{d:>6g}" for d in DISTANCES))
    lines.append("  side px        " + "".join(f"{600 * rf.SIZE / d:>6.0f}" for d in DISTANCES))
    for name, label in READERS.items():
        lines.append(
            f"  {label:<14} " + "".join(_pct(by_distance[name][d]).rjust(6) for d in DISTANCES)
        )
    lines.append("by size class (border side in the image, px)")
    lines.append("  " + " " * 42 + "".join(f"{c:>8}" for c in SIZE_CLASSES))
    for name, label in READERS.items():
        for row, cell in _ROWS:
            lines.append(
                f"  {label:<13}{row:<17}"
                + "".join(f"{cell(tallies[name], c):>8}" for c in SIZE_CLASSES)
            )
    v = tallies[VITAG]
    lines.append("  vitag outcomes (tags drawn)")
    for outcome in sorted(v.outcomes, key=lambda o: (o != READ, o)):
        lines.append(
            f"    {outcome:<40}" + "".join(f"{v.outcomes[outcome][c]:>8}" for c in SIZE_CLASSES)
        )
    lines.append(
        "  misreads: " + ", ".join(f"{label} {tallies[n].misreads}" for n, label in READERS.items())
    )
    return lines


def bench_detect(
    frames_per_distance: int = 30,
    seconds: float = 2.0,
    seed: int = 0,
    clutter: int = 1000,
    hard: int = 200,
    mirrors: int = 100,
) -> dict[str, Any]:
    """Reading range, safety and speed of the VITag detector against cv2.aruco DICT_4X4_50."""
    vitag = VitagDetector()
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        frames, tallies, by_distance = sweep(frames_per_distance, seed, vitag)
        safe = safety(clutter, hard, mirrors, seed, vitag)
        fps = speed(frames, seconds, vitag)
        april = apriltag_readers(max(1, frames_per_distance // 2), seed)
    finally:
        cv2.setNumThreads(threads)
    print(f"{len(frames)} frames 640x480, a VITag and an ArUco 4x4 in each (same distance)")
    for line in report(tallies, by_distance):
        print(line)
    print(
        f"safety: {safe['clutter_frames']} clutter frames: {safe['vitag_false_positives']} vitag, "
        f"{safe['aruco_false_positives']} aruco false positives"
    )
    print("  hard tags: " + ", ".join(f"{k} {n}" for k, n in sorted(safe["hard"].items())))
    print("  mirror images: " + ", ".join(f"{k} {n}" for k, n in sorted(safe["mirrors"].items())))
    for line in apriltag_report(april):
        print(line)
    print(
        f"speed, one thread, {seconds:g} s of CPU time per detector in 4 alternated rounds, "
        f"on the {len(frames)} sweep frames"
    )
    print(f"  vitag            {fps['vitag_fps']:8.1f} frames/s")
    print(f"  aruco 4x4_50     {fps['aruco_fps']:8.1f} frames/s")
    print(
        f"  ratio vitag/aruco {fps['ratio']:.2f} "
        f"(rounds {fps['ratio_min']:.2f} to {fps['ratio_max']:.2f})"
    )
    return {
        "target": "detect",
        "frames": len(frames),
        "image": [rf.WIDTH, rf.HEIGHT],
        "threads": 1,
        **fps,
        "distances_m": list(DISTANCES),
        "read_rate_by_distance": {
            READERS[n].replace(" ", "_"): [r[d] for d in DISTANCES] for n, r in by_distance.items()
        },
        "size_classes": list(SIZE_CLASSES),
        "vitag": tallies[VITAG].to_json(),
        "aruco": tallies[ARUCO].to_json(),
        "aruco_subpix": tallies[ARUCO_SUBPIX].to_json(),
        "safety": safe,
        "apriltag": {name: tally.to_json() for name, tally in april.items()},
    }


__all__ = ["bench_detect", "mirror_id", "size_class"]
