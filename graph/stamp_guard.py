"""The robot's clock as its messages tell it: stamps that jump far ahead, or back.

Sensor stamps come from the robot's own clock, so the service never compares them with its
own: an offset between robot and server does not matter. What does matter is a stamp that
does not continue the robot's timeline: one message stamped far in the future (a glitch that
would make every later message look late), or stamps that start again near zero (the robot
or its drivers restarted). Both look the same at first, so such a message is held, not
judged: if the robot's timeline goes on without it for `confirm` seconds, it was a glitch and
is dropped; if instead more messages continue *its* timeline for `confirm` seconds, the clock
really jumped, and the held messages are handed back as a new base (ahead: the robot was
silent; behind: it restarted, and the caller starts its estimator again from its last pose).

All of it is decided by stamps and arrival order alone, so a replay of the same messages in
the same order decides the same.
"""

from __future__ import annotations

import enum
from collections import Counter
from dataclasses import dataclass, field

from vitagloc.messages import Measurement


class Verdict(enum.Enum):
    """What to do with one message."""

    ACCEPT = "accept"  # feed it
    HOLD = "hold"  # kept back: it may start a new base
    REBASE = "rebase"  # the clock jumped: feed `Decision.held` (restart first if `behind`)
    DROP = "drop"  # neither base: counted


@dataclass(frozen=True)
class Decision:
    """The verdict on one message, and for a rebase the messages of the new base in order."""

    verdict: Verdict
    held: tuple[Measurement, ...] = ()
    behind: bool = False  # a rebase to earlier stamps (a restart)


ACCEPTED = Decision(Verdict.ACCEPT)  # immutable: one for every message accepted


@dataclass(frozen=True)
class StampLimits:
    """How far a stamp may stray before it is held (seconds of robot time)."""

    ahead: float = 1.0  # past the newest stamp of any stream
    behind: float = 0.25  # before the same stream's newest stamp (fixes: `fix_behind`)
    fix_behind: float = 5.0  # a camera's fixes may come late, and from several cameras
    confirm: float = 0.5  # robot time a new base must span (and the old one must go on)
    confirm_count: int = 3  # messages a new base must hold at least
    hold_max: int = 10_000  # messages held at most (the oldest go first)


@dataclass
class _Cluster:
    """Held messages that continue one another: a candidate new base."""

    first: float
    newest: float
    base_now: float  # the old base's newest stamp when the first was held
    messages: list[Measurement] = field(default_factory=list)


class StampGuard:
    """Judges each message's stamp against the robot's timeline so far."""

    def __init__(self, limits: StampLimits | None = None) -> None:
        self.limits = limits or StampLimits()
        self.now: float | None = None  # newest accepted stamp, any stream
        self.newest: dict[str, float] = {}  # newest accepted stamp per message kind
        self.counts: Counter[str] = Counter()
        self._held: _Cluster | None = None

    @property
    def holding(self) -> int:
        """How many messages are held."""
        return len(self._held.messages) if self._held else 0

    def check(self, m: Measurement) -> Decision:
        """The verdict on `m`, which arrived after every message checked before it."""
        now = self.now
        if now is None:
            return self._accept(m)
        # whether it strays, and else `_accept`, inline: this runs for every message
        lim, t, kind = self.limits, m.t, m.kind
        last = self.newest.get(kind)
        if t > now + lim.ahead or (
            last is not None and t < last - (lim.fix_behind if kind == "fix" else lim.behind)
        ):
            return self._hold(m)
        if t > now:
            self.now = t
        if last is None or t > last:
            self.newest[kind] = t
        if self._held is not None:
            self._expire()
        return ACCEPTED

    def _accept(self, m: Measurement) -> Decision:
        t, now = m.t, self.now
        if now is None or t > now:
            self.now = t
        last = self.newest.get(m.kind)
        if last is None or t > last:
            self.newest[m.kind] = t
        return ACCEPTED

    def _expire(self) -> None:
        """Drop the held messages once the old base has gone on for `confirm` without them."""
        c = self._held
        if c is not None and self.now is not None and self.now - c.base_now >= self.limits.confirm:
            ahead = c.first > c.base_now
            self.counts["stamps_ahead_dropped" if ahead else "stamps_behind_dropped"] += len(
                c.messages
            )
            self._held = None

    def _hold(self, m: Measurement) -> Decision:
        lim = self.limits
        assert self.now is not None
        c = self._held
        if c is None:
            c = self._held = _Cluster(m.t, m.t, self.now)
        elif not (c.first - lim.fix_behind <= m.t <= c.newest + lim.ahead):
            self.counts["stamps_stray_dropped"] += 1  # fits neither base
            return Decision(Verdict.DROP)
        c.messages.append(m)
        c.first, c.newest = min(c.first, m.t), max(c.newest, m.t)
        if len(c.messages) > lim.hold_max:
            del c.messages[0]
            self.counts["stamps_held_overflow"] += 1
        if c.newest - c.first >= lim.confirm and len(c.messages) >= lim.confirm_count:
            return self._rebase(c)
        return Decision(Verdict.HOLD)

    def _rebase(self, c: _Cluster) -> Decision:
        behind = c.first < c.base_now
        self.counts["clock_restarts" if behind else "clock_jumps_ahead"] += 1
        self._held = None
        self.now = None
        self.newest = {}
        for m in c.messages:
            self._accept(m)
        return Decision(Verdict.REBASE, tuple(c.messages), behind)
