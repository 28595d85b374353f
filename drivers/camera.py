"""The camera driver: frames from a device, a video file or still images, each with its time,
and publishing them as JPEG on `vitagloc/<robot>/camera/jpeg` for a front end elsewhere.

Needs only OpenCV and numpy (no GTSAM): it runs on the robot's Pi.
"""

from __future__ import annotations

import glob
import json
import time
from collections.abc import Iterator
from typing import Any

import cv2
import numpy as np

from vitagloc.errors import UserError

JPEG_STREAM = "camera/jpeg"


def device_frames(device: str, clock: Any = time.monotonic) -> Iterator[tuple[float, np.ndarray]]:
    """(time, grey frame) from a camera index ("0") or a video file, timed by `clock` on grab."""
    cap = cv2.VideoCapture(int(device) if device.isdigit() else device)
    if not cap.isOpened():
        raise UserError(f"cannot open camera or video {device!r}")
    try:
        while True:
            ok = cap.grab()
            t = clock()
            if not ok:
                return
            ok, frame = cap.retrieve()
            if not ok:
                return
            yield t, cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    finally:
        cap.release()


def image_frames(pattern: str, fps: float) -> Iterator[tuple[float, np.ndarray]]:
    """(time, grey frame) from image files in name order, at `fps` frames per second of time."""
    paths = sorted(glob.glob(pattern))
    if not paths:
        raise UserError(f"no image matches {pattern!r}")
    for i, path in enumerate(paths):
        gray = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise UserError(f"{path}: not an image OpenCV can read")
        yield i / fps, gray


def encode_frame(t: float, gray: np.ndarray, seq: int, quality: int = 90) -> tuple[bytes, bytes]:
    """(payload, attachment) of a camera/jpeg message: the JPEG, and {"v": 1, "t", "seq"}."""
    ok, buf = cv2.imencode(".jpg", gray, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("JPEG encoding failed")
    meta = json.dumps({"v": 1, "t": t, "seq": seq}, separators=(",", ":")).encode()
    return buf.tobytes(), meta


def decode_frame(payload: bytes, attachment: bytes | None) -> tuple[float, int, np.ndarray]:
    """(t, seq, grey image) of a camera/jpeg message; ValueError when it is not one."""
    if attachment is None:
        raise ValueError("camera frame without its {v, t, seq} attachment")
    try:
        meta = json.loads(attachment.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ValueError("camera frame attachment is not JSON") from None
    if not isinstance(meta, dict) or meta.get("v") != 1:
        raise ValueError("camera frame attachment is not version 1")
    t = meta.get("t")
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not np.isfinite(t):
        raise ValueError("camera frame time 't' is missing or not finite")
    gray = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_GRAYSCALE)
    if gray is None:
        raise ValueError("camera frame payload is not a JPEG")
    return float(t), int(meta.get("seq", -1)), gray
