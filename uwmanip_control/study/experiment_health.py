"""What ``uwmanip-experiment`` decides about the running stack.  Pure: no rclpy, no clock.

The experiment reads the graph and the diagnostics; this judges them: whether the stack is
healthy, why not, and during a run whether a condition that appeared after the check has
lasted ``wait`` [s] (a steady time passed in).

A stack is judged from
* ``statuses``: the last diagnostics status by name (``'/ns/node: what'``), a ``Status``;
* ``publishers``: the nodes (``'/ns/name'``) that publish ``joint_states``.
"""

from typing import Dict, List, Mapping, NamedTuple, Optional, Sequence

ARM_STATUS = ('servo link', 'mock arm')  # the driver is the arm's side when both run


class Status(NamedTuple):
    """One diagnostics status: its name, at ERROR or not, and its message."""

    name: str
    error: bool
    message: str


class StackHealth:
    """The health rules of the experiment, for the stack under namespace ``ns``."""

    def __init__(self, ns: str, wait: float) -> None:
        """Judge the stack under ``ns`` ('' or '/name'); ``wait`` [s] for what may come late."""
        self.ns = ns
        self.wait = wait
        self._since: Dict[str, Optional[float]] = {'silent': None, 'error': None}

    def status(self, statuses: Mapping[str, Status], what: str) -> Optional[Status]:
        """Return the status of ``what`` ('controller', 'mock arm', ...) in our namespace."""
        for name, st in statuses.items():
            if name.startswith(f'{self.ns}/') and name.endswith(f': {what}'):
                return st
        return None

    def arms(self, statuses: Mapping[str, Status]) -> Dict[str, Status]:
        """Return the arm-side statuses seen, by what they are, the driver's first."""
        out = {}
        for what in ARM_STATUS:
            st = self.status(statuses, what)
            if st is not None:
                out[what] = st
        return out

    def unreported(self, statuses: Mapping[str, Status], publishers: Sequence[str]
                   ) -> List[str]:
        """Return the joint_states publishers with no arm status seen (sorted).

        A driver just started has its publisher before its first diagnostics; until it
        reports, the stack cannot be judged (a driver without its device reports ERROR).
        """
        suffixes = tuple(f': {a}' for a in ARM_STATUS)
        seen = {name.rsplit(': ', 1)[0] for name in statuses if name.endswith(suffixes)}
        return sorted(set(publishers) - seen)

    def arm_errors(self, statuses: Mapping[str, Status]) -> List[str]:
        """Return 'NAME reports ERROR: MESSAGE' for each arm-side status at ERROR."""
        return [f'{st.name} reports ERROR: {st.message}'
                for st in self.arms(statuses).values() if st.error]

    def silent_message(self, silent: Sequence[str]) -> str:
        """Say which joint_states publishers reported no arm status in time."""
        return (f'{", ".join(silent)} publish{"es" if len(silent) == 1 else ""} '
                f'{self.ns}/joint_states but reported no arm status within {self.wait:g} s: '
                'a second arm or driver on the topic?')

    def healthy(self, statuses: Mapping[str, Status], publishers: Sequence[str]) -> bool:
        """Return True when the controller and the arm report, neither at ERROR, all known."""
        ctrl, arms = self.status(statuses, 'controller'), self.arms(statuses)
        return ctrl is not None and bool(arms) and not ctrl.error and \
            not next(iter(arms.values())).error and not self.unreported(statuses, publishers)

    def refusal(self, statuses: Mapping[str, Status], publishers: Sequence[str]) -> str:
        """Return why the stack may not run an experiment ('' when it may)."""
        ctrl, arms = self.status(statuses, 'controller'), self.arms(statuses)
        if ctrl is None:
            return (f'no diagnostics from {self.ns}/controller within {self.wait:g} s: is '
                    'the stack running (ros2 run uwmanip controller, trajectory and '
                    'mock_hardware or serial_driver) in this ROS_DOMAIN_ID?')
        if not arms:
            return (f'no diagnostics from the arm (mock_hardware or serial_driver) within '
                    f'{self.wait:g} s')
        if ctrl.error:
            return f'{ctrl.name} reports ERROR: {ctrl.message}'
        errors = self.arm_errors(statuses)
        if errors:
            return errors[0]
        silent = self.unreported(statuses, publishers)
        if silent:
            return self.silent_message(silent)
        return ''

    def watch(self, now: float, statuses: Mapping[str, Status],
              publishers: Sequence[str]) -> str:
        """During a run: why to stop it at steady time ``now`` [s] ('' to go on).

        DDS can discover a node after the check passed (on a loaded host the experiment
        once recorded the mock beside a second publisher); such a publisher, or an arm-side
        ERROR delivered only now (a driver without its device), gets ``wait`` to clear.
        """
        silent = self.unreported(statuses, publishers)
        if self._lasting('silent', bool(silent), now):
            return self.silent_message(silent)
        errors = self.arm_errors(statuses)
        if self._lasting('error', bool(errors), now):
            return errors[0]
        return ''

    def _lasting(self, key: str, present: bool, now: float) -> bool:
        """Track when a condition began; True once it has lasted ``wait``."""
        if not present:
            self._since[key] = None
            return False
        if self._since[key] is None:
            self._since[key] = now
        return now - self._since[key] >= self.wait
