"""The live view under the secure profile: it reads with a read-only client certificate and
refuses the service's or a robot's; `serve --view` under --secure is refused (it would read
with the service's); with a client certificate the view follows a secure fleet (serve, sim
and view each their own process, mutual TLS on loopback)."""

from __future__ import annotations

import json
import signal
import subprocess
import urllib.request
from pathlib import Path

import pytest
from processes import text
from secure_fleet import make_fleet
from waiting import wait_until

from vitagloc.cli import main
from vitagloc.demo import free_port, vitagloc_process


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_fleet(tmp_path_factory.mktemp("fleet"))


@pytest.mark.parametrize("member", ["service", "r1"])
def test_the_view_refuses_a_certificate_that_may_write(
    fleet: Path, member: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["view", "--secure", str(fleet / member), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert "read-only client certificate" in err and len(err.splitlines()) == 1


def test_serve_refuses_the_view_under_the_secure_profile(
    fleet: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for flag in ("--view", "--foxglove"):
        assert main(["serve", "--secure", str(fleet / "service"), flag, "0"]) == 2
        assert "vitagloc view --secure CLIENT_DIR" in capsys.readouterr().err


@pytest.mark.slow
def test_the_view_follows_a_secure_fleet_with_a_client_certificate(
    fleet: Path, tmp_path: Path, procs: list[subprocess.Popen[bytes]]
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"  # taken as tls/ under --secure
    port = free_port()
    logs = {n: tmp_path / f"{n}.log" for n in ("serve", "sim", "view")}
    serve = vitagloc_process(
        ["serve", "--robot", "r1", "--map", "warehouse", "--listen", endpoint,
         "--secure", str(fleet / "service")],
        logs["serve"],
    )  # fmt: skip
    procs.append(serve)
    wait_until(lambda: "ready" in text(logs["serve"]) or serve.poll() is not None, 120, "serve")
    assert serve.poll() is None, text(logs["serve"])
    view = vitagloc_process(
        ["view", "--port", str(port), "--connect", endpoint, "--secure", str(fleet / "view")],
        logs["view"],
    )
    procs.append(view)
    wait_until(lambda: "view at" in text(logs["view"]) or view.poll() is not None, 120, "view")
    assert view.poll() is None, text(logs["view"])
    sim = vitagloc_process(
        ["sim", "--duration", "60", "--connect", endpoint, "--secure", str(fleet / "sim")],
        logs["sim"],
    )
    procs.append(sim)

    def state() -> dict[str, object]:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/state.json", timeout=30) as r:
            return json.loads(r.read())  # type: ignore[no-any-return]  # the view's JSON

    def r1_seen() -> bool:
        robots = state()["robots"]
        assert isinstance(robots, dict)
        return bool(robots.get("r1", {}).get("pose")) and bool(robots["r1"].get("status"))

    wait_until(r1_seen, 120, "r1's pose and status in the view")
    markers = state()["map"]
    assert isinstance(markers, list) and len(markers) > 100  # the map query answered over TLS
    view.send_signal(signal.SIGTERM)
    assert view.wait(timeout=60) == 0, text(logs["view"])
    assert "stopped" in text(logs["view"])
