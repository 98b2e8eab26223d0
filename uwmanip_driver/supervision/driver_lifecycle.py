"""The serial driver's managed-node rules (ROS 2 lifecycle), pure: states in, decisions out.

The driver is a ``rclpy.lifecycle`` node.  Its primary states mean, on the board's word:

- ``unconfigured``: the port is closed; nothing is read or sent.
- ``inactive``: the port is open and the board answered VERSION with a protocol this
  driver speaks; ``joint_states`` and ``servo_modes`` are published; no COMMAND goes out
  (the servos are disabled, or hold after ``deactivate``).
- ``active``: the operator enabled the arm on this link and STATE confirmed it; COMMANDs go
  out while the board accepts them (an emergency stop or a servo fault refuses them, and the
  node stays active, as the servos report holding).

``StartPolicy`` is where ``autostart`` takes the node at start, and ``active_lost`` and
``needs_person`` what ends ``active`` on its own.  Times ``now`` [s] are the caller's
steady clock.
"""

import enum
from typing import Optional

from uwmanip_driver.link.serial_transport import Backoff


class Lifecycle(str, enum.Enum):
    """The primary states of a managed node (lifecycle_msgs/State labels)."""

    UNCONFIGURED = 'unconfigured'
    INACTIVE = 'inactive'
    ACTIVE = 'active'
    FINALIZED = 'finalized'


class Transition(str, enum.Enum):
    """The transitions the driver takes on its own (lifecycle_msgs/Transition labels)."""

    CONFIGURE = 'configure'
    ACTIVATE = 'activate'


AUTOSTART_CHOICES = (Lifecycle.UNCONFIGURED.value, Lifecycle.INACTIVE.value,
                     Lifecycle.ACTIVE.value)


class StartPolicy:
    """Bring the node to ``target`` once, at start; then the operator or a manager decides.

    Configure is tried again after each failure (the board may be powered after the
    computer), at the transport's backoff.  Activate is tried once: an arm outside its
    limits or an emergency stop stays disabled until a person looks.  The policy ends once
    the target is reached, once activate was tried, or as soon as the node is seen in a
    state the policy did not lead it to (someone else drove it).
    """

    def __init__(self, target: str, backoff: Backoff) -> None:
        self.target = Lifecycle(target)
        self._backoff = backoff
        self._next_try = -float('inf')
        self.done = self.target is Lifecycle.UNCONFIGURED

    def step(self, state: Lifecycle, now: float) -> Optional[Transition]:
        """Return the transition to trigger at ``now``, or None."""
        if self.done:
            return None
        if state is self.target or state not in (Lifecycle.UNCONFIGURED, Lifecycle.INACTIVE):
            self.done = True
            return None
        if state is Lifecycle.INACTIVE:
            self.done = True  # activate once, whatever it answers
            return Transition.ACTIVATE
        if now < self._next_try:
            return None
        self._next_try = now + self._backoff.next_delay()
        return Transition.CONFIGURE
