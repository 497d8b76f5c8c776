"""One retry policy for a device that went away during a capture (the arm's link, the camera).

As bluesky's suspenders keep "wait until the device is back" out of plan code, the capture
engine hands a reconnect attempt to :meth:`RetryPolicy.retry` and only words the outcome. The
policy tries at once, then pauses ``backoff_s`` seconds, doubling after every failed try up to
``backoff_max_s``, and gives up when the next pause would end more than ``budget_s`` seconds
after the device was first seen down. Times are seconds on ``clock`` (``time.monotonic`` unless
a test gives its own, with a ``sleep`` that advances it).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from armcal.core.errors import DeviceError


@dataclass(frozen=True)
class RetryOutcome:
    """How a retry ended.

    Attributes:
        recovered: an attempt succeeded.
        attempts: tries made, the successful one included.
        waited_s: seconds from the device first seen down to the end (success or giving up).
        last_error: the last attempt's DeviceError (the first cause when none failed).
    """

    recovered: bool
    attempts: int
    waited_s: float
    last_error: Exception


@dataclass(frozen=True)
class RetryPolicy:
    """Retry budget and backoff, seconds (see the module docstring).

    Attributes:
        budget_s: give up when the next pause would end past this, counted from the moment the
            device was first seen down.
        backoff_s: first pause between attempts.
        backoff_max_s: the pause doubles after each failed attempt, up to this.
        clock: monotonic seconds now.
        sleep: pause for the given seconds.
    """

    budget_s: float
    backoff_s: float
    backoff_max_s: float
    clock: Callable[[], float] = field(default=time.monotonic, compare=False, repr=False)
    sleep: Callable[[float], None] = field(default=time.sleep, compare=False, repr=False)

    def pauses(self) -> Iterator[float]:
        """The pauses after each failed attempt: ``backoff_s``, doubling, capped."""
        delay = self.backoff_s
        while True:
            yield delay
            delay = min(2 * delay, self.backoff_max_s)

    def retry(self, attempt: Callable[[], object], down_since: float, cause: Exception, *,
              give_up_on: tuple[type[Exception], ...] = ()) -> RetryOutcome:
        """Call ``attempt`` until it returns without a DeviceError or the budget is spent.

        ``down_since`` is the ``clock`` time the device was first seen down, ``cause`` the
        error that showed it. A DeviceError from ``attempt`` is a failed try; one of
        ``give_up_on`` (e.g. SafetyError: the device answers, but a person must act) and any
        other exception propagate at once.
        """
        attempts, last, pauses = 0, cause, self.pauses()
        while True:
            attempts += 1
            try:
                attempt()
            except give_up_on:
                raise
            except DeviceError as exc:
                last = exc
            else:
                return RetryOutcome(True, attempts, self.clock() - down_since, last)
            pause = next(pauses)
            waited = self.clock() - down_since
            if waited + pause > self.budget_s:
                return RetryOutcome(False, attempts, waited, last)
            self.sleep(pause)
