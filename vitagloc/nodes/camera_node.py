"""The camera node: frames in (from the camera driver in-process, or JPEG over Zenoh), fixes
out on `vitagloc/<robot>/fix`, each with the raw observation it came from on
`vitagloc/<robot>/marker`, and its frame rate and counters on `…/status`.

Frames from Zenoh go through a one-slot mailbox: when detection is slower than the camera, the
oldest unprocessed frame is replaced (and counted as dropped) so fixes stay current instead of
falling ever further behind.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from vitagloc.frontends.camera_frontend import CameraFrontend
from vitagloc.jpeg_frames import JPEG_STREAM, decode_frame
from vitagloc.nodes.node import Node
from vitagloc.wire import encode_measurement

if TYPE_CHECKING:
    import zenoh


class CameraNode(Node):
    """Publishes the fixes of a CameraFrontend on Zenoh."""

    kind = "camera"

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        frontend: CameraFrontend,
        status_period: float = 1.0,
        log: Callable[[str], None] | None = None,
    ) -> None:
        super().__init__(session, robot, status_period, log)
        self.frontend = frontend
        self._fix_pub = self.publisher("fix")
        self._marker_pub = self.publisher("marker")
        self._slot: tuple[float, np.ndarray] | None = None
        self._cv = threading.Condition()
        self._frame_times: list[float] = []

    # ------------------------------------------------------------ frames
    def handle_frame(self, t: float, gray: np.ndarray) -> int:
        """Detect, publish the fixes of one frame and their observations; return how many."""
        fixes = self.frontend.observe(t, gray)
        for f, obs in fixes:
            self._fix_pub.put(encode_measurement(f))
            self._marker_pub.put(encode_measurement(obs))
        self._frame_times.append(time.monotonic())
        self.publish_status_if_due()
        return len(fixes)

    def fps(self) -> float:
        """Frames processed per second over the last few seconds (wall clock)."""
        now = time.monotonic()
        self._frame_times = [t for t in self._frame_times if now - t <= 5.0]
        if len(self._frame_times) < 2:
            return 0.0
        span = self._frame_times[-1] - self._frame_times[0]
        return (len(self._frame_times) - 1) / span if span > 0 else 0.0

    def status(self) -> dict[str, Any]:
        """{"node": "camera", "robot", "fps", "counts"}."""
        return {
            **super().status(),
            "fps": round(self.fps(), 2),
            "counts": dict(self.frontend.counts),
        }

    # ------------------------------------------------------------ sources
    def run_source(self, frames: Iterable[tuple[float, np.ndarray]]) -> None:
        """In-process: take frames from a driver iterator until it ends or the node stops."""
        for t, gray in frames:
            if self.stopped:
                break
            self.handle_frame(t, gray)
        self.publish_status()

    def _on_frame(self, sample: zenoh.Sample) -> None:
        """A camera/jpeg message (on a Zenoh thread): decode it into the one-slot mailbox."""
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        try:
            t, _, gray = decode_frame(sample.payload.to_bytes(), att)
        except ValueError as exc:
            self.frontend.counts["rejected_frames"] += 1
            self.warn(
                "rejected_frames",
                f"rejected a frame: {exc}",
                self.frontend.counts["rejected_frames"],
            )
            return
        with self._cv:
            if self._slot is not None:
                self.frontend.counts["dropped_frames"] += 1
            self._slot = (t, gray)
            self._cv.notify()

    def run_zenoh(self, idle_exit: float | None = None) -> None:
        """Subscribe to camera/jpeg and process frames until stopped."""
        self.subscriber(JPEG_STREAM, self._on_frame)
        last = time.monotonic()
        while not self.stopped:
            with self._cv:
                self._cv.wait_for(lambda: self._slot is not None or self.stopped, timeout=0.2)
                item, self._slot = self._slot, None
            if item is None:
                if idle_exit is not None and time.monotonic() - last > idle_exit:
                    break
                self.publish_status_if_due()
                continue
            last = time.monotonic()
            self.handle_frame(*item)
        self.publish_status()

    def stop(self) -> None:
        """Ask the loop to end (thread-safe)."""
        super().stop()
        with self._cv:
            self._cv.notify_all()
