"""The demo: simulated robot and smoothing service as separate processes over Zenoh on loopback,
a live view of the pose stream, then a table of ATE and a plot of truth vs estimates."""

from __future__ import annotations

import bisect
import math
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vitagloc.bus import ZenohSettings, free_port, open_session
from vitagloc.choices import Method
from vitagloc.config.fleet_ca import ROSTER, issue_node
from vitagloc.config.marker_map import MarkerMap, load_marker_map, map_document
from vitagloc.config.robot import RobotConfig, load_robot
from vitagloc.errors import UserError
from vitagloc.eval.method_colours import COLOURS
from vitagloc.eval.metrics import ate
from vitagloc.eval.plots import plot_comparison
from vitagloc.eval.replay import run_estimator
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.json_out import write_json
from vitagloc.logfile import LogHeader, read_log
from vitagloc.messages import Fix, MessageError, PoseEstimate, Truth
from vitagloc.nodes.recorder import Recorder
from vitagloc.secure_profile import as_tls
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.tum import write_tum
from vitagloc.wire import decode_measurement, decode_pose, decode_status, key


def vitagloc_process(args: list[str], log_path: Path) -> subprocess.Popen[bytes]:
    """Start `python -m vitagloc ARGS` with its output in a log file."""
    fh = log_path.open("w", encoding="utf-8")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "vitagloc", *args], stdout=fh, stderr=subprocess.STDOUT, env=env
    )


def wait_for_line(path: Path, text: str, proc: subprocess.Popen[bytes], timeout: float) -> None:
    """Wait until a process's log shows `text`; fail clearly if it dies or times out."""
    name = f"vitagloc {proc.args[3]}" if isinstance(proc.args, list) else str(proc.args)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(encoding="utf-8", errors="replace"):
            return
        if proc.poll() is not None:
            raise UserError(f"{name} exited early:\n{path.read_text(encoding='utf-8')}")
        time.sleep(0.05)
    raise UserError(f"{name} not ready after {timeout:.0f} s (see {path})")


@dataclass
class LiveView:
    """What the demo's own Zenoh session sees of the pose, truth and status streams."""

    poses: list[PoseEstimate] = field(default_factory=list)
    status: dict[str, Any] = field(default_factory=dict)
    truth: list[Truth] = field(default_factory=list)
    fixes_used: list[tuple[float, int]] = field(default_factory=list)  # (status t, count)
    rejected: int = 0

    def pose_at(self, t: float) -> PoseEstimate | None:
        """The newest pose published for a time at or before `t` (None before the first)."""
        times = [p.t for p in self.poses]
        i = bisect.bisect_right(times, t + 1e-6)
        return self.poses[i - 1] if i else None

    def error_of(self, pose: PoseEstimate) -> float:
        """Position error of a pose against the truth at its own time, interpolated between
        the truth samples around it (nan outside the truth seen so far)."""
        times = [m.t for m in self.truth]
        i = bisect.bisect_left(times, pose.t)
        if i == len(times) or (i == 0 and times[0] > pose.t + 1e-9):
            return math.nan
        b = self.truth[i]
        a = self.truth[i - 1] if i > 0 else b
        w = 0.0 if b.t == a.t else (pose.t - a.t) / (b.t - a.t)
        x, y = a.x + w * (b.x - a.x), a.y + w * (b.y - a.y)
        return math.hypot(pose.x - x, pose.y - y)

    def fixes_used_at(self, t: float) -> int:
        """The service's fixes-used count in its newest status of a time at or before `t`."""
        counts = [n for st_t, n in self.fixes_used if st_t <= t + 1e-6]
        return counts[-1] if counts else 0


def _subscribe_view(session: Any, robot: str) -> tuple[LiveView, list[Any]]:
    view = LiveView()
    lock = threading.Lock()

    def on_pose(sample: Any) -> None:
        try:
            p = decode_pose(sample.payload.to_bytes())
        except MessageError:
            view.rejected += 1
            return
        with lock:
            view.poses.append(p)

    def on_status(sample: Any) -> None:
        try:
            st = decode_status(sample.payload.to_bytes())
        except MessageError:
            return
        view.status[st.get("node", "?")] = st
        t, counts = st.get("t"), st.get("counts")
        if st.get("node") == "serve" and isinstance(t, (int, float)) and isinstance(counts, dict):
            used = counts.get("fixes_used", 0)
            view.fixes_used.append((float(t), used if isinstance(used, int) else 0))

    def on_truth(sample: Any) -> None:
        try:
            m = decode_measurement("sim/truth", sample.payload.to_bytes())
        except MessageError:
            return
        if isinstance(m, Truth) and (not view.truth or m.t > view.truth[-1].t):
            view.truth.append(m)

    subs = [
        session.declare_subscriber(key(robot, "pose"), on_pose),
        session.declare_subscriber(key(robot, "sim/truth"), on_truth),
        session.declare_subscriber(key(robot, "status"), on_status),
    ]
    return view, subs


def _status_line(t: float, view: LiveView) -> str:
    """One line about simulated time `t`: the pose published for it, its error against the
    truth at the pose's own time, and the fixes the service had used by then."""
    pose = view.pose_at(t)
    if pose is None:
        return f"t={t:6.1f} s  waiting for the first pose (the service starts at the first fix)"
    err = view.error_of(pose)
    sig = math.sqrt(max(pose.cov[0], 0) + max(pose.cov[4], 0)) if pose.cov else math.nan
    shown = f"{100 * err:5.1f} cm" if math.isfinite(err) else "   —   "
    return (
        f"t={t:6.1f} s  x={pose.x:7.2f} y={pose.y:6.2f} yaw={math.degrees(pose.yaw):7.1f}°  "
        f"σxy={100 * sig:5.1f} cm  err={shown}  fixes used {view.fixes_used_at(t)}"
    )


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    """Terminate the demo's processes (SIGTERM, then SIGKILL after 10 s)."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()


def _status_period(rate: float) -> float:
    """The service's status period for the demo: one status per simulated second (at most one
    a second, at least twenty), so that each line's fixes-used count is that second's."""
    return min(1.0, max(0.05, 1.0 / rate))


def _sim_args(scenario: str, duration: float, rate: float, robot: str, endpoint: str) -> list[str]:
    """The `vitagloc sim` command line of the demo's simulated robot."""
    return [
        *("sim", "--scenario", scenario, "--duration", str(duration), "--rate", str(rate)),
        *("--robot", robot, "--connect", endpoint),
    ]


def _drain(recorder: Recorder, view: LiveView, timeout: float = 120.0) -> None:
    """Wait until the pose of the last odometry step sent has arrived (or `timeout` s): after
    the simulator exits, the service's last poses are still on their way."""
    odom = recorder.latest.get("odom")
    deadline = time.monotonic() + timeout
    while odom is not None and time.monotonic() < deadline:
        if view.poses and view.poses[-1].t >= odom.t - 1e-6:
            return
        time.sleep(0.02)


LINE_WAIT = 2.0
"""Wall seconds a status line waits for the service's pose and status of its time."""


def _has_reached(view: LiveView, t: float) -> bool:
    """Whether the service's poses and its status have reached simulated time `t` (before the
    first pose there is nothing to wait for)."""
    if not view.poses:
        return True
    newest = view.poses[-1]
    status_t = view.fixes_used[-1][0] if view.fixes_used else -math.inf
    return newest.t >= t - 0.05 and status_t >= t - 0.05


def _follow(sim: subprocess.Popen[bytes], recorder: Recorder, view: LiveView, wait: float) -> None:
    """Print one status line per simulated second until the simulator exits (or `wait` s):
    each once the truth, the pose and the service's status of that second have arrived (or
    LINE_WAIT s have passed), so that its numbers are those of that second."""
    next_t = 1.0
    deadline = time.monotonic() + wait
    waiting_since: float | None = None
    while time.monotonic() < deadline:
        done = sim.poll() is not None
        if done:
            _drain(recorder, view)
        truth = recorder.latest.get("sim/truth")
        t_now = truth.t if truth else 0.0
        while next_t <= t_now + 0.05:  # sensor clocks carry small offsets
            now = time.monotonic()
            waiting_since = now if waiting_since is None else waiting_since
            if not (done or _has_reached(view, next_t) or now - waiting_since > LINE_WAIT):
                break
            print(_status_line(next_t, view), flush=True)
            next_t += 1.0
            waiting_since = None
        if done:
            return
        time.sleep(0.02)


def demo_certificates(ca_dir: Path, out_dir: Path, robot: str) -> dict[str, Path]:
    """Issue the demo's nodes from a fleet CA into `out_dir`: the service, the simulator of
    `robot` and the demo's own viewer (a client), each with the roster that lists all three."""
    dirs = {"serve": out_dir / "service", "sim": out_dir / "sim", "view": out_dir / "view"}
    issue_node(ca_dir, dirs["serve"], "service", days=2)
    issue_node(ca_dir, dirs["sim"], "sim", robot, days=2)
    issue_node(ca_dir, dirs["view"], "client", "demo", days=2)
    for d in dirs.values():
        shutil.copyfile(ca_dir / ROSTER, d / ROSTER)
    return dirs


def _view_settings(endpoint: str, zenoh_config: str | None, view_dir: Path | None) -> ZenohSettings:
    """The demo's own session: plain, or the viewer's certificate under the secure profile."""
    if view_dir is None:
        return ZenohSettings(connect=(endpoint,), config_file=zenoh_config)
    from vitagloc.config.zenoh_secure import load_secure

    secure = load_secure(view_dir)
    return ZenohSettings(
        connect=(endpoint,), config_file=zenoh_config, secure=secure.secure, mode=secure.mode
    )


def run_demo(
    out_dir: Path,
    duration: float = 60.0,
    rate: float = 5.0,
    scenario_name: str = "warehouse_loop",
    robot: str = "r1",
    endpoint: str | None = None,
    zenoh_config: str | None = None,
    secure_ca: Path | None = None,
) -> dict[str, Any]:
    """Run the whole demo; return the table rows. Prints one status line per simulated second.
    With `secure_ca` (a fleet CA's directory) every node runs under the secure profile."""
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(scenario_name)
    markers = load_marker_map(scenario.map)
    robot_cfg = load_robot(scenario.robot)
    endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
    extra = ["--zenoh-config", zenoh_config] if zenoh_config else []
    certs = demo_certificates(secure_ca, out_dir / "certs", robot) if secure_ca else None
    if certs is not None:
        endpoint = as_tls(endpoint)
    print(
        f"demo: service and simulator on Zenoh at {endpoint}; {duration:g} s of simulated time "
        f"at {rate:g}× real time; output in {out_dir}/"
        + (f"; secure profile, certificates in {out_dir / 'certs'}/" if certs else ""),
        flush=True,
    )

    def secure(node: str) -> list[str]:
        return ["--secure", str(certs[node])] if certs else []

    log_path = out_dir / "recorded.jsonl"
    serve = vitagloc_process(
        [
            *("serve", "--robot", robot, "--listen", endpoint, *extra, *secure("serve")),
            *("--status-period", f"{_status_period(rate):g}"),
        ],
        out_dir / "serve.log",
    )
    procs = [serve]
    try:
        wait_for_line(out_dir / "serve.log", "ready", serve, 60.0)
        view_dir = certs["view"] if certs else None
        session = open_session(_view_settings(endpoint, zenoh_config, view_dir))
        header = LogHeader(robot=robot, map=map_document(scenario.map))
        recorder = Recorder(session, robot, str(log_path), header)
        view, subs = _subscribe_view(session, robot)
        sim_args = _sim_args(scenario_name, duration, rate, robot, endpoint)
        sim = vitagloc_process([*sim_args, *extra, *secure("sim")], out_dir / "sim.log")
        procs.append(sim)
        _follow(sim, recorder, view, duration / rate + 120.0)
        if sim.returncode not in (0, None):
            raise UserError(
                f"the simulator failed:\n{(out_dir / 'sim.log').read_text(encoding='utf-8')}"
            )
        recorder.close()
        for s in subs:
            s.undeclare()
        session.close()
    finally:
        _stop(procs)
    return summarize(out_dir, log_path, view, markers, robot_cfg)


# The baselines the demo replays from the recorded log: (table label, method, use the IMU).
BASELINES: tuple[tuple[str, Method, bool], ...] = (
    ("dead reckoning, encoders only", Method.DR, False),
    ("dead reckoning, encoders + IMU yaw", Method.DR, True),
    ("reference Kalman filter (kf)", Method.KF, True),
    ("iSAM2, whole history (replay)", Method.ISAM2, True),
    ("batch LM, offline (replay)", Method.BATCH, True),
)
LIVE = "fixed-lag iSAM2, live over Zenoh"
PLOT_COLOURS = {
    BASELINES[0][0]: COLOURS["dr encoders"],
    BASELINES[1][0]: COLOURS["dr"],
    BASELINES[2][0]: COLOURS["kf"],
    BASELINES[3][0]: COLOURS["isam2"],
    BASELINES[4][0]: COLOURS["batch"],
    LIVE: COLOURS["live"],
}
"""Every row of the table in the plot, in its method's colour."""


def _row(rmse: float, worst: float, n: int) -> dict[str, Any]:
    return {"ate_rmse_m": rmse, "ate_max_m": worst, "n_poses": n}


def _replay_baselines(
    log_path: Path, robot_cfg: RobotConfig
) -> tuple[list[Truth], list[float], dict[str, dict[str, Any]], dict[str, list[PoseEstimate]]]:
    """The recorded log's truth and fix stamps, and each baseline's table row and trajectory
    (online; batch: its smoothed one)."""
    header, items, _ = read_log(log_path, warn=lambda _msg: None)
    rows: dict[str, dict[str, Any]] = {}
    online: dict[str, list[PoseEstimate]] = {}
    for label, method, use_imu in BASELINES:
        opts = EstimatorOptions(use_imu=use_imu, covariance=True, covariance_every=10)
        m = run_estimator(method, items, robot_cfg, header.initial, opts)
        rows[label] = _row(m.metrics["ate_rmse_m"], m.metrics["ate_max_m"], m.metrics["n_poses"])
        online[label] = m.online
    truth = [m for m in items if isinstance(m, Truth)]
    return truth, [m.t for m in items if isinstance(m, Fix)], rows, online


def _print_table(rows: dict[str, dict[str, Any]]) -> None:
    print()
    print(f"{'method':<40} {'ATE RMSE [m]':>13} {'ATE max [m]':>12} {'poses':>7}")
    for label, row in rows.items():
        print(
            f"{label:<40} {row['ate_rmse_m']:>13.4f} {row['ate_max_m']:>12.4f} {row['n_poses']:>7}"
        )


def summarize(
    out_dir: Path, log_path: Path, view: LiveView, markers: MarkerMap, robot_cfg: RobotConfig
) -> dict[str, Any]:
    """Replay the recorded log with the baselines, score the live pose stream beside them, print
    the table, and write the plot, the live trajectory (TUM) and the table (JSON)."""
    truth, fixes, rows, trajectories = _replay_baselines(log_path, robot_cfg)
    live = ate(view.poses, truth)
    rows[LIVE] = _row(live.rmse, live.max, len(view.poses))
    shown: dict[str, Sequence[PoseEstimate]] = {**trajectories, LIVE: view.poses}
    write_tum(out_dir / "live_fixed_lag.tum", view.poses)
    plots = plot_comparison(
        out_dir / "demo.png",
        truth,
        shown,
        markers,
        fixes,
        title="vitagloc demo",
        colours=PLOT_COLOURS,
    )
    _print_table(rows)
    print(f"\nplots: {', '.join(str(p) for p in plots)}")
    print(f"log:  {log_path}\nlive poses: {out_dir / 'live_fixed_lag.tum'}")
    write_json(out_dir / "demo.json", rows)
    return rows
