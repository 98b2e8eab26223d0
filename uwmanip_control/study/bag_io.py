"""Read a rosbag2 (MCAP or sqlite3, from ``ros2 bag record`` or any writer) into a Recording.

Only the standard topics are read, under an optional namespace ``ns``:

  <ns>/joint_states                     sensor_msgs/JointState (required)
  <ns>/reference                        trajectory_msgs/JointTrajectory
  <ns>/<controller>/reference           trajectory_msgs/JointTrajectory (the law's)
  <ns>/<controller>/torque_applied      sensor_msgs/JointState
  <ns>/<controller>/parameters          rcl_interfaces/ParameterEvent (every value)

Every failure is a ``BagError`` whose message names the bag and what is wrong.
"""

from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from uwmanip_control.study.recording import Recording, Series
from uwmanip_control.supervision.reference import arrived_ahead

# rcl_interfaces/msg/ParameterType -> the ParameterValue field holding it
_VALUE_FIELDS = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                 5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                 8: 'double_array_value', 9: 'string_array_value'}


# The type each topic read must have (rosbags' names).
TYPES = {'states': 'sensor_msgs/msg/JointState',
         'reference': 'trajectory_msgs/msg/JointTrajectory',
         'law_reference': 'trajectory_msgs/msg/JointTrajectory',
         'torque': 'sensor_msgs/msg/JointState', 'parameters': 'rcl_interfaces/msg/ParameterEvent'}


class BagError(ValueError):
    """A bag that cannot be read or lacks what the analysis needs."""

    def __init__(self, bag: str, what: str) -> None:
        super().__init__(f'{bag}: {what}')
        self.bag = bag
        self.what = what


def _topic(ns: str, name: str) -> str:
    ns = '/' + ns.strip('/') if ns.strip('/') else ''
    return f'{ns}/{name}'


def parameter_values(event) -> Dict[str, Any]:
    """{name: value} of a ParameterEvent's ``new_parameters`` (arrays as lists)."""
    out: Dict[str, Any] = {}
    for p in event.new_parameters:
        field = _VALUE_FIELDS.get(int(p.value.type))
        if field is None:
            continue
        v = getattr(p.value, field)
        out[p.name] = v.tolist() if isinstance(v, np.ndarray) else \
            (list(v) if isinstance(v, (list, tuple)) else v)
    return out


def _stamp(item) -> float:
    """Header stamp [s] of a (log time [s], message) pair; the log time for a zero stamp."""
    log_time, msg = item
    st = msg.header.stamp
    return st.sec + st.nanosec * 1e-9 if (st.sec or st.nanosec) else log_time


def _rows(rows: List[Tuple[float, List[float]]], what: str, n: int) -> Series:
    good = [(t, v) for t, v in rows if len(v) == n]
    t = np.array([r[0] for r in good], dtype=float)
    order = np.argsort(t, kind='stable')
    values = np.array([r[1] for r in good], dtype=float).reshape(len(good), n)
    return Series(t[order], {what: values[order]})


def read_bag(bag: str, ns: str = '', controller: str = 'controller') -> Recording:
    """Read ``bag`` (a rosbag2 folder, or a file inside one) into a Recording."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    path = Path(bag)
    if path.is_file():
        path = path.parent
    if not path.exists():
        raise BagError(bag, 'no such bag')
    topics = {'states': _topic(ns, 'joint_states'), 'reference': _topic(ns, 'reference'),
              'law_reference': _topic(ns, f'{controller}/reference'),
              'torque': _topic(ns, f'{controller}/torque_applied'),
              'parameters': _topic(ns, f'{controller}/parameters')}
    by_topic = {v: k for k, v in topics.items()}
    raw: Dict[str, List] = {k: [] for k in topics}
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            conns = [c for c in reader.connections if c.topic in by_topic]
            present = {c.topic for c in conns}
            if topics['states'] not in present:
                have = ', '.join(sorted({c.topic for c in reader.connections})) or 'no topics'
                raise BagError(bag, f'no {topics["states"]} (sensor_msgs/JointState) in the '
                               f'bag; it has {have}')
            for conn in conns:
                want = TYPES[by_topic[conn.topic]]
                if conn.msgtype != want:
                    raise BagError(bag, f'{conn.topic} is {conn.msgtype}, not {want}')
            for conn, log_ns, data in reader.messages(connections=conns):
                raw[by_topic[conn.topic]].append((log_ns * 1e-9,
                                                  reader.deserialize(data, conn.msgtype)))
    except BagError:
        raise
    except Exception as err:  # noqa: B902 - rosbags, its YAML and the codecs raise many kinds
        what = str(err).split('\n', 1)[0][:200]
        raise BagError(bag, f'cannot be read ({type(err).__name__}: {what}); truncated or '
                       'corrupted?') from None
    return _recording(bag, raw, topics)


def _recording(bag: str, raw: Dict[str, List], topics: Dict[str, str]) -> Recording:
    states = raw['states']
    if not states:
        raise BagError(bag, f'{topics["states"]} holds no messages (an empty bag?)')
    joints = _joints(bag, raw, topics)
    n = len(joints)
    st: List[Tuple[float, List[float], List[float], Optional[List[float]]]] = []
    skipped = 0
    for item in states:
        m = item[1]
        names = list(m.name)
        if len(m.position) != len(names) or any(j not in names for j in joints):
            skipped += 1  # another device's JointState (the gripper's), or malformed
            continue
        idx = [names.index(j) for j in joints]
        vel = [float(m.velocity[i]) for i in idx] if len(m.velocity) == len(names) else [0.0] * n
        eff = [float(m.effort[i]) for i in idx] if len(m.effort) == len(names) else None
        st.append((_stamp(item), [float(m.position[i]) for i in idx], vel, eff))
    st.sort(key=lambda r: r[0])
    unique = [r for k, r in enumerate(st) if k == 0 or r[0] != st[k - 1][0]]
    duplicates, st = len(st) - len(unique), unique  # one sample recorded twice is one
    t = np.array([r[0] for r in st])
    values = {'position': np.array([r[1] for r in st]).reshape(len(st), n),
              'velocity': np.array([r[2] for r in st]).reshape(len(st), n)}
    if st and all(r[3] is not None for r in st):
        values['effort'] = np.array([r[3] for r in st]).reshape(len(st), n)
    rec = Recording(joints, Series(t, values))
    rec.reference = _reference(raw['reference'], joints, full=True)
    rec.law_reference = _reference(raw['law_reference'], joints, full=False)
    if raw['torque']:
        rows = [(_stamp(it), _ordered(it[1].name, it[1].effort, joints)) for it in raw['torque']]
        rec.torque = _rows([r for r in rows if r[1] is not None], 'effort', n)
    for log_time, ev in raw['parameters']:
        values = parameter_values(ev)
        if 'law' in values:
            stamp = ev.stamp.sec + ev.stamp.nanosec * 1e-9
            rec.parameters.append((stamp if stamp else log_time, values))
    if not raw['reference'] and not raw['law_reference']:
        rec.notes.append(f'no {topics["reference"]} or {topics["law_reference"]}')
    if skipped:
        rec.notes.append(f'{skipped} {topics["states"]} messages without {joints} skipped')
    if duplicates:
        rec.notes.append(f'{duplicates} duplicated samples (the same stamp) counted once')
    return rec


def _joints(bag: str, raw: Dict[str, List], topics: Dict[str, str]) -> List[str]:
    """Return the arm's joints, in the controller's command order when its parameters are there.

    From the controller's ``joints`` parameter, else the reference's joint names, else the
    name set most joint_states messages carry (a gripper's JointState on the same topic
    is another device's); refused, naming both, when the joints are not all carried or the
    reference names others.
    """
    counts: Dict[Tuple[str, ...], int] = {}
    for _, m in raw['states']:
        counts[tuple(m.name)] = counts.get(tuple(m.name), 0) + 1
    carried = {name for names in counts for name in names}
    events = [parameter_values(ev) for _, ev in raw['parameters']]
    order = next((list(e['joints']) for e in events if 'joints' in e), None)
    ref = next((list(m.joint_names) for _, m in raw['reference'] + raw['law_reference']
                if m.joint_names), None)
    joints = order or ref or list(max(counts, key=counts.get))
    if not joints:
        raise BagError(bag, f'the {topics["states"]} messages name no joints')
    seen = ', '.join(str(list(k)) for k in counts)
    missing = [j for j in joints if j not in carried]
    if missing:
        raise BagError(bag, f'{"the controller" if order else "the reference"} names joints '
                       f'{joints}, but {topics["states"]} carries {seen}: {missing} never')
    if ref is not None and any(j not in ref for j in joints):
        raise BagError(bag, f'{topics["reference"]} names joints {ref}, {topics["states"]} '
                       f'carries {seen}: they do not match')
    return joints


def _ordered(names, values, joints: List[str]) -> Optional[List[float]]:
    names = list(names)
    if len(values) != len(names) or any(j not in names for j in joints):
        return None
    return [float(values[names.index(j)]) for j in joints]


def _reference(msgs: List, joints: List[str], full: bool) -> Optional[Series]:
    rows = []
    for item in msgs:
        m = item[1]
        for pt in m.points:  # each at the stamp plus its time_from_start, as the controller
            p = _ordered(m.joint_names, pt.positions, joints)
            if p is None:
                continue
            v = _ordered(m.joint_names, pt.velocities, joints) or [0.0] * len(joints)
            a = _ordered(m.joint_names, pt.accelerations, joints) or [0.0] * len(joints)
            ahead = pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 if full else 0.0
            t = _stamp(item) + ahead
            rows.append((t, p, v, a, arrived_ahead(t, item[0]), item[0]))
    if not rows:
        return None
    rows.sort(key=lambda r: r[0])
    n = len(joints)
    t = np.array([r[0] for r in rows])
    values = {'position': np.array([r[1] for r in rows]).reshape(len(rows), n)}
    if full:
        values['velocity'] = np.array([r[2] for r in rows]).reshape(len(rows), n)
        values['acceleration'] = np.array([r[3] for r in rows]).reshape(len(rows), n)
        values['ahead'] = np.array([r[4] for r in rows], dtype=bool).reshape(len(rows), 1)
        values['received'] = np.array([r[5] for r in rows]).reshape(len(rows), 1)
    return Series(t, values)
