"""The mock arm's runtime: the arm, its simulated clock and the one place that steps it.

Shared by the mock's three modes (real time, lockstep, the firmware on a pty), each of which
only decides *when* to step.  Simulated time is ``steps * dt`` [s] from the start (or the
last reset); every access goes through ``lock``, so a mode's thread and the node's
callbacks never see half a step.
"""

import math
import threading
from typing import Callable, List, Sequence, Tuple

from uwmanip_control.core.hardware import N_JOINTS
from uwmanip_control.core.rejects import Rejected, RejectLog
from uwmanip_driver.mock.gripper_plant import GripperPlant
from uwmanip_driver.mock.mock_arm import MockArm, MockSettings


class MockRuntime:
    """A MockArm and its simulated clock."""

    def __init__(self, arm: MockArm) -> None:
        self.arm = arm
        self.dt = arm.dt  # [s] plant step
        self.lock = threading.RLock()
        self.steps = 0
        self.late = 0  # real-time ticks that ran more than periodic.LATE_S late
        self.rejects = RejectLog()
        self.gripper = GripperPlant()  # stepped here on topics; the firmware steps it on a pty

    @property
    def sim_time(self) -> float:
        """Simulated time [s]."""
        return self.steps * self.dt

    def command(self, tau: Sequence[float], now: float = 0.0) -> None:
        """Take a torque command [N m] received now (at the current simulated time).

        Raises Rejected for a command of the wrong length or with NaN/Inf, counted in
        ``rejects`` by reason; ``now`` [s] (the caller's steady clock) throttles the log.
        """
        data = list(tau)
        err = None
        if len(data) != N_JOINTS:
            err = Rejected('wrong_length', f'{len(data)} values, expected {N_JOINTS}')
        elif not all(isinstance(x, (int, float)) and math.isfinite(x) for x in data):
            err = Rejected('non_finite', 'NaN or Inf in the command')
        if err is not None:
            with self.lock:
                raise self.rejects.refuse(err, now)
        with self.lock:
            self.arm.command(data, self.sim_time)

    def drain_log(self) -> List[Tuple[str, str]]:
        """(level, text) lines to log since the last call."""
        with self.lock:
            return self.rejects.drain()

    def step(self, advance: Callable[[float], None] = None) -> float:
        """Advance one plant step from the current time; return the new time [s].

        ``advance(t)`` replaces the arm's own step (the firmware steps the arm itself).
        """
        with self.lock:
            if advance is None:
                self.arm.step(self.sim_time)
                self.gripper.step(self.dt)
            else:
                advance(self.sim_time)
            self.steps += 1
            return self.sim_time

    def measure(self) -> Tuple[float, List[float], List[float], List[float]]:
        """(sim time [s], q [rad], qd [rad/s], applied torque [N m])."""
        with self.lock:
            q, qd, eff = self.arm.measure()
            return self.sim_time, q, qd, eff

    def reset(self) -> None:
        """Put the arm back to its initial state (the clock runs on)."""
        with self.lock:
            self.arm.reset()

    def reconfigure(self, settings: MockSettings) -> None:
        with self.lock:
            self.arm.reconfigure(settings)
