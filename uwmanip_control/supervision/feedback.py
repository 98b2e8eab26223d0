"""The feedback watchdog of the controller.  Pure.

Feedback is lost when no valid sample arrived for ``timeout`` [s] of the caller's steady
clock.  ``check`` reports the loss once; the next sample reports the resumption once.
"""

from typing import Optional


class FeedbackMonitor:
    """Watches the time of the last valid sample."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout  # [s]
        self.last: Optional[float] = None  # steady time [s] of the last sample
        self.lost = False
        self.timeouts = 0

    def sample(self, now: float) -> bool:
        """Note a valid sample at ``now`` [s]; True when it ends a loss (restart the law)."""
        self.last = now
        resumed = self.lost
        self.lost = False
        return resumed

    def check(self, now: float) -> bool:
        """Return True once, when the silence at ``now`` [s] first exceeds the timeout."""
        if self.last is None or self.lost:
            return False
        if now - self.last > self.timeout:
            self.lost = True
            self.timeouts += 1
            return True
        return False

    def force_lost(self) -> None:
        """Treat feedback as lost (on stop): no command until the next sample restarts."""
        self.lost = True
