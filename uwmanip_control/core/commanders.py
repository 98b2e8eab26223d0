"""One commander at a time.  Pure.

Two controllers on the same command topic would alternate their torques on the actuators
every sample.  The arm's side (the driver, the mock) watches two signals:

* the publisher count of its command topic: more than one is a conflict;
* the command rate against its own state rate: a commander answers each state sample once,
  so over a window of RATE_WINDOW_S more than RATE_FACTOR commands per state sample (plus
  RATE_SLACK for start-up bursts) means a second commander the graph does not show (one
  behind a relay, or a node whose publisher is not yet discovered).  The bound must hold
  over the last window and over the last two together: a lone commander that stalled
  answers the samples it missed in a burst in the next window (a 0.8 s stall at 51 Hz: 91
  commands in one window after 11 in the one before), yet over both it sent no more than
  one per sample.  A second commander that keeps publishing exceeds both.

While either signal holds it refuses every command and holds position; it resumes only when
both have cleared: one publisher and, over a whole window, a command rate within the bound.
Times are the caller's steady clock [s]; the counters are safe to call from any thread.
"""

import threading
from typing import Optional

RATE_WINDOW_S = 1.0  # [s] commands and state samples are compared over this window
RATE_FACTOR = 1.5  # [commands per state sample] above this (plus the slack): a second commander
RATE_SLACK = 10  # [commands per window] allowance for bursts (start-up, a late executor)


class CommanderGuard:
    """Tracks the command topic's publishers and command rate; ``allows`` is False in a conflict.

    ``on_state`` for each state sample the arm publishes, ``on_command`` for each command
    received (refused ones included), ``update`` periodically with the publisher count.
    """

    def __init__(self, window: float = RATE_WINDOW_S, factor: float = RATE_FACTOR,
                 slack: int = RATE_SLACK) -> None:
        self.window = window
        self.factor = factor
        self.slack = slack
        self.publishers = 0
        self.conflict = False
        self.conflicts = 0  # times a conflict began
        self.reason = ''  # why the current (or last) conflict began
        self.command_rate_hz = 0.0  # over the last whole window
        self.state_rate_hz = 0.0
        self._rate_conflict = False
        self._commands = 0
        self._states = 0
        self._window_start: Optional[float] = None
        self._previous = (0, 0)  # (commands, states) of the window before the last
        self._count_lock = threading.Lock()

    @property
    def allows(self) -> bool:
        return not self.conflict

    def on_state(self, samples: int = 1) -> None:
        """Count state samples published."""
        with self._count_lock:
            self._states += samples

    def on_command(self) -> bool:
        """Count one command received; True if it may reach the actuators."""
        with self._count_lock:
            self._commands += 1
        return not self.conflict

    def _close_window(self, now: float) -> None:
        if self._window_start is None:
            self._window_start = now
            with self._count_lock:
                self._commands = self._states = 0
            return
        span = now - self._window_start
        if span < self.window:
            return
        with self._count_lock:
            commands, states = self._commands, self._states
            self._commands = self._states = 0
        self._window_start = now
        self.command_rate_hz = commands / span
        self.state_rate_hz = states / span
        both = (commands + self._previous[0], states + self._previous[1])
        self._previous = (commands, states)
        self._rate_conflict = (commands > self.factor * states + self.slack and
                               both[0] > self.factor * both[1] + self.slack)

    def update(self, publishers: int, now: float) -> Optional[str]:
        """Take the publisher count at ``now`` [s]; 'conflict' or 'resolved' when that changes."""
        self.publishers = publishers
        self._close_window(now)
        conflict = publishers > 1 or self._rate_conflict
        if conflict and not self.conflict:
            self.conflict = True
            self.conflicts += 1
            if publishers > 1:
                self.reason = f'{publishers} publishers on the command topic'
            else:
                self.reason = (f'commands at {self.command_rate_hz:.0f} Hz against '
                               f'{self.state_rate_hz:.0f} Hz of state samples')
            return 'conflict'
        if not conflict and self.conflict:
            self.conflict = False
            return 'resolved'
        return None
