"""The settings of `vitagloc bench service` and its criteria for "keeps up", without imports:
the CLI's help reads the defaults from here."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Criteria:
    """When a run "keeps up": every odometry step of the window got its own pose (nothing
    composed or lost), the pose stream never lagged the newest odometry by more than
    `max_lag` of robot time. A run does not count when the load did not publish on time or
    when other processes took more than `others` of the node's core (the machine is shared)."""

    delivered: float = 0.995  # share of the window's odometry steps with a pose of their own
    max_lag: float = 0.1  # s of robot time: newest odometry stamp sent − newest pose's t
    load_late_p99: float = 0.01  # s (one odometry period): publish time − due time, p99
    others: float = 0.1  # share of the node's core busy with other processes

    def describe(self) -> str:
        """The criteria in one line, for the report."""
        return (
            f"keeps up = ≥ {100 * self.delivered:g} % of the window's odometry steps get their "
            f"own pose, the pose stream's lag (newest odometry stamp sent − newest pose t "
            f"received) stays ≤ {1e3 * self.max_lag:g} ms of robot time; a run does not count "
            f"(and is repeated) when the load publishes late (p99 > "
            f"{1e3 * self.load_late_p99:g} ms) or other processes take more than "
            f"{100 * self.others:g} % of the node's core"
        )


@dataclass(frozen=True)
class ServiceBenchSettings:
    """What `vitagloc bench service` runs."""

    warmup: float = 5.0  # s before the window: robots appear, start at their fixes
    window: float = 10.0  # s measured, for each N of the search
    latency_window: float = 20.0  # s measured at N = 1
    first: int = 8  # the search's first N after N = 1
    max_robots: int = 256  # the search stops here
    precision: float = 0.05  # bisection until the bracket is this narrow (relative)
    robots_per_load: int = 100  # robots per load process
    seed: int = 1
    method: str = "fixed-lag"
    echo: bool = True  # measure the bare Zenoh echo at every N too
    imu: bool = True  # the robots send 100 Hz IMU heading beside odometry and fixes
    round_period_ms: float | None = None  # `serve --round-period`; None: serve's default
    spread: float = 1.0  # s between robots' starts at most (eval/service_load.py, `phase`)
    attempts: int = 2  # runs of one N at most while they do not count
    quiet_wait: float = 20.0  # s at most before a run, waiting for the node's core to be idle
    in_process_robots: int = 10  # the in-process part (eval/service_cost.py)
    in_process_duration: float = 8.0
    pin: bool = True
    criteria: Criteria = field(default_factory=Criteria)
