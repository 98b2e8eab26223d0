"""Rejected inputs: one exception with a reason code, and a counter that throttles logs.  Pure.

Every input a node refuses (a malformed message, an implausible value) raises ``Rejected``
with a short machine-readable ``reason`` (the diagnostics key ``rejected_<reason>``) and a
human ``detail``.  ``RejectLog`` counts them by reason and queues a log line at most once per
``period`` seconds of the caller's clock per reason; the pure layers queue their other lines
there too (``note``), and the node logs whatever ``drain`` returns.
"""

import math
from typing import Dict, List, Optional, Tuple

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
    """Counts rejections by reason and queues the (level, text) lines the node should log."""

    def __init__(self, period: float = 2.0) -> None:
        self.period = period  # [s] at most one log line per reason per period
        self.counts: Dict[str, int] = {}
        self._last_log: Dict[str, float] = {}
        self._lines: List[Tuple[str, str]] = []

    def refuse(self, err: Rejected, now: float) -> Rejected:
        """Count ``err`` at time ``now`` [s], queue its line when due; return it to raise."""
        text = self.record(err, now)
        if text is not None:
            self._lines.append(('warn', text))
        return err

    def note(self, level: str, text: str) -> None:
        """Queue a line to log; level: info | warn | error."""
        self._lines.append((level, text))

    def drain(self) -> List[Tuple[str, str]]:
        """(level, text) lines queued since the last call."""
        out, self._lines = self._lines, []
        return out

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
