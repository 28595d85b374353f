"""`vitagloc bench service`: the smoothing service's latency and how many robots one core
serves, beside a bare Zenoh echo measured the same way in the same run.

Each run is separate processes on loopback: the node under test (`vitagloc serve`, or the bare
echo of eval/zenoh_echo.py) pinned alone to the last core; on the other cores the load
(eval/service_load.py: N simulated robots at 100 Hz odometry + 100 Hz IMU + 10 Hz fixes, or
without the IMU, one process per `robots_per_load` robots) and the subscriber of the poses
(eval/pose_probe.py).
After a warm-up, a window is measured: the node's CPU, the end-to-end latency (odometry
published → its pose received), delivery, the pose stream's lag and the load's punctuality
(eval/service_metrics.py, where "keeps up" is defined). N = 1 gives the latency; then a
search (doubling, then bisection) finds the largest N that keeps up.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from vitagloc.bus import free_port
from vitagloc.eval.bench_processes import Child, core_times, cpu_sets, python_module
from vitagloc.eval.bench_service_settings import ServiceBenchSettings
from vitagloc.eval.service_cost import ROUND_PERIOD, service_cost
from vitagloc.eval.service_load import PERIOD, ROBOT_PREFIX, Workload, phase, workload
from vitagloc.eval.service_metrics import evaluate

SERVE, ECHO = "serve", "echo"
TAIL = 0.5  # s the load goes on after the window, so that the window's last steps complete
DRAIN = 1.5  # s the subscriber waits after the load for the last poses
# Counters of the service that say it shed load (summed over the robots' last statuses).
SHED = (
    "backlogs_composed",
    "odom_composed_overload",
    "fixes_dropped_overload",
    "imu_thinned_overload",
)


def search_largest(keeps_up: Callable[[int], bool], first: int, top: int, precision: float) -> int:
    """The largest N ≤ `top` for which `keeps_up(N)`, assuming it holds below some N and
    fails above: double from `first`, then bisect until the bracket is narrower than
    `precision` × N (or one robot). 0 when even one robot does not keep up."""
    lo, hi = 0, 0
    n = max(1, min(first, top))
    while True:
        if keeps_up(n):
            lo = n
            if n >= top:
                return lo
            n = min(2 * n, top)
        else:
            hi = n
            break
    while hi - lo > max(1, int(lo * precision)):
        mid = (lo + hi) // 2
        if keeps_up(mid):
            lo = mid
        else:
            hi = mid
    return lo


def _sleep_until(t: float) -> None:
    time.sleep(max(t - time.monotonic(), 0.0))


class ServiceBench:
    """Runs the trials of one `vitagloc bench service` and keeps their results."""

    def __init__(
        self, settings: ServiceBenchSettings, workdir: Path, progress: Callable[[str], None]
    ) -> None:
        self.settings = settings
        self.workdir = workdir
        self.progress = progress
        self.trials: list[dict[str, Any]] = []
        self._workloads: dict[float, Workload] = {}
        self.node_cores, self.load_cores = cpu_sets() if settings.pin else (None, None)

    def workload(self, duration: float) -> Workload:
        """The robots' messages for a run of `duration` s (the load processes make the same)."""
        if duration not in self._workloads:
            self._workloads[duration] = workload(duration, self.settings.seed, self.settings.imu)
        return self._workloads[duration]

    def wait_quiet(self, idle: float = 0.9) -> None:
        """Wait (up to `quiet_wait` s) for a second in which the node's core is `idle` idle:
        the machine is shared, and a run on a busy core measures less than a core."""
        deadline = time.monotonic() + self.settings.quiet_wait
        while time.monotonic() < deadline:
            before, t0 = core_times(self.node_cores), time.monotonic()
            time.sleep(1.0)
            after = core_times(self.node_cores)
            if before is None or after is None:
                return
            if (after[1] - before[1]) / (time.monotonic() - t0) >= idle:
                return

    def trial(self, n: int, node: str, window: float) -> dict[str, Any]:
        """One run of `n` robots against `node` (serve or echo); its results."""
        s = self.settings
        self.wait_quiet()
        d = self.workdir / f"{node}-{n}-{len(self.trials)}"
        d.mkdir()
        duration = s.warmup + window + TAIL
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        if node == SERVE:
            argv = python_module(
                "vitagloc",
                *("serve", "--robots", f"{ROBOT_PREFIX}*", "--listen", endpoint),
                *("--method", s.method),
                *(
                    ()
                    if s.round_period_ms is None
                    else ("--round-period", f"{s.round_period_ms:g}")
                ),
            )
            ready = "vitagloc serve: ready"
        else:
            argv = python_module("vitagloc.eval.zenoh_echo", "--listen", endpoint)
            ready = "ready"
        children = [Child(node, argv, d / f"{node}.log", self.node_cores)]
        n_loads = -(-n // s.robots_per_load)
        try:
            children[0].wait_ready(ready)
            children.append(
                Child(
                    "pose subscriber",
                    python_module(
                        "vitagloc.eval.pose_probe",
                        *("--connect", endpoint, "--until", str(duration + DRAIN)),
                        *("--out", str(d / "poses.npz"), "--counts", str(d / "counts.json")),
                    ),
                    d / "probe.log",
                    self.load_cores,
                )
            )
            for i in range(n_loads):
                first = i * s.robots_per_load
                children.append(
                    Child(
                        f"load {i}",
                        python_module(
                            "vitagloc.eval.service_load",
                            *("--connect", endpoint, "--first", str(first)),
                            *("--count", str(min(s.robots_per_load, n - first))),
                            *("--total", str(n), "--duration", str(duration)),
                            *("--spread", f"{s.spread:g}"),
                            *("--seed", str(s.seed), "--out", str(d / f"load{i}.npy")),
                            *(() if s.imu else ("--no-imu",)),
                        ),
                        d / f"load{i}.log",
                        self.load_cores,
                    )
                )
            for c in children[1:]:
                c.wait_ready()
            t0 = time.monotonic() + 0.5
            for c in children[1:]:
                c.start(t0)
            _sleep_until(t0 + s.warmup)
            cpu0, core0 = [c.cpu_seconds() for c in children], core_times(self.node_cores)
            wall0 = time.monotonic()
            _sleep_until(t0 + s.warmup + window)
            cpu1, core1 = [c.cpu_seconds() for c in children], core_times(self.node_cores)
            wall1 = time.monotonic()
            for c in children[1:]:
                c.wait(timeout=duration + DRAIN + 120.0)
        finally:
            for c in reversed(children):
                c.stop()
        cores = [
            None if a is None or b is None else (b - a) / (wall1 - wall0)
            for a, b in zip(cpu0, cpu1, strict=True)
        ]
        w = self.workload(duration)
        sent = np.concatenate([np.load(d / f"load{i}.npy") for i in range(n_loads)])
        phases = np.array([phase(r, n, s.spread) for r in range(n)])
        due = t0 + w.offset[None, :] + phases[:, None]
        with np.load(d / "poses.npz") as z:
            receipts = {k: z[k] for k in ("robot", "t", "recv")}
        window_t = (t0 + s.warmup, t0 + s.warmup + window)
        result = evaluate(w.stream, w.stamp, due, sent, receipts, window_t, s.criteria)
        counts = json.loads((d / "counts.json").read_text(encoding="utf-8"))["counts"]
        share = _core_share(core0, core1, cores[0], wall1 - wall0)
        others = share["core_others"]
        contested = others is not None and others > s.criteria.others
        result.update(
            contested=contested,
            counts=bool(result["load_on_time"]) and not contested,
            node=node,
            window_s=window,
            node_cores=None if cores[0] is None else round(cores[0], 3),
            **share,
            load_cores=None if None in cores[1:] else round(sum(c or 0.0 for c in cores[1:]), 3),
            load_processes=n_loads,
            shed={k: counts.get(k, 0) for k in SHED} if node == SERVE else None,
        )
        self.trials.append(result)
        self.progress(trial_line(result))
        return result

    def measured(self, n: int, node: str, window: float) -> dict[str, Any]:
        """A trial, repeated (up to `attempts` runs in all) while it does not count: the load
        was late or the node's core was busy with other processes. The last one is taken, and
        the report says whether it counts."""
        for _ in range(self.settings.attempts - 1):
            r = self.trial(n, node, window)
            if r["counts"]:
                return r
            time.sleep(2.0)
        return self.trial(n, node, window)

    def keeps_up(self, n: int) -> bool:
        """The service at `n` robots (and the bare echo beside it, if asked): kept up?"""
        r = self.measured(n, SERVE, self.settings.window)
        if self.settings.echo:
            self.trial(n, ECHO, self.settings.window)  # the peer, once: it is not searched
        return bool(r["verdict"] == "keeps up")


def _core_share(
    before: tuple[float, float] | None,
    after: tuple[float, float] | None,
    node: float | None,
    wall: float,
) -> dict[str, float | None]:
    """How the node's core was used over the window: idle, and busy with other processes
    than the node (the machine is shared: such a run measured less than a core)."""
    if before is None or after is None or node is None:
        return {"core_idle": None, "core_others": None}
    busy, idle = after[0] - before[0], after[1] - before[1]
    return {
        "core_idle": round(idle / wall, 3),
        "core_others": round(max(busy / wall - node, 0.0), 3),
    }


def cost_line(c: dict[str, Any]) -> str:
    """The in-process figures in one line."""
    u, g = c["us_per_message"], c["collector"]
    return (
        f"in process ({c['robots']} robots × {c['duration_s']:g} s, no Zenoh): "
        f"{u['whole']:.1f} µs CPU per message = decode {u['decode']:.1f} + estimator "
        f"{u['estimate']:.1f} + encode {u['encode']:.1f} + service {u['service']:.1f}; "
        f"{c['robots_per_core_in_process']:g} robots per core before Zenoh; the estimator "
        f"solving every key as it is made: {u['estimate_solving_every_key']:.1f} µs "
        f"(×{u['estimate'] / max(u['estimate_solving_every_key'], 1e-9):.2f}); a full pass "
        f"of the garbage collector {g['full_pass_ms']:.1f} ms CPU "
        f"({g['tracked_objects_per_robot']:.0f} objects, {g['full_pass_ms_per_robot']:.2f} ms "
        "per robot)"
    )


def trial_line(r: dict[str, Any]) -> str:
    """One run in one line."""
    e, c, lag = r["e2e_ms"], r["e2e_from_completing_ms"], r["lag_ms"]
    cores = "   -" if r["node_cores"] is None else f"{r['node_cores']:4.2f}"
    return (
        f"{r['robots']:5d} {r['node']:>5} {cores} {r['messages_per_s']:8.0f} "
        f"{_ms(e['p50'])}/{_ms(e['p99'])} {_ms(c['p50'])}/{_ms(c['p99'])} "
        f"{100 * r['delivered']:7.2f} % {_ms(lag['max'])} {_ms(r['load_late_ms']['p99'])} "
        f"{_share(r['core_others'])}  {r['verdict']}{_flags(r)}"
    )


def _share(v: float | None) -> str:
    return "   -" if v is None else f"{v:4.2f}"


def _flags(r: dict[str, Any]) -> str:
    """Why a run does not count, if it does not."""
    why = [
        w for w, bad in (("load late", not r["load_on_time"]), ("contested", r["contested"])) if bad
    ]
    return f" (does not count: {', '.join(why)})" if why else ""


def _ms(v: float | None) -> str:
    return "     -" if v is None else f"{v:6.2f}"


HEADER = (
    "    N  node cores    msg/s  e2e p50/p99 ms  from completing  delivered  lag max ms  "
    "load late p99 ms  others  verdict"
)


def _find(trials: list[dict[str, Any]], n: int, node: str) -> dict[str, Any] | None:
    found = [t for t in trials if t["robots"] == n and t["node"] == node]
    return found[-1] if found else None


def _pair(serve: dict[str, Any] | None, echo: dict[str, Any] | None) -> str:
    """The service's figures at one N beside the echo's."""
    if serve is None:
        return "not measured"
    e = serve["e2e_ms"]
    text = (
        f"service {serve['node_cores']} core, e2e p50 {e['p50']} / p99 {e['p99']} ms{_flags(serve)}"
    )
    if echo is not None:
        b = echo["e2e_ms"]
        text += (
            f"; bare Zenoh echo {echo['node_cores']} core, p50 {b['p50']} / p99 {b['p99']} ms"
            f"{_flags(echo)}"
        )
    return text


def bench_service(
    settings: ServiceBenchSettings, progress: Callable[[str], None] = print
) -> dict[str, Any]:
    """N = 1 for latency, then the search for the largest N that keeps up; the report."""
    s = settings
    with tempfile.TemporaryDirectory(prefix="vitagloc-bench-service-") as tmp:
        bench = ServiceBench(s, Path(tmp), progress)
        tick = ROUND_PERIOD if s.round_period_ms is None else s.round_period_ms / 1e3
        where = (
            f"node on core {sorted(bench.node_cores)}, load on cores {sorted(bench.load_cores)}"
            if bench.node_cores and bench.load_cores
            else "nothing pinned (fewer than two cores)"
        )
        progress(
            f"bench service: method {s.method}; a robot = 100 Hz odometry + "
            f"{'100 Hz IMU + ' if s.imu else ''}10 Hz fixes (odometry period "
            f"{1e3 * PERIOD:g} ms), starts up to {s.spread:g} s apart; service rounds "
            f"{1e3 * tick:g} ms; {where}; "
            f"warm-up {s.warmup:g} s, "
            f"window {s.window:g} s (N = 1: {s.latency_window:g} s)"
        )
        progress(f"criteria: {s.criteria.describe()}; CPU: {cpu_model()}")
        cost = service_cost(
            s.in_process_robots,
            s.in_process_duration,
            s.method,
            tick=tick,
            imu=s.imu,
            spread=s.spread,
        )
        progress(cost_line(cost))
        progress(HEADER)
        one = bench.measured(1, SERVE, s.latency_window)
        one_echo = bench.measured(1, ECHO, s.latency_window)
        best = search_largest(bench.keeps_up, s.first, s.max_robots, s.precision)
        trials = bench.trials
    above = sorted({t["robots"] for t in trials if t["node"] == SERVE and t["robots"] > best})
    p99 = one["e2e_ms"]["p99"]
    verdict = {
        "robots_per_core": best,
        "robots_per_core_asked": 50,
        "robots_per_core_goal": 200,
        "robots_per_core_met": best >= 50,
        "n1_e2e_p99_ms": p99,
        "n1_e2e_p99_asked_ms": 5.0,
        "n1_e2e_p99_met": p99 is not None and p99 <= 5.0,
        "runs": sum(t["node"] == SERVE for t in trials),
        "runs_not_counted": sum(t["node"] == SERVE and not t["counts"] for t in trials),
        "robots_per_core_by_cpu": _by_cpu(_find(trials, best, SERVE)),
        "cpu_over_echo": echo_ratio(_find(trials, best, SERVE), _find(trials, best, ECHO)),
    }
    progress(f"N = 1: {_pair(one, one_echo)} (asked p99 ≤ 5 ms: {_met(verdict['n1_e2e_p99_met'])})")
    progress(
        f"robots per service core: {best} keep up (asked ≥ 50: "
        f"{_met(verdict['robots_per_core_met'])}; goal ≥ 200); at {best}: "
        f"{_pair(_find(trials, best, SERVE), _find(trials, best, ECHO))}"
    )
    at_best = _find(trials, best, SERVE)
    if at_best is not None and verdict["robots_per_core_by_cpu"] is not None:
        progress(
            f"by CPU time: {best} robots took {at_best['node_cores']} core, "
            f"so one core's worth is {verdict['robots_per_core_by_cpu']} robots at that cost per "
            "robot (an extrapolation, less sensitive to a shared core than the search)"
        )
    if verdict["cpu_over_echo"] is not None:
        progress(
            f"against bare Zenoh: at {best} robots the service takes {verdict['cpu_over_echo']}× "
            "the echo's CPU (a ratio, which carries to another machine; robots per core do not)"
        )
    if above:
        first_fail = _find(trials, above[0], SERVE)
        assert first_fail is not None
        progress(
            f"at {above[0]}: {first_fail['verdict']}, delivered "
            f"{100 * first_fail['delivered']:.1f} %, lag max {first_fail['lag_ms']['max']} ms, "
            f"shed {first_fail['shed']}{_flags(first_fail)}"
        )
    if verdict["runs_not_counted"]:
        progress(
            f"{verdict['runs_not_counted']} of {verdict['runs']} service runs do not count even "
            f"after {s.attempts} attempts (a shared machine): their figures are shown as measured"
        )
    return {
        "target": "service",
        "settings": {k: v for k, v in asdict(s).items() if k != "criteria"},
        "criteria": asdict(s.criteria),
        "criteria_text": s.criteria.describe(),
        "cpu": cpu_model(),
        "node_cores": sorted(bench.node_cores) if bench.node_cores else None,
        "load_cores": sorted(bench.load_cores) if bench.load_cores else None,
        "in_process": cost,
        "n1": {"serve": one, "echo": one_echo},
        "verdict": verdict,
        "trials": trials,
    }


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The machine's CPU model, for the report: robots per core depend on the machine (the
    same commit kept up with 46 on one machine of a kind and 58 on another)."""
    try:
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            if line.startswith("model name") and ":" in line:
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def echo_ratio(serve: dict[str, Any] | None, echo: dict[str, Any] | None) -> float | None:
    """The service's CPU per robot over the bare Zenoh echo's at the same N: the figure that
    carries from one machine to another, where robots per core do not."""
    if serve is None or echo is None or not serve["node_cores"] or not echo["node_cores"]:
        return None
    return round(float(serve["node_cores"]) / float(echo["node_cores"]), 2)


def _by_cpu(r: dict[str, Any] | None) -> int | None:
    """Robots one core would serve at the per-robot CPU cost of a run that kept up."""
    if r is None or not r["node_cores"]:
        return None
    return int(r["robots"] / r["node_cores"])


def _met(ok: bool) -> str:
    return "met" if ok else "not met"
