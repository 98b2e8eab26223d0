"""Mapping a message's joint names onto the node's joint order.  Pure.

Messages name their joints (sensor_msgs/JointState.name, JointTrajectory.joint_names) in any
order and may carry extra joints; the node works in the order of its ``joints`` parameter.
The index of each name list is cached (name lists repeat on every message).
"""

from typing import Dict, List, Optional, Sequence, Tuple

from uwmanip_control.core.rejects import Rejected

CACHE_SIZE = 64  # distinct name lists remembered
MAX_NAMES = 64  # a message naming more joints than this is refused without a look


class JointMap:
    """Indices of ``joints`` in a message's name list."""

    def __init__(self, joints: Sequence[str], reason: str = 'unknown_joint_names') -> None:
        self.joints: List[str] = list(joints)
        self.reason = reason  # Rejected.reason when the names do not fit
        self._cache: Dict[Tuple[str, ...], Optional[List[int]]] = {}

    def index(self, names: Sequence[str]) -> List[int]:
        """Find the position in ``names`` of each of our joints.

        Raises Rejected when one is missing, a name repeats, or the list is implausibly long.
        """
        if len(names) > MAX_NAMES:
            raise Rejected(self.reason, f'{len(names)} joint names (at most {MAX_NAMES})')
        key = tuple(names)
        idx = self._cache.get(key, False)
        if idx is False:
            pos: Optional[Dict[str, int]] = {}
            for i, n in enumerate(names):
                if n in pos:
                    pos = None
                    break
                pos[n] = i
            idx = None if pos is None or any(j not in pos for j in self.joints) \
                else [pos[j] for j in self.joints]
            if len(self._cache) >= CACHE_SIZE:
                self._cache.clear()
            self._cache[key] = idx
        if idx is None:
            raise Rejected(self.reason, f'names {list(names)} lack {self.joints} or repeat')
        return idx
