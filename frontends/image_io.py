"""Reading images from disk for the command-line tools."""

from __future__ import annotations

import cv2
import numpy as np


def read_gray(path: str) -> np.ndarray | None:
    """The image as grey uint8, or None if unreadable (without OpenCV's warning on stderr)."""
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError:
        return None
    return cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
