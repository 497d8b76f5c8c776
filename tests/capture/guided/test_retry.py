"""The retry policy on a fake clock: backoff doubling to its cap, the budget counted from the
moment the device was first seen down, and which errors are retried."""

from __future__ import annotations

import pytest

from armcal.capture.guided.retry import RetryPolicy
from armcal.core.errors import DeviceError, InputError, LinkLostError, SafetyError


class FakeClock:
    """Monotonic seconds that move only when the policy sleeps (or a test says so)."""

    def __init__(self, now: float = 100.0):
        self.now = now
        self.pauses: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.pauses.append(seconds)
        self.now += seconds


def _policy(clock: FakeClock, budget_s: float, backoff_s: float = 0.5,
            backoff_max_s: float = 2.0) -> RetryPolicy:
    return RetryPolicy(budget_s, backoff_s, backoff_max_s, clock=clock, sleep=clock.sleep)


def _failing(n_failures: int, calls: list[int]):
    def attempt() -> None:
        calls.append(1)
        if len(calls) <= n_failures:
            raise LinkLostError(f"still down (try {len(calls)})")
    return attempt


def test_pauses_double_up_to_the_cap():
    pauses = RetryPolicy(30.0, 0.5, 2.0).pauses()
    assert [next(pauses) for _ in range(6)] == [0.5, 1.0, 2.0, 2.0, 2.0, 2.0]


def test_the_budget_is_spent_after_n_tries_with_doubling_backoff():
    clock, calls = FakeClock(), []
    out = _policy(clock, budget_s=5.0).retry(_failing(100, calls), clock(),
                                             DeviceError("gone"))
    # tries at 0, 0.5, 1.5, 3.5 s; the pause after the 4th (2 s) would end at 5.5 s > 5 s
    assert clock.pauses == [0.5, 1.0, 2.0]
    assert (out.recovered, out.attempts, out.waited_s) == (False, 4, 3.5)
    assert str(out.last_error) == "still down (try 4)" and len(calls) == 4


def test_a_pause_that_ends_exactly_at_the_budget_is_taken():
    clock, calls = FakeClock(), []
    out = _policy(clock, budget_s=3.5).retry(_failing(100, calls), clock(), DeviceError("gone"))
    assert clock.pauses == [0.5, 1.0, 2.0] and out.attempts == 4 and not out.recovered


def test_the_budget_counts_from_when_the_device_was_first_seen_down():
    clock, calls = FakeClock(), []
    down_since = clock() - 4.0  # an earlier outage at this pose already used 4 s
    out = _policy(clock, budget_s=5.0).retry(_failing(100, calls), down_since,
                                             DeviceError("gone"))
    assert clock.pauses == [0.5] and out.attempts == 2 and out.waited_s == 4.5


def test_recovery_reports_the_tries_and_the_time_since_down():
    clock, calls = FakeClock(), []
    out = _policy(clock, budget_s=30.0).retry(_failing(2, calls), clock(), DeviceError("gone"))
    assert (out.recovered, out.attempts, out.waited_s) == (True, 3, 1.5)
    assert clock.pauses == [0.5, 1.0]


def test_success_at_the_first_try_does_not_pause():
    clock = FakeClock()
    cause = DeviceError("gone")
    out = _policy(clock, budget_s=0.0).retry(lambda: None, clock(), cause)
    assert (out.recovered, out.attempts, out.waited_s, out.last_error) == (True, 1, 0.0, cause)
    assert clock.pauses == []


def test_a_zero_budget_tries_once():
    clock, calls = FakeClock(), []
    out = _policy(clock, budget_s=0.0).retry(_failing(100, calls), clock(), DeviceError("gone"))
    assert (out.recovered, out.attempts) == (False, 1) and clock.pauses == []


def test_give_up_on_and_non_device_errors_propagate_at_once():
    clock = FakeClock()

    def blocked() -> None:
        raise SafetyError("protective stop is active")

    with pytest.raises(SafetyError, match="protective stop"):
        _policy(clock, 30.0).retry(blocked, clock(), DeviceError("gone"),
                                   give_up_on=(SafetyError,))

    def broken() -> None:
        raise InputError("not a device fault")

    with pytest.raises(InputError):
        _policy(clock, 30.0).retry(broken, clock(), DeviceError("gone"))
    assert clock.pauses == []
    # without give_up_on a SafetyError is a DeviceError like any other: retried
    out = _policy(clock, 1.0).retry(blocked, clock(), DeviceError("gone"))
    assert not out.recovered and out.attempts == 2
