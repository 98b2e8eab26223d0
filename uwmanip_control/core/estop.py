"""The emergency stop's latch on the arm's side.  Pure.

``emergency_stop`` (std_msgs/Bool, latched) is the operator's demand.  The arm's side (the
serial driver, or the mock) latches a stop the moment the demand turns true, or its own
``~/estop`` service is called, and keeps it until ``~/release`` is called *while the demand
is false*: a stop never ends by itself, and never while someone still demands it.
"""

from typing import Optional, Tuple


class EstopLatch:
    """``active`` from the first demand (or trigger) until an accepted ``release``."""

    def __init__(self) -> None:
        self.demand = False  # the emergency_stop topic's latest value
        self.active = False  # the latched stop
        self.engagements = 0
        self.reason = ''

    def on_demand(self, value: bool) -> Optional[str]:
        """Take the topic's value; 'engaged' when this latches a stop."""
        self.demand = bool(value)
        if self.demand:
            return self.trigger('the emergency_stop topic is true')
        return None

    def trigger(self, why: str) -> Optional[str]:
        """Latch a stop now; 'engaged' unless one was latched already."""
        if self.active:
            return None
        self.active = True
        self.engagements += 1
        self.reason = why
        return 'engaged'

    def release(self) -> Tuple[bool, str]:
        """End the latched stop, unless the demand is still true: (done, message)."""
        if self.demand:
            return False, 'refused: the emergency_stop topic is still true'
        if not self.active:
            return True, 'no emergency stop was latched'
        self.active = False
        return True, 'emergency stop released: the servos hold until the next command'
