"""The processes of a benchmark: started on chosen cores, ready when they say so, started
together, measured in CPU seconds from /proc, stopped.

A child prints `ready` (or the service's own ready line) on stdout; the bench then writes the
common start time (CLOCK_MONOTONIC) to every child's stdin, so that all of them count from
the same instant.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from vitagloc.errors import UserError


def cpu_sets() -> tuple[set[int] | None, set[int] | None]:
    """(the measured node's cores, the load's cores): the last core alone and the others, or
    (None, None) when there are not two cores to split (nothing is pinned then)."""
    if not hasattr(os, "sched_getaffinity"):
        return None, None
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        return None, None
    return {cores[-1]}, set(cores[:-1])


def core_times(cores: set[int] | None) -> tuple[float, float] | None:
    """(busy, idle) seconds of these cores since boot, from /proc/stat; None without."""
    if not cores:
        return None
    busy = idle = 0.0
    try:
        lines = Path("/proc/stat").read_text().splitlines()
    except OSError:
        return None
    tick = os.sysconf("SC_CLK_TCK")
    for line in lines:
        name, _, rest = line.partition(" ")
        if name.startswith("cpu") and name[3:].isdigit() and int(name[3:]) in cores:
            v = [int(x) for x in rest.split()]
            idle += (v[3] + v[4]) / tick  # idle, iowait
            busy += (sum(v[:8]) - v[3] - v[4]) / tick  # user nice system … irq softirq steal
    return busy, idle


class Child:
    """One process of the bench, its output in a log file."""

    def __init__(self, name: str, argv: Sequence[str], log: Path, cores: set[int] | None) -> None:
        self.name = name
        self.log = log
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        with log.open("w", encoding="utf-8") as fh:
            self.proc = subprocess.Popen(
                list(argv),
                stdin=subprocess.PIPE,
                stdout=fh,
                stderr=subprocess.STDOUT,
                env=env,
                preexec_fn=(lambda: os.sched_setaffinity(0, cores)) if cores else None,
            )

    def wait_ready(self, text: str = "ready", timeout: float = 120.0) -> None:
        """Wait until the child's log shows `text`; UserError if it exits or times out."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log.read_text(encoding="utf-8", errors="replace"):
                return
            if self.proc.poll() is not None:
                raise UserError(f"bench: {self.name} exited early: {self.tail()}")
            time.sleep(0.05)
        raise UserError(f"bench: {self.name} not ready after {timeout:.0f} s (see {self.log})")

    def start(self, t0: float) -> None:
        """Tell the child the common start time."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"{t0!r}\n".encode())
        self.proc.stdin.flush()

    def cpu_seconds(self) -> float | None:
        """User + system CPU of the child so far (every thread), from /proc; None without."""
        try:
            stat = Path(f"/proc/{self.proc.pid}/stat").read_text()
        except OSError:
            return None
        fields = stat[stat.rindex(")") + 2 :].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def wait(self, timeout: float) -> None:
        """Wait for the child to exit by itself; UserError if it fails or hangs."""
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            raise UserError(f"bench: {self.name} did not finish (see {self.log})") from None
        if rc != 0:
            raise UserError(f"bench: {self.name} failed ({rc}): {self.tail()}")

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 10 s."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdin is not None:
            self.proc.stdin.close()

    def tail(self, lines: int = 5) -> str:
        """The last lines of the child's log."""
        text = self.log.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        return " | ".join(text[-lines:])


def python_module(module: str, *args: str) -> list[str]:
    """The command line of `python -m module args` in this interpreter."""
    return [sys.executable, "-m", module, *args]
