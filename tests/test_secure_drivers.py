"""The real drivers and service, unchanged, under the secure profile: the drivers on emulated
chips (on the virtual clock, so the input is the same run for run) publish with robot r1's
certificate to `vitagloc serve --secure` in its own process, and a client's certificate reads
the pose stream. Its ATE is within 5 % of the same run on the plain profile."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
import zenoh
from secure_fleet import make_fleet, session
from waiting import wait_until

from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.demo import free_port, vitagloc_process, wait_for_line
from vitagloc.eval.metrics import ate
from vitagloc.messages import PoseEstimate, Truth
from vitagloc.nodes.drive import DeviceSources, driver_nodes, run_nodes
from vitagloc.sim.chips.emulated_robot import emulated_hardware
from vitagloc.sim.chips.virtual_clock import VirtualClock
from vitagloc.sim.chips.world import emulated_world
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.wire import decode_pose, key

pytestmark = pytest.mark.slow
DURATION = 20.0
SCENARIO = "warehouse_loop"


def drivers_run(tmp: Path, fleet: Path | None) -> tuple[list[PoseEstimate], list[Truth], dict]:
    """Emulated drivers → service → pose stream; `fleet` None is the plain profile."""
    sc = load_scenario(SCENARIO)
    robot = load_robot(sc.robot)
    world = emulated_world(sc, load_marker_map(sc.map), robot, DURATION)
    clock = VirtualClock(0.0, DURATION)
    hw = emulated_hardware(world, robot, clock.now)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log = tmp / "serve.log"
    extra = ["--secure", str(fleet / "service")] if fleet else []
    serve = vitagloc_process(["serve", "--listen", endpoint, *extra], log)
    poses: list[PoseEstimate] = []
    lock = threading.Lock()

    def on_pose(sample: zenoh.Sample) -> None:
        with lock:
            poses.append(decode_pose(sample.payload.to_bytes()))

    def last_t() -> float:
        with lock:
            return poses[-1].t if poses else -1.0

    try:
        wait_for_line(log, "ready", serve, 120.0)
        viewer = session(fleet / "view" if fleet else None, endpoint)
        sub = viewer.declare_subscriber(key("r1", "pose"), on_pose)
        drivers = session(fleet / "r1" if fleet else None, endpoint)
        sources = DeviceSources(i2c=hw.i2c, lgpio=hw.lgpio, fixes=hw.fixes)
        nodes = driver_nodes(["imu", "encoders", "camera"], robot, "r1", drivers, sources, clock)
        wait_until(
            lambda: all(n._pub.matching_status.matching for n in nodes),
            what="the service to subscribe to every driver",
        )
        run_nodes(nodes, clock, until=lambda: clock.finished)
        counts = {n.kind: dict(n.counts) for n in nodes}
        for n in nodes:
            n.close()
        wait_until(lambda: last_t() >= DURATION - 0.05, what="the last pose")
        sub.undeclare()
        viewer.close()
        drivers.close()
    finally:
        serve.terminate()
        serve.wait(timeout=60)
    truth = [m for _, m in world.run.events if isinstance(m, Truth)]
    return poses, truth, counts


def test_drivers_and_service_localize_as_well_under_the_secure_profile(tmp_path: Path) -> None:
    fleet = make_fleet(tmp_path / "fleet")
    (tmp_path / "plain").mkdir()
    (tmp_path / "secure").mkdir()
    plain, truth, plain_counts = drivers_run(tmp_path / "plain", None)
    secure, truth_s, secure_counts = drivers_run(tmp_path / "secure", fleet)
    rmse_plain, rmse_secure = ate(plain, truth).rmse, ate(secure, truth_s).rmse
    print(
        f"ATE plain {rmse_plain:.5f} m ({len(plain)} poses), secure {rmse_secure:.5f} m "
        f"({len(secure)} poses), ratio {rmse_secure / rmse_plain:.4f}; "
        f"published plain {plain_counts}, secure {secure_counts}"
    )
    assert len(secure) >= 0.99 * DURATION * 100  # one pose per odometry step, as on plain
    assert abs(rmse_secure - rmse_plain) <= 0.05 * rmse_plain
