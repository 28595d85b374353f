"""`vitagloc bench view`: the frame rate the live view's page holds with a fleet, in headless
Debian chromium (Playwright), against the same page with no robot in the same run.

A synthetic fleet publishes what the service would, on its own Zenoh session: every robot's
pose at 100 Hz (driving loops round the warehouse's aisles, the covariance growing between
fixes), a fix 5 times a second (one in ten off by 2 m, for the gated mark) and its status once
a second. The view runs on another session and serves the page; the page draws on every
animation frame. Reported per repeat: frames drawn per second (idle and with the fleet, and
their ratio), updates applied per second, frames lost, poses published and received.
"""

from __future__ import annotations

import math
import shutil
import socket
import threading
import time
from pathlib import Path
from typing import Any

from vitagloc.bus import ZenohSettings, open_session
from vitagloc.errors import UserError
from vitagloc.messages import Fix, PoseEstimate
from vitagloc.nodes.fleet_feed import map_file_document
from vitagloc.nodes.fleet_outputs import FleetOutputs, OutputSettings
from vitagloc.wire import encode_measurement, encode_pose, encode_status, key

POSE_RATE = 100.0  # Hz per robot, the service's pose stream with the default encoders
FIX_EVERY = 20  # poses: 5 fixes a second
AISLES = (-2.0, 0.0, 2.0, 4.5, 7.0)  # y of the lanes robots drive along (warehouse map)


def _loop(i: int, s: float) -> tuple[float, float, float]:
    """Robot i's pose after driving s metres round a 38 m × 2.5 m loop of its own lanes."""
    y0 = AISLES[i % (len(AISLES) - 1)]
    y1 = y0 + 2.5
    length, width = 38.0, y1 - y0
    s = (s + 7.0 * i) % (2 * (length + width))
    if s < length:
        return 1.0 + s, y0, 0.0
    s -= length
    if s < width:
        return 1.0 + length, y0 + s, math.pi / 2
    s -= width
    if s < length:
        return 1.0 + length - s, y1, math.pi
    return 1.0, y1 - (s - length), -math.pi / 2


class SyntheticFleet:
    """Publishes `robots` robots' poses, fixes and statuses until stopped."""

    def __init__(self, endpoint: str, robots: int) -> None:
        self.session = open_session(ZenohSettings(listen=(endpoint,)))
        self.robots = [f"r{i + 1}" for i in range(robots)]
        self.published = 0
        self._run = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._publish, name="fleet", daemon=True)
        self._thread.start()

    def drive(self, on: bool) -> None:
        """Start or pause publishing."""
        if on:
            self._run.set()
        else:
            self._run.clear()

    def _publish(self) -> None:
        put = self.session.put
        step, t, last_status = 0, 0.0, 0.0
        start = time.monotonic()
        while not self._stop.is_set():
            if not self._run.wait(0.1):
                start = time.monotonic() - t
                continue
            t = step / POSE_RATE
            since_fix = (step % FIX_EVERY) / FIX_EVERY
            for i, name in enumerate(self.robots):
                x, y, yaw = _loop(i, t)
                var = (0.03 + 0.1 * since_fix) ** 2
                cov = (var, 0.3 * var, 0.0, 0.3 * var, 0.6 * var, 0.0, 0.0, 0.0, 1e-4)
                put(key(name, "pose"), encode_pose(PoseEstimate(t, x, y, yaw, cov)))
                self.published += 1
                if step % FIX_EVERY == i % FIX_EVERY:
                    off = 2.0 if (step // FIX_EVERY) % 10 == 0 else 0.02
                    fix = Fix(t, x + off, y, yaw, (4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 1e-3), 10)
                    put(key(name, "fix"), encode_measurement(fix))
            if t - last_status >= 1.0:
                last_status = t
                for name in self.robots:
                    put(key(name, "status"), encode_status(self._status(name, t)))
            step += 1
            delay = start + step / POSE_RATE - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def _status(self, name: str, t: float) -> dict[str, Any]:
        sensors = {
            s: {"rate": 100.0, "age": 0.01, "silent": False, "t": t} for s in ("odom", "imu")
        }
        sensors["fix"] = {"rate": 5.0, "age": 0.1, "silent": False, "t": t}
        if name == self.robots[-1]:
            sensors["imu"] = {"rate": 0.0, "age": 4.2, "silent": True, "t": t - 4.2}
        return {
            "node": "serve",
            "robot": name,
            "state": "active",
            "method": "fixed-lag",
            "t": t,
            "sensors": sensors,
            "silent": ["imu"] if name == self.robots[-1] else [],
            "counts": {"fixes_used": int(t * 4.5), "fixes_rejected_gate": int(t * 0.5)},
        }

    def close(self) -> None:
        self._stop.set()
        self._run.set()
        self._thread.join(timeout=10)
        self.session.close()


def _page_counts(page: Any) -> dict[str, float]:
    return page.evaluate(  # type: ignore[no-any-return]  # JSON from the page
        "({t: performance.now(), drawn: window.vitaglocView.drawn,"
        " applied: window.vitaglocView.framesApplied, gaps: window.vitaglocView.gaps,"
        " robots: Object.keys(window.vitaglocView.robots).length})"
    )


def _wait(page: Any, condition: str, timeout: float = 120.0) -> None:
    """Poll a JavaScript condition (the page's CSP rules out Playwright's own waiting, which
    evaluates a string inside the page)."""
    deadline = time.monotonic() + timeout
    while not page.evaluate(condition):
        if time.monotonic() > deadline:
            raise UserError(f"bench view: the page did not get to `{condition}` in {timeout:g} s")
        page.wait_for_timeout(50)


def _window(page: Any, seconds: float) -> dict[str, float]:
    a = _page_counts(page)
    page.wait_for_timeout(seconds * 1000)
    b = _page_counts(page)
    dt = (b["t"] - a["t"]) / 1000
    return {
        "fps": (b["drawn"] - a["drawn"]) / dt,
        "updates_per_s": (b["applied"] - a["applied"]) / dt,
        "frames_lost": b["gaps"] - a["gaps"],
        "robots": b["robots"],
    }


def bench_view(
    robots: int = 12,
    seconds: float = 10.0,
    repeat: int = 3,
    chromium: str | None = None,
    screenshot: Path | None = None,
) -> dict[str, Any]:
    """Page frame rate idle and with `robots` robots, `repeat` times; prints a table."""
    exe = chromium or shutil.which("chromium")
    if exe is None:
        raise UserError("bench view needs chromium (apt-get install chromium, or --chromium PATH)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise UserError("bench view needs Playwright: pip install -e '.[dev]'") from None
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{probe.getsockname()[1]}"
    fleet = SyntheticFleet(endpoint, robots)
    session = open_session(ZenohSettings(connect=(endpoint,)))
    outputs = FleetOutputs(
        session,
        OutputSettings(view_port=0),
        map_document=map_file_document("warehouse"),
        log=lambda _: None,
    )
    runs: list[dict[str, Any]] = []
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1400, "height": 800})
            page.goto(outputs.view.url)
            _wait(page, "window.vitaglocView && window.vitaglocView.snapshots > 0")
            for n in range(repeat):
                fleet.drive(False)
                page.reload()
                _wait(page, "window.vitaglocView && window.vitaglocView.snapshots > 0")
                idle = _window(page, seconds)
                sent0, rx0 = fleet.published, outputs.feed.counts["rx_pose"]
                fleet.drive(True)
                _wait(page, f"Object.keys(window.vitaglocView.robots).length >= {robots}")
                busy = _window(page, seconds)
                fleet.drive(False)
                busy["poses_published"] = fleet.published - sent0
                busy["poses_received"] = outputs.feed.counts["rx_pose"] - rx0
                runs.append({"idle": idle, "fleet": busy, "ratio": busy["fps"] / idle["fps"]})
                print(
                    f"run {n + 1}: idle {idle['fps']:.1f} fps; {robots} robots {busy['fps']:.1f}"
                    f" fps (×{busy['fps'] / idle['fps']:.2f}), {busy['updates_per_s']:.1f}"
                    f" updates/s, {busy['frames_lost']:.0f} frames lost, poses received "
                    f"{busy['poses_received']}/{busy['poses_published']}",
                    flush=True,
                )
            if screenshot is not None:
                fleet.drive(True)
                page.wait_for_timeout(3000)
                screenshot.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(screenshot))
                fleet.drive(False)
                print(f"screenshot: {screenshot}")
            browser.close()
    finally:
        outputs.close()
        session.close()
        fleet.close()
    fps = [r["fleet"]["fps"] for r in runs]
    ratios = [r["ratio"] for r in runs]
    print(
        f"{robots} robots: {min(fps):.1f}–{max(fps):.1f} fps over {repeat} runs of {seconds:g} s; "
        f"against the idle page ×{min(ratios):.2f}–×{max(ratios):.2f}"
    )
    return {"robots": robots, "seconds": seconds, "runs": runs}
