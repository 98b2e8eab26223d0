"""Rejected inputs: one exception with a reason code, and a counter that throttles logs.  Pure.

Every input a node refuses (a malformed message, an implausible value) raises ``Rejected``
with a short machine-readable ``reason`` (the diagnostics key ``rejected_<reason>``) and a
human ``detail``.  ``RejectLog`` counts them by reason and says when a log line is due, at
most once per ``period`` seconds of the caller's clock per reason.
"""

import math
from typing import Dict, Optional

MAX_DETAIL = 200  # [characters] a rejection's detail is cut to this in logs


class Rejected(ValueError):
    """An input the node refuses; ``reason`` is a counter key, ``detail`` says why."""

    def __init__(self, reason: str, detail: str) -> None:
        if len(detail) > MAX_DETAIL:
            detail = detail[:MAX_DETAIL - 3] + '...'
        super().__init__(f'{reason}: {detail}')
        self.reason = reason
        self.detail = detail


class RejectLog:
    """Counts rejections by reason; ``record`` returns a log line when one is due."""

    def __init__(self, period: float = 2.0) -> None:
        self.period = period  # [s] at most one log line per reason per period
        self.counts: Dict[str, int] = {}
        self._last_log: Dict[str, float] = {}

    def record(self, err: Rejected, now: float) -> Optional[str]:
        """Count ``err`` at time ``now`` [s]; the text to log, or None while throttled."""
        reason = err.reason
        self.counts[reason] = self.counts.get(reason, 0) + 1
        if now - self._last_log.get(reason, -math.inf) >= self.period:
            self._last_log[reason] = now
            return f'rejected message ({reason}, {self.counts[reason]} so far): {err.detail}'
        return None

    @property
    def total(self) -> int:
        return sum(self.counts.values())
