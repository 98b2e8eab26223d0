"""uwmanip-analyze on bags written by hand from known signals, with no nodes involved.

Each bag holds a 1 kHz run of two joints whose error, reference and torque are known in
closed form, and a law change in the middle: the analysis must give the metrics computed
directly from those arrays, exactly, in MCAP and in sqlite3, and refuse bad bags with one
line and exit code 2.
"""

import json
import math
import os

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from uwmanip_control.core import metrics
from uwmanip_control.study import analyze, bag_io

JOINTS = ['joint1', 'joint2']
T0 = 1000.0  # [s] first stamp
RATE = 1000.0  # [Hz]
DURATION = 4.0  # [s]
SHORT = 0.5  # [s] a bag whose metrics are not the subject
SWITCH = 2.5  # [s] after T0: the law changes from tde_nrlsmc to smc


def _stamp(msg, t: float) -> None:
    ns = int(round(t * 1e9))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)


def _param(name, value):
    if isinstance(value, str):
        v = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    elif isinstance(value, list) and isinstance(value[0], str):
        v = ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY, string_array_value=value)
    elif isinstance(value, list):
        v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=value)
    else:
        v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
    return Parameter(name=name, value=v)


def _event(t: float, law: str, k1: float) -> ParameterEvent:
    ev = ParameterEvent(node='/controller', new_parameters=[
        _param('law', law), _param('joints', JOINTS), _param('k1', k1),
        _param('torque_limits', [28.0, 11.0]),
        _param('feedback_timeout', 0.1), _param('publish_study_topics', 'x')])
    ns = int(round(t * 1e9))
    ev.stamp.sec, ev.stamp.nanosec = divmod(ns, 1_000_000_000)
    return ev


def signals(duration: float = DURATION):
    """Known arrays: t [s], q_ref, q [rad], tau [N m], each (samples, 2), ``duration`` [s]."""
    t = T0 + np.arange(int(duration * RATE)) / RATE
    tr = t - T0
    q_ref = np.stack([0.5 * np.sin(tr), 0.2 * np.sin(tr)], axis=1)
    e = np.stack([0.3 * np.exp(-tr / 0.2) * np.cos(6.0 * tr),
                  -0.1 * np.exp(-tr / 0.4)], axis=1)
    tau = np.stack([10.0 * np.sin(3.0 * tr) + 40.0 * (tr < 0.1), np.cos(5.0 * tr)], axis=1)
    tau[:, 0] = np.clip(tau[:, 0], -28.0, 28.0)  # 100 ms saturated on joint 1
    return t, q_ref, q_ref - e, tau


_DTYPES = {'double': np.float64, 'float': np.float32, 'int64': np.int64, 'int32': np.int32,
           'boolean': np.bool_, 'octet': np.uint8, 'uint8': np.uint8}


def to_store(msg, store):
    """The rosbags typestore twin of an rclpy message (rosbags serialises it exactly).

    rclpy's serialize_message returns its buffer with a few bytes of slack at the end, which
    rosbags' strict reader refuses; messages taken from the wire carry none.
    """
    module = type(msg).__module__.split('.')
    cls = store.types[f'{module[0]}/msg/{type(msg).__name__}']
    fields = {}
    for name, kind in msg.get_fields_and_field_types().items():
        v = getattr(msg, name)
        if kind.startswith('sequence<'):
            inner = kind[len('sequence<'):-1]
            if inner in _DTYPES:
                fields[name] = np.array(list(v), dtype=_DTYPES[inner])
            elif inner == 'string':
                fields[name] = list(v)
            else:
                fields[name] = [to_store(x, store) for x in v]
        elif '/' in kind:
            fields[name] = to_store(v, store)
        elif kind in ('byte', 'octet'):  # rclpy's bytes of length 1, rosbags' int
            fields[name] = v[0]
        else:
            fields[name] = v
    return cls(**fields)


def write_bag(path: str, storage: str = 'mcap', skip=(), states: bool = True,
              states_type: str = 'sensor_msgs/msg/JointState', gripper: bool = False,
              duplicate: bool = False, ref_names=JOINTS, params: bool = True,
              duration: float = DURATION, lead_in: int = 0) -> None:
    """A bag of the known signals; ``gripper``: a gripper's JointState on /joint_states
    first and between; ``duplicate``: every sample recorded twice; ``ref_names``: the
    reference's joint names; ``states_type``: the type /joint_states is declared as;
    ``duration`` [s] of the signals; ``lead_in``: the first reference message carries the
    first ``lead_in`` + 1 points (stamped at the first, each at its time_from_start), as the
    trajectory node's first message with a start_time does."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    t, q_ref, q, tau = signals(duration)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    w = Writer(path, version=9, storage_plugin=plugin)
    w.open()
    conns = {}
    for topic, kind in (('/joint_states', states_type),
                        ('/reference', 'trajectory_msgs/msg/JointTrajectory'),
                        ('/controller/torque_applied', 'sensor_msgs/msg/JointState'),
                        ('/controller/parameters', 'rcl_interfaces/msg/ParameterEvent')):
        if topic not in skip:
            conns[topic] = w.add_connection(topic, kind, typestore=store)

    def put(topic, msg, t_log):
        if topic in conns:
            raw = store.serialize_cdr(to_store(msg, store), conns[topic].msgtype)
            w.write(conns[topic], int(round(t_log * 1e9)), bytes(raw))
    if params:
        put('/controller/parameters', _event(T0 - 1.0, 'tde_nrlsmc', 3.0), T0 - 1.0)
    if states_type != 'sensor_msgs/msg/JointState':
        from std_msgs.msg import Float64MultiArray
        put('/joint_states', Float64MultiArray(data=[1.0]), T0)
        w.close()
        return
    for k in range(len(t) if states else 0):
        if gripper and k % 100 == 0:
            grip = JointState(name=['gripper_joint'], position=[0.5], velocity=[0.0],
                              effort=[0.0])
            _stamp(grip, t[k] - 0.0001)
            put('/joint_states', grip, t[k] - 0.0001)
        if abs(t[k] - (T0 + SWITCH)) < 0.5 / RATE:
            put('/controller/parameters', _event(t[k], 'smc', 8.0), t[k])
        if k == 0 or k > lead_in:
            ref = JointTrajectory(joint_names=list(ref_names), points=[
                _ref_point(q_ref[i], t[i] - T0, t[i] - t[k])
                for i in range(k, (lead_in + 1) if k == 0 else k + 1)])
            _stamp(ref, t[k])
            put('/reference', ref, t[k])
        js = JointState(name=list(reversed(JOINTS)), position=list(q[k][::-1]),
                        velocity=[0.0, 0.0], effort=[0.0, 0.0])  # joints taken by name
        _stamp(js, t[k])
        put('/joint_states', js, t[k])
        if duplicate:
            put('/joint_states', js, t[k])
        ta = JointState(name=JOINTS, effort=list(tau[k]))
        _stamp(ta, t[k])
        put('/controller/torque_applied', ta, t[k])
    w.close()


def _ref_point(p, tr: float, ahead: float) -> JointTrajectoryPoint:
    """The reference's point at profile time ``tr`` [s], ``ahead`` [s] after its stamp."""
    sec, nsec = divmod(int(round(ahead * 1e9)), 1_000_000_000)
    pt = JointTrajectoryPoint(positions=list(p), velocities=[0.5 * math.cos(tr),
                                                             0.2 * math.cos(tr)],
                              accelerations=[-0.5 * math.sin(tr), -0.2 * math.sin(tr)])
    pt.time_from_start.sec, pt.time_from_start.nanosec = sec, nsec
    return pt


def expected():
    """The metrics of each segment computed straight from the known arrays."""
    t, q_ref, q, tau = signals()
    out = []
    for sel in (t < T0 + SWITCH - 0.5 / RATE, t >= T0 + SWITCH - 0.5 / RATE):
        ts = t[sel] - t[sel][0]
        m = metrics.summarise(ts, q_ref[sel], q[sel], tau[sel], JOINTS)
        m['saturation_share'] = [float(np.mean(np.abs(tau[sel][:, j]) >= lim * (1 - 1e-9)))
                                 for j, lim in enumerate((28.0, 11.0))]
        out.append(m)
    return out


@pytest.fixture(scope='module', params=['mcap', 'sqlite3'])
def bag(request, tmp_path_factory):
    path = str(tmp_path_factory.mktemp(request.param) / 'run')
    write_bag(path, request.param)
    return path


def run_json(capsys, *args):
    assert analyze.main([*args, '--json']) == 0
    out = capsys.readouterr().out
    assert out.count('\n') == 1  # exactly one object
    return json.loads(out)


def test_known_signals_give_the_known_metrics_exactly(bag, capsys):
    runs = run_json(capsys, bag)['runs']
    assert [(r['segment'], r['law']) for r in runs] == [(0, 'tde_nrlsmc'), (1, 'smc')]
    assert runs[0]['parameters']['k1'] == 3.0 and runs[1]['parameters']['k1'] == 8.0
    assert runs[1]['t_start_s'] == pytest.approx(T0 + SWITCH, abs=1e-6)
    for r, want in zip(runs, expected()):
        assert r['bag'] == bag
        for got_j, want_j in zip(r['joints'], want['joints']):
            assert got_j['name'] == want_j['name']
            for key in ('rise_time_s', 'overshoot_rad', 'rmse_rad'):
                w = want_j[key]
                assert (got_j[key] is None) if math.isnan(w) else got_j[key] == pytest.approx(
                    w, rel=1e-12, abs=1e-15), key
        for key in ('torque_pk_pk_steady_nm', 'torque_mean_steady_nm', 'saturation_share'):
            assert r[key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key
        assert r['sample_rate_hz'] == pytest.approx(RATE, rel=1e-6)
        assert r['feedback_timeouts'] == 0 and r['reference_timeouts'] == 0
    assert runs[0]['saturation_share'][0] == pytest.approx(0.1 / SWITCH, abs=2e-3)


def test_a_message_of_several_points_gives_each_point_at_its_time(tmp_path, capsys):
    one, many = str(tmp_path / 'one'), str(tmp_path / 'many')
    write_bag(one, duration=SHORT)
    write_bag(many, duration=SHORT, lead_in=50)
    a, b = bag_io.read_bag(one), bag_io.read_bag(many)
    assert len(a.reference) == len(b.reference) == len(a.states) > 50
    assert np.allclose(a.reference.t, b.reference.t, atol=1e-9)
    assert np.allclose(a.reference.values['position'], b.reference.values['position'])
    assert b.reference.values['ahead'][:50].sum() > 0  # the message's points were ahead

    def rmse(path):
        return [j['rmse_rad'] for r in run_json(capsys, path)['runs'] for j in r['joints']]
    assert rmse(many) == pytest.approx(rmse(one), rel=1e-12)


def test_rmse_window_narrows_only_the_rmse(bag, capsys):
    whole = run_json(capsys, bag)['runs'][0]
    late = run_json(capsys, bag, '--from', '1.0', '--to', '2.0')['runs'][0]
    t, q_ref, q, _ = signals()
    sel = (t - T0 >= 1.0) & (t - T0 <= 2.0)
    assert late['joints'][0]['rmse_rad'] == pytest.approx(
        metrics.rmse((q_ref - q)[sel, 0]), rel=1e-12)
    assert late['joints'][0]['rise_time_s'] == whole['joints'][0]['rise_time_s']


def test_markdown_tables_and_plots(bag, capsys, tmp_path):
    assert analyze.main([bag, '--plot', str(tmp_path / 'plots')]) == 0
    out = capsys.readouterr().out
    for title in ('## Tracking (Tables 4 and 6)', '## Chattering (Table 5)', '## Run quality',
                  '## Law and gains in force'):
        assert title in out
    assert '| tde_nrlsmc |' in out and '| smc |' in out
    for name in ('tracking', 'errors', 'torques'):
        path = tmp_path / 'plots' / f'{name}.png'
        assert path.stat().st_size > 10_000
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_a_gap_in_the_samples_is_a_feedback_timeout(tmp_path, capsys):
    from uwmanip_control.study.recording import Recording, Series, analyse
    t = np.concatenate([np.arange(0, 1, 0.001), np.arange(1.2, 2, 0.001)])
    zeros = np.zeros((len(t), 1))
    rec = Recording(['j'], Series(t, {'position': zeros, 'effort': zeros}),
                    reference=Series(np.array([0.0]), {'position': np.zeros((1, 1))}))
    (r,) = analyse(rec)
    assert r['feedback_timeouts'] == 1 and r['law'] == 'unknown'


def _bad(capsys, path) -> str:
    assert analyze.main([str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'Traceback' not in err
    assert str(path) in err
    return err


def test_bad_bags_give_one_line_and_exit_code_2(tmp_path, capsys):
    assert 'no such bag' in _bad(capsys, tmp_path / 'nothing')
    write_bag(str(tmp_path / 'empty'), states=False, skip=('/controller/parameters',),
              duration=SHORT)
    assert 'no messages' in _bad(capsys, tmp_path / 'empty')
    write_bag(str(tmp_path / 'no_states'), skip=('/joint_states',), duration=SHORT)
    assert 'no /joint_states' in _bad(capsys, tmp_path / 'no_states')
    write_bag(str(tmp_path / 'no_reference'), skip=('/reference',), duration=SHORT)
    assert 'no reference' in _bad(capsys, tmp_path / 'no_reference')
    write_bag(str(tmp_path / 'cut'), duration=SHORT)
    (mcap_file,) = [f for f in os.listdir(tmp_path / 'cut') if f.endswith('.mcap')]
    data = (tmp_path / 'cut' / mcap_file).read_bytes()
    (tmp_path / 'cut' / mcap_file).write_bytes(data[:len(data) // 2])
    assert 'truncated or corrupted' in _bad(capsys, tmp_path / 'cut')
    write_bag(str(tmp_path / 'wrong_type'), states_type='std_msgs/msg/Float64MultiArray',
              duration=SHORT)
    assert '/joint_states is std_msgs/msg/Float64MultiArray, not sensor_msgs/msg/JointState' \
        in _bad(capsys, tmp_path / 'wrong_type')
    write_bag(str(tmp_path / 'bad_metadata'), duration=SHORT)
    metadata = tmp_path / 'bad_metadata' / 'metadata.yaml'
    metadata.write_text('rosbag2_bagfile_information: {version: [\n')
    assert 'truncated or corrupted' in _bad(capsys, tmp_path / 'bad_metadata')
    write_bag(str(tmp_path / 'other_names'), ref_names=['shoulder', 'elbow'], params=False,
              duration=SHORT)
    err = _bad(capsys, tmp_path / 'other_names')
    assert "['shoulder', 'elbow']" in err and "['joint2', 'joint1']" in err


def test_a_gripper_message_is_skipped_and_a_duplicated_sample_is_one(tmp_path, capsys):
    """A gripper's JointState on the topic (first, and every 100 samples) is another
    device's; a sample recorded twice (same stamp) is one: the metrics are unchanged."""
    plain = tmp_path / 'plain'
    write_bag(str(plain), duration=SHORT)
    want = run_json(capsys, str(plain))['runs'][0]
    for name, kw in (('gripper', {'gripper': True}), ('twice', {'duplicate': True})):
        write_bag(str(tmp_path / name), duration=SHORT, **kw)
        got = run_json(capsys, str(tmp_path / name))['runs'][0]
        assert got['samples'] == want['samples'], name
        assert got['sample_rate_hz'] == pytest.approx(want['sample_rate_hz']), name
        assert got['joints'] == want['joints'], name


def test_bad_options_exit_2(bag, capsys):
    with pytest.raises(SystemExit) as e:
        analyze.main([bag, '--from', '2', '--to', '1'])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        analyze.main([bag, '--from', 'nan'])
    assert e.value.code == 2


def _share_bag(path: str, lost=(), last_stamps: bool = True) -> int:
    """A 53.3 Hz joint_states stream and the driver's counter read once a second.

    Each sample is stamped when it was taken and published 20 ms later, 120 ms later from
    t = 3 s on (a loaded host); the counter's readings are stamped when they are published.
    Returns the count of messages published between the first and last reading.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    w = Writer(path, version=9)
    w.open()
    c_js = w.add_connection('/joint_states', 'sensor_msgs/msg/JointState', typestore=store)
    c_diag = w.add_connection('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
                              typestore=store)
    period = 18.75e-3
    events = []  # (publication time, message, connection)
    published, last_ns = 0, 0
    samples = [T0 + k * period for k in range(320)]
    for k, t in enumerate(samples):
        js = JointState(name=JOINTS, position=[0.0, 0.0], velocity=[0.0, 0.0])
        _stamp(js, t)
        events.append((t + (0.02 if t < T0 + 3.0 else 0.12), 'js', js, k))
    events.sort(key=lambda e: e[0])
    readings = [T0 + r for r in (0.5, 1.5, 2.5, 3.5, 4.5, 5.5)]
    n_between, first = 0, None
    for when, _, js, k in events:
        while readings and readings[0] < when:
            t_read = readings.pop(0)
            values = [KeyValue(key='joint_states_published', value=str(published))]
            if last_stamps:
                values.append(KeyValue(key='joint_states_published_last_stamp_ns',
                                       value=str(last_ns)))
            arr = DiagnosticArray(status=[DiagnosticStatus(name='/serial_driver: servo link',
                                                           values=values)])
            _stamp(arr, t_read)
            w.write(c_diag, int(t_read * 1e9), bytes(store.serialize_cdr(
                to_store(arr, store), c_diag.msgtype)))
            first = published if first is None else first
            n_between = published - first
        published += 1
        last_ns = js.header.stamp.sec * 10**9 + js.header.stamp.nanosec
        if k not in lost:
            w.write(c_js, int(when * 1e9), bytes(store.serialize_cdr(to_store(js, store),
                                                                     c_js.msgtype)))
    w.close()
    return n_between


def test_the_recorded_share_is_exact_by_the_newest_counted_stamp(tmp_path):
    """A recorder's share counts exactly what was published between two counter readings.

    Read at the stamp of the newest message counted, the count is exact whatever the
    latency; read at the diagnostics' own stamp it is off by the latency's change (here
    100 ms, 5.3 samples), which made a complete bag look INCOMPLETE on a loaded host.
    """
    from uwmanip_control.study.experiment import recorded_share
    n = _share_bag(str(tmp_path / 'exact'))
    assert n > 250
    assert recorded_share(str(tmp_path / 'exact'), '')['/joint_states'] == (n, n)
    n_lost = _share_bag(str(tmp_path / 'lost'), lost=(100, 101, 250))
    assert recorded_share(str(tmp_path / 'lost'), '')['/joint_states'] == (n_lost - 3, n_lost)
    # A publisher without the last stamp: the diagnostics' stamp, and the old error.
    n_old = _share_bag(str(tmp_path / 'old'), last_stamps=False)
    recorded, published = recorded_share(str(tmp_path / 'old'), '')['/joint_states']
    assert published == n_old and abs(recorded - published - 0.1 / 18.75e-3) <= 1.0
