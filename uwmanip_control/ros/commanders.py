"""The arm side's commander watch: core.commanders.CommanderGuard wired to a node's graph."""

import time
from typing import Any, Callable, Dict, Tuple

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from uwmanip_control.core.commanders import CommanderGuard

COMMAND_TOPIC = 'effort_controller/commands'
CHECK_PERIOD_S = 0.1  # [s] how often the command topic's publishers are counted


class CommanderWatch:
    """Counts the publishers of ``COMMAND_TOPIC`` every CHECK_PERIOD_S (steady clock).

    On a conflict it calls ``hold()`` once and logs an error saying ``held`` (what the arm
    does now); commands stay refused (``guard.on_command`` is False) until it is resolved.
    """

    def __init__(self, node: Node, hold: Callable[[], None], held: str) -> None:
        self.guard = CommanderGuard()
        self._node = node
        self._hold = hold
        self._held = held
        node.create_timer(CHECK_PERIOD_S, self.check,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def check(self) -> None:
        g = self.guard
        event = g.update(self._node.count_publishers(COMMAND_TOPIC), time.monotonic())
        if event == 'conflict':
            self._hold()
            self._node.get_logger().error(f'a second commander: {g.reason}; {self._held}, '
                                          'refusing all commands until one remains')
        elif event == 'resolved':
            self._node.get_logger().info('one commander again: commands accepted')

    def report(self, values: Dict[str, Any], level: str, message: str) -> Tuple[str, str]:
        """Add the guard's diagnostics to ``values``; the (level, message) in force."""
        g = self.guard
        values['commanders'] = g.publishers
        values['commander_conflicts'] = g.conflicts
        values['command_rate_hz'] = g.command_rate_hz
        if g.conflict:
            return 'error', f'a second commander ({g.reason}): holding, commands refused'
        return level, message
