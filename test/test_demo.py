"""The main job, shortened: processes, rosbag2 output, metrics, plots."""

import json
import math
import os

import pytest

from uwmanip_control.study import demo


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
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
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
