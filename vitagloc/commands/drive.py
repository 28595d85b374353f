"""`vitagloc drive`: the robot's drivers on its Pi — IMU, wheel encoders, camera — publishing
on Zenoh for the smoothing service. `--emulate` runs the same drivers against emulated chips
that the simulator fills, to try a robot file or the wiring of the nodes without hardware."""

from __future__ import annotations

import argparse
import signal
from typing import Any

from vitagloc.bus import open_session
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import RATE, SECONDS, SIM_DURATION, Choice, ConfigRef
from vitagloc.commands.zenoh_args import add_zenoh_arguments, settings_from_args
from vitagloc.config.robot import RobotConfig, load_robot
from vitagloc.errors import UserError

DEVICES = ("imu", "encoders", "camera")


def register(sub: Subparsers) -> None:
    """Add the `drive` command."""
    p = sub.add_parser(
        "drive",
        help="run the robot's drivers: IMU, wheel encoders, camera → Zenoh",
        description=(
            "Run the drivers of the robot file's `drivers:` section and publish on "
            "vitagloc/<robot>/{imu,odom,camera/jpeg|fix}, with each driver's state on "
            "vitagloc/<robot>/status (node imu, encoders, capture). A driver that loses its "
            "device retries with backoff and says so on its status; it never publishes from a "
            "half-configured chip. The robot's name is the robot file's `name`."
        ),
        epilog=(
            "devices: imu — ICM-20948 or BNO055 over I²C (smbus2), heading from the gyro, the "
            "chip's fusion or the magnetometer; encoders — two quadrature wheel encoders through "
            "lgpio edge alerts (docs/encoders.md); camera — V4L2 or Picamera2 with fixed "
            "exposure, JPEG frames or fixes; all — every one in one process."
        ),
    )
    device = Choice((*DEVICES, "all"))
    p.add_argument("device", type=device, metavar=device.metavar, help="which driver to run")
    p.add_argument(
        "--robot-config",
        type=ConfigRef("robots"),
        default="default",
        metavar="NAME|FILE",
        help="robot file: its name, drivers and imu_calibration (default: %(default)s)",
    )
    p.add_argument(
        "--map",
        type=ConfigRef("maps"),
        default=None,
        metavar="NAME|FILE",
        help="marker map, for drivers.camera.output fixes (the front end runs on the Pi) "
        "(default: the robot file's `map`)",
    )
    p.add_argument(
        "--emulate",
        type=ConfigRef("scenarios"),
        default=None,
        metavar="SCENARIO",
        help="no hardware: the same drivers read emulated chips the simulator fills from this "
        "scenario (the camera sends the model camera's fixes)",
    )
    p.add_argument(
        "--duration",
        type=SECONDS,
        default=None,
        metavar="S",
        help="stop after S s of robot time (default: until stopped; --emulate: the scenario's)",
    )
    p.add_argument(
        "--rate",
        type=RATE,
        default=1.0,
        metavar="X",
        help="--emulate: run X times faster than real time (default: 1)",
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def _hardware(devices: list[str], robot: RobotConfig) -> tuple[Any, Any]:
    """The Pi's clock and its device sources (the I²C adapter, lgpio, the camera)."""
    from vitagloc.drivers.camera import Capture
    from vitagloc.drivers.clock import MonotonicClock
    from vitagloc.drivers.i2c import open_i2c
    from vitagloc.nodes.drive import DeviceSources

    clock = MonotonicClock()
    i2c = open_i2c(robot.drivers.imu.bus) if "imu" in devices else None
    intr = robot.camera.intrinsics

    def capture() -> Capture:
        return Capture(robot.drivers.camera, intr.width, intr.height, clock)

    return clock, DeviceSources(i2c=i2c, capture=capture)


def _emulated(args: argparse.Namespace, robot: RobotConfig) -> tuple[Any, Any, float]:
    """A live clock at --rate, and emulated chips the simulator fills from the scenario."""
    from vitagloc.config.marker_map import load_marker_map
    from vitagloc.drivers.clock import ScaledClock
    from vitagloc.nodes.drive import DeviceSources
    from vitagloc.sim.chips.emulated_robot import emulated_hardware
    from vitagloc.sim.chips.world import emulated_world
    from vitagloc.sim.scenario_file import load_scenario

    scenario = load_scenario(args.emulate)
    duration = args.duration if args.duration is not None else scenario.duration
    if not SIM_DURATION.contains(duration):
        raise UserError(f"--duration with --emulate: expected {SIM_DURATION.accepted()}")
    clock = ScaledClock(args.rate)
    try:
        world = emulated_world(scenario, load_marker_map(scenario.map), robot, duration)
    except ValueError as exc:
        raise UserError(f"--emulate {args.emulate}: {exc}") from None
    hw = emulated_hardware(world, robot, clock.now)
    return clock, DeviceSources(i2c=hw.i2c, lgpio=hw.lgpio, fixes=hw.fixes), duration


def _wait_for_the_service(nodes: list[Any], timeout: float = 10.0) -> None:
    """Wait (at most `timeout` s) until someone subscribes to the drivers' streams, so that the
    first samples are not lost; say so if nobody does, and publish anyway."""
    import time

    deadline = time.monotonic() + timeout
    pubs = [p for n in nodes for p in n.publishers()]
    while time.monotonic() < deadline:
        if pubs and all(p.matching_status.matching for p in pubs):
            return
        time.sleep(0.05)
    print(
        f"vitagloc drive: nobody subscribes to the drivers' streams after {timeout:g} s "
        "(is `vitagloc serve` running, and --connect right?); publishing anyway",
        flush=True,
    )


def run(args: argparse.Namespace) -> int:
    from vitagloc.config.marker_map import load_marker_map
    from vitagloc.nodes.drive import driver_nodes, run_nodes, stop_nodes

    devices = list(DEVICES) if args.device == "all" else [args.device]
    robot = load_robot(args.robot_config)
    map_ref = args.map or robot.map
    markers = load_marker_map(map_ref) if map_ref else None
    if args.emulate:
        clock, sources, duration = _emulated(args, robot)
    else:
        clock, sources = _hardware(devices, robot)
        duration = args.duration
    session = open_session(settings_from_args(args))
    try:
        nodes = driver_nodes(devices, robot, robot.name, session, sources, clock, markers)
    except ValueError as exc:
        session.close()
        raise UserError(str(exc)) from None
    signal.signal(signal.SIGTERM, lambda *_: stop_nodes(nodes))
    signal.signal(signal.SIGINT, lambda *_: stop_nodes(nodes))
    mode = f"emulated ({args.emulate}, {args.rate:g}× real time)" if args.emulate else "hardware"
    print(f"vitagloc drive: ready: robot '{robot.name}', {', '.join(devices)}, {mode}", flush=True)
    end = float("inf") if duration is None else clock.now() + duration
    _wait_for_the_service(nodes)
    try:
        run_nodes(nodes, clock, until=lambda: clock.now() >= end)
    finally:
        for n in nodes:
            n.close()
        if sources.i2c is not None:
            sources.i2c.close()
        session.close()
    counts = {n.kind: n.counts.get("published", 0) for n in nodes}
    print(f"vitagloc drive: stopped: published {counts}", flush=True)
    return 0
