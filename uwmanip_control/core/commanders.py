"""One commander at a time.  Pure.

Two controllers on the same command topic would alternate their torques on the actuators
every sample.  The arm's side (the driver, the mock) counts the publishers of its command
topic; while there is more than one it refuses every command and holds position, and it
resumes only when one remains.
"""

from typing import Optional


class CommanderGuard:
    """Tracks the publisher count of the command topic; ``allows`` is False in a conflict."""

    def __init__(self) -> None:
        self.publishers = 0
        self.conflict = False
        self.conflicts = 0  # times a second commander appeared

    @property
    def allows(self) -> bool:
        return not self.conflict

    def update(self, publishers: int) -> Optional[str]:
        """Take the current publisher count; 'conflict' or 'resolved' when that changes."""
        self.publishers = publishers
        if publishers > 1 and not self.conflict:
            self.conflict = True
            self.conflicts += 1
            return 'conflict'
        if publishers <= 1 and self.conflict:
            self.conflict = False
            return 'resolved'
        return None
