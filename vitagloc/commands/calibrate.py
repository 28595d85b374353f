"""`vitagloc calibrate camera`: intrinsics from chessboard photos, saved as ROS camera_info YAML."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    AnyPath,
    BoardCorners,
    Choice,
    InputFile,
    Length,
    Number,
    NumberList,
    OutputFile,
    Text,
    add_json_argument,
    check_outputs,
)
from vitagloc.config.camera_file import plain_intrinsics, save_camera
from vitagloc.config.driver_settings import ImuCalibration
from vitagloc.config.robot import RobotConfig
from vitagloc.config.robot_file_edit import update_robot_file
from vitagloc.drivers.clock import Clock
from vitagloc.drivers.imu_chip import ImuChip, ImuSample, read_for
from vitagloc.errors import UserError
from vitagloc.eval.imu_noise_calibration import IMU_HORIZONS, STEP
from vitagloc.eval.noise_calibration import HORIZONS
from vitagloc.frontends.calibration import (
    MIN_VIEWS,
    OUTLIER_FACTOR,
    Board,
    CalibrationResult,
    calibrate,
)
from vitagloc.frontends.image_io import read_gray
from vitagloc.frontends.imu_calibration import (
    CalibrationReport,
    accel_offsets,
    calibration_from,
    write_calibration,
)
from vitagloc.json_out import STDOUT, report_stream, write_json
from vitagloc.messages import ImuYaw, Odom, Truth


def register(sub: Subparsers) -> None:
    """Add `calibrate` and its `camera` subcommand."""
    p = sub.add_parser("calibrate", help="calibrate sensors (camera intrinsics, IMU)")
    targets = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    cam = targets.add_parser(
        "camera",
        help="camera intrinsics from chessboard images",
        description=(
            "Find a chessboard in each photo, fit a pinhole camera with plumb_bob distortion "
            "(fx fy cx cy, k1 k2 p1 p2 k3) and write it as a ROS camera_info YAML file, which a "
            "robot file reads as it is: `camera: {intrinsics: cam.yaml}` (a path relative to the "
            "robot file). Photos that cannot be read, are not the size most photos have, or "
            f"show no board are skipped, each with the reason; so is a view whose reprojection "
            f"error is an outlier (over {OUTLIER_FACTOR:g}× the median). At least {MIN_VIEWS} "
            "views are needed."
        ),
        epilog="example: vitagloc calibrate camera shots/*.jpg --board 9x6 --square 25mm",
    )
    cam.add_argument(
        "images",
        nargs="+",
        type=AnyPath("an image path"),
        metavar="IMAGE",
        help="chessboard photos",
    )
    cam.add_argument(
        "--board",
        type=BoardCorners(),
        default="9x6",
        metavar="COLSxROWS",
        help="inner corners, as OpenCV counts them (a board of 10×7 squares has 9x6) "
        "(default: %(default)s)",
    )
    cam.add_argument(
        "--square",
        type=Length(0.001, 1.0),
        default=0.025,
        metavar="S",
        help="square side: 0.025 (metres), 25mm or 2.5cm; scales only the board poses "
        "(default: 0.025 m)",
    )
    cam.add_argument(
        "--out",
        type=OutputFile((".yaml", ".yml")),
        default="cam.yaml",
        metavar="CAM.yaml",
        help="camera file to write (default: %(default)s)",
    )
    cam.add_argument(
        "--robot-config",
        type=OutputFile((".yaml", ".yml")),
        default=None,
        metavar="ROBOT.yaml",
        help="also write the intrinsics into this robot file's camera.intrinsics, keeping the "
        "rest of the file and its comments (the file is created if it does not exist)",
    )
    cam.add_argument(
        "--name", type=Text(), default="camera", help="camera_name in the file (default: camera)"
    )
    add_json_argument(cam, "the fit")
    cam.set_defaults(func=run)
    imu = targets.add_parser(
        "imu",
        help="IMU gyro bias, magnetometer hard/soft iron, accelerometer offsets → robot file",
        description=(
            "Read the robot file's IMU (drivers.imu) and write what it measures into the "
            "file's imu_calibration section, keeping the rest of the file and its comments. "
            "First the robot stands still for --still seconds: the gyro bias (checked: the "
            "window is rejected if the robot moved) and, level, the accelerometer offsets. "
            "Then, with --mag S, turn the IMU (or the robot) slowly through every orientation "
            "for S seconds: the magnetometer's hard- and soft-iron fit (an ellipsoid)."
        ),
    )
    imu.add_argument(
        "--robot-config",
        type=InputFile("robot file"),
        required=True,
        metavar="ROBOT.yaml",
        help="robot file: drivers.imu says which chip; imu_calibration is written into it",
    )
    imu.add_argument(
        "--still",
        type=Number(0.0, 3600.0, "s", lo_open=True),
        default=10.0,
        metavar="S",
        help="seconds standing still (default: %(default)s)",
    )
    imu.add_argument(
        "--mag",
        type=Number(0.0, 3600.0, "s"),
        default=0.0,
        metavar="S",
        help="seconds of turning the IMU all round for the magnetometer (default: 0, skipped)",
    )
    add_json_argument(imu, "the fit reports")
    imu.set_defaults(func=run_imu)
    noise = targets.add_parser(
        "noise",
        help="odometry and IMU noise models (noise.odom, noise.imu_yaw) from logs, NEES-matched",
        description=(
            "Compose the odometry of each log over windows of a few horizons and compare it "
            "with the truth's motion over the same windows; fit noise.odom (per_sqrt_m, "
            "per_sqrt_rad, per_sqrt_rad_xy) by maximum likelihood, then scale the distance and "
            "the turn terms so that the mean window NEES is 3 both on straights and in turns. "
            "Logs with imu_yaw lines also fit noise.imu_yaw (white, random_walk): from the "
            "truth, the IMU's heading change over windows less the truth's, with the gyro bias "
            "(per 30 s) and scale error taken out as `vitagloc survey` estimates them, "
            "NEES-matched (1 = honest); or, with --imu-from standstill, from the Allan "
            "deviation of the yaw while the wheels say the robot stands (no truth needed for "
            "it). Prints the NEES per horizon before and after, and writes the values into "
            "--robot-config if given. The online estimator fuses the IMU as white noise without "
            "a bias: a robot file used for `serve` may want the larger random_walk it had."
        ),
    )
    noise.add_argument(
        "logs",
        nargs="+",
        type=InputFile("measurement log"),
        metavar="LOG",
        help="measurement logs with truth",
    )
    noise.add_argument(
        "--robot-config",
        type=InputFile("robot file"),
        default=None,
        metavar="ROBOT.yaml",
        help="robot file to start from and to write noise.odom into, keeping its other keys "
        "and comments (default: the first log's robot, only printed)",
    )
    noise.add_argument(
        "--horizons",
        type=NumberList(Number(0.0, 3600.0, "s", lo_open=True)),
        default=",".join(f"{h:g}" for h in HORIZONS),
        metavar="S,S,…",
        help="window lengths in seconds: the gaps between fixes the odometry must bridge "
        "(default: %(default)s)",
    )
    noise.add_argument(
        "--imu-from",
        type=Choice(("truth", "standstill", "off")),
        default="truth",
        metavar="{truth,standstill,off}",
        help="fit noise.imu_yaw against the truth, from standstill stretches of at least "
        "20 s (Allan deviation), or not at all (default: %(default)s; skipped, with a note, "
        "when the logs have no imu_yaw lines)",
    )
    noise.add_argument(
        "--imu-step",
        type=Number(0.005, 10.0, "s"),
        default=STEP,
        metavar="S",
        help="the grid the IMU's windows are cut on, its shortest window "
        "(default: %(default)g s, a 10 Hz camera's frame spacing)",
    )
    noise.add_argument(
        "--imu-horizons",
        type=NumberList(Number(0.0, 3600.0, "s", lo_open=True)),
        default=",".join(f"{h:g}" for h in IMU_HORIZONS),
        metavar="S,S,…",
        help="IMU window lengths in seconds (default: %(default)s)",
    )
    add_json_argument(noise, "the fit")
    noise.set_defaults(func=run_noise)


def read_views(paths: list[str]) -> list[tuple[str, np.ndarray | str]]:
    """Each photo in grey, or why it cannot be read (it is skipped, with that reason)."""
    views: list[tuple[str, np.ndarray | str]] = []
    for path in paths:
        p = Path(path)
        image = read_gray(path) if p.is_file() else None
        if image is not None:
            views.append((path, image))
        elif not p.exists():
            why = (
                "no file matches this pattern" if any(c in path for c in "*?[") else "no such file"
            )
            views.append((path, why))
        else:
            views.append((path, "cannot read it as an image"))
    return views


def run(args: argparse.Namespace) -> int:
    """Calibrate from the images, write the camera file, report the fit."""
    cols, rows = args.board
    board = Board(cols, rows, args.square)
    report = report_stream(args.json)
    check_outputs(
        args.images, {"--out": args.out, "--robot-config": args.robot_config, "--json": args.json}
    )
    result = calibrate(read_views(args.images), board)
    save_camera(replace(result.intrinsics, name=args.name), args.out)
    written = [args.out]
    if args.robot_config is not None:
        update_robot_file(
            args.robot_config, "camera.intrinsics", plain_intrinsics(result.intrinsics)
        )
        written.append(f"{args.robot_config} (camera.intrinsics)")
    if args.json:
        write_json(
            args.json, {**result.to_json(), "out": args.out, "robot_config": args.robot_config}
        )
    if args.json != STDOUT:
        print(_summary(result, written), file=report)
    return 0


def _summary(result: CalibrationResult, written: list[str]) -> str:
    i = result.intrinsics
    given = len(result.used) + len(result.skipped)
    lines = [f"skipped {s.name}: {s.reason}" for s in result.skipped]
    lines += [
        f"views used: {len(result.used)} of {given}, reprojection error per view:",
        *(
            f"  {name}: {err:.3f} px"
            for name, err in zip(result.used, result.per_view_px, strict=True)
        ),
        f"fx {i.fx:.2f}  fy {i.fy:.2f}  cx {i.cx:.2f}  cy {i.cy:.2f}  ({i.width}×{i.height} px)",
        "distortion (k1 k2 p1 p2 k3): " + " ".join(f"{d:+.5f}" for d in i.dist),
        f"RMS reprojection error: {result.rms_px:.3f} px",
        f"wrote {', '.join(written)}",
        f"a robot file uses it as it is: camera: {{intrinsics: {written[0]}}} (relative to the "
        "robot file)",
    ]
    return "\n".join(lines)


def run_imu(args: argparse.Namespace) -> int:
    """Measure the IMU of the robot file and write its imu_calibration section."""
    from vitagloc.config.paths import resolve
    from vitagloc.config.robot import load_robot
    from vitagloc.drivers.clock import MonotonicClock
    from vitagloc.drivers.i2c import open_i2c
    from vitagloc.drivers.imu_detect import DetectedImu

    path = resolve(args.robot_config, "robots")
    robot = load_robot(path)
    clock = MonotonicClock()
    bus = open_i2c(robot.drivers.imu.bus)
    try:
        chip = DetectedImu(bus, robot.drivers.imu, clock)
        try:
            chip.start()
        except OSError as exc:
            raise UserError(f"IMU: {exc}") from None
        cal, report = measure_imu(chip, clock, args.still, args.mag, robot.imu_calibration)
    finally:
        bus.close()
    written = write_calibration(path, cal)
    if args.json:
        write_json(args.json, {"robot_config": str(path), **report.to_json()})
    if args.json != STDOUT:
        print(
            f"{chip.model}: gyro bias {[f'{v:+.5f}' for v in cal.gyro_bias]} rad/s, "
            f"accel offset {[f'{v:+.3f}' for v in cal.accel_offset]} m/s²"
        )
        if report.mag is not None:
            print(
                f"magnetometer: field {report.mag.field:.1f} µT, residual "
                f"{report.mag.residual_before:.2f} → {report.mag.residual_after:.2f} µT RMS"
            )
        print(f"wrote {written.source} (imu_calibration)")
    return 0


def measure_imu(
    chip: ImuChip,
    clock: Clock,
    still: float,
    mag: float,
    base: ImuCalibration,
    prompt: Callable[[str], None] = print,
) -> tuple[ImuCalibration, CalibrationReport]:
    """Read the chip standing still for `still` s, then turning for `mag` s, and fit."""
    prompt(f"keep the robot still for {still:g} s …")
    resting = read_for(chip, clock, still)
    turning: list[ImuSample] = []
    if mag > 0:
        prompt(f"now turn the IMU slowly through every orientation for {mag:g} s …")
        turning = read_for(chip, clock, mag)
    level = [s.accel for s in resting if s.accel is not None] or None
    field = [s.mag for s in turning if s.mag is not None]
    if mag > 0 and not field:
        raise UserError(f"{chip.model} gave no magnetometer readings to fit")
    if level is not None:
        try:
            accel_offsets(level)
        except UserError as exc:  # e.g. the chip is not mounted level: the rest still counts
            prompt(f"accelerometer offsets left as they were: {exc}")
            level = None
    return calibration_from(resting, field if mag > 0 else None, level, base=base)


def run_noise(args: argparse.Namespace) -> int:
    """Fit noise.odom (and noise.imu_yaw) to the logs against their truth; report and write."""
    from vitagloc.config.robot import load_robot
    from vitagloc.eval.noise_calibration import (
        fit_noise,
        nees_table,
        overall_nees,
        windows_of,
    )
    from vitagloc.logfile import read_log

    horizons = list(args.horizons)
    check_outputs(args.logs, {"--robot-config": args.robot_config, "--json": args.json})
    path = Path(args.robot_config) if args.robot_config else None
    windows = None
    robot = None
    logs: list[tuple[str, list[Odom], list[ImuYaw], list[Truth]]] = []
    for log in args.logs:
        header, items, _ = read_log(log)
        if robot is None:
            named = header.extra.get("robot_config")
            robot = load_robot(path or (named if isinstance(named, str) else "default"))
        records = list(items)
        odom = [m for m in records if isinstance(m, Odom)]
        truth = [m for m in records if isinstance(m, Truth)]
        logs.append((log, odom, [m for m in records if isinstance(m, ImuYaw)], truth))
        if args.imu_from == "standstill" and not any(m.yaw is not None for m in truth):
            continue  # the IMU's fit needs no truth; the odometry's is skipped for this log
        w = windows_of(odom, truth, robot.odom_noise, horizons, source=log)
        windows = w if windows is None else windows.joined(w)
    assert robot is not None  # argparse: at least one log
    report: dict[str, Any] = {"robot_config": None if path is None else str(path)}
    lines: list[str] = []
    if windows is not None:
        before = robot.odom_noise
        after = fit_noise(windows, before)
        values = {
            "floor": list(after.floor),
            "per_sqrt_m": [round(v, 6) for v in after.per_sqrt_m],
            "per_sqrt_rad": round(after.per_sqrt_rad, 6),
            "per_sqrt_rad_xy": round(after.per_sqrt_rad_xy, 6),
            "turn_deadband": after.turn_deadband,
            # not fitted here, and the section is written whole: kept as they were
            "heading_jump": before.heading_jump,
            "heading_drift": before.heading_drift,
        }
        if path is not None:
            update_robot_file(path, "noise.odom", values)
        table = list(zip(nees_table(windows, before), nees_table(windows, after), strict=True))
        report.update(
            noise_odom=values,
            windows=len(windows),
            nees_before=[b for b, _ in table],
            nees_after=[a for _, a in table],
        )
        lines.append(f"{len(windows)} windows from {len(args.logs)} log(s)")
        lines.append(
            f"{'horizon':>8} {'motion':<9} {'windows':>7} {'NEES before':>11} {'NEES after':>10}"
        )
        for b, a in table:
            lines.append(
                f"{b['horizon_s']:>7g}s {b['motion']:<9} {b['windows']:>7} "
                f"{b['nees']:>11.2f} {a['nees']:>10.2f}"
            )
        o = overall_nees(windows, after)
        lines.append(
            f"mean NEES after (3 = honest): straight {o['straight']:.2f}, turn {o['turn']:.2f}"
        )
        lines.append("noise:\n  odom:")
        lines.extend(f"    {k}: {v}" for k, v in values.items())
    else:
        lines.append("noise.odom not fitted: the logs have no truth")
    lines.extend(_imu_noise_fit(args, logs, robot, path, report))
    if path is not None:
        written = [k for k in ("noise_odom", "noise_imu_yaw") if k in report]
        lines.append(f"wrote {path} ({', '.join(k.replace('noise_', 'noise.') for k in written)})")
    if args.json:
        write_json(args.json, report)
    if args.json == STDOUT:
        return 0
    print("\n".join(lines))
    return 0


def _imu_noise_fit(
    args: argparse.Namespace,
    logs: list[tuple[str, list[Odom], list[ImuYaw], list[Truth]]],
    robot: RobotConfig,
    path: Path | None,
    report: dict[str, Any],
) -> list[str]:
    """Fit noise.imu_yaw as --imu-from says, write it into `path`, add it to `report`; the
    lines to print."""
    from vitagloc.eval.imu_noise_calibration import (
        AllanFit,
        allan_fit,
        fit_imu_noise,
        imu_nees_table,
        imu_windows_of,
        standstill_spans,
    )

    if args.imu_from == "off":
        return []
    with_imu = [entry for entry in logs if len(entry[2]) >= 3]
    if not with_imu:
        return ["noise.imu_yaw not fitted: the logs have no imu_yaw lines"]
    before = robot.imu_noise
    lines: list[str] = []
    if args.imu_from == "truth":
        windows = None
        for log, _, imu, truth in with_imu:
            w = imu_windows_of(imu, truth, args.imu_step, list(args.imu_horizons), source=log)
            windows = w if windows is None else windows.joined(w)
        assert windows is not None
        after = fit_imu_noise(windows, before)
        table = list(
            zip(imu_nees_table(windows, before), imu_nees_table(windows, after), strict=True)
        )
        report.update(
            imu_windows=len(windows),
            imu_nees_before=[b for b, _ in table],
            imu_nees_after=[a for _, a in table],
        )
        lines.append(
            f"IMU: {len(windows)} windows on a {args.imu_step:g} s grid, gyro bias and scale "
            "taken out"
        )
        lines.append(
            f"{'horizon':>8} {'windows':>7} {'RMS mrad':>8} {'NEES before':>11} {'NEES after':>10}"
        )
        for b, a in table:
            lines.append(
                f"{b['horizon_s']:>7g}s {b['windows']:>7} {b['rms_error_rad'] * 1e3:>8.3f} "
                f"{b['nees']:>11.2f} {a['nees']:>10.2f}"
            )
        lines.append("mean NEES after: 1 = honest")
    else:
        spans = [(log, span) for log, odom, _, _ in with_imu for span in standstill_spans(odom)]
        if not spans:
            raise UserError("--imu-from standstill: no log stands still for 20 s or more")
        fits = [
            allan_fit(imu, [s for log, s in spans if log == name])
            for name, _, imu, _ in with_imu
            if any(log == name for log, _ in spans)
        ]
        seconds = sum(f.seconds for f in fits)
        white = math.sqrt(sum(f.white_per_reading**2 * f.seconds for f in fits) / seconds)
        walk = math.sqrt(sum(f.angle_random_walk**2 * f.seconds for f in fits) / seconds)
        after = AllanFit(np.zeros(0), np.zeros(0), white, walk, seconds).noise(before)
        report.update(
            standstill_s=seconds,
            allan=[
                {"tau_s": float(t), "adev_rad_s": float(a)}
                for f in fits
                for t, a in zip(f.tau, f.adev, strict=True)
            ],
        )
        lines.append(
            f"IMU: {seconds:.0f} s of standstill, Allan deviation: angle random walk "
            f"{walk * 1e3:.3f} mrad/√s, white {white * 1e3:.3f} mrad a reading"
        )
    values = {
        "white": round(after.white, 7),
        "random_walk": round(after.random_walk, 7),
        "absolute": before.absolute,
        "per_sqrt_rad": before.per_sqrt_rad,  # the estimator's, not fitted here: kept
        "bias_walk": before.bias_walk,  # the survey's, not fitted here: kept
    }
    if path is not None:
        update_robot_file(path, "noise.imu_yaw", values)
    report["noise_imu_yaw"] = values
    lines.append("  imu_yaw:")
    lines.extend(f"    {k}: {v}" for k, v in values.items())
    return lines
