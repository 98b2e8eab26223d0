"""One commander at a time.  Pure.

Two controllers on the same command topic would alternate their torques on the actuators
every sample.  The arm's side (the driver, the mock) watches two signals:

* the publisher count of its command topic: more than one is a conflict;
* the commands' publication sequence numbers (each publisher numbers its messages 1, 2,
  3, ...; the middleware hands the number over with each message): one publisher's only
  ever increase, whatever its rate, while two interleaved go back at almost every message.
  SEQUENCE_REGRESSIONS or more in a window of WINDOW_S are a second commander the graph
  does not show yet (a node whose publisher is not yet discovered); one is a commander
  that restarted.  A single commander at any steady rate is accepted (ros2_control's
  manager at 100 Hz against the link's 53 Hz of states): the link conflates what it
  cannot send.  Two commanders merged behind one relay publisher are not seen.

While either signal holds it refuses every command and holds position; it resumes only when
both have cleared: one publisher, and a whole window without such regressions.  The
command and state rates are kept for the diagnostics.  Times are the caller's steady clock
[s]; the counters are safe to call from any thread.
"""

import threading
from typing import Optional

WINDOW_S = 1.0  # [s] sequence regressions are counted, and the rates measured, over this
SEQUENCE_REGRESSIONS = 2  # in one window: a second commander (one alone: a restart)


class CommanderGuard:
    """Tracks the command topic's publishers and sequence numbers (``allows``: no conflict).

    ``on_state`` for each state sample the arm publishes, ``on_command`` for each command
    received (refused ones included) with its publication sequence number, ``update``
    periodically with the publisher count.
    """

    def __init__(self, window: float = WINDOW_S,
                 regressions: int = SEQUENCE_REGRESSIONS) -> None:
        self.window = window
        self.regressions = regressions
        self.publishers = 0
        self.conflict = False
        self.conflicts = 0  # times a conflict began
        self.reason = ''  # why the current (or last) conflict began
        self.command_rate_hz = 0.0  # over the last whole window
        self.state_rate_hz = 0.0
        self._seq_conflict = False
        self._last_seq: Optional[int] = None
        self._regressions = 0  # in the window under way
        self._commands = 0
        self._states = 0
        self._window_start: Optional[float] = None
        self._count_lock = threading.Lock()

    @property
    def allows(self) -> bool:
        return not self.conflict

    def on_state(self, samples: int = 1) -> None:
        """Count state samples published."""
        with self._count_lock:
            self._states += samples

    def on_command(self, seq: Optional[int] = None) -> bool:
        """Count one command received; True if it may reach the actuators.

        ``seq``: its publication sequence number, when the middleware gives one.
        """
        with self._count_lock:
            self._commands += 1
            if seq is not None:
                if self._last_seq is not None and seq <= self._last_seq:
                    self._regressions += 1
                self._last_seq = seq
        return not self.conflict

    def _close_window(self, now: float) -> None:
        if self._window_start is None:
            self._window_start = now
            with self._count_lock:
                self._commands = self._states = self._regressions = 0
            return
        span = now - self._window_start
        if span < self.window:
            return
        with self._count_lock:
            commands, states, regressions = self._commands, self._states, self._regressions
            self._commands = self._states = self._regressions = 0
        self._window_start = now
        self.command_rate_hz = commands / span
        self.state_rate_hz = states / span
        self._seq_conflict = regressions >= self.regressions

    def update(self, publishers: int, now: float) -> Optional[str]:
        """Take the publisher count at ``now`` [s]; 'conflict' or 'resolved' when that changes."""
        self.publishers = publishers
        self._close_window(now)
        with self._count_lock:  # a second commander shows within the window under way
            running = self._regressions >= self.regressions
        conflict = publishers > 1 or self._seq_conflict or running
        if conflict and not self.conflict:
            self.conflict = True
            self.conflicts += 1
            if publishers > 1:
                self.reason = f'{publishers} publishers on the command topic'
            else:
                self.reason = ('commands from two publishers (their sequence numbers '
                               'interleave)')
            return 'conflict'
        if not conflict and self.conflict:
            self.conflict = False
            return 'resolved'
        return None
