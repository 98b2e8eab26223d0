"""The simulated gripper (RSF-11B on a worm gear): travels at a fixed speed to its target.

Pure.  An object between the jaws (``object_at`` [rad], the position where they meet it;
None: nothing there) stops a closing gripper there, short of its target, as a real grip
does: the host then sees it stall.  Closing is the direction of increasing position
(``gripper_open`` 0 to ``gripper_closed`` 1.5 rad in the shipped driver parameters).
"""

from typing import Optional

SPEED = 1.0  # [rad/s] the gripper's travel speed


class GripperPlant:
    """The gripper's position [rad], moving towards ``target`` while ``enabled``."""

    def __init__(self, object_at: Optional[float] = None) -> None:
        self.position = 0.0
        self.target = 0.0
        self.enabled = False
        self.object_at = object_at

    def step(self, dt: float) -> None:
        """Move for ``dt`` [s]."""
        if not self.enabled:
            return
        move = SPEED * dt
        new = self.position + max(-move, min(move, self.target - self.position))
        if self.object_at is not None and self.position <= self.object_at < new:
            new = self.object_at  # the jaws closed on the object
        self.position = new
