"""The main job, shortened: processes, rosbag2 output, metrics, plots."""

import json
import math
import os

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState

from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.ros.qos import QOS
from uwmanip_control.study import analyze, bag_io, demo, experiment, recording


def test_demo_runs_records_a_bag_and_reports(tmp_path, capsys, domain_id, monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    assert demo.main(['--law', 'tde_nrlsmc', '--duration', '1.5', '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert 'TDE-NRLSMC' in out and 'study RMSE' in out
    summary = json.loads((tmp_path / 'closed_loop.json').read_text())
    res = summary['controllers']['TDE-NRLSMC']
    # The loop tracks as the study does: the arm rises to the reference (a controller that
    # refused the reference, e.g. on a clock mismatch, would leave rise time undefined).
    # Over 1.5 s the RMSE is mostly the reaching phase; the study's rise is 0.47-0.49 s.
    for j in res['joints']:
        assert math.isfinite(j['rise_time_s']) and 0.3 < j['rise_time_s'] < 0.7, j
        assert 0.0 < j['rmse_rad'] < 0.2, j
    assert os.path.getsize(tmp_path / 'closed_loop.png') > 20000
    # The bag is a rosbag2 that `ros2 bag` (here: the rosbags reader) can open.
    with AnyReader([tmp_path / 'bag_tde_nrlsmc'],
                   default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        assert topics['/joint_states'] >= 1400 and topics['/effort_controller/commands'] >= 1400
        for name in demo.TOPICS:
            assert name in topics, name
        conn = [c for c in reader.connections if c.topic == '/controller/tde_estimate'][0]
        for _, _, raw in reader.messages(connections=[conn]):
            msg = reader.deserialize(raw, conn.msgtype)
            assert list(msg.name) == ['joint1', 'joint2'] and len(msg.effort) == 2
            break


def test_demo_refuses_without_loopback_discovery(monkeypatch):
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE')
    with pytest.raises(SystemExit, match='LOCALHOST'):
        demo.main(['--duration', '1'])


def test_a_demo_bag_round_trips_through_uwmanip_analyze(tmp_path, capsys, domain_id,
                                                        monkeypatch):
    """Live errors = the bag's analysis within 1 %; QoS, simulated log times, parameters."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    bag = tmp_path / 'bag'
    loop = demo.DemoLoop(Law.TDE_NRLSMC, str(bag))
    loop.start()
    live = []
    loop.node.create_subscription(JointState, '/controller/error', lambda m: live.append(
        (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, list(m.position))), QOS)
    try:
        loop.spin_until(2.0, progress_every=10.0)
    finally:
        loop.stop()
    assert analyze.main([str(bag), '--json']) == 0
    (run,) = json.loads(capsys.readouterr().out)['runs']
    assert run['law'] == 'tde_nrlsmc' and run['parameters']['k1'] == 3.0  # Table 3
    # Each live error against the bag's at the same stamp (the observer may join late or,
    # on a loaded host, miss some: it is judged on what it got).
    al = recording.align(bag_io.read_bag(str(bag)))
    bag_e = {round(t * 1e6): al.q_ref[k] - al.q[k] for k, t in enumerate(al.t) if al.covered[k]}
    pairs = [(np.array(e), bag_e[round(t * 1e6)]) for t, e in live if round(t * 1e6) in bag_e]
    assert len(pairs) > 500, (len(pairs), len(live))
    worst = max(float(np.max(np.abs(a - b))) for a, b in pairs)
    scale = max(float(np.max(np.abs(b))) for _, b in pairs)
    assert worst <= 0.01 * scale, (worst, scale)
    assert run['sample_rate_hz'] == pytest.approx(1000.0, rel=0.01)  # simulated time
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        # Log times are simulated: 2 s of simulated run is a 2 s bag, whatever the wall time.
        assert reader.duration * 1e-9 == pytest.approx(2.0, abs=0.1)
        counts = {c.topic: c.msgcount for c in reader.connections}
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert qos['/reference'][0].durability is QosDurability.TRANSIENT_LOCAL
    assert qos['/controller/parameters'][0].durability is QosDurability.TRANSIENT_LOCAL
    assert qos['/joint_states'][0].durability is QosDurability.VOLATILE
    assert counts['/joint_states'] == loop.recorder.counts['/joint_states']
    # An independent reader: the MCAP library sees the same topics and counts.
    mcap_reader = pytest.importorskip('mcap.reader')
    (name,) = [f for f in os.listdir(bag) if f.endswith('.mcap')]
    with open(bag / name, 'rb') as f:
        summary = mcap_reader.make_reader(f).get_summary()
    by_topic = {summary.channels[cid].topic: n
                for cid, n in summary.statistics.channel_message_counts.items()}
    assert by_topic == counts


def test_the_experiment_demo_path_runs_in_process_and_reports(tmp_path, capsys, domain_id,
                                                              monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    assert experiment.main(['--demo', '--law', 'tde_smc', '--duration', '1',
                            '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert '## Tracking (Tables 4 and 6)' in out and '| tde_smc |' in out
    assert (tmp_path / 'bag_tde_smc' / 'metadata.yaml').exists()
