"""The camera driver: frames from a device, a video file or still images, each with its time
(`vitagloc/jpeg_frames.py` codes them for `vitagloc/<robot>/camera/jpeg`).

A camera is opened with fixed exposure and gain (auto exposure lengthens the exposure in a dim
aisle and smears marker edges): through Picamera2 for a Pi camera module (`device:
picamera2`, an optional import), otherwise OpenCV's V4L2 capture. Needs only OpenCV and numpy
(no GTSAM): it runs on the robot's Pi.
"""

from __future__ import annotations

import glob
import time
from collections.abc import Iterator
from typing import Any

import cv2
import numpy as np

from vitagloc.config.driver_settings import CameraSettings
from vitagloc.drivers.clock import Clock
from vitagloc.errors import UserError

PICAMERA2 = "picamera2"  # `drivers.camera.device` naming a Pi camera module
V4L2_MANUAL_EXPOSURE = 1  # V4L2 exposure_auto menu: 1 = manual, 3 = aperture priority (auto)


def device_frames(device: str, clock: Any = time.monotonic) -> Iterator[tuple[float, np.ndarray]]:
    """(time, grey frame) from a camera index ("0") or a video file, timed by `clock` on grab.
    A device that does not open is one UserError (OpenCV's own warnings about it are muted)."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        cap = cv2.VideoCapture(int(device) if device.isdigit() else device)
    finally:
        cv2.utils.logging.setLogLevel(level)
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


class Capture:
    """An open camera: grey frames stamped at grab on the robot clock."""

    def __init__(self, settings: CameraSettings, width: int, height: int, clock: Clock) -> None:
        self.settings, self.clock = settings, clock
        self.width, self.height = width, height
        self._cap: Any = None
        self._picam: Any = None

    def open(self) -> None:
        """Open the device with its size and fixed exposure; OSError if it is not there."""
        self.close()
        s = self.settings
        if s.device == PICAMERA2:
            self._picam = _open_picamera2(s, self.width, self.height)
            return
        source: int | str = int(s.device) if s.device.isdigit() else s.device
        cap = cv2.VideoCapture(source, cv2.CAP_V4L2) if isinstance(source, int) else None
        if cap is None or not cap.isOpened():
            cap = cv2.VideoCapture(source)
        if not cap.isOpened():
            raise OSError(f"cannot open camera or video {s.device!r}")
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        cap.set(cv2.CAP_PROP_FPS, s.rate)
        cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, V4L2_MANUAL_EXPOSURE)
        cap.set(cv2.CAP_PROP_EXPOSURE, s.exposure_us / 100.0)  # V4L2: units of 100 µs
        cap.set(cv2.CAP_PROP_GAIN, s.gain)
        self._cap = cap

    def grab(self) -> tuple[float, np.ndarray]:
        """The next frame (grey) and the robot time it was grabbed; OSError when it fails."""
        if self._picam is not None:
            frame = self._picam.capture_array("main")[: self.height, : self.width]  # YUV420: Y
            t = self.clock.now()
        else:
            if self._cap is None or not self._cap.grab():
                raise OSError(f"camera {self.settings.device!r}: no frame")
            t = self.clock.now()
            ok, frame = self._cap.retrieve()
            if not ok:
                raise OSError(f"camera {self.settings.device!r}: frame lost")
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
        return t, gray

    def close(self) -> None:
        """Release the device."""
        if self._cap is not None:
            self._cap.release()
            self._cap = None
        if self._picam is not None:
            self._picam.close()
            self._picam = None


def _open_picamera2(settings: CameraSettings, width: int, height: int) -> Any:
    """A started Picamera2 with fixed exposure and gain (optional import: a Pi camera module)."""
    try:
        from picamera2 import Picamera2  # type: ignore[import-not-found]  # only on a Pi
    except ImportError:
        raise UserError("device picamera2: apt install python3-picamera2") from None
    cam = Picamera2()
    config = cam.create_video_configuration({"size": (width, height), "format": "YUV420"})
    cam.configure(config)
    cam.set_controls(
        {
            "AeEnable": False,
            "ExposureTime": int(settings.exposure_us),
            "AnalogueGain": float(settings.gain),
            "FrameRate": float(settings.rate),
        }
    )
    cam.start()
    return cam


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
