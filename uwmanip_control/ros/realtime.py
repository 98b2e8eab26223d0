"""Real-time scheduling for the threads that need it."""

import os

from rclpy.node import Node


def raise_thread_priority(node: Node, priority: int, what: str) -> bool:
    """Put the calling thread on SCHED_FIFO at ``priority`` (0 = leave it alone).

    Needs CAP_SYS_NICE or an rtprio limit (as ros2_control's control thread does); without
    them it warns and the thread keeps normal scheduling.
    """
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as err:
        node.get_logger().warning(f'cannot use SCHED_FIFO priority {priority} for {what} '
                                  f'({err}); it runs at normal priority')
        return False
    node.get_logger().info(f'{what} at SCHED_FIFO priority {priority}')
    return True
