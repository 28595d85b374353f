"""The live view in a real headless browser: Debian's chromium, driven by Playwright pointed at
that executable. `vitagloc serve --view` and `vitagloc sim` run as their own processes over
Zenoh on loopback; the page must load, show both robots, follow them as they drive, and its
screenshot must show them (the robots' colours are counted in its pixels).

Skipped, saying why, where chromium or Playwright cannot be had (`make install` installs
chromium when it is missing and the user is root)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest
from processes import text
from waiting import wait_until

from vitagloc.demo import free_port, vitagloc_process

CHROMIUM = os.environ.get("VITAGLOC_CHROMIUM") or shutil.which("chromium")
ROBOT_COLOURS = {"r1": (0x1E, 0x88, 0xE5), "r2": (0xE5, 0x39, 0x35)}  # view.js COLORS, in order

pytestmark = pytest.mark.slow


def chromium_or_skip() -> str:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.skip("Playwright is not installed (pip install -e '.[dev]')")
    if CHROMIUM is None:
        pytest.skip(
            "no chromium on this machine: `apt-get install chromium` (make install does it "
            "as root), or point VITAGLOC_CHROMIUM at a Chromium executable"
        )
    return CHROMIUM


def colour_pixels(png: Path, rgb: tuple[int, int, int]) -> int:
    """Pixels of the screenshot within a small distance of a colour."""
    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(png).convert("RGB")).astype(int)
    return int((np.abs(a - np.array(rgb)).sum(axis=2) < 40).sum())


def test_the_page_follows_the_fleet_in_a_real_browser(
    tmp_path: Path, procs: list[subprocess.Popen[bytes]]
) -> None:
    exe = chromium_or_skip()
    from playwright.sync_api import sync_playwright

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    port = free_port()
    serve_log = tmp_path / "serve.log"
    serve = vitagloc_process(
        ["serve", "--map", "warehouse", "--listen", endpoint, "--view", str(port)], serve_log
    )
    procs.append(serve)
    wait_until(lambda: "ready" in text(serve_log) or serve.poll() is not None, 120, "serve")
    assert serve.poll() is None, text(serve_log)
    assert f"view at http://127.0.0.1:{port}/" in text(serve_log)
    sim = vitagloc_process(
        ["sim", "--scenario", "two_robots", "--duration", "120", "--connect", endpoint],
        tmp_path / "sim.log",
    )
    procs.append(sim)

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 700})
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(f"http://127.0.0.1:{port}/")
            assert page.title() == "vitagloc · fleet"

            def positions() -> dict[str, list[float]]:
                return page.evaluate(  # type: ignore[no-any-return]  # JSON from the page
                    "Object.fromEntries(Object.entries(window.vitaglocView.robots)"
                    ".filter(([n, r]) => r.pose).map(([n, r]) => [n, [r.pose.x, r.pose.y]]))"
                )

            wait_until(lambda: set(positions()) == {"r1", "r2"}, 120, "both robots on the page")
            first = positions()

            def both_moved() -> bool:
                now = positions()
                return all(
                    abs(now[n][0] - first[n][0]) + abs(now[n][1] - first[n][1]) > 1.0 for n in first
                )

            wait_until(both_moved, 120, "both robots to move a metre on the page")
            wait_until(
                lambda: (
                    page.locator("#robots tbody tr").count() == 2
                    and "active" in page.locator("#robots tbody").inner_text()
                ),
                60,
                "the status table with both robots active",
            )
            markers = page.evaluate("window.vitaglocView.markers.length")
            view = page.evaluate(
                "({fps: window.vitaglocView.fps, frames: window.vitaglocView.framesApplied,"
                " gaps: window.vitaglocView.gaps})"
            )
            shot = tmp_path / "fleet.png"
            page.screenshot(path=str(shot))
        finally:
            browser.close()
    print(f"screenshot {shot}; page: {view}; robots moved from {first}")
    assert not errors, errors
    assert markers > 100  # the warehouse map's markers, from the service's map
    assert view["frames"] > 0 and view["gaps"] == 0
    for name, rgb in ROBOT_COLOURS.items():
        assert colour_pixels(shot, rgb) > 30, f"{name}'s colour is not in the screenshot"
    serve.send_signal(signal.SIGTERM)
    assert serve.wait(timeout=60) == 0, text(serve_log)
