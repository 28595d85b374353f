"""When the service thread waits out a round (nodes/round_pacer.py), on made-up clocks."""

from __future__ import annotations

from vitagloc.nodes.round_pacer import RoundPacer

PERIOD = 0.003


def _sleeps(rate: float, seconds: float, per_round: float = 50e-6) -> list[float]:
    """The pacer's sleeps for one message every 1/`rate` s, each round `per_round` s long
    (rounds start when a message comes or when the last sleep ends)."""
    pacer, sleeps, t = RoundPacer(PERIOD), [], 0.0
    next_msg = 0.0
    while t < seconds:
        t = max(t, next_msg)
        messages = 0
        while next_msg <= t:  # what came meanwhile, taken in this round
            messages += 1
            next_msg += 1.0 / rate
        rest = pacer.rest(t, t + per_round, messages)
        sleeps.append(rest)
        t += per_round + rest
    return sleeps


def test_one_robot_is_answered_at_once() -> None:
    # One robot: 100 Hz odometry + 100 Hz IMU heading, fewer than one message a round period.
    assert not any(_sleeps(206.0, 2.0))


def test_a_fleet_is_served_in_rounds() -> None:
    # Fifty robots: 5500 messages a second, every round after the first window (20 ms, 110
    # rounds of one message each) waits.
    sleeps = _sleeps(5500.0, 2.0)
    assert not any(sleeps[:100])
    after = sleeps[120:]
    assert all(s > 0.0 for s in after)
    assert sum(after) > 1.5  # most of the time waiting, not waking for each message


def test_a_fleet_that_goes_quiet_is_answered_at_once_again() -> None:
    pacer = RoundPacer(PERIOD)
    t = 0.0
    for _ in range(300):  # 20 messages a round of 0.1 ms, 30 ms of them
        t += pacer.rest(t, t + 1e-4, 20) + 1e-4
    assert pacer.loaded
    t += 1.0  # a second of silence, then single messages 50 ms apart
    rests = []
    for _ in range(5):
        rests.append(pacer.rest(t, t + 1e-4, 1))
        t += 0.05
    assert rests == [0.0] * 5 and not pacer.loaded
