"""`vitagloc detect`: find markers in images; with a camera file, also their pose."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from vitagloc.camera_model import CameraModel
from vitagloc.choices import VITAG
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    FAMILY,
    AnyPath,
    InputFile,
    Length,
    Number,
    add_json_argument,
)
from vitagloc.config.camera_file import load_camera
from vitagloc.errors import UserError
from vitagloc.frontends.aruco import detect_markers, reader
from vitagloc.frontends.detection import Detection
from vitagloc.frontends.image_io import read_gray
from vitagloc.frontends.marker_pose import DEFAULT_PIXEL_SIGMA, estimate_marker_pose
from vitagloc.json_out import STDOUT, write_json

MARKER_SIZE = Length(0.001, 10.0)
"""A marker's printed side, from a 1 mm tag on a bench to a 10 m one on a hangar wall."""

VITAG_READER = "vitagloc"  # `detect --json` "reader": VITags are read by vitagloc's own detector


def register(sub: Subparsers) -> None:
    """Add the `detect` command."""
    p = sub.add_parser(
        "detect",
        help="find fiducial markers in images (and their pose, given a camera file)",
        description=(
            "Detect markers of one family in each image and print id, family and the four corners "
            "(spec order: top-left next to the ring / ArUco origin, then clockwise). With --camera "
            "and --size, also the camera→marker pose of both IPPE solutions (best first). "
            "AprilTags are read by the AprilTag library (pupil-apriltags) where it is installed, "
            "else by cv2.aruco; --json names the reader of each image."
        ),
    )
    p.add_argument("images", nargs="+", type=AnyPath("an image path"), metavar="IMAGE")
    p.add_argument(
        "--family",
        type=FAMILY,
        default=VITAG,
        metavar="FAMILY",
        help="vitag, aruco:DICT_6X6_250 (any OpenCV ArUco dictionary) or apriltag:36h11 "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--camera",
        type=InputFile("camera file"),
        metavar="CAM.yaml",
        help="camera file (ROS camera_info YAML)",
    )
    p.add_argument(
        "--size",
        type=MARKER_SIZE,
        metavar="S",
        help="marker side (outer black border): 0.15 (metres), 15cm or 150mm (with --camera)",
    )
    p.add_argument(
        "--pixel-sigma",
        type=Number(0.0, 100.0, "px", lo_open=True),
        default=DEFAULT_PIXEL_SIGMA,
        metavar="PX",
        help="corner noise for the pose covariance (default: %(default)s)",
    )
    add_json_argument(p, "the detections (instead of the table)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Detect in every image; unreadable ones are reported and make the exit code 1."""
    family = args.family
    if (args.camera is None) != (args.size is None):
        raise UserError("--camera and --size go together: the pose needs both")
    camera = load_camera(args.camera) if args.camera else None
    used = VITAG_READER if family == VITAG else reader(family)
    results, failed = [], 0
    for path in args.images:
        image = read_gray(path)
        if image is None:
            print(f"vitagloc detect: error: cannot read image '{path}'", file=sys.stderr)
            results.append({"image": path, "error": "cannot read image"})
            failed += 1
            continue
        found = detect(image, family, camera)
        records = [_record(d, camera, args) for d in found]
        results.append({"image": path, "reader": used, "detections": records})
    if args.json:
        write_json(args.json, results)
    if args.json != STDOUT:
        print(_table(results))
    return 1 if failed else 0


def detect(gray: np.ndarray, family: str, camera: CameraModel | None = None) -> list[Detection]:
    """Markers of `family` (canonical string or "vitag") in a grey image."""
    if family != VITAG:
        return detect_markers(gray, family)
    from vitagloc.frontends.vitag.detector import detect_vitags

    return detect_vitags(gray, camera)


def _record(det: Detection, camera: CameraModel | None, args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = det.to_json()
    if camera is not None:
        pose = estimate_marker_pose(det.corners, args.size, camera, args.pixel_sigma)
        out["pose"] = {**pose.to_json(), "range_m": pose.range_m}
    return out


def _table(results: list[dict[str, Any]]) -> str:
    lines = []
    for entry in results:
        if "error" in entry:
            lines.append(f"{entry['image']}: {entry['error']}")
            continue
        lines.append(f"{entry['image']}: {len(entry['detections'])} marker(s) ({entry['reader']})")
        for d in entry["detections"]:
            corners = " ".join(f"({x:.1f},{y:.1f})" for x, y in d["corners"])
            line = f"  {d['family']:<20} id {d['id']:>4}  {corners}"
            if "pose" in d:
                p = d["pose"]
                t = " ".join(f"{v:+.3f}" for v in p["tvec"])
                line += f"  t [{t}] m  range {p['range_m']:.3f} m  reproj {p['reproj_px']:.2f} px"
                if p["alt"] is not None:
                    line += f" (alt {p['alt']['reproj_px']:.2f} px)"
            lines.append(line)
    return "\n".join(lines)
